"""The hybrid visual-inertial observer on SE_2(3) as pure functions.

Implements docs/math.md §2 (= Wang & Tayebi's HINO with constant gains), not the
paper's literal eqs. 16 and 20 (errata E1–E7 in docs/errata.md):

* flow (§2.3): with e_i = p_i − p̂ − R̂ y_i, ē = Σ k_i e_i and
  A1 = Σ k_i e_i (p_i − p_c)ᵀ,
  Δ_R = k_R skew(A1), dR̂/dt = R̂ hat(ω) + Δ_R R̂,
  dv̂/dt = R̂ a + g + Δ_R v̂ + k_v2 ē, dp̂/dt = v̂ + Δ_R (p̂ − p_c) + k_p ē;
* jumps (§2.4): three candidates R_q = ℜ(θ, u_q) about the eigenvectors of
  the landmark covariance M3, rotation about the centroid p_c; jump when
  Φ(R̂) − min_q Φ(R_qᵀR̂) ≥ δ, 0 < δ < (1 − cos θ)(λ1 + λ2).

Only the landmarks flagged valid count: the centroid, covariance, δ and
gains are those of the valid subset (``LandmarkGeometry``).
"""

import math
from dataclasses import dataclass

import numpy as np

from drake_vio.lie import hat, project_to_so3, rodrigues, skew, so3_exp

# Two eigenvalues of M3 closer than this (relative) count as equal in the δ
# rule of the authors' code (docs/math.md §2.4).
_EQUAL_EIGENVALUES = 1e-9
# Below this second principal moment (relative to the largest, or 1 m²) the
# valid landmarks count as collinear: attitude unobservable, no correction.
_COLLINEAR = 1e-9


