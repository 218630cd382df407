"""The hybrid observer's gains and the landmark constants of docs/math.md §2.2.

The observer's formulas are in ``reference`` (numpy, the specification)
and ``kernel`` (plain floats, what the system runs on every step).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from drake_vio.lie import rodrigues
from drake_vio.validation import require_nonnegative, require_positive

# rule of the authors' code (docs/math.md §2.4).
_EQUAL_EIGENVALUES = 1e-9
# Below this second principal moment (relative to the largest, or 1 m²) the
# valid landmarks count as collinear: attitude unobservable, no correction.
_COLLINEAR = 1e-9


@dataclass
class AttitudeGainSchedule:
    """A second, lower attitude gain once the estimate has settled
    (docs/math.md §2.4, "Gain schedule"; docs/observer.md).

    k_R only sets the time scale of the attitude error's flow, and the
    jump set, δ and the jump map do not depend on it, so switching k_R
    between two positive values keeps the attitude error's global
    convergence (at the lower gain's rate); the translational gains do
    not change. A high k_R converges fast from
    a large error; a low one passes less stereo noise into R̂ (and, over
    the lever arm to the landmarks, into p̂).

    Attributes:
        k_R: the settled attitude gain; None = no schedule (constant gains,
            the paper's observer).
        residual_m: the estimate counts as settled once the landmark
            residual (the ``residual`` output) has stayed below this for
            ``dwell_s``.
        dwell_s: how long [s].
        exit_residual_m: back to the first gain when the residual exceeds
            this, at a jump, or while fewer than 3 landmarks are valid.
        noise_multiple: κ of the noise-scaled thresholds: both thresholds
            above are multiplied by max(1, κ σ_n / ``residual_m``), σ_n the
            residual the measurement noise alone gives (the stereo
            sensor's covariances, ``reference.residual_noise_floor``), so
            that a noisier camera settles on its own noise floor; None =
            the fixed thresholds (docs/observer.md, "A schedule for any
            camera").
    """

    k_R: float | None = None
    residual_m: float = 0.005
    dwell_s: float = 0.5
    exit_residual_m: float = 0.02
    noise_multiple: float | None = 2.5

    def validate(self, prefix="observer.schedule"):
        """Raises ValueError naming the first bad field."""
        if self.k_R is not None:
            require_positive(f"{prefix}.k_R", self.k_R)
        require_positive(f"{prefix}.residual_m", self.residual_m)
        require_nonnegative(f"{prefix}.dwell_s", self.dwell_s)
        exit_residual = require_positive(f"{prefix}.exit_residual_m",
                                         self.exit_residual_m)
        if not exit_residual > self.residual_m:
            raise ValueError(
                f"{prefix}.exit_residual_m must exceed {prefix}.residual_m "
                f"({self.residual_m}) so that the schedule does not chatter "
                f"(got {exit_residual})")
        if self.noise_multiple is not None:
            require_positive(f"{prefix}.noise_multiple", self.noise_multiple)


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
        schedule: the settled attitude gain (``AttitudeGainSchedule``; off
            by default).
    """

    k_R: float | None = None
    k_v1: float = 9.0
    k_v2: float = 25.0
    k_p: float = 6.0
    landmark_weight: float = 1.0
    jump_angle: float = 0.8 * math.pi
    delta_fraction: float = 0.3
    schedule: AttitudeGainSchedule = field(
        default_factory=AttitudeGainSchedule)

    def attitude_gain(self, gravity):
        """k_R, with the paper's default ḡ² = ‖g‖²."""
        if self.k_R is None:
            return float(np.dot(gravity, gravity))
        return float(self.k_R)

    def validate(self, prefix="observer"):
        """Raises ValueError naming the first bad field."""
        if self.k_R is not None:
            require_positive(f"{prefix}.k_R", self.k_R)
        for name in ("k_v2", "k_p", "landmark_weight"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        # k_v1 has no effect (erratum E4), so zero is allowed; the paper's
        # calK needs it non-negative.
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
        self.schedule.validate(f"{prefix}.schedule")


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

