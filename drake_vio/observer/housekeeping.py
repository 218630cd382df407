"""The hybrid observer's housekeeping, one function per job, for both of
its forms (docs/observer.md, "Housekeeping").

``system.HybridObserver`` runs its housekeeping in every unrestricted
update; ``sampled.SampledHybridObserver`` runs the same jobs at each
IMU tick, around its exact step. Both run them in this order:

1. track the held frame: a frame whose capture time moved on
   (``is_new_frame``) restarts the IMU increments at its capture time,
   extrapolated at constant ω, a (``restarted_increments``);
2. the Kabsch start (``initialization: kabsch``): the first frame with
   ≥ 3 valid, non-collinear landmarks sets (R̂, p̂) (``kabsch_start``);
3. (the continuous form only) rescale the quaternions to unit norm;
4. jump while X̂ is in the jump set (``jump_while_in_jump_set``);
5. the gain schedule's rule (``scheduled_mode``).

Jobs 1 and 2 touch different parts of the state (the increments, the
estimate), so their order does not change the result. Each form keeps
what is its own: how its state holds the attitudes (quaternions or
matrices), how a jump is applied to it and how the held frame is moved
to the present.
"""

import math
from dataclasses import replace

from drake_vio.observer import kernel, reference

# Each jump lowers Φ by ≥ δ, so the jumps end; the bound is a guard.
MAX_JUMPS = 100


def is_new_frame(t_c, frame_time):
    """A held frame the increments do not start at yet: its capture time
    t_c (None = no frame, or no capture time) differs from the one they
    start at."""
    return t_c is not None and t_c != frame_time


def restarted_increments(gyro, accel, tau):
    """(ΔR row-major, Δv, Δp) as float tuples: the IMU increments of a
    new frame over τ since its capture, at constant ω, a
    (``reference.extrapolated_increments``)."""
    dR, dv, dp = reference.extrapolated_increments(gyro, accel, tau)
    return (tuple(dR.ravel().tolist()), tuple(dv.tolist()),
            tuple(dp.tolist()))


def kabsch_start(frame):
    """(R, p), the closed-form pose of the held frame (``reference.
    kabsch`` on the valid landmarks), or None when it has too few valid,
    non-collinear landmarks. ``frame`` is the held frame as
    ``system.HeldFrameMixin`` caches it: (geometry, valid mask, (C, s),
    the valid rows y_i)."""
    geometry, _, _, rows = frame
    if geometry is None:
        return None
    return reference.kabsch(geometry.centroid + geometry.offsets, rows,
                            geometry.weights)


def jump_while_in_jump_set(state, statistics, geometry, candidates,
                           rotation, jump, predict):
    """Applies the jump map while X̂ is in the jump set (docs/math.md
    §2.4): Φ(R̂) − min_q Φ(R_qᵀR̂) ≥ δ.

    Args:
        state: the observer's state, in the form's own representation.
        statistics: the held frame's statistics moved to the present at
            ``state``, a tuple whose first entry is C (row-major 9-tuple).
        geometry: the held frame's ``gains.LandmarkGeometry`` (its δ).
        candidates: the three R_q as row-major 9-tuples.
        rotation: R̂ of a state, as a row-major 9-tuple.
        jump: (state, q) → the state after the jump to candidate q.
        predict: state → its ``statistics`` (the held frame's prediction
            uses R̂ and v̂, which a jump changes).

    Returns:
        (state, its statistics, the number of jumps made, the last
        candidate applied as 1, 2, 3, or 0 for none).
    """
    jumps, last_q = 0, 0
    for _ in range(MAX_JUMPS):
        margin, q = kernel.jump_margin(rotation(state), statistics[0],
                                       candidates)
        if margin < geometry.delta:
            break
        state = jump(state, q)
        jumps, last_q = jumps + 1, q + 1
        statistics = predict(state)
    return state, statistics, jumps, last_q


def scheduled_mode(schedule, mode, t, residual, jumped, noise_floor=None):
    """``mode`` (a ``system.ObserverMode``) with the gain schedule's rule
    applied at time t and landmark residual ``residual`` (``gains.
    AttitudeGainSchedule``; docs/observer.md, "A schedule for any camera"):
    settle once the residual has stayed below ``residual_m`` for
    ``dwell_s``; leave at a jump, above ``exit_residual_m`` or with too few
    landmarks (residual ∞). With ``noise_floor`` σ_n (the residual the
    measurement noise alone gives; None = not known) both thresholds are
    scaled by max(1, κ σ_n / ``residual_m``), κ = ``noise_multiple``."""
    settled, below_since = mode.settled, mode.below_since
    if jumped or not mode.initialized:
        return replace(mode, settled=False, below_since=math.nan)
    scale = 1.0
    if (schedule.noise_multiple is not None and noise_floor is not None
            and math.isfinite(noise_floor)):
        scale = max(1.0, schedule.noise_multiple * noise_floor
                    / schedule.residual_m)
    if settled:
        if not residual <= schedule.exit_residual_m * scale:
            settled, below_since = False, math.nan
    elif residual < schedule.residual_m * scale:
        if math.isnan(below_since):
            below_since = t
        settled = t - below_since >= schedule.dwell_s
    else:
        below_since = math.nan
    return replace(mode, settled=settled, below_since=below_since)
