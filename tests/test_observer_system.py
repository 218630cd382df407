"""The HybridObserver LeafSystem on a prescribed rigid-body motion."""

import numpy as np
import pytest
import rigid_body_truth as rb
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from drake_vio.lie import rodrigues, rotation_angle
from drake_vio.observer.gains import (
    AttitudeGainSchedule,
    ObserverGains,
    landmark_geometry,
)
from drake_vio.observer.kernel import P_HAT, V_HAT
from drake_vio.observer.system import (
    HybridObserver,
    ObserverConfig,
    ObserverMode,
)

GEOMETRY = landmark_geometry(rb.LANDMARKS_6_1, [1] * 4,
                             ObserverGains(landmark_weight=0.25))


def _observer(jumps=True, **kwargs):
    return HybridObserver(rb.LANDMARKS_6_1, rb.GRAVITY,
                          ObserverConfig(landmark_weight=0.25, **kwargs),
                          jumps=jumps)


def _run(R_err, p_hat=None, v_hat=None, duration=3.0, frame_rate_hz=None,
         accuracy=1e-6, **kwargs):
    """Simulates from R̃(0) = R_err; returns the error log and the mode."""
    observer = _observer(**kwargs)
    diagram, _, observer = rb.build(observer, rb.LANDMARKS_6_1,
                                    frame_rate_hz)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    context.SetAccuracy(accuracy)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    observer_context = observer.GetMyMutableContextFromRoot(context)
    R0, p0, v0, _ = rb.pose(0.0)
    observer.set_estimate(
        observer_context, R_err.T @ R0,
        np.zeros(3) if v_hat is None else v_hat,
        np.zeros(3) if p_hat is None else p_hat)
    log = []

    def monitor(root_context):
        t = root_context.get_time()
        R_hat, _, p_hat_now = observer.get_estimate(
            observer.GetMyContextFromRoot(root_context))
        R, p, _, _ = rb.pose(t)
        log.append((t, np.degrees(rotation_angle(R @ R_hat.T)),
                    np.linalg.norm(p - p_hat_now),
                    np.abs(R_hat.T @ R_hat - np.eye(3)).max()))
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.AdvanceTo(duration)
    mode = observer.GetOutputPort("mode").Eval(
        observer.GetMyContextFromRoot(context))
    return np.array(log), mode


def _settle_time(t, error, threshold):
    above = np.flatnonzero(error >= threshold)
    return 0.0 if above.size == 0 else t[min(above[-1] + 1, len(t) - 1)]


AXES = [("u1", GEOMETRY.eigenvectors[:, 0]),
        ("u2", GEOMETRY.eigenvectors[:, 1]),
        ("u3", GEOMETRY.eigenvectors[:, 2]),
        ("random a", np.array([0.3, -0.8, 0.52])),
        ("random b", np.array([-0.9, 0.1, 0.4]))]


@pytest.mark.slow
@pytest.mark.parametrize("name, axis", AXES)
def test_from_180_degrees_one_jump_then_fast_convergence(name, axis):
    log, mode = _run(rodrigues(np.pi, axis))
    t, att, pos = log[:, 0], log[:, 1], log[:, 2]
    # docs/math.md §6.1: exactly one jump, at t = 0 (to the candidate about the
    # same eigenvector for the critical points).
    assert mode[0] == 1
    if name.startswith("u"):
        assert mode[1] == int(name[1])
    assert att[0] < 170.0  # the monitor first runs after the t = 0 jump
    assert _settle_time(t, att, 1.0) < 0.5
    assert _settle_time(t, pos, 0.01) < 3.0


@pytest.mark.slow
def test_from_the_papers_initial_estimate():
    """p̂(0) = [3.6, 0, 1.0] m, R̂(0) = I, v̂(0) = 0 (R(0) = I here)."""
    log, mode = _run(np.eye(3), p_hat=np.array([3.6, 0.0, 1.0]))
    assert mode[0] == 0  # no attitude error, so no jump
    t, pos = log[:, 0], log[:, 2]
    assert pos[0] > 2.0
    assert _settle_time(t, pos, 0.01) < 3.0
    assert log[-1, 1] < 0.01


