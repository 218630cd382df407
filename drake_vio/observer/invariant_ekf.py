"""The right-invariant EKF on SE_2(3) with known landmarks, in numpy
(docs/invariant_ekf.md): the baseline estimator a user would pick instead
of the hybrid observer.

State X̂ = Ψ̄(R̂, v̂, p̂) of the IMU frame S in world, optionally the IMU
biases θ̂ = [b̂_g; b̂_a]; error η = X̂ X⁻¹ ≈ exp(ξ^∧), ξ = [ξ_R; ξ_v; ξ_p];
bias error ζ = θ̂ − θ; covariance P of [ξ; ζ] (9 or 15 rows).

These functions are the filter, and the block (``ekf_system``) runs them
as they are: the filter's work is 9×9 and 15×15 matrix algebra, which
numpy does well. The one formula evaluated at every integrator step, the
estimate carried from the last tick to the present for the outputs, has
a float kernel too (``carry_floats``, the form of ``propagate_mean``;
docs/performance.md, "Kernels").
"""

import math
from dataclasses import dataclass

import numpy as np

from drake_vio.lie import (
    expm_se23,
    hat,
    se23_exp,
    so3_left_jacobian,
    so3_log,
)
from drake_vio.lie_floats import cross, mat_mul, mat_vec, se3_exp
from drake_vio.validation import require_nonnegative, require_positive

NAV = 9  # [ξ_R, ξ_v, ξ_p]
BIAS = 6  # [ζ_g, ζ_a]
# The largest σ or noise density a config may give.
_LARGEST_SIGMA = 1e6


@dataclass
class InvariantEkfConfig:
    """The invariant EKF's settings (``observer.ekf``; used with
    ``loop.estimator: invariant_ekf``).

    Attributes:
        rate_hz: the tick rate for a continuous IMU (a sampled one sets
            the ticks: one after each sample; ``ekf_system``).
        attitude_sigma_deg, velocity_sigma_m_s, position_sigma_m: the
            initial estimate's 1σ errors in world coordinates; P(0) is
            their covariance mapped into the invariant error
            (``initial_covariance``).
        bias_states: estimate the IMU biases too (15 states).
        gyro_bias_sigma_rad_s, accel_bias_sigma_m_s2: their initial 1σ.
        gyro_noise_density, accel_noise_density, gyro_bias_walk,
            accel_bias_walk: the IMU noise the filter assumes; None = the
            IMU's own datasheet values (``imu.*``), or for an ideal IMU,
            which has none, the ``IDEAL_IMU_NOISE`` floor.
        landmark_sigma_floor_m: added in quadrature to each landmark's
            stereo covariance (a noise-free camera reports zero).
    """

    rate_hz: float = 1000.0
    attitude_sigma_deg: float = 30.0
    velocity_sigma_m_s: float = 0.3
    position_sigma_m: float = 0.5
    bias_states: bool = False
    gyro_bias_sigma_rad_s: float = 2e-3
    accel_bias_sigma_m_s2: float = 0.05
    gyro_noise_density: float | None = None
    accel_noise_density: float | None = None
    gyro_bias_walk: float | None = None
    accel_bias_walk: float | None = None
    landmark_sigma_floor_m: float = 2e-4

    def validate(self, prefix="observer.ekf"):
        """Raises ValueError naming the first bad field (each σ and density
        at most ``_LARGEST_SIGMA``, so that its square is a finite
        covariance)."""
        require_positive(f"{prefix}.rate_hz", self.rate_hz)
        sigmas = ["attitude_sigma_deg", "velocity_sigma_m_s",
                  "position_sigma_m", "gyro_bias_sigma_rad_s",
                  "accel_bias_sigma_m_s2"]
        for name in sigmas:
            require_positive(f"{prefix}.{name}", getattr(self, name))
        densities = ["gyro_noise_density", "accel_noise_density",
                     "gyro_bias_walk", "accel_bias_walk",
                     "landmark_sigma_floor_m"]
        for name in densities:
            if getattr(self, name) is not None:
                require_nonnegative(f"{prefix}.{name}", getattr(self, name))
        for name in sigmas + densities:
            value = getattr(self, name)
            if value is not None and float(value) > _LARGEST_SIGMA:
                raise ValueError(f"{prefix}.{name} must be at most "
                                 f"{_LARGEST_SIGMA:g} (got {value}): its "
                                 f"square is a covariance")
        if not isinstance(self.bias_states, bool):
            raise ValueError(f"{prefix}.bias_states must be true or false "
                             f"(got {self.bias_states!r})")
        return self

    @property
    def dimension(self):
        return NAV + (BIAS if self.bias_states else 0)


