"""Hybrid task-space controller on SE(3) (math.md section 3)."""