@pytest.mark.slow
def test_flow_only_is_held_on_the_180_degree_set():
    """The π-sphere is invariant under the flow: flow-only leaves only
    through round-off, while the hybrid observer jumps off at once."""
    R_err = rodrigues(np.pi, GEOMETRY.eigenvectors[:, 2])  # the saddle
    hybrid, _ = _run(R_err, duration=1.0)
    flow, mode = _run(R_err, duration=1.0, jumps=False)
    assert mode[0] == 0
    t_hybrid = _settle_time(hybrid[:, 0], hybrid[:, 1], 179.0)
    t_flow = _settle_time(flow[:, 0], flow[:, 1], 179.0)
    assert t_hybrid == 0.0 or t_hybrid < 0.01
    assert t_flow > 0.05
    assert _settle_time(flow[:, 0], flow[:, 1], 1.0) > 4 * _settle_time(
        hybrid[:, 0], hybrid[:, 1], 1.0)


@pytest.mark.slow
def test_held_30_hz_frames_are_predicted_forward():
    R_err = rodrigues(np.pi, [0.3, -0.8, 0.52])
    with_prediction, mode = _run(R_err, frame_rate_hz=30.0)
    held, _ = _run(R_err, frame_rate_hz=30.0,
                   predict_held_measurements=False)
    assert mode[0] == 1
    late = with_prediction[:, 0] > 2.5
    assert with_prediction[late, 1].max() < 0.01  # degrees
    assert with_prediction[late, 2].max() < 1e-3  # metres
    # Holding frames unchanged leaves a bias > 10× larger.
    late_held = held[:, 0] > 2.5
    assert held[late_held, 2].max() > 10 * with_prediction[late, 2].max()


@pytest.mark.slow
def test_rotation_estimate_stays_orthonormal():
    log, _ = _run(rodrigues(2.0, [1, 2, 3]), duration=3.0, accuracy=1e-6)
    assert log[:, 3].max() < 1e-14  # R(q/|q|), any integrator


def _fixed_context(observer, y=None, valid=None, gyro=(0, 0, 0.1),
                   accel=(0, 0, 9.81)):
    context = observer.CreateDefaultContext()
    n = observer.num_landmarks
    observer.GetInputPort("gyro").FixValue(context, np.array(gyro, float))
    observer.GetInputPort("accel").FixValue(context, np.array(accel, float))
    y = rb.measurements(0.0, rb.LANDMARKS_6_1) if y is None else y
    observer.GetInputPort("landmarks").FixValue(context, np.ravel(y))
    observer.GetInputPort("landmark_valid").FixValue(
        context, np.ones(n) if valid is None else np.asarray(valid, float))
    observer.GetInputPort("capture_time").FixValue(context, [0.0])
    return context


def test_too_few_valid_landmarks_is_degraded_imu_only():
    observer = _observer()
    context = _fixed_context(observer, valid=[1, 1, 0, 0])
    assert observer.GetOutputPort("degraded").Eval(context)[0] == 1.0
    R, v, p = observer.get_estimate(context)
    derivatives = observer.EvalTimeDerivatives(context).CopyToVector()
    accel = np.array([0, 0, 9.81])
    np.testing.assert_allclose(derivatives[V_HAT], R @ accel + rb.GRAVITY)
    np.testing.assert_allclose(derivatives[P_HAT], v)
    # Full set: the landmark correction acts.
    full = _fixed_context(observer)
    assert observer.GetOutputPort("degraded").Eval(full)[0] == 0.0
    assert not np.allclose(
        observer.EvalTimeDerivatives(full).CopyToVector()[P_HAT], v)


def test_nan_measurement_is_rejected_as_invalid():
    observer = _observer()
    y = rb.measurements(0.0, rb.LANDMARKS_6_1)
    y[1, 2] = np.nan
    context = _fixed_context(observer, y=y)
    derivatives = observer.EvalTimeDerivatives(context).CopyToVector()
    assert np.all(np.isfinite(derivatives))
    # Three valid landmarks remain: still corrected, not degraded.
    assert observer.GetOutputPort("degraded").Eval(context)[0] == 0.0
    y[2, 0] = np.nan
    context = _fixed_context(observer, y=y)
    assert observer.GetOutputPort("degraded").Eval(context)[0] == 1.0


