"""The InvariantEkfObserver block: the hybrid observer's ports, its timing
against the formulas run by hand, convergence, the Kabsch start, and its
NEES on the arm in the closed loop."""

import numpy as np
import pytest
import rigid_body_truth as rb
from pydrake.common import RandomGenerator
from pydrake.math import RollPitchYaw
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from drake_vio.diagram import build_closed_loop
from drake_vio.lie import rodrigues
from drake_vio.observer import invariant_ekf as ekf
from drake_vio.observer.ekf_system import InvariantEkfObserver
from drake_vio.observer.sampled import SampledHybridObserver
from drake_vio.observer.system import HybridObserver, ObserverConfig
from drake_vio.scenario import load_scenario


def _observer(rate_hz=1000.0, **kwargs):
    return InvariantEkfObserver(rb.LANDMARKS_6_1, rb.GRAVITY, ObserverConfig(
        ekf=ekf.InvariantEkfConfig(rate_hz=rate_hz), **kwargs))


def _ports(system):
    inputs = {system.get_input_port(i).get_name()
              for i in range(system.num_input_ports())}
    outputs = {system.get_output_port(i).get_name()
               for i in range(system.num_output_ports())}
    return inputs, outputs


def test_it_has_the_hybrid_observers_ports():
    hybrid = HybridObserver(rb.LANDMARKS_6_1, rb.GRAVITY, ObserverConfig())
    ours_in, ours_out = _ports(_observer())
    hybrid_in, hybrid_out = _ports(hybrid)
    # The same ports (both read the landmark covariances; the filter's
    # own covariance is its one extra output).
    assert hybrid_in == ours_in and hybrid_out <= ours_out
    assert "landmark_covariance" in ours_in
    assert ours_out - hybrid_out == {"covariance"}


@pytest.mark.parametrize("text, block, jumps", [
    ("", HybridObserver, True),
    ("loop: {estimator: flow_only}", HybridObserver, False),
    ("loop: {estimator: invariant_ekf}", InvariantEkfObserver, None),
    ("{loop: {estimator: invariant_ekf, observer_form: sampled}, imu: "
     "{ideal: false}}", InvariantEkfObserver, None),
    ("{loop: {estimator: flow_only, observer_form: sampled}, imu: "
     "{ideal: false}}", SampledHybridObserver, False),
])
def test_the_diagram_puts_the_estimator_of_the_loop_section_in(text, block,
                                                               jumps):
    """``loop.estimator`` picks the block (the InvariantEkfObserver under
    either form) and whether the hybrid observer jumps."""
    observer = build_closed_loop(load_scenario(text=text), log=False) \
        .observer
    assert type(observer) is block
    if jumps is not None:
        assert observer.jumps is jumps


def _run(observer, R_err, p_err, duration, frame_rate_hz=30.0):
    diagram, _, observer = rb.build(observer, rb.LANDMARKS_6_1,
                                    frame_rate_hz)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    R0, p0, v0, _ = rb.pose(0.0)
    observer.set_estimate(observer.GetMyMutableContextFromRoot(context),
                          R_err.T @ R0, v0, p0 + p_err)
    log = rb.error_log(simulator, observer,
                       np.arange(0.0, duration + 1e-9, 0.05))
    return log, observer, context


def test_it_converges_from_a_small_error():
    log, _, _ = _run(_observer(rate_hz=500.0),
                     rodrigues(np.radians(10.0), [1, 1, 0] / np.sqrt(2)),
                     np.array([0.2, -0.1, 0.1]), 3.0)
    # (the frame of t = 0, applied at initialization, removes most of
    # the 10°; exact frames keep the rest small)
    assert log[0, 1] < 1.0
    late = log[log[:, 0] >= 2.0]
    # A continuous IMU read at the ticks is first-order accurate: the
    # residual errors are its 2 ms steps, not the filter.
    assert late[:, 1].max() < 0.05 and late[:, 2].max() < 2e-3


