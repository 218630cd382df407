"""The right-invariant EKF's formulas (drake_vio/observer/invariant_ekf.py)
against independent references: a fine Runge–Kutta integration of the
rigid-body motion, finite differences of the error maps, and the χ²
distribution its NEES must follow when the noise is what it assumes."""

import numpy as np
import pytest
import rigid_body_truth as rb

from drake_vio.lie import se23_exp, so3_exp
from drake_vio.observer import invariant_ekf as ekf

G = np.array([0.0, 0.0, -9.81])


def _random_state(rng):
    return (so3_exp(rng.normal(size=3)), rng.normal(size=3),
            rng.normal(size=3) * 2)


def _left_perturb(xi, R, v, p):
    """X̂ = exp(ξ^∧) X."""
    E = se23_exp(xi)
    return E[:3, :3] @ R, E[:3, :3] @ v + E[:3, 3], E[:3, :3] @ p + E[:3, 4]


def _rk4(R, v, p, omega, a, dt, steps=400):
    """Ṙ = R ω×, v̇ = R a + g, ṗ = v by classical RK4 on the 3×3 matrix."""
    def f(x):
        R, v, _ = x[:9].reshape(3, 3), x[9:12], x[12:]
        W = np.array([[0, -omega[2], omega[1]], [omega[2], 0, -omega[0]],
                      [-omega[1], omega[0], 0]])
        return np.concatenate([(R @ W).ravel(), R @ a + G, v])
    x = np.concatenate([R.ravel(), v, p])
    h = dt / steps
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x[:9].reshape(3, 3), x[9:12], x[12:]


@pytest.mark.parametrize("seed", range(4))
def test_propagation_is_the_exact_motion_at_constant_rate_and_force(seed):
    rng = np.random.default_rng(seed)
    R, v, p = _random_state(rng)
    omega, a = rng.normal(size=3) * 2, rng.normal(size=3) * 5
    dt = 0.2  # long, so that a first-order step would be far off
    exact = ekf.propagate_mean(R, v, p, omega, a, G, dt)
    for ours, reference in zip(exact, _rk4(R, v, p, omega, a, dt),
                               strict=True):
        np.testing.assert_allclose(ours, reference, atol=1e-9)
    # The first-order step of the spec is not: the test can tell.
    assert np.linalg.norm(v + (R @ a + G) * dt - exact[1]) > 1e-3


@pytest.mark.parametrize("size", [1e-5, 0.3])
def test_the_error_transition_is_the_log_linear_error_dynamics(size):
    """η = X̂X⁻¹ of two motions under the same IMU readings evolves as
    ξ(t) = Φ ξ(0): to first order for a small error, and, the invariant
    EKF's log-linear property, exactly for a large one too."""
    rng = np.random.default_rng(7)
    R, v, p = _random_state(rng)
    omega, a, dt = rng.normal(size=3), rng.normal(size=3) * 3, 0.1
    xi = size * rng.normal(size=9)
    R_hat, v_hat, p_hat = _left_perturb(xi, R, v, p)
    truth = ekf.propagate_mean(R, v, p, omega, a, G, dt)
    estimate = ekf.propagate_mean(R_hat, v_hat, p_hat, omega, a, G, dt)
    Phi = ekf.error_transition(R_hat, v_hat, p_hat, G, dt, False)
    np.testing.assert_allclose(ekf.right_error(*estimate, *truth),
                               Phi @ xi, rtol=1e-9, atol=1e-12)


def test_the_bias_columns_match_finite_differences():
    """A bias error ζ in the estimate's IMU readings makes the error
    Φ[:, 9:] ζ after one step (to first order in ζ)."""
    rng = np.random.default_rng(3)
    R, v, p = _random_state(rng)
    omega, a, dt = rng.normal(size=3), rng.normal(size=3) * 3, 0.01
    truth = ekf.propagate_mean(R, v, p, omega, a, G, dt)
    Phi = ekf.error_transition(R, v, p, G, dt, True, end=truth)
    eps = 1e-6
    for k in range(6):
        zeta = np.zeros(6)
        zeta[k] = eps  # θ̂ − θ: the estimate subtracts a bias too large
        estimate = ekf.propagate_mean(R, v, p, omega - zeta[:3],
                                      a - zeta[3:], G, dt)
        column = ekf.right_error(*estimate, *truth) / eps
        np.testing.assert_allclose(column, Phi[:9, 9 + k],
                                   atol=1e-3 * np.abs(Phi[:9, 9:]).max())


def test_the_landmark_jacobian_matches_finite_differences():
    """z = R̂ y_i + p̂ − p_i with X̂ = exp(ξ^∧) X: ∂z/∂ξ = −H at ξ = 0."""
    rng = np.random.default_rng(5)
    R, v, p = _random_state(rng)
    points = rng.normal(size=(4, 3)) * 3
    y = (points - p) @ R  # exact measurements of X
    H = ekf.landmark_jacobian(points)
    eps = 1e-6
    numeric = np.zeros_like(H)
    for k in range(9):
        step = np.zeros(9)
        step[k] = eps
        plus = _left_perturb(step, R, v, p)
        minus = _left_perturb(-step, R, v, p)
        numeric[:, k] = (ekf.innovation(plus[0], plus[2], points, y)
                         - ekf.innovation(minus[0], minus[2], points, y)
                         ) / (2 * eps)
    np.testing.assert_allclose(numeric, -H, atol=1e-8)


