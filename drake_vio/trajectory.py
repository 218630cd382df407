"""Desired paths for the tool (arm-and-scenario.md §3)."""

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

# The tool x-axis points to world −z (R_d = R_y(π/2), arm-and-scenario.md §3).
R_W_TOOL_DOWN = RotationMatrix.MakeYRotation(np.pi / 2)


def square_corners(center=(3.25, 0.0, 1.0), side=0.5):
    """The paper's square in the vertical x–z plane through ``center``.

    Returns:
        4×3 array, counter-clockwise seen from −y, starting bottom-left:
        (3.0, 0.75), (3.5, 0.75), (3.5, 1.25), (3.0, 1.25) m for the
        defaults.
    """
    c = np.asarray(center, dtype=float)
    h = 0.5 * side
    offsets = np.array([[-h, 0, -h], [h, 0, -h], [h, 0, h], [-h, 0, h]])
    return c + offsets


def corner_poses(center=(3.25, 0.0, 1.0), side=0.5,
                 R_WT=R_W_TOOL_DOWN):
    """The desired tool poses X_WT at the four corners."""
    return [RigidTransform(R_WT, p) for p in square_corners(center, side)]


def rest_to_rest(tau):
    """Quintic time scaling s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1] (clipped):
    zero velocity and acceleration at both ends. Returns (s, ds/dτ,
    d²s/dτ²)."""
    tau = np.clip(tau, 0.0, 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return s, ds, dds


def square_position(t, center=(3.25, 0.0, 1.0), side=0.5,
                    seconds_per_side=5.0):
    """Tool position on the square lap at time t ≥ 0 (rest-to-rest on each
    side, starting and ending at the first corner; held after one lap).

    Returns:
        (p, v, a): position, velocity and acceleration in world.
    """
    corners = square_corners(center, side)
    lap = 4 * seconds_per_side
    t = float(np.clip(t, 0.0, lap))
    k = min(int(t // seconds_per_side), 3)
    tau = (t - k * seconds_per_side) / seconds_per_side
    start, end = corners[k], corners[(k + 1) % 4]
    s, ds, dds = rest_to_rest(tau)
    delta = end - start
    return (start + s * delta, ds / seconds_per_side * delta,
            dds / seconds_per_side**2 * delta)