def test_nan_imu_is_a_clear_error():
    observer = _observer()
    context = _fixed_context(observer, gyro=(np.nan, 0, 0))
    with pytest.raises(RuntimeError, match="IMU input is not finite"):
        observer.EvalTimeDerivatives(context)


def test_wrong_landmark_array_size_is_rejected():
    observer = _observer()
    context = observer.CreateDefaultContext()
    with pytest.raises(Exception, match="size|dimension|Size"):
        observer.GetInputPort("landmarks").FixValue(context, np.zeros(5))
        observer.GetInputPort("landmarks").Eval(context)


def test_state_outputs_have_no_direct_feedthrough():
    observer = _observer()
    for output in ("pose", "estimate", "mode"):
        for i in range(observer.num_input_ports()):
            assert not observer.HasDirectFeedthrough(
                i, observer.GetOutputPort(output).get_index())


def test_pose_output_is_the_estimate():
    observer = _observer()
    context = _fixed_context(observer)
    R = rodrigues(0.4, [0, 1, 1])
    observer.set_estimate(context, R, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0])
    X = observer.GetOutputPort("pose").Eval(context)
    assert isinstance(X, RigidTransform)
    np.testing.assert_allclose(X.rotation().matrix(), R, atol=1e-12)
    np.testing.assert_allclose(X.translation(), [1, 2, 3])
    estimate = observer.GetOutputPort("estimate").Eval(context)
    np.testing.assert_allclose(estimate[:9], R.ravel(), atol=1e-12)
    np.testing.assert_allclose(estimate[9:], [0.1, 0.2, 0.3, 1, 2, 3])


@pytest.mark.parametrize("field, value, match", [
    ("k_p", 0.0, "observer.k_p"), ("jump_angle", 4.0, "observer.jump_angle"),
    ("delta_fraction", 1.0, "observer.delta_fraction"),
    ("k_R", float("nan"), "observer.k_R")])
def test_bad_gains_are_rejected(field, value, match):
    with pytest.raises(ValueError, match=match):
        HybridObserver(rb.LANDMARKS_6_1, rb.GRAVITY,
                       ObserverConfig(**{field: value}))


def test_only_valid_landmarks_count():
    """With landmark 3 invalid the flow equals that of an observer that
    knows only landmarks 0–2 (centroid, covariance and gains of the
    valid subset)."""
    full = _observer()
    y = rb.measurements(0.3, rb.LANDMARKS_6_1) + 0.05  # some residual
    y[3] = [7.0, -3.0, 2.0]  # garbage in an invalid slot
    context = _fixed_context(full, y=y, valid=[1, 1, 1, 0])
    R = rodrigues(0.5, [1, 0, 1])
    full.set_estimate(context, R, [0.1, 0, 0], [0.2, 0.1, 0.9])
    three = HybridObserver(rb.LANDMARKS_6_1[:3], rb.GRAVITY,
                           ObserverConfig(landmark_weight=0.25))
    context3 = three.CreateDefaultContext()
    for name in ("gyro", "accel", "capture_time"):
        three.GetInputPort(name).FixValue(
            context3, full.GetInputPort(name).Eval(context))
    three.GetInputPort("landmarks").FixValue(context3, y[:3].ravel())
    three.GetInputPort("landmark_valid").FixValue(context3, np.ones(3))
    three.set_estimate(context3, R, [0.1, 0, 0], [0.2, 0.1, 0.9])
    np.testing.assert_allclose(
        full.EvalTimeDerivatives(context).CopyToVector(),
        three.EvalTimeDerivatives(context3).CopyToVector(), atol=1e-12)