# The noise an ideal (noise-free) IMU is assumed to have: a filter that
# believes its IMU perfect stops listening to the camera.
IDEAL_IMU_NOISE = dict(gyro_noise_density=1e-4, accel_noise_density=1e-3,
                       gyro_bias_walk=1e-6, accel_bias_walk=1e-5)


@dataclass(frozen=True)
class AssumedImuNoise:
    """Continuous-time IMU noise densities the filter assumes (Kalibr's
    model, docs/arm.md §4): white noise σ_g [rad/s/√Hz], σ_a [m/s²/√Hz],
    bias random walks σ_bg [rad/s²/√Hz], σ_ba [m/s³/√Hz]."""

    gyro: float
    accel: float
    gyro_bias_walk: float
    accel_bias_walk: float

    @staticmethod
    def assumed(config: InvariantEkfConfig, imu_densities=None):
        """The noise of ``config``, its None fields taken from
        ``imu_densities`` (a dict with ``IDEAL_IMU_NOISE``'s keys; None =
        an ideal IMU)."""
        source = IDEAL_IMU_NOISE if imu_densities is None else imu_densities
        given = {name: getattr(config, name) for name in IDEAL_IMU_NOISE}
        return AssumedImuNoise(*(
            float(source[name] if value is None else value)
            for name, value in given.items()))

    def continuous_covariance(self, bias_states):
        """Q_c = blkdiag(σ_g² I, σ_a² I, 0 [, σ_bg² I, σ_ba² I])."""
        diagonal = [self.gyro**2] * 3 + [self.accel**2] * 3 + [0.0] * 3
        if bias_states:
            diagonal += ([self.gyro_bias_walk**2] * 3
                         + [self.accel_bias_walk**2] * 3)
        return np.diag(diagonal)


# ---------------------------------------------------------------- group maps


def adjoint(R, v, p):
    """Ad_X = [[R, 0, 0], [v× R, R, 0], [p× R, 0, R]] (9×9) of
    X = Ψ̄(R, v, p): exp((Ad_X ξ)^∧) = X exp(ξ^∧) X⁻¹."""
    A = np.zeros((NAV, NAV))
    A[0:3, 0:3] = A[3:6, 3:6] = A[6:9, 6:9] = R
    A[3:6, 0:3] = hat(v) @ R
    A[6:9, 0:3] = hat(p) @ R
    return A


def right_error(R_hat, v_hat, p_hat, R, v, p):
    """ξ = log(X̂ X⁻¹), the right-invariant error of an estimate against
    the truth (for NEES and tests)."""
    R_err = R_hat @ R.T
    phi = so3_log(R_err)
    J_inv = np.linalg.inv(so3_left_jacobian(phi))
    return np.concatenate([phi, J_inv @ (v_hat - R_err @ v),
                           J_inv @ (p_hat - R_err @ p)])


def initial_covariance(config: InvariantEkfConfig, v_hat, p_hat):
    """P(0): the world-frame errors (attitude φ with R̂ = Exp(φ) R, δv, δp)
    of ``config``'s σ, mapped into ξ to first order:
    ξ_R = φ, ξ_v = δv + v̂× φ, ξ_p = δp + p̂× φ (docs/invariant_ekf.md,
    "Initialization": an attitude error alone makes a position error
    ‖φ‖‖p̂‖ in invariant coordinates)."""
    J = np.eye(NAV)
    J[3:6, 0:3] = hat(v_hat)
    J[6:9, 0:3] = hat(p_hat)
    world = np.diag([np.radians(config.attitude_sigma_deg)**2] * 3
                    + [config.velocity_sigma_m_s**2] * 3
                    + [config.position_sigma_m**2] * 3)
    P = np.zeros((config.dimension, config.dimension))
    P[:NAV, :NAV] = J @ world @ J.T
    if config.bias_states:
        P[NAV:, NAV:] = np.diag([config.gyro_bias_sigma_rad_s**2] * 3
                                + [config.accel_bias_sigma_m_s2**2] * 3)
    return P


# --------------------------------------------------------------- propagation