def test_an_exact_frame_removes_most_of_a_small_error():
    rng = np.random.default_rng(11)
    R, v, p = _random_state(rng)
    points = rng.normal(size=(5, 3)) * 3
    y = (points - p) @ R
    config = ekf.InvariantEkfConfig(attitude_sigma_deg=2.0,
                                    position_sigma_m=0.05)
    xi = np.concatenate([np.radians(1.0) * np.array([1, -1, 0.5]),
                         [0.01, 0, 0], [0.02, -0.01, 0.03]])
    R_hat, v_hat, p_hat = _left_perturb(xi, R, v, p)
    P = ekf.initial_covariance(config, v_hat, p_hat)
    Sigma = np.repeat(np.eye(3)[None] * 1e-6, 5, axis=0)
    R1, v1, p1, _, P1, z = ekf.update(R_hat, v_hat, p_hat, None, P, points,
                                      y, Sigma)
    after = ekf.right_error(R1, v1, p1, R, v, p)
    assert np.linalg.norm(after[[0, 1, 2, 6, 7, 8]]) < 0.02 * np.linalg.norm(
        xi[[0, 1, 2, 6, 7, 8]])
    observed = [0, 1, 2, 6, 7, 8]  # (one frame says nothing of v)
    assert (np.trace(P1[np.ix_(observed, observed)])
            < 0.01 * np.trace(P[np.ix_(observed, observed)]))
    assert np.all(np.linalg.eigvalsh(P1) > 0)
    # The wrong sign would double the error instead.
    assert np.linalg.norm(z) > 0


def _simulate_filter(seed, duration=8.0, bias_states=False):
    """The filter on rb's motion with exactly the noise it assumes: IMU
    samples at 200 Hz (the truth at mid-interval plus white noise
    σ/√Δt), four landmarks at 30 Hz with an anisotropic covariance (1 cm
    along one axis of S, 1.5 mm across, like a stereo depth error), and
    an initial error drawn from P(0). Returns the NEES at every frame."""
    rng = np.random.default_rng(seed)
    dt, frame_every = 0.005, 7  # ≈ 28.6 Hz
    noise = ekf.AssumedImuNoise(1.75e-4, 6e-4, 0.0, 0.0)
    Q_c = noise.continuous_covariance(bias_states)
    config = ekf.InvariantEkfConfig(attitude_sigma_deg=3.0,
                                    velocity_sigma_m_s=0.05,
                                    position_sigma_m=0.05,
                                    bias_states=bias_states)
    R, p, v, _ = rb.pose(0.0)
    P = ekf.initial_covariance(config, v, p)
    xi0 = np.linalg.cholesky(P[:9, :9]) @ rng.normal(size=9)
    R_hat, v_hat, p_hat = _left_perturb(xi0, R, v, p)
    bias = np.zeros(6) if bias_states else None
    axis_S = np.array([0.0, 0.6, 0.8])
    Sigma_1 = 1.5e-3**2 * np.eye(3) + (1e-2**2 - 1.5e-3**2) * np.outer(
        axis_S, axis_S)
    chol = np.linalg.cholesky(Sigma_1)
    Sigma = np.repeat(Sigma_1[None], len(rb.LANDMARKS_6_1), axis=0)
    values = []
    for k in range(int(duration / dt)):
        t = k * dt
        if k % frame_every == 0:
            y = rb.measurements(t, rb.LANDMARKS_6_1)
            y = y + rng.normal(size=y.shape) @ chol.T
            R_hat, v_hat, p_hat, bias, P, _ = ekf.update(
                R_hat, v_hat, p_hat, bias, P, rb.LANDMARKS_6_1, y, Sigma)
            R, p, v, _ = rb.pose(t)
            xi = ekf.right_error(R_hat, v_hat, p_hat, R, v, p)
            values.append((t, ekf.nees(xi, P[:9, :9])))
        gyro, accel = rb.imu(t + dt / 2)
        gyro = gyro + rng.normal(size=3) * noise.gyro / np.sqrt(dt)
        accel = accel + rng.normal(size=3) * noise.accel / np.sqrt(dt)
        R_hat, v_hat, p_hat, P = ekf.propagate(
            R_hat, v_hat, p_hat, bias, P, gyro, accel, rb.GRAVITY, dt, Q_c)
    return np.array(values)


# χ²(9) quantiles 0.025 and 0.975.
CHI2_9 = (2.700389, 19.022768)


@pytest.mark.slow
@pytest.mark.parametrize("bias_states", [False, True])
def test_the_nees_follows_chi_squared_with_nine_degrees_of_freedom(
        bias_states):
    runs = [_simulate_filter(seed, bias_states=bias_states)
            for seed in range(6)]
    after = np.concatenate([r[r[:, 0] >= 1.0, 1] for r in runs])
    inside = np.mean((after >= CHI2_9[0]) & (after <= CHI2_9[1]))
    assert inside >= 0.90, f"{inside:.1%} of the NEES in the 95 % band"
    # and centred on 9, as a consistent filter's is
    assert 7.0 < np.mean(after) < 11.0, np.mean(after)


@pytest.mark.parametrize("seed", range(6))
def test_the_float_kernel_is_propagate_mean(seed):
    rng = np.random.default_rng(seed)
    R, v, p = _random_state(rng)
    # small and large rotations (the series and the closed form)
    omega = rng.normal(size=3) * (0.01 if seed % 2 else 3.0)
    a, tau = rng.normal(size=3) * 5, 0.004 * (1 + seed)
    reference = ekf.propagate_mean(R, v, p, omega, a, G, tau)
    kernel = ekf.carry_floats(tuple(R.ravel()), tuple(v), tuple(p),
                              tuple(omega), tuple(a), tuple(G), tau)
    np.testing.assert_allclose(np.reshape(kernel[0], (3, 3)), reference[0],
                               atol=1e-14)
    np.testing.assert_allclose(kernel[1], reference[1], atol=1e-13)
    np.testing.assert_allclose(kernel[2], reference[2], atol=1e-13)
