"""The transition to the path after engagement (controller/engagement.py):
its twist and twist rate against finite differences of its pose."""

import numpy as np
from pydrake.math import RigidTransform

from drake_vio import lie
from drake_vio.controller.engagement import (
    Blend,
    blended_pose,
    blended_twists,
    start_blend,
)

# A desired motion with a constant body twist: X_d(t) = X_d0 exp(t z_d).
X_D0 = lie.psi(lie.rodrigues(0.4, [0.2, 1.0, -0.3]), [3.2, 0.1, 1.0])
Z_D = np.array([0.1, -0.2, 0.3, 0.05, 0.1, -0.02])
BLEND = Blend(0.5, 1.6, (0.6, -0.9, 1.2, 0.3, -0.2, 0.15))


def _desired(t):
    return RigidTransform(X_D0 @ lie.se3_exp(t * Z_D))


def _pose(t):
    return blended_pose(BLEND, t, _desired(t)).GetAsMatrix4()


def _twists(t):
    z_b, zdot_b = blended_twists(BLEND, t, tuple(Z_D), (0.0,) * 6)
    return np.array(z_b), np.array(zdot_b)


def test_twist_and_rate_match_finite_differences():
    h = 1e-5
    for t in (0.6, 0.9, 1.3, 1.9, 2.05):
        X = _pose(t)
        dX = (_pose(t + h) - _pose(t - h)) / (2 * h)
        z_b, zdot_b = _twists(t)
        np.testing.assert_allclose(lie.vee(np.linalg.inv(X) @ dX), z_b,
                                   atol=1e-8)
        np.testing.assert_allclose(
            (_twists(t + h)[0] - _twists(t - h)[0]) / (2 * h), zdot_b,
            atol=1e-6)


def test_the_transition_starts_at_the_estimate_and_ends_on_the_path():
    X_hat = RigidTransform(X_D0 @ lie.se3_exp(np.array(BLEND.xi)))
    blend = start_blend(0.5, _desired(0.5), X_hat, np.eye(6),
                        [0.5, 0.6, 0.6, 1.0, 1.0, 1.5], 0.6, 0.5)
    start = blended_pose(blend, 0.5, _desired(0.5)).GetAsMatrix4()
    np.testing.assert_allclose(start, X_hat.GetAsMatrix4(), atol=1e-12)
    end = blend.start_s + blend.duration_s
    np.testing.assert_allclose(
        blended_pose(blend, end, _desired(end)).GetAsMatrix4(),
        _desired(end).GetAsMatrix4(), atol=1e-12)
    # T from the limits: the quintic's peak rate 15/8 of the mean, at 60 %.
    travel = np.max(np.abs(blend.xi) / [0.5, 0.6, 0.6, 1.0, 1.0, 1.5])
    assert blend.duration_s == max(0.5, 15 / 8 * travel / 0.6)
