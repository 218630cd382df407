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