def test_every_evaluation_sees_a_rotation_whatever_the_state():
    """An integrator may leave |q̂| ≠ 1 within a step: the outputs, the
    residual and the flow still use the rotation R(q̂/|q̂|) (the quaternion
    part of the flow scales with |q̂|, everything else is unchanged)."""
    from drake_vio.lie import orthonormality_error
    from drake_vio.observer.kernel import Q_HAT
    observer = _observer()
    y = rb.measurements(0.2, rb.LANDMARKS_6_1) + 0.03
    unit = _fixed_context(observer, y=y)
    R = rodrigues(2.5, [0.2, -0.4, 1.0])
    observer.set_estimate(unit, R, [0.1, 0.2, 0.3], [1.0, 0.5, 0.8])
    scaled = _fixed_context(observer, y=y)
    x = unit.get_continuous_state_vector().CopyToVector()
    x[Q_HAT] *= 1.7
    scaled.get_mutable_continuous_state_vector().SetFromVector(x)
    for context in (unit, scaled):
        estimate = observer.GetOutputPort("estimate").Eval(context)
        assert orthonormality_error(estimate[:9].reshape(3, 3)) < 1e-14
        np.testing.assert_allclose(estimate[:9], R.ravel(), atol=1e-14)
    np.testing.assert_allclose(
        observer.GetOutputPort("residual").Eval(scaled),
        observer.GetOutputPort("residual").Eval(unit), rtol=1e-13)
    d_unit = observer.EvalTimeDerivatives(unit).CopyToVector()
    d_scaled = observer.EvalTimeDerivatives(scaled).CopyToVector()
    np.testing.assert_allclose(d_scaled[Q_HAT], 1.7 * d_unit[Q_HAT],
                               rtol=1e-12)
    np.testing.assert_allclose(d_scaled[4:], d_unit[4:], rtol=1e-12,
                               atol=1e-12)


# ------------------------------------------------------ attitude gain schedule
# docs/observer.md, "Gain schedule"; gains.AttitudeGainSchedule.


def _scheduled_observer(k_R=2.0, **schedule):
    return _observer(schedule=AttitudeGainSchedule(k_R=k_R, **schedule))


def _at_rest(observer):
    """A context of ``observer`` with the inputs of the body at rest at
    rb.pose(0): ω = 0, a = −Rᵀg, exact measurements y_i = Rᵀ(p_i − p) of
    all landmarks. Returns (context, R, p)."""
    context = observer.CreateDefaultContext()
    R, p, _, _ = rb.pose(0.0)
    observer.GetInputPort("gyro").FixValue(context, np.zeros(3))
    observer.GetInputPort("accel").FixValue(context, -R.T @ rb.GRAVITY)
    observer.GetInputPort("landmarks").FixValue(
        context, ((rb.LANDMARKS_6_1 - p) @ R).ravel())
    observer.GetInputPort("landmark_valid").FixValue(
        context, np.ones(len(rb.LANDMARKS_6_1)))
    return context, R, p


def test_the_settled_gain_scales_only_the_attitude_correction():
    """ω = 0: dq̂/dt = ½(0, δ)⊗q̂ with δ ∝ k_R (docs/math.md §2.3), so the
    settled mode scales the q̂ rate by k_R_settled / ḡ²; with v̂ = 0 the
    velocity rate R̂a + g + Δ_R v̂ + k_v2 ē does not see k_R (the position
    rate does, through Δ_R(p̂ − p_c))."""
    observer = _scheduled_observer(k_R=2.0)
    context, R, p = _at_rest(observer)
    observer.set_estimate(context, rodrigues(0.2, [0.3, -0.8, 0.52]) @ R,
                          np.zeros(3), p + [0.01, -0.02, 0.03])

    def rates(settled):
        context.get_mutable_abstract_state(0).set_value(
            ObserverMode(settled=settled))
        derivatives = observer.AllocateTimeDerivatives()
        observer.CalcTimeDerivatives(context, derivatives)
        return derivatives.CopyToVector()

    high, low = rates(False), rates(True)
    g_sq = float(rb.GRAVITY @ rb.GRAVITY)
    np.testing.assert_allclose(low[0:4], high[0:4] * 2.0 / g_sq,
                               rtol=1e-12, atol=1e-15)
    assert np.linalg.norm(high[0:4]) > 1e-3
    np.testing.assert_allclose(low[V_HAT], high[V_HAT], rtol=1e-12)


