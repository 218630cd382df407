"""Hybrid task-space controller on SE(3) (docs/math.md section 3)."""
