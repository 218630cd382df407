"""The hybrid observer's housekeeping jobs (``observer.housekeeping``,
docs/observer.md, "Housekeeping") one by one, against closed forms and
the rules as docs/observer.md states them."""

import math
from dataclasses import replace

import numpy as np
import pytest
from pydrake.math import RotationMatrix
from rigid_body_truth import LANDMARKS_6_1

from drake_vio.lie import rotation_angle
from drake_vio.observer import housekeeping as hk
from drake_vio.observer import kernel
from drake_vio.observer import reference as ref
from drake_vio.observer.gains import (
    AttitudeGainSchedule,
    ObserverGains,
    landmark_geometry,
)
from drake_vio.observer.system import ObserverMode

GAINS = ObserverGains(landmark_weight=0.25)
GEOMETRY = landmark_geometry(LANDMARKS_6_1, np.ones(4, dtype=bool), GAINS)


def _frame(R, p, valid=(True,) * 4):
    """The held frame as ``HeldFrameMixin`` caches it, for exact
    measurements y_i = Rᵀ(p_i − p) at the pose (R, p)."""
    geometry = landmark_geometry(LANDMARKS_6_1, np.array(valid), GAINS)
    if geometry is None:
        return None, np.array(valid), None, None
    rows = [tuple(y) for y in ((LANDMARKS_6_1[geometry.index] - p) @ R)
            .tolist()]
    statistics = kernel.frame_statistics(
        rows, geometry.weights.tolist(),
        [tuple(w) for w in geometry.weighted_offsets.tolist()])
    return geometry, np.array(valid), statistics, rows


@pytest.mark.parametrize("t_c, frame_time, new", [
    (None, math.nan, False),   # no frame yet
    (None, 0.1, False),        # capture time unconnected
    (0.1, math.nan, True),     # the first frame
    (0.1, 0.1, False),         # the frame the increments start at
    (0.2, 0.1, True),          # the next one
])
def test_a_new_frame_is_one_whose_capture_time_moved_on(t_c, frame_time,
                                                        new):
    assert hk.is_new_frame(t_c, frame_time) is new


def test_restarted_increments_are_those_of_constant_rates():
    w, a, tau = 0.8, (0.3, -0.2, 9.9), -0.004
    D, dv, dp = hk.restarted_increments([0.0, 0.0, w], list(a), tau)
    c, s = math.cos(w * tau), math.sin(w * tau)
    np.testing.assert_allclose(D, (c, -s, 0, s, c, 0, 0, 0, 1),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(dv, np.multiply(a, tau), rtol=0, atol=1e-15)
    np.testing.assert_allclose(dp, np.multiply(a, 0.5 * tau * tau),
                               rtol=0, atol=1e-15)
    assert hk.restarted_increments([1.0, 2.0, 3.0], [4.0, 5.0, 6.0],
                                   0.0) == ((1.0, 0.0, 0.0, 0.0, 1.0, 0.0,
                                             0.0, 0.0, 1.0), (0.0,) * 3,
                                            (0.0,) * 3)


def test_the_kabsch_start_is_the_pose_of_exact_measurements():
    R = (RotationMatrix.MakeZRotation(2.5)
         @ RotationMatrix.MakeYRotation(-0.4)
         @ RotationMatrix.MakeXRotation(3.0)).matrix()
    p = np.array([0.3, -1.2, 2.0])
    R0, p0 = hk.kabsch_start(_frame(R, p))
    np.testing.assert_allclose(R0, R, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p0, p, rtol=0, atol=1e-12)
    assert hk.kabsch_start(_frame(R, p, (True, True, False, False))) is None


def test_a_jump_takes_the_estimate_out_of_the_jump_set():
    # The truth at (I, 0); the estimate π about the least-inertia axis
    # u_1, an undesired critical point of Φ, deep in the jump set.
    geometry, _, statistics, _ = _frame(np.eye(3), np.zeros(3))
    u1 = geometry.eigenvectors[:, 0]
    R_hat = 2.0 * np.outer(u1, u1) - np.eye(3)
    stats = ref.frame_statistics(LANDMARKS_6_1, geometry)
    margin, _ = ref.jump_margin(R_hat, stats, geometry)
    assert margin >= geometry.delta
    calls = []

    def jump(R, q):
        calls.append(q)
        return ref.jump(R, np.zeros(3), np.zeros(3), q, geometry)[0]

    R_new, after, jumps, last_q = hk.jump_while_in_jump_set(
        R_hat, statistics, geometry,
        [tuple(Rq.ravel()) for Rq in geometry.candidates],
        lambda R: tuple(R.ravel().tolist()), jump, lambda R: statistics)
    assert jumps == len(calls) >= 1
    assert last_q == calls[-1] + 1
    assert after is statistics
    assert ref.jump_margin(R_new, stats, geometry)[0] < geometry.delta
    assert rotation_angle(R_new) < rotation_angle(R_hat) - 0.5


def test_no_jump_outside_the_jump_set_and_a_guard_inside_it():
    geometry = replace(GEOMETRY, delta=1.0)
    C = (0.0,) * 9  # margin 0 for any R̂

    def never(*_):
        raise AssertionError("no jump, no new prediction")

    identity = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    candidates = [identity] * 3
    assert hk.jump_while_in_jump_set(
        "x", (C,), geometry, candidates, lambda _: identity, never,
        never) == ("x", (C,), 0, 0)
    # A jump map that never leaves the set stops at the guard.
    stuck = replace(GEOMETRY, delta=-1.0)
    assert hk.jump_while_in_jump_set(
        "x", (C,), stuck, candidates, lambda _: identity,
        lambda x, q: x, lambda x: (C,))[2:] == (hk.MAX_JUMPS, 1)


def test_the_schedule_settles_after_the_dwell_and_leaves_on_each_rule():
    schedule = AttitudeGainSchedule(k_R=6.0, residual_m=0.005, dwell_s=0.5,
                                    exit_residual_m=0.02)
    mode = ObserverMode()
    mode = hk.scheduled_mode(schedule, mode, 1.0, 0.004, False)
    assert (mode.settled, mode.below_since) == (False, 1.0)
    mode = hk.scheduled_mode(schedule, mode, 1.4, 0.004, False)
    assert (mode.settled, mode.below_since) == (False, 1.0)
    mode = hk.scheduled_mode(schedule, mode, 1.5, 0.004, False)
    assert (mode.settled, mode.below_since) == (True, 1.0)
    # Settled: between the two thresholds it stays.
    assert hk.scheduled_mode(schedule, mode, 2.0, 0.019, False).settled
    for residual, jumped in ((0.021, False), (math.inf, False),
                             (0.001, True)):
        left = hk.scheduled_mode(schedule, mode, 2.0, residual, jumped)
        assert not left.settled and math.isnan(left.below_since)
    # Waiting: above residual_m the dwell restarts.
    waiting = hk.scheduled_mode(schedule, ObserverMode(below_since=1.0),
                                1.2, 0.006, False)
    assert not waiting.settled and math.isnan(waiting.below_since)
    # Not initialized (kabsch before its first frame): never settled.
    assert not hk.scheduled_mode(schedule, ObserverMode(
        initialized=False, below_since=0.0), 9.0, 0.0, False).settled
