"""Known landmark positions p_i in world (paper §II, assumption n ≥ 3,
non-collinear)."""

import numpy as np

from drake_vio.validation import require_finite

# Relative size of the second principal axis below which a layout counts as
# collinear: the observer's attitude is then unobservable about that line
# (docs/math.md §2.2, λ2 > 0).
_COLLINEAR_TOLERANCE = 1e-6


def validate_landmarks(p_W, name="landmarks"):
    """Returns the landmarks as an (n, 3) float array.

    Raises:
        ValueError: with a one-line message naming ``name``, if there are
            fewer than 3 landmarks, an entry is not finite, a row is not
            [x, y, z], or all landmarks lie on one line.
    """
    if isinstance(p_W, (list, tuple)) and any(
            not isinstance(row, (list, tuple, np.ndarray)) or len(row) != 3
            for row in p_W):
        bad = next(i for i, row in enumerate(p_W)
                   if not isinstance(row, (list, tuple, np.ndarray))
                   or len(row) != 3)
        raise ValueError(f"{name}[{bad}] must be a point [x, y, z] (got "
                         f"{p_W[bad]!r})")
    array = require_finite(name, p_W)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(
            f"{name} must be a list of [x, y, z] points (got shape "
            f"{array.shape})")
    if array.shape[0] < 3:
        raise ValueError(
            f"{name} needs at least 3 non-collinear points (got "
            f"{array.shape[0]})")
    for i in range(1, array.shape[0]):
        same = np.flatnonzero(np.all(array[:i] == array[i], axis=1))
        if same.size:
            raise ValueError(f"{name}[{i}] repeats {name}[{same[0]}] "
                             f"({array[i].tolist()}); remove one")
    centered = array - array.mean(axis=0)
    sigma = np.linalg.svd(centered, compute_uv=False)
    if sigma[1] <= _COLLINEAR_TOLERANCE * max(1.0, sigma[0]):
        raise ValueError(
            f"{name} are collinear; the attitude about their line is "
            f"unobservable — add a point off that line")
    return array


# Six landmarks below the paper's square [A]: four on the ground and two on
# posts 0.25–0.30 m high, so that the layout spreads in all three directions
# and stays inside the camera's view (it looks straight down from 0.85–1.35 m
# above the ground) along the whole lap.
DEFAULT_LANDMARKS_W = np.array([
    [3.20, -0.50, 0.00],
    [3.54, -0.45, 0.00],
    [3.20, 0.55, 0.00],
    [3.54, 0.50, 0.00],
    [3.37, 0.25, 0.30],
    [3.37, -0.20, 0.25],
])


# Ten tags for ``stereo.visibility: tag`` [A] (``realistic``, ``hydraulic``):
# two staggered rows 0.09 m apart along x, two tags on 0.25 m posts. The
# camera's view along x slides from x = 3.05-3.45 m to 3.55-3.90 m over the
# lap and the gripper hides the tags on its side, so no fixed tag is seen
# all lap; this keeps at least 4 whole tags in both images throughout
# (docs/evidence.md, "Tag visibility and the layout").
TAG_LANDMARKS_W = np.array([
    [3.08, -0.25, 0.00],
    [3.17, 0.25, 0.00],
    [3.26, -0.25, 0.00],
    [3.35, 0.25, 0.25],
    [3.44, -0.25, 0.00],
    [3.53, 0.25, 0.00],
    [3.62, -0.25, 0.25],
    [3.71, 0.25, 0.00],
    [3.80, -0.25, 0.00],
    [3.89, 0.25, 0.00],
])