def test_a_tick_is_the_formulas_run_by_hand():
    """Two ticks of the block against propagate/update called directly:
    the frame of t = 0 is applied at 0, the IMU reading at each tick
    propagates the interval that ends there."""
    observer = _observer(rate_hz=100.0)
    simulator = Simulator(observer)  # the block alone, inputs fixed
    own = simulator.get_mutable_context()
    R0, p0, v0, _ = rb.pose(0.0)
    gyro, accel = np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.0, 9.0])
    y = rb.measurements(0.0, rb.LANDMARKS_6_1)
    observer.GetInputPort("gyro").FixValue(own, gyro)
    observer.GetInputPort("accel").FixValue(own, accel)
    observer.GetInputPort("landmarks").FixValue(own, y.ravel())
    observer.GetInputPort("landmark_valid").FixValue(own, np.ones(4))
    observer.GetInputPort("capture_time").FixValue(own, [0.0])
    Sigma = np.repeat(np.eye(3)[None] * 1e-4, 4, axis=0)
    observer.GetInputPort("landmark_covariance").FixValue(
        own, Sigma.ravel())
    R_hat = rodrigues(0.1, [0, 0, 1]) @ R0
    observer.set_estimate(own, R_hat, v0, p0 + 0.05)
    P = ekf.initial_covariance(ObserverConfig().ekf, v0, p0 + 0.05)
    simulator.AdvanceTo(0.015)  # ticks at 0 (update) and 0.01
    floor = ObserverConfig().ekf.landmark_sigma_floor_m ** 2 * np.eye(3)
    R, v, p, _, P, _ = ekf.update(R_hat, v0, p0 + 0.05, None, P,
                                  rb.LANDMARKS_6_1, y, Sigma + floor)
    Q_c = ekf.AssumedImuNoise.assumed(ObserverConfig().ekf) \
        .continuous_covariance(False)
    R, v, p, P = ekf.propagate(R, v, p, None, P, gyro, accel, rb.GRAVITY,
                               0.01, Q_c)
    state = observer.get_filter_state(own)
    for ours, by_hand in zip(state, (R, v, p, None, P), strict=True):
        if by_hand is not None:
            np.testing.assert_allclose(ours, by_hand, rtol=1e-9, atol=1e-12)
    # Between ticks the outputs carry the estimate to the present.
    R_now, v_now, p_now = observer.get_estimate(own)
    expected = ekf.propagate_mean(R, v, p, gyro, accel, rb.GRAVITY, 0.005)
    np.testing.assert_allclose(p_now, expected[2], atol=1e-12)
    assert np.linalg.norm(p_now - p) > 1e-4


def test_a_kabsch_start_removes_even_a_half_turn():
    R_err = rodrigues(np.pi, [0.0, 0.6, 0.8])
    # (the estimate set before the start is 180° and 1.5 m off; the first
    # frame, at initialization, replaces it)
    log, _, _ = _run(_observer(initialization="kabsch", rate_hz=500.0),
                     R_err, np.array([1.0, -1.0, 0.5]), 0.5)
    assert log[:, 1].max() < 0.05 and log[:, 2].max() < 2e-3


def test_without_kabsch_it_is_slow_from_a_half_turn():
    """The honest baseline: a local filter from 180° creeps out of the
    saddle (docs/invariant_ekf.md)."""
    R_err = rodrigues(np.pi, [0.0, 0.6, 0.8])
    log, _, _ = _run(_observer(rate_hz=200.0), R_err, np.zeros(3), 0.5)
    assert log[-1, 1] > 5.0


# χ²(9) quantiles 0.025 and 0.975.
CHI2_9 = (2.700389, 19.022768)


