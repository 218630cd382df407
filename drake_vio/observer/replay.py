"""Frames that arrive late: the IMU buffer of the hybrid observer's two
forms and the capture-time jump (docs/math.md §2.7).

A frame captured at t_c reaches the observer at t_c + L (``sensors.
frame_delay``). The held-frame prediction moves it to the present with
the IMU increments Γ(t_c → t) = Ψ̄(ΔR, Δv, Δp); with a delay these are no
longer a few microseconds at constant ω, a but L of measured motion, so
the observer keeps what it needs to replay them:

- the continuous form keeps its own increments at each capture time k·T
  (``snapshot``, ``increments_since``): Γ(t_c → t) = Γ(o → t_c)⁻¹ Γ(o → t)
  for the origin o the increments started at;
- the sampled form keeps the IMU readings of its recent steps
  (``replayed_increments``), each exact for a reading held over its step.

The jump map is applied at the capture time (``capture_time_jump``): the
estimate carried back to t_c by the increments, X̂(t_c) = X_q⁻¹ X̂(t_c),
carried forward again. Attitude and the jump test are unchanged by the
carry (R̂ΔRᵀ is R̂ at t_c); velocity and position differ from a jump at t
by the gravity the carry holds fixed in world.

All on float tuples (ΔR row-major), as ``kernel``.
"""

import numpy as np

from drake_vio.lie import project_to_so3
from drake_vio.lie_floats import mat_mul, mat_vec, transpose
from drake_vio.observer import kernel

IDENTITY = ((1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
            (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def relative_increments(first, second, tau):
    """Γ(t₁ → t₂) = Γ(o → t₁)⁻¹ Γ(o → t₂) of two increments (ΔR, Δv, Δp)
    from one origin o, τ = t₂ − t₁: (R₁ᵀR₂, R₁ᵀ(v₂ − v₁),
    R₁ᵀ(p₂ − p₁ − v₁ τ)), the rotation re-orthonormalised (a chain of
    these, one per frame, would otherwise grow its rounding geometrically).
    """
    R1, v1, p1 = first
    R2, v2, p2 = second
    Rt = transpose(R1)
    dv = tuple(v2[i] - v1[i] for i in range(3))
    dp = tuple(p2[i] - p1[i] - v1[i] * tau for i in range(3))
    R = project_to_so3(np.reshape(mat_mul(Rt, R2), (3, 3)))
    return tuple(R.ravel().tolist()), mat_vec(Rt, dv), mat_vec(Rt, dp)


def snapshot_at(snapshots, t):
    """The snapshot (t_k, increments) of ``snapshots`` at time t (within
    ``tolerance``), or None."""
    for entry in snapshots:
        if abs(entry[0] - t) <= TIME_TOLERANCE_S:
            return entry
    return None


# Capture times and snapshot times are the same periodic event times,
# computed alike; this absorbs any rounding between them [A].
TIME_TOLERANCE_S = 1e-9


def is_capture_time(t, period):
    """Whether t is a multiple of the frame period (a capture time)."""
    return abs(t - round(t / period) * period) <= TIME_TOLERANCE_S


def restart_snapshots(snapshots, t_c):
    """The snapshots after a frame captured at t_c becomes the origin:
    those taken after t_c re-expressed from it (``relative_increments``),
    the rest dropped."""
    base = snapshot_at(snapshots, t_c)
    if base is None:
        return ()
    return tuple((t, relative_increments(base[1], increments, t - t_c))
                 for t, increments in snapshots
                 if t > t_c + TIME_TOLERANCE_S)


def replayed_increments(steps, t_c, t_end):
    """Γ(t_c → t_end) replayed from the buffered steps, each (start, dt,
    gyro, accel): the reading held over [start, start + dt). Exact for
    such readings (``kernel.imu_factor``, ``kernel.increment_step``).
    None when the buffer does not reach back to t_c."""
    if not steps or steps[0][0] > t_c + TIME_TOLERANCE_S:
        return None
    increments = IDENTITY
    for start, dt, gyro, accel in steps:
        begin = max(start, t_c)
        end = min(start + dt, t_end)
        if end - begin <= 0.0:
            continue
        factor = kernel.imu_factor(gyro, accel, end - begin)
        increments = kernel.increment_step(*increments, factor,
                                           end - begin)
    return increments


def trimmed(entries, t_keep):
    """``entries`` (each starting with its time) from the last one at or
    before t_keep on."""
    keep = 0
    for k, entry in enumerate(entries):
        if entry[0] <= t_keep:
            keep = k
    return tuple(entries[keep:])


def capture_time_jump(R, v, p, q, geometry, tau, gravity):
    """X̂⁺ of the jump to candidate q applied at the capture time τ ago
    (module docstring): R̂⁺ = R_qᵀR̂, v̂⁺ = R_qᵀ(v̂ − gτ) + gτ,
    p̂⁺ = p_c + R_qᵀ(p̂ − ½gτ² − p_c) + ½gτ²; ``reference.jump`` at τ = 0.
    numpy arrays in and out."""
    R_q = geometry.candidates[q]
    p_c = geometry.centroid
    g = np.asarray(gravity, dtype=float)
    fall = 0.5 * tau * tau * g
    return (project_to_so3(R_q.T @ R), R_q.T @ (v - g * tau) + g * tau,
            p_c + R_q.T @ (p - fall - p_c) + fall)
