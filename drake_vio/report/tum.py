"""Trajectories in the TUM format that evo (``evo_ape``, ``evo_rpe``) and
most SLAM tools read: one line per pose, ``timestamp tx ty tz qx qy qz
qw``."""


def tum_text(t, poses):
    """The TUM lines of RigidTransforms ``poses`` at times ``t``; poses with
    a non-finite entry are left out (a run that diverged)."""
    lines = []
    for time, X in zip(t, poses, strict=True):
        p = X.translation()
        q = X.rotation().ToQuaternion()
        values = (float(time), *p, q.x(), q.y(), q.z(), q.w())
        if all(v == v and abs(v) != float("inf") for v in values):
            lines.append(" ".join(f"{v:.9f}" if i == 0 else f"{v:.12g}"
                                  for i, v in enumerate(values)))
    return "\n".join(lines) + "\n"


def write_tum(path, t, poses):
    """Writes ``tum_text`` to ``path``."""
    with open(path, "w", encoding="utf-8") as f:
        f.write(tum_text(t, poses))
