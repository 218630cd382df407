"""The hybrid visual-inertial observer on SE_2(3) in plain numpy: the
specification.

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
gains are those of the valid subset (``gains.LandmarkGeometry``).

Each function reads like its equation. The observer system runs the
per-step formulas (flow, held-frame prediction, residual, jump test) from
``kernel``, on plain floats, and the per-frame or per-jump ones (frame
statistics, the jump itself) from here; tests/test_observer_law.py checks
each kernel function against its form here.
"""

import math
from dataclasses import dataclass

import numpy as np

from drake_vio.lie import (
    expm_se23,
    hat,
    project_to_so3,
    psi_bar,
    skew,
    so3_exp,
)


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


def residual_noise_floor(weights, Sigma_S, floor_m):
    """σ_n = √(Σ_i k_i (tr Σ_i + 3σ₀²) / Σ_i k_i): the RMS of the
    ``residual`` output that the measurement noise alone gives, with the
    true pose (E‖e_i‖² = tr Σ_i; rotating Σ_i does not change its trace),
    σ₀ = ``floor_m`` the floor for noise-free sensors (docs/observer.md,
    "A schedule for any camera").

    Args:
        weights: the k_i of the m valid landmarks.
        Sigma_S: m×3×3 covariances of their measurements.
    """
    k = np.asarray(weights, dtype=float)
    traces = np.einsum("nii->n", np.asarray(Sigma_S, dtype=float))
    return float(math.sqrt((k @ (traces + 3.0 * floor_m * floor_m))
                           / k.sum()))


def normalized_residual(A, b, p_W, y_S, Sigma_S, floor_m):
    """The landmark residual normalized by what the measurement noise
    explains (docs/controller.md, "Start-up"): per degree of freedom,

        r² = (1/3m) Σ_i e_iᵀ (A Σ_i Aᵀ + σ₀² I)⁻¹ e_i,   e_i = p_i − b − A y_i,

    over the m valid landmarks, with Σ_i each measurement's covariance in
    S and σ₀ = ``floor_m`` a floor for noise-free sensors. With the true
    pose and Gaussian noise, 3m·r² is χ²(3m), so r² ≈ 1.

    Args:
        A, b: the map of S to world the estimate implies (R̂, p̂ for a
            current frame; ``kernel.held_frame_map`` for a held one), as a
            3×3 array and a 3-vector.
        p_W, y_S: m×3 landmark positions and their measurements.
        Sigma_S: m×3×3 covariances of y_S.
    """
    A = np.asarray(A, dtype=float)
    e = (np.asarray(p_W, dtype=float) - np.asarray(b, dtype=float)
         - np.asarray(y_S, dtype=float) @ A.T)
    C = (A @ np.asarray(Sigma_S, dtype=float) @ A.T
         + floor_m * floor_m * np.eye(3))
    return float(np.einsum("ij,ij->", e, np.linalg.solve(
        C, e[:, :, None])[:, :, 0]) / (3 * len(e)))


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


def innovation(R_hat, p_hat, stats, geometry, k_R, k_v2, k_p):
    """The innovation Δ ∈ se_2(3) of docs/math.md §2.3 as a 5×5 matrix,
    [[Δ_R, Δ_v, Δ_p], [0, 0, 0]], with Δ_R = k_R skew(M3 − R̂C),
    ē = k_c (p_c − p̂) − R̂s, Δ_v = k_v2 ē and Δ_p = k_p ē − Δ_R p_c, so
    that ΔX̂ holds the correction terms of ``flow``. k_R is explicit (the
    gain schedule's, ``gains.AttitudeGainSchedule``, or ḡ²)."""
    delta_R = k_R * skew(geometry.M3 - R_hat @ stats.C)
    e_bar = geometry.total_weight * (geometry.centroid - p_hat) \
        - R_hat @ stats.s
    delta = np.zeros((5, 5))
    delta[:3, :3] = delta_R
    delta[:3, 3] = k_v2 * e_bar
    delta[:3, 4] = k_p * e_bar - delta_R @ geometry.centroid
    return delta


def _imu_matrices(gyro, accel, gravity):
    """(U, G) of docs/math.md §2.1: dX/dt = X U + G X for the true state,
    U = [[hat(ω), a, 0], [0, 0, 1], [0, 0, 0]] and
    G = [[0, g, 0], [0, 0, −1], [0, 0, 0]]."""
    U = np.zeros((5, 5))
    U[:3, :3] = hat(gyro)
    U[:3, 3] = accel
    U[3, 4] = 1.0
    G = np.zeros((5, 5))
    G[:3, 3] = gravity
    G[3, 4] = -1.0
    return U, G


def exact_step(R_hat, v_hat, p_hat, gyro, accel, delta, gravity, dt):
    """One step of the sampled observer (docs/math.md §2.5):
    X̂⁺ = expm(dt (G + Δ)) X̂ expm(dt U), the exact flow of §2.3 over dt
    for ω, a and the innovation Δ (``innovation``) held constant, both
    exponentials in closed form (``lie.expm_se23``); R̂⁺ re-orthonormalised.

    Returns:
        (R̂⁺, v̂⁺, p̂⁺).
    """
    U, G = _imu_matrices(gyro, accel, gravity)
    X = (expm_se23(dt * (G + delta)) @ psi_bar(R_hat, v_hat, p_hat)
         @ expm_se23(dt * U))
    return project_to_so3(X[:3, :3]), X[:3, 3].copy(), X[:3, 4].copy()


def increment_step(delta_R, delta_v, delta_p, gyro, accel, dt):
    """The IMU increments of ``predict_measurements`` one step on:
    Γ⁺ = Γ expm(dt U) with Γ = Ψ̄(ΔR, Δv, Δp), exact for ω, a constant
    over dt (dΔR/dt = ΔR hat(ω), dΔv/dt = ΔR a, dΔp/dt = Δv; the (4, 5)
    entry of the product, τ, is dropped). ΔR⁺ re-orthonormalised.

    Returns:
        (ΔR⁺, Δv⁺, Δp⁺).
    """
    U, _ = _imu_matrices(gyro, accel, np.zeros(3))
    X = psi_bar(delta_R, delta_v, delta_p) @ expm_se23(dt * U)
    return project_to_so3(X[:3, :3]), X[:3, 3].copy(), X[:3, 4].copy()



def kabsch(points_W, y_S, weights):
    """The pose (R, p) minimising Σ k_i ‖p_i − p − R y_i‖² over SO(3) × ℝ³
    in closed form (Kabsch / Umeyama without scale; docs/observer.md,
    "Initialization"): with the weighted centroids p_c, ȳ and
    H = Σ k_i (y_i − ȳ)(p_i − p_c)ᵀ = U S Vᵀ, R = V diag(1, 1, det(VUᵀ)) Uᵀ
    (the sign keeps R a rotation) and p = p_c − R ȳ. Needs ≥ 3
    non-collinear points.
    """
    points = np.asarray(points_W, dtype=float)
    y = np.asarray(y_S, dtype=float)
    k = np.asarray(weights, dtype=float)
    p_c = k @ points / k.sum()
    y_bar = k @ y / k.sum()
    H = ((y - y_bar) * k[:, None]).T @ (points - p_c)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    R = Vt.T @ D @ U.T
    return R, p_c - R @ y_bar