@dataclass
class ObserverGains:
    """Gains of docs/math.md §2.2 (paper values by default).

    Attributes:
        k_R: attitude gain; None = ḡ² (the paper's value).
        k_v1: the paper's k_v1; it has no effect (erratum E4), kept so that
            scenarios can state the paper's calK in full.
        k_v2: velocity gain (from the position residual).
        k_p: position gain.
        landmark_weight: k_i for every landmark (Σ k_i sets the translational
            poles: s² + k_p Σk_i s + k_v2 Σk_i).
        jump_angle: θ of the candidates, in (0, π].
        delta_fraction: δ as a fraction of its bound (1 − cos θ)(λ1 + λ2).
        hybrid: False = flow only (no jumps), for comparisons.
    """

    k_R: float | None = None
    k_v1: float = 9.0
    k_v2: float = 25.0
    k_p: float = 6.0
    landmark_weight: float = 1.0
    jump_angle: float = 0.8 * np.pi
    delta_fraction: float = 0.3
    hybrid: bool = True

    def attitude_gain(self, gravity):
        """k_R, with the paper's default ḡ² = ‖g‖²."""
        if self.k_R is None:
            return float(np.dot(gravity, gravity))
        return float(self.k_R)

    def validate(self, prefix="observer"):
        """Raises ValueError naming the first bad field."""
        from drake_vio.validation import require_positive
        if self.k_R is not None:
            require_positive(f"{prefix}.k_R", self.k_R)
        for name in ("k_v2", "k_p", "landmark_weight"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        # k_v1 has no effect (erratum E4), so zero is allowed; the paper's
        # calK needs it non-negative.
        from drake_vio.validation import require_nonnegative
        require_nonnegative(f"{prefix}.k_v1", self.k_v1)
        angle = require_positive(f"{prefix}.jump_angle", self.jump_angle)
        if angle > np.pi:
            raise ValueError(
                f"{prefix}.jump_angle must be in (0, pi] (got {angle})")
        fraction = require_positive(f"{prefix}.delta_fraction",
                                    self.delta_fraction)
        if fraction >= 1.0:
            raise ValueError(
                f"{prefix}.delta_fraction must be in (0, 1) so that the "
                f"undesired critical points lie in the jump set (got "
                f"{fraction})")


@dataclass(frozen=True)
class LandmarkGeometry:
    """Constants of docs/math.md §2.2 for one subset of valid landmarks.

    Attributes:
        index: indices of the landmarks used.
        weights: k_i of those landmarks.
        centroid: p_c = Σ k_i p_i / k_c.
        offsets: p_i − p_c (m×3).
        M3: Σ k_i (p_i − p_c)(p_i − p_c)ᵀ.
        eigenvalues: λ1 ≤ λ2 ≤ λ3 of M3 = Σ k_i (p_i − p_c)(p_i − p_c)ᵀ.
        eigenvectors: u_1, u_2, u_3 as columns.
        candidates: the three R_q = ℜ(θ, u_q).
        delta: the jump threshold δ.
        total_weight: k_c = Σ k_i.
        candidate_stack: the candidates as one 3×3×3 array.
        weighted_offsets: k_i (p_i − p_c) (m×3).
    """

    index: np.ndarray
    weights: np.ndarray
    centroid: np.ndarray
    offsets: np.ndarray
    M3: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    candidates: tuple
    delta: float
    total_weight: float
    candidate_stack: np.ndarray
    weighted_offsets: np.ndarray


def delta_bound(eigenvalues, jump_angle):
    """(1 − cos θ)·Δ_M, the largest admissible δ (docs/math.md §2.4, E6).

    Δ_M = λ1 + λ2 for distinct eigenvalues; the authors' code uses 2λ/3 if
    all three are equal and min(2λ2, tr M3 − 2λ2) if two are equal.
    """
    lam = np.sort(np.asarray(eigenvalues, dtype=float))
    scale = max(lam[2], 1e-300)
    close = np.abs(np.diff(lam)) <= _EQUAL_EIGENVALUES * scale
    if close.all():
        delta_m = 2.0 * lam[1] / 3.0
    elif close.any():
        repeated = lam[1]
        delta_m = min(2.0 * repeated, lam.sum() - 2.0 * repeated)
    else:
        delta_m = lam[0] + lam[1]
    return (1.0 - np.cos(jump_angle)) * delta_m


def landmark_geometry(landmarks_W, valid, gains):
    """The §2.2 constants of the valid landmarks, or None when fewer than 3
    valid landmarks are not collinear (the observer then runs on the IMU
    alone)."""
    index = np.flatnonzero(np.asarray(valid, dtype=bool))
    if index.size < 3:
        return None
    points = np.asarray(landmarks_W, dtype=float)[index]
    weights = np.full(index.size, float(gains.landmark_weight))
    centroid = weights @ points / weights.sum()
    offsets = points - centroid
    M3 = (offsets * weights[:, None]).T @ offsets
    eigenvalues, eigenvectors = np.linalg.eigh(M3)
    if eigenvalues[1] <= _COLLINEAR * max(eigenvalues[2], 1.0):
        return None
    candidates = tuple(rodrigues(gains.jump_angle, eigenvectors[:, q])
                       for q in range(3))
    delta = gains.delta_fraction * delta_bound(eigenvalues, gains.jump_angle)
    return LandmarkGeometry(index, weights, centroid, offsets, M3,
                            eigenvalues, eigenvectors, candidates, delta,
                            float(weights.sum()), np.array(candidates),
                            offsets * weights[:, None])


@dataclass(frozen=True)
class FrameStatistics:
    """What the flow and the jump test need of one set of measurements.

    With o_i = p_i − p_c (Σ k_i o_i = 0), all of docs/math.md §2.3–§2.4 is a
    function of three sums over the valid landmarks:

    Attributes:
        C: Σ k_i y_i o_iᵀ (3×3).
        s: Σ k_i y_i.
        q: Σ k_i ‖y_i − ȳ‖², ȳ = s / k_c (invariant under rigid motion).
    """

    C: np.ndarray
    s: np.ndarray
    q: float


def frame_statistics(y_S, geometry):
    """FrameStatistics of the measurements y_S (n×3; only the rows in
    ``geometry.index`` are used). With the weighted offsets
    W = [k_i o_i] and ȳ = s/k_c: C = yᵀW, s = Σ k_i y_i and
    q = Σ k_i ‖y_i‖² − k_c ‖ȳ‖²."""
    y = y_S[geometry.index]
    s = geometry.weights @ y
    q = float(np.einsum("i,ij,ij->", geometry.weights, y, y)
              - s @ s / geometry.total_weight)
    return FrameStatistics(y.T @ geometry.weighted_offsets, s, max(q, 0.0))


def flow(R_hat, v_hat, p_hat, gyro, accel, stats, geometry, gains, gravity):
    """dX̂/dt of docs/math.md §2.3; IMU-only propagation if ``geometry`` is None.

    In terms of the frame statistics, A1 = Σ k_i e_i o_iᵀ = M3 − R̂ C and
    ē = Σ k_i e_i = k_c (p_c − p̂) − R̂ s, so that

        Δ_R = k_R skew(A1),  dR̂/dt = R̂ hat(ω) + Δ_R R̂,
        dv̂/dt = R̂ a + g + Δ_R v̂ + k_v2 ē,
        dp̂/dt = v̂ + Δ_R (p̂ − p_c) + k_p ē.

    Returns:
        (dR̂/dt, dv̂/dt, dp̂/dt).
    """
    dR = R_hat @ hat(gyro)
    dv = R_hat @ accel + gravity
    dp = np.array(v_hat, dtype=float)
    if geometry is not None:
        k_R = gains.attitude_gain(gravity)
        delta_R = k_R * skew(geometry.M3 - R_hat @ stats.C)
        e_bar = geometry.total_weight * (geometry.centroid - p_hat) \
            - R_hat @ stats.s
        dR = dR + delta_R @ R_hat
        dv = dv + delta_R @ v_hat + gains.k_v2 * e_bar
        dp = dp + delta_R @ (p_hat - geometry.centroid) + gains.k_p * e_bar
    return dR, dv, dp


def attitude_cost(R_hat, stats, geometry):
    """Φ(R̂) = ½ Σ k_i ‖(p_i − p_c) − R̂ (y_i − ȳ)‖² (docs/math.md §2.4)
    = ½ (tr M3 + q) − tr(R̂ C)."""
    return 0.5 * (np.trace(geometry.M3) + stats.q) - float(
        np.sum(R_hat * stats.C.T))


def jump_margin(R_hat, stats, geometry):
    """(Φ(R̂) − min_q Φ(R_qᵀR̂), q*) — the jump set is margin ≥ δ.

    Φ(R_qᵀR̂) − Φ(R̂) = tr(R̂C) − tr(R_qᵀR̂C), so only traces are needed.
    """
    RC = R_hat @ stats.C
    gains = np.einsum("qij,ij->q", geometry.candidate_stack, RC) - np.trace(
        RC)
    q = int(np.argmax(gains))
    return float(gains[q]), q


def landmark_residual(R_hat, p_hat, y_S, geometry):
    """RMS landmark residual √(Σ k_i ‖e_i‖² / k_c), e_i = p_i − p̂ − R̂ y_i,
    computed from the residuals themselves over the valid landmarks.

    It is zero exactly when the estimate explains the measurements. It is
    not computed through Σ k_i ‖e_i‖² = 2Φ(R̂) + k_c‖p_c − p̂ − R̂ȳ‖²: that
    identity needs R̂ᵀR̂ = I, and off SO(3) it can read 0 while the
    estimate is far off (``residual_by_identity`` keeps it for the test
    that shows this).

    Args:
        y_S: m×3 measurements of the landmarks ``geometry.index``, in that
            order (the rows already selected).
    """
    p = geometry.centroid + geometry.offsets
    e = p - np.asarray(p_hat) - np.asarray(y_S) @ np.asarray(R_hat).T
    total = float(np.einsum("i,ij,ij->", geometry.weights, e, e))
    return math.sqrt(total / geometry.total_weight)


def residual_by_identity(R_hat, p_hat, stats, geometry):
    """The residual as it was computed before (clipped at 0): through
    2Φ(R̂) + k_c‖p_c − p̂ − R̂ȳ‖², which equals ``landmark_residual`` only
    for a rotation R̂. Kept for tests only."""
    k_c = geometry.total_weight
    offset = geometry.centroid - p_hat - R_hat @ (stats.s / k_c)
    total = 2.0 * attitude_cost(R_hat, stats, geometry) + k_c * (
        offset @ offset)
    return float(np.sqrt(max(total, 0.0) / k_c))


def jump(R_hat, v_hat, p_hat, q, geometry):
    """X̂⁺ = X_q⁻¹ X̂ with X_q = Ψ̄(R_q, 0, (I − R_q) p_c) (docs/math.md §2.4):
    rotation about the landmark centroid; the translational error is
    unchanged."""
    R_q = geometry.candidates[q]
    p_c = geometry.centroid
    return (project_to_so3(R_q.T @ R_hat), R_q.T @ v_hat,
            p_c + R_q.T @ (p_hat - p_c))


def predict_measurements(y_captured, tau, delta_R, delta_v, delta_p, R_hat,
                         v_hat, gravity):
    """Moves measurements taken τ seconds ago to now with the IMU motion.

    With the IMU increments since the capture time t_c (integrated from
    ΔR = I, Δv = Δp = 0 by dΔR/dt = ΔR hat(ω), dΔv/dt = ΔR a,
    dΔp/dt = Δv), the exact relation

        y_i(t) = ΔRᵀ (y_i(t_c) − Δp + τ Δv) − R(t)ᵀ (τ v(t) − ½ τ² g)

    holds; R(t) and v(t) are replaced by the current estimate, so the
    prediction error is O(τ·(‖ṽ‖ + ḡ τ ‖R̃ − I‖)).

    Args:
        y_captured: n×3 measurements at t_c (IMU frame at t_c).
    """
    body = R_hat.T @ (tau * v_hat - 0.5 * tau**2 * gravity)
    return (y_captured - delta_p + tau * delta_v) @ delta_R - body


def predict_statistics(stats, tau, delta_R, delta_v, delta_p, R_hat, v_hat,
                       gravity, total_weight):
    """``predict_measurements`` applied to the statistics: with
    y_i(t) = ΔRᵀ y_i(t_c) + w, C(t) = ΔRᵀ C(t_c) (Σ k_i o_i = 0),
    s(t) = ΔRᵀ s(t_c) + k_c w, q unchanged."""
    w = delta_R.T @ (tau * delta_v - delta_p) - R_hat.T @ (
        tau * v_hat - 0.5 * tau**2 * gravity)
    return FrameStatistics(delta_R.T @ stats.C,
                           delta_R.T @ stats.s + total_weight * w, stats.q)


def extrapolated_increments(gyro, accel, tau):
    """IMU increments (ΔR, Δv, Δp) over τ at constant ω, a (to second
    order), for the time between a capture and the observer noticing it
    (none for a continuous sensor: τ = 0 gives the identity directly)."""
    if tau == 0.0:
        return np.eye(3), np.zeros(3), np.zeros(3)
    delta_R = so3_exp(np.asarray(gyro) * tau)
    delta_v = np.asarray(accel) * tau
    return delta_R, delta_v, 0.5 * tau * delta_v


# --------------------------------------------------------------------------
# The same formulas on plain floats, for the observer's hot path (the
# integrator calls them several times per step; numpy's per-call cost
# dominates at 3×3). Matrices are row-major 9-tuples, vectors 3-tuples,
# quaternions (w, x, y, z) 4-tuples. The tests check each against its numpy
# form above.
#
# The observer's state (20 numbers) keeps the attitudes as quaternions:
# x = [q̂ (4), v̂, p̂, Δq (4), Δv, Δp], R̂ = R(q̂/|q̂|), ΔR = R(Δq/|Δq|).
# Whatever an integrator does to q̂ within a step, the R̂ that the flow,
# the witness, the residual and the outputs see is a rotation
# (docs/observer.md, "The estimate lives on SO(3)").

STATE_SIZE = 20
Q_HAT, V_HAT, P_HAT = slice(0, 4), slice(4, 7), slice(7, 10)
DELTA_Q, DELTA_V, DELTA_P = slice(10, 14), slice(14, 17), slice(17, 20)


def rotation_floats(q):
    """R(q/|q|) as a row-major 9-tuple (``lie.quaternion_to_rotation``)."""
    w, x, y, z = q
    s = 2.0 / (w * w + x * x + y * y + z * z)
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz = s * x * y, s * x * z, s * y * z
    wx, wy, wz = s * w * x, s * w * y, s * w * z
    return (1.0 - yy - zz, xy - wz, xz + wy,
            xy + wz, 1.0 - xx - zz, yz - wx,
            xz - wy, yz + wx, 1.0 - xx - yy)


def unpack_floats(x):
    """(R̂, v̂, p̂, ΔR, Δv, Δp) of the state list x, as float tuples."""
    return (rotation_floats(x[0:4]), tuple(x[4:7]), tuple(x[7:10]),
            rotation_floats(x[10:14]), tuple(x[14:17]), tuple(x[17:20]))


def _quaternion_rate(q, w, d):
    """dq/dt = ½ (0, d) ⊗ q + ½ q ⊗ (0, w): the quaternion of
    dR/dt = hat(d) R + R hat(w) (world rate d, body rate w)."""
    q0, q1, q2, q3 = q
    w0, w1, w2 = w
    d0, d1, d2 = d
    # ½ q ⊗ w
    a0 = -0.5 * (q1 * w0 + q2 * w1 + q3 * w2)
    a1 = 0.5 * (q0 * w0 + q2 * w2 - q3 * w1)
    a2 = 0.5 * (q0 * w1 + q3 * w0 - q1 * w2)
    a3 = 0.5 * (q0 * w2 + q1 * w1 - q2 * w0)
    # ½ d ⊗ q
    b0 = -0.5 * (d0 * q1 + d1 * q2 + d2 * q3)
    b1 = 0.5 * (q0 * d0 + d1 * q3 - d2 * q2)
    b2 = 0.5 * (q0 * d1 + d2 * q1 - d0 * q3)
    b3 = 0.5 * (q0 * d2 + d0 * q2 - d1 * q1)
    return [a0 + b0, a1 + b1, a2 + b2, a3 + b3]


_ZERO3 = (0.0, 0.0, 0.0)


def flow_floats(x, gyro, accel, C, s, k_c, p_c, k_R, k_v2, k_p, gravity):
    """The observer's 20 state derivatives: ``flow`` (docs/math.md §2.3) for
    X̂ = (q̂, v̂, p̂) with the statistics (C, s) now, then the IMU
    increments (Δq, Δv, Δp) of ``predict_measurements``:
    dΔR/dt = ΔR hat(ω), dΔv/dt = ΔR a, dΔp/dt = Δv.

    dR̂/dt = R̂ hat(ω) + Δ_R R̂ with Δ_R = k_R skew(M3 − R̂C)
    = ½k_R((R̂C)ᵀ − R̂C) = hat(δ) (M3 is symmetric); the quaternion
    follows dq̂/dt = ½ (0, δ) ⊗ q̂ + ½ q̂ ⊗ (0, ω).
    ``C`` None = IMU-only propagation (no valid landmark geometry).

    Returns:
        list of 20 floats.
    """
    R, (v0, v1, v2), (p0, p1, p2), D, dv, _ = unpack_floats(x)
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    a0, a1, a2 = accel
    out_v = [r0 * a0 + r1 * a1 + r2 * a2 + gravity[0],
             r3 * a0 + r4 * a1 + r5 * a2 + gravity[1],
             r6 * a0 + r7 * a1 + r8 * a2 + gravity[2]]
    out_p = [v0, v1, v2]
    delta = _ZERO3
    if C is not None:
        c0, c1, c2, c3, c4, c5, c6, c7, c8 = C
        h = 0.5 * k_R
        # Δ_R = [[0, x01, x02], [−x01, 0, x12], [−x02, −x12, 0]]
        x01 = h * ((r3 * c0 + r4 * c3 + r5 * c6)
                   - (r0 * c1 + r1 * c4 + r2 * c7))
        x02 = h * ((r6 * c0 + r7 * c3 + r8 * c6)
                   - (r0 * c2 + r1 * c5 + r2 * c8))
        x12 = h * ((r6 * c1 + r7 * c4 + r8 * c7)
                   - (r3 * c2 + r4 * c5 + r5 * c8))
        s0, s1, s2 = s
        e0 = k_c * (p_c[0] - p0) - (r0 * s0 + r1 * s1 + r2 * s2)
        e1 = k_c * (p_c[1] - p1) - (r3 * s0 + r4 * s1 + r5 * s2)
        e2 = k_c * (p_c[2] - p2) - (r6 * s0 + r7 * s1 + r8 * s2)
        o0, o1, o2 = p0 - p_c[0], p1 - p_c[1], p2 - p_c[2]
        out_v[0] += x01 * v1 + x02 * v2 + k_v2 * e0
        out_v[1] += x12 * v2 - x01 * v0 + k_v2 * e1
        out_v[2] += k_v2 * e2 - x02 * v0 - x12 * v1
        out_p[0] += x01 * o1 + x02 * o2 + k_p * e0
        out_p[1] += x12 * o2 - x01 * o0 + k_p * e1
        out_p[2] += k_p * e2 - x02 * o0 - x12 * o1
        delta = (-x12, x02, -x01)
    d0, d1, d2, d3, d4, d5, d6, d7, d8 = D
    return (_quaternion_rate(x[0:4], gyro, delta) + out_v + out_p
            + _quaternion_rate(x[10:14], gyro, _ZERO3)
            + [d0 * a0 + d1 * a1 + d2 * a2, d3 * a0 + d4 * a1 + d5 * a2,
               d6 * a0 + d7 * a1 + d8 * a2]
            + list(dv))


def predict_statistics_floats(C, s, tau, R, v, D, dv, dp, gravity, k_c):
    """``predict_statistics`` on floats: (C(t), s(t)) from the statistics
    at capture, the estimate (R̂, v̂) and the increments (ΔR, Δv, Δp)."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    v0, v1, v2 = v
    d0, d1, d2, d3, d4, d5, d6, d7, d8 = D
    u0, u1, u2 = dv
    q0, q1, q2 = dp
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = C
    # b = τΔv − Δp and c = τv̂ − ½τ²g; w = ΔRᵀ b − R̂ᵀ c.
    b0, b1, b2 = tau * u0 - q0, tau * u1 - q1, tau * u2 - q2
    half = 0.5 * tau * tau
    e0 = tau * v0 - half * gravity[0]
    e1 = tau * v1 - half * gravity[1]
    e2 = tau * v2 - half * gravity[2]
    t0, t1, t2 = s[0] + k_c * b0, s[1] + k_c * b1, s[2] + k_c * b2
    return ((d0 * c0 + d3 * c3 + d6 * c6, d0 * c1 + d3 * c4 + d6 * c7,
             d0 * c2 + d3 * c5 + d6 * c8, d1 * c0 + d4 * c3 + d7 * c6,
             d1 * c1 + d4 * c4 + d7 * c7, d1 * c2 + d4 * c5 + d7 * c8,
             d2 * c0 + d5 * c3 + d8 * c6, d2 * c1 + d5 * c4 + d8 * c7,
             d2 * c2 + d5 * c5 + d8 * c8),
            (d0 * t0 + d3 * t1 + d6 * t2
             - k_c * (r0 * e0 + r3 * e1 + r6 * e2),
             d1 * t0 + d4 * t1 + d7 * t2
             - k_c * (r1 * e0 + r4 * e1 + r7 * e2),
             d2 * t0 + d5 * t1 + d8 * t2
             - k_c * (r2 * e0 + r5 * e1 + r8 * e2)))


def held_frame_map_floats(R, p, increments, v, gravity):
    """(A, b) with R̂ y_i(t) + p̂ = A y_i(t_c) + b for the held frame moved
    to the present (``predict_measurements``):
    A = R̂ΔRᵀ, b = p̂ + R̂ΔRᵀ(τΔv − Δp) − (τv̂ − ½τ²g); (R̂, p̂) for
    ``increments`` None (a current frame)."""
    if increments is None:
        return R, p
    tau, D, dv, dp = increments
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    d0, d1, d2, d3, d4, d5, d6, d7, d8 = D
    A = (r0 * d0 + r1 * d1 + r2 * d2, r0 * d3 + r1 * d4 + r2 * d5,
         r0 * d6 + r1 * d7 + r2 * d8, r3 * d0 + r4 * d1 + r5 * d2,
         r3 * d3 + r4 * d4 + r5 * d5, r3 * d6 + r4 * d7 + r5 * d8,
         r6 * d0 + r7 * d1 + r8 * d2, r6 * d3 + r7 * d4 + r8 * d5,
         r6 * d6 + r7 * d7 + r8 * d8)
    w0, w1, w2 = (tau * dv[0] - dp[0], tau * dv[1] - dp[1],
                  tau * dv[2] - dp[2])
    half = 0.5 * tau * tau
    b = [p[i] + A[3 * i] * w0 + A[3 * i + 1] * w1 + A[3 * i + 2] * w2
         - (tau * v[i] - half * gravity[i]) for i in range(3)]
    return A, b


def landmark_residual_floats(A, b, points, weights, y, k_c):
    """``landmark_residual`` on floats: √(Σ k_i‖p_i − b − A y_i‖²/k_c),
    each residual formed and squared (A = R̂, b = p̂ for a current frame;
    ``held_frame_map_floats`` for a held one)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2 = b
    total = 0.0
    for (p0, p1, p2), k, (y0, y1, y2) in zip(points, weights, y,
                                             strict=True):
        e0 = p0 - b0 - (a0 * y0 + a1 * y1 + a2 * y2)
        e1 = p1 - b1 - (a3 * y0 + a4 * y1 + a5 * y2)
        e2 = p2 - b2 - (a6 * y0 + a7 * y1 + a8 * y2)
        total += k * (e0 * e0 + e1 * e1 + e2 * e2)
    return math.sqrt(total / k_c)


def jump_margin_floats(R, C, candidates):
    """``jump_margin`` on floats: R and C row-major 9-tuples, candidates
    the three R_q as 9-tuples. Returns (margin, q*)."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = C
    RC = (r0 * c0 + r1 * c3 + r2 * c6, r0 * c1 + r1 * c4 + r2 * c7,
          r0 * c2 + r1 * c5 + r2 * c8, r3 * c0 + r4 * c3 + r5 * c6,
          r3 * c1 + r4 * c4 + r5 * c7, r3 * c2 + r4 * c5 + r5 * c8,
          r6 * c0 + r7 * c3 + r8 * c6, r6 * c1 + r7 * c4 + r8 * c7,
          r6 * c2 + r7 * c5 + r8 * c8)
    trace = RC[0] + RC[4] + RC[8]
    best, best_q = -float("inf"), 0
    for q, W in enumerate(candidates):
        value = sum(w * m for w, m in zip(W, RC, strict=True)) - trace
        if value > best:
            best, best_q = value, q
    return best, best_q