def body_increments(omega, a, dt):
    """(ΔR, Δv, Δp): the IMU frame's motion over dt at constant body rate
    ω and specific force a, gravity aside: ΔR = Exp(ω dt), Δv = J(ω dt) a dt,
    Δp = N(ω dt) a dt² (the closed form of ``lie.expm_se23``)."""
    W = np.zeros((5, 5))
    W[:3, :3] = hat(np.asarray(omega) * dt)
    W[:3, 3] = np.asarray(a) * dt
    W[3, 4] = dt
    E = expm_se23(W)
    return E[:3, :3], E[:3, 3], E[:3, 4]


def propagate_mean(R, v, p, omega, a, gravity, dt):
    """X(t + dt) for constant ω, a (exact): R⁺ = R ΔR,
    v⁺ = v + g dt + R Δv, p⁺ = p + v dt + ½ g dt² + R Δp."""
    dR, dv, dp = body_increments(omega, a, dt)
    g = np.asarray(gravity)
    return (R @ dR, v + g * dt + R @ dv,
            p + v * dt + 0.5 * g * dt * dt + R @ dp)


def carry_floats(R, v, p, omega, a, gravity, tau):
    """``propagate_mean`` on floats (R a row-major 9-tuple, vectors
    3-tuples): ΔR and J(φ) aτ from ``lie_floats.se3_exp``, and
    Δp = N(φ) aτ² = ½aτ² + C φ×aτ² + D φ×(φ×aτ²), φ = ωτ, with
    C = (θ − sin θ)/θ³, D = (θ²/2 + cos θ − 1)/θ⁴ (series for small θ)."""
    phi = (omega[0] * tau, omega[1] * tau, omega[2] * tau)
    dR, dv = se3_exp(phi + (a[0] * tau, a[1] * tau, a[2] * tau))
    t2 = phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2
    if t2 < 4e-4:
        C = (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0)) / 6.0
        D = (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0)) / 24.0
    else:
        theta = math.sqrt(t2)
        C = (theta - math.sin(theta)) / (t2 * theta)
        D = (0.5 * t2 + math.cos(theta) - 1.0) / (t2 * t2)
    tau2 = tau * tau
    b = (a[0] * tau2, a[1] * tau2, a[2] * tau2)
    u1 = cross(phi, b)
    u2 = cross(phi, u1)
    dp = tuple(0.5 * b[i] + C * u1[i] + D * u2[i] for i in range(3))
    Rdv, Rdp = mat_vec(R, dv), mat_vec(R, dp)
    g = gravity
    return (mat_mul(R, dR),
            tuple(v[i] + g[i] * tau + Rdv[i] for i in range(3)),
            tuple(p[i] + v[i] * tau + 0.5 * g[i] * tau2 + Rdp[i]
                  for i in range(3)))


def error_transition(R, v, p, gravity, dt, bias_states, end=None):
    """Φ = exp(A dt) of the error dynamics ξ̇ = A ξ (+ bias columns).

    A = [[0, 0, 0], [g×, 0, 0], [0, I, 0]] is nilpotent (A³ = 0), so
    exp(A dt) = I + A dt + ½ A² dt² exactly. With bias states the ζ
    columns are ∫₀^dt exp(A s) ds B, B = −Ad_X̂[:, :6] (the "imperfect"
    InEKF: they depend on the estimate). Ad_X̂ moves within the step
    (v̂ by g dt), so B is the mean of its values at the start (R, v, p)
    and at ``end`` = (R⁺, v⁺, p⁺) when given, at the start alone if not.
    """
    G = hat(gravity)
    n = NAV + (BIAS if bias_states else 0)
    Phi = np.eye(n)
    Phi[3:6, 0:3] = G * dt
    Phi[6:9, 0:3] = 0.5 * G * dt * dt
    Phi[6:9, 3:6] = np.eye(3) * dt
    if bias_states:
        B = -adjoint(R, v, p)[:, :BIAS]
        if end is not None:
            B = 0.5 * (B - adjoint(*end)[:, :BIAS])
        A = np.zeros((NAV, NAV))
        A[3:6, 0:3] = G
        A[6:9, 3:6] = np.eye(3)
        integral = (np.eye(NAV) * dt + A * dt**2 / 2
                    + A @ A * dt**3 / 6)
        Phi[:NAV, NAV:] = integral @ B
    return Phi