def _schedule_run(phases, **schedule):
    """Runs the rigid-body motion from the true pose with a schedule;
    ``phases`` is a list of (t_end, p̂ offset or None): at the start of a
    phase the offset, if any, is added to p̂. Returns the mode output at
    the end of each phase."""
    observer = _scheduled_observer(**schedule)
    diagram, _, observer = rb.build(observer, rb.LANDMARKS_6_1, 30.0)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    observer_context = observer.GetMyMutableContextFromRoot(context)
    R0, p0, v0, _ = rb.pose(0.0)
    observer.set_estimate(observer_context, R0, v0, p0)
    modes = []
    for t_end, offset in phases:
        if offset is not None:
            R_hat, v_hat, p_hat = observer.get_estimate(observer_context)
            observer.set_estimate(observer_context, R_hat, v_hat,
                                  p_hat + offset)
        simulator.AdvanceTo(t_end)
        modes.append(observer.GetOutputPort("mode").Eval(
            observer_context).copy())
    return modes


def test_the_schedule_settles_after_the_dwell_and_leaves_on_a_residual():
    # From the true pose the residual is ~0: settled once 0.3 s have passed
    # (not before), then a 5 cm jolt of p̂ (residual 5 cm > 2 cm) leaves.
    early, settled, jolted = _schedule_run(
        [(0.2, None), (0.5, None), (0.55, np.array([0.05, 0.0, 0.0]))],
        dwell_s=0.3)
    assert early[2] == 0.0
    assert settled[2] == 1.0
    assert jolted[2] == 0.0
    assert jolted[0] == 0  # a residual exit, not a jump


def test_the_schedule_settles_only_below_its_residual():
    # A 2 cm offset of p̂ decays within the 0.6 s (k_p k_c = 9 1/s) but
    # not to 1 µm: settled with a 5 mm threshold, never with a 1 µm one.
    offset = np.array([0.02, 0.0, 0.0])
    (coarse,) = _schedule_run([(0.6, offset)], dwell_s=0.1)
    (fine,) = _schedule_run([(0.6, offset)], dwell_s=0.1, residual_m=1e-6,
                            exit_residual_m=1e-5)
    assert coarse[2] == 1.0
    assert fine[2] == 0.0


def test_a_jump_leaves_the_settled_gain():
    # exit_residual_m so large that only the jump can leave.
    observer = _scheduled_observer(exit_residual_m=100.0)
    context, R, p = _at_rest(observer)
    # Settled, then R̂ 175° off (in the jump set): the housekeeping jumps.
    observer.set_estimate(context, rodrigues(np.radians(175.0),
                                             GEOMETRY.eigenvectors[:, 2]) @ R,
                          np.zeros(3), p)
    context.get_mutable_abstract_state(0).set_value(
        ObserverMode(settled=True, below_since=0.0))
    simulator = Simulator(observer, context)
    simulator.AdvanceTo(0.05)
    mode = observer.GetOutputPort("mode").Eval(context)
    assert mode[0] >= 1
    assert mode[2] == 0.0


@pytest.mark.parametrize("schedule, field", [
    ({"k_R": -1.0}, "observer.schedule.k_R"),
    ({"k_R": 5.0, "exit_residual_m": 0.004}, "observer.schedule.exit"),
    ({"k_R": 5.0, "dwell_s": -0.1}, "observer.schedule.dwell_s"),
])
def test_a_bad_schedule_names_its_field(schedule, field):
    with pytest.raises(ValueError, match=field):
        ObserverConfig(schedule=AttitudeGainSchedule(**schedule)).validate()


def test_the_schedule_leaves_when_the_landmarks_are_lost():
    """Fewer than 3 valid landmarks: the residual is ∞, so the settled
    gain is left at the next housekeeping (here the 10 Hz one)."""
    observer = _scheduled_observer()
    context, R, p = _at_rest(observer)
    valid = observer.GetInputPort("landmark_valid")
    observer.set_estimate(context, R, np.zeros(3), p)
    context.get_mutable_abstract_state(0).set_value(
        ObserverMode(settled=True, below_since=0.0))
    simulator = Simulator(observer, context)
    simulator.AdvanceTo(0.15)
    assert observer.GetOutputPort("mode").Eval(context)[2] == 1.0
    valid.FixValue(context, [1.0, 1.0] + [0.0] * (len(rb.LANDMARKS_6_1) - 2))
    simulator.AdvanceTo(0.25)
    assert observer.GetOutputPort("mode").Eval(context)[2] == 0.0