@pytest.mark.slow
def test_its_nees_on_the_arm_follows_chi_squared():
    """Seeded closed-loop runs on the arm (realistic sensors, the IMU's bias
    walk off since the 9-state filter does not model it): after 3 s the
    NEES of the 9 navigation errors stays in χ²(9)'s 95 % band ≥ 90 % of
    the time. Sampled 2 µs after IMU samples, when the filter's estimate
    refers to the sample time."""
    values = []
    for seed in range(2):
        # (on the six landmarks seen whole that realistic shipped before
        # the tag rule of issue 29: with the tag rule and its ten-tag
        # layout 76 % of the NEES falls in the band, mean 43; open, in
        # docs/evidence.md)
        scenario = load_scenario(name="realistic", text=(
            "{duration: 8.0, seed: %d, loop: {estimator: invariant_ekf}, "
            "imu: {gyro_bias_random_walk: 0, accel_bias_random_walk: 0}, "
            "landmarks: [[3.20, -0.50, 0.00], [3.54, -0.45, 0.00], "
            "[3.20, 0.55, 0.00], [3.54, 0.50, 0.00], [3.37, 0.25, 0.30], "
            "[3.37, -0.20, 0.25]], stereo: {visibility: point}}" % seed))
        handles = build_closed_loop(scenario, log=False)
        simulator = Simulator(handles.diagram)
        ApplySimulatorConfig(scenario.simulator, simulator)
        context = simulator.get_mutable_context()
        handles.diagram.SetRandomContext(context, RandomGenerator(seed))
        plant, arm, observer = (handles.plant, handles.arm,
                                handles.observer)
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context),
                           handles.q0)
        o = scenario.observer
        observer.set_estimate(
            observer.GetMyMutableContextFromRoot(context),
            RollPitchYaw(np.radians(o.initial_rpy_deg)).ToRotationMatrix()
            .matrix(), o.initial_velocity, o.initial_position)
        for t in np.arange(3.0, scenario.duration, 0.1):
            simulator.AdvanceTo(t + 2e-6)
            plant_context = plant.GetMyContextFromRoot(context)
            X_WS = arm.imu_frame.CalcPoseInWorld(plant_context)
            v_WS = arm.imu_frame.CalcSpatialVelocityInWorld(
                plant_context).translational()
            R_hat, v_hat, p_hat, _, P = observer.get_filter_state(
                observer.GetMyContextFromRoot(context))
            xi = ekf.right_error(R_hat, v_hat, p_hat,
                                 X_WS.rotation().matrix(), v_WS,
                                 X_WS.translation())
            values.append(ekf.nees(xi, P[:9, :9]))
    values = np.array(values)
    inside = np.mean((values >= CHI2_9[0]) & (values <= CHI2_9[1]))
    assert inside >= 0.90, f"{inside:.1%} in the band, mean {values.mean()}"
    assert 6.0 < values.mean() < 13.0


def test_frames_without_a_capture_time_are_used_with_a_sampled_imu():
    """``capture_time`` unconnected = every frame is current, also when
    the ticks come 1 µs after the IMU's samples."""
    observer = InvariantEkfObserver(
        rb.LANDMARKS_6_1, rb.GRAVITY, ObserverConfig(), imu_period=0.005)
    simulator = Simulator(observer)
    context = simulator.get_mutable_context()
    R0, p0, v0, _ = rb.pose(0.0)
    observer.GetInputPort("gyro").FixValue(context, np.zeros(3))
    observer.GetInputPort("accel").FixValue(context, -R0.T @ rb.GRAVITY)
    observer.GetInputPort("landmarks").FixValue(
        context, rb.measurements(0.0, rb.LANDMARKS_6_1).ravel())
    observer.GetInputPort("landmark_valid").FixValue(context, np.zeros(4))
    observer.set_estimate(context, R0, np.zeros(3), p0 + 0.05)
    simulator.AdvanceTo(0.001)  # (initialized with no valid landmark)
    observer.GetInputPort("landmark_valid").FixValue(context, np.ones(4))
    simulator.AdvanceTo(0.012)
    residual = observer.GetOutputPort("residual").Eval(context)[0]
    assert np.isfinite(residual) and residual < 0.01
    _, _, p_hat = observer.get_estimate(context)
    assert np.linalg.norm(p_hat - p0) < 0.01