def propagate(R, v, p, bias, P, gyro, accel, gravity, dt, Q_c):
    """One propagation step on held IMU readings (docs/invariant_ekf.md,
    "Propagation"): the mean exactly, P⁺ = Φ P Φᵀ + Φ G Q_c Gᵀ Φᵀ dt with
    G = blkdiag(Ad_X̂ [, I₆]) mapping the IMU noise into ξ (and ζ).

    ``bias`` is None (9 states) or [b̂_g; b̂_a]; returns (R, v, p, P).
    """
    bias_states = bias is not None
    omega = np.asarray(gyro) - (bias[:3] if bias_states else 0.0)
    a = np.asarray(accel) - (bias[3:] if bias_states else 0.0)
    # The mean by its float kernel (``carry_floats``, tested against
    # ``propagate_mean``).
    R1, v1, p1 = carry_floats(
        tuple(R.ravel().tolist()), tuple(v.tolist()), tuple(p.tolist()),
        tuple(omega.tolist()), tuple(a.tolist()), tuple(gravity), dt)
    end = (np.reshape(R1, (3, 3)), np.array(v1), np.array(p1))
    Phi = error_transition(R, v, p, gravity, dt, bias_states, end)
    G = np.eye(P.shape[0])
    G[:NAV, :NAV] = adjoint(R, v, p)
    noise = Phi @ G
    P = Phi @ P @ Phi.T + noise @ Q_c @ noise.T * dt
    return (*end, 0.5 * (P + P.T))


# -------------------------------------------------------------------- update


def landmark_jacobian(points_W):
    """H (3m × 9): H_i = [p_i×, 0, −I], so that the innovation
    z_i = R̂ y_i + p̂ − p_i ≈ −H_i ξ + R̂ n_i (docs/invariant_ekf.md,
    "Landmark update"); constant, the invariant EKF's defining property."""
    points = np.asarray(points_W, dtype=float)
    H = np.zeros((3 * len(points), NAV))
    for i, p_i in enumerate(points):
        H[3 * i:3 * i + 3, 0:3] = hat(p_i)
        H[3 * i:3 * i + 3, 6:9] = -np.eye(3)
    return H


def innovation(R, p, points_W, y_S):
    """z = [R̂ y_i + p̂ − p_i]_i stacked (3m)."""
    return (np.asarray(y_S) @ R.T + p - np.asarray(points_W)).ravel()


def update(R, v, p, bias, P, points_W, y_S, Sigma_S):
    """The landmark update of one camera frame (docs/invariant_ekf.md):
    S = H P Hᵀ + N with N = blkdiag(R̂ Σ_i R̂ᵀ), K = P Hᵀ S⁻¹, δ = K z,
    X̂ ← exp(δ_{1:9}^∧) X̂, θ̂ ← θ̂ + δ_{10:15}, Joseph-form P.

    Args:
        points_W: m×3 known landmark positions p_i (the valid ones).
        y_S: m×3 measurements y_i in S.
        Sigma_S: m×3×3 covariances of y_i in S.

    Returns:
        (R, v, p, bias, P, z): the corrected estimate and the innovation.
    """
    n = P.shape[0]
    H = np.zeros((3 * len(points_W), n))
    H[:, :NAV] = landmark_jacobian(points_W)
    z = innovation(R, p, points_W, y_S)
    N = np.zeros((H.shape[0], H.shape[0]))
    for i, Sigma in enumerate(Sigma_S):
        N[3 * i:3 * i + 3, 3 * i:3 * i + 3] = R @ Sigma @ R.T
    PHt = P @ H.T
    S = H @ PHt + N
    K = np.linalg.solve(S, PHt.T).T
    delta = K @ z
    E = se23_exp(delta[:NAV])
    R_new = E[:3, :3] @ R
    v_new = E[:3, :3] @ v + E[:3, 3]
    p_new = E[:3, :3] @ p + E[:3, 4]
    if bias is not None:
        bias = bias + delta[NAV:]
    IKH = np.eye(n) - K @ H
    P = IKH @ P @ IKH.T + K @ N @ K.T
    return R_new, v_new, p_new, bias, 0.5 * (P + P.T), z


def nees(xi, P_nav):
    """ξᵀ P⁻¹ ξ over the 9 navigation states: χ²(9) for a consistent
    filter."""
    return float(xi @ np.linalg.solve(P_nav, xi))

