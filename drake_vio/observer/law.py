"""The hybrid visual-inertial observer on SE_2(3) as pure functions.

Implements math.md §2 (= Wang & Tayebi's HINO with constant gains), not the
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

from dataclasses import dataclass

import numpy as np

from drake_vio.lie import hat, project_to_so3, rodrigues, skew, so3_exp

# Two eigenvalues of M3 closer than this (relative) count as equal in the δ
# rule of the authors' code (math.md §2.4).
_EQUAL_EIGENVALUES = 1e-9
# Below this second principal moment (relative to the largest, or 1 m²) the
# valid landmarks count as collinear: attitude unobservable, no correction.
_COLLINEAR = 1e-9


@dataclass
class ObserverGains:
    """Gains of math.md §2.2 (paper values by default).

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
    """Constants of math.md §2.2 for one subset of valid landmarks.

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


def delta_bound(eigenvalues, jump_angle):
    """(1 − cos θ)·Δ_M, the largest admissible δ (math.md §2.4, E6).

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
                            float(weights.sum()), np.array(candidates))


@dataclass(frozen=True)
class FrameStatistics:
    """What the flow and the jump test need of one set of measurements.

    With o_i = p_i − p_c (Σ k_i o_i = 0), all of math.md §2.3–§2.4 is a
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
    ``geometry.index`` are used)."""
    y = y_S[geometry.index]
    weighted = y * geometry.weights[:, None]
    s = weighted.sum(axis=0)
    y_bar = s / geometry.total_weight
    centered = y - y_bar
    return FrameStatistics(
        weighted.T @ geometry.offsets, s,
        float(geometry.weights @ np.einsum("ij,ij->i", centered, centered)))


def flow(R_hat, v_hat, p_hat, gyro, accel, stats, geometry, gains, gravity):
    """dX̂/dt of math.md §2.3; IMU-only propagation if ``geometry`` is None.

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
    """Φ(R̂) = ½ Σ k_i ‖(p_i − p_c) − R̂ (y_i − ȳ)‖² (math.md §2.4)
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


def landmark_residual(R_hat, p_hat, stats, geometry):
    """RMS landmark residual √(Σ k_i ‖e_i‖² / k_c), e_i = p_i − p̂ − R̂ y_i.

    Σ k_i ‖e_i‖² = 2Φ(R̂) + k_c ‖p_c − p̂ − R̂ ȳ‖² (the cross terms vanish
    because Σ k_i (p_i − p_c) = 0 = Σ k_i (y_i − ȳ)); it is zero exactly
    when the estimate explains the measurements.
    """
    k_c = geometry.total_weight
    offset = geometry.centroid - p_hat - R_hat @ (stats.s / k_c)
    total = 2.0 * attitude_cost(R_hat, stats, geometry) + k_c * (
        offset @ offset)
    return float(np.sqrt(max(total, 0.0) / k_c))


def jump(R_hat, v_hat, p_hat, q, geometry):
    """X̂⁺ = X_q⁻¹ X̂ with X_q = Ψ̄(R_q, 0, (I − R_q) p_c) (math.md §2.4):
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
