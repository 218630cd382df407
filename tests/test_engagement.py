"""The transition to the path after engagement (controller/engagement.py):
its twist and twist rate against finite differences of its pose; and the
start-up rule on plain values, without Drake."""

import math
from types import SimpleNamespace

import numpy as np
from pydrake.math import RigidTransform

from drake_vio import lie
from drake_vio.controller.engagement import (
    ENGAGE,
    FALL_BACK,
    HOLD,
    Blend,
    blended_pose,
    blended_twists,
    start_blend,
    start_up_rule,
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


# --------------------------------------------------------------------------
# the rule on plain values (no Drake)


def _mode(**fields):
    base = dict(engaged=False, consistent_since=math.nan,
                lost_since=math.nan, fallbacks=0)
    return SimpleNamespace(**{**base, **fields})


_RULE = SimpleNamespace(engage_dwell_s=0.5, fallback_lost_s=0.3)
_Q = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)


def _walk(checks, mode=None):
    """Applies the rule at each (t, health) or (t, health, settled) of
    ``checks``, as the block does (an engagement sets ``engaged``);
    returns the actions."""
    mode = mode or _mode()
    actions = []
    for t, health, *settled in checks:
        action, changes = start_up_rule(mode, t, _RULE, health, _Q,
                                        *settled)
        if action == ENGAGE:
            changes = {**changes, "engaged": True}
        mode = SimpleNamespace(**{**vars(mode), **changes})
        actions.append(action)
    return actions, mode


def test_the_rule_engages_after_a_dwell_of_consistent_checks():
    good, bad = (True, False, True), (False, False, True)
    checks = [(0.0, bad), (0.1, good), (0.3, good), (0.59, good),
              (0.6, good)]
    actions, mode = _walk(checks)
    assert actions == [HOLD] * 4 + [ENGAGE]
    assert mode.consistent_since == 0.1
    # a dip restarts the dwell; too few landmarks counts as a dip
    actions, mode = _walk([(0.0, good), (0.2, bad), (0.3, good),
                           (0.7, (True, False, False)), (0.8, good),
                           (1.29, good), (1.3, good)])
    assert actions == [HOLD] * 6 + [ENGAGE]
    assert mode.consistent_since == 0.8


def test_the_rule_waits_for_the_schedule_alongside_the_dwell():
    """The dwell counts whether or not the observer's schedule has
    settled; the rule engages at the first check at which both hold."""
    good = (True, False, True)
    # settled late: engaged at the settling, the dwell long complete
    actions, mode = _walk([(0.0, good, False), (0.5, good, False),
                           (0.9, good, False), (1.0, good, True)])
    assert actions == [HOLD] * 3 + [ENGAGE]
    assert mode.consistent_since == 0.0
    # settled early: the dwell decides
    actions, _ = _walk([(0.0, good, True), (0.49, good, True),
                        (0.5, good, True)])
    assert actions == [HOLD, HOLD, ENGAGE]
    # unsettled again before the dwell ends: no engagement
    actions, _ = _walk([(0.0, good, True), (0.3, good, False),
                        (0.6, good, False)])
    assert actions == [HOLD] * 3


def test_the_rule_falls_back_on_an_inconsistent_or_lost_estimate():
    engaged = _mode(engaged=True, fallbacks=2)
    action, changes = start_up_rule(engaged, 5.0, _RULE,
                                    (False, True, True), _Q)
    assert action == FALL_BACK
    assert changes == {"engaged": False, "q_hold": _Q, "fallbacks": 3,
                       "consistent_since": changes["consistent_since"],
                       "lost_since": changes["lost_since"], "blend": None,
                       "j": 1}
    assert math.isnan(changes["consistent_since"])
    # inconsistent with too few landmarks: lost, not yet long enough
    lost = (False, True, False)
    actions, mode = _walk([(5.0, lost), (5.2, lost), (5.31, lost)],
                          engaged)
    assert actions == [HOLD, HOLD, FALL_BACK]
    # landmarks back before fallback_lost_s: the count restarts
    actions, mode = _walk([(5.0, lost), (5.2, (True, False, True)),
                           (5.4, lost), (5.6, lost)], engaged)
    assert actions == [HOLD] * 4 and mode.lost_since == 5.4
    # no encoder sample yet: it cannot hold, so it waits
    assert start_up_rule(engaged, 5.0, _RULE, (False, True, True),
                         None) == (HOLD, {})
