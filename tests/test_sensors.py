"""Tests of the IMU and stereo landmark sensor blocks on the arm."""

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from drake_vio.arm import add_hydraulic_arm, solve_tool_pose_ik
from drake_vio.sensors.encoders import EncoderConfig, EncoderNoise, Encoders
from drake_vio.sensors.imu import ImuConfig, ImuNoise, add_imu
from drake_vio.sensors.stereo import (
    StereoConfig,
    StereoLandmarkCamera,
    add_stereo_landmark_sensor,
    project,
    visible,
)

# Landmarks on the ground and on low posts below the paper's square.
LANDMARKS_W = np.array([
    [3.15, -0.45, 0.0], [3.55, -0.40, 0.0], [3.20, 0.45, 0.25],
    [3.50, 0.40, 0.0], [3.35, 0.00, 0.30], [3.30, -0.10, 0.0]])


def _build(imu_config, stereo_config, landmarks=LANDMARKS_W):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    arm = add_hydraulic_arm(plant)
    plant.Finalize()
    imu = add_imu(builder, plant, arm.imu_frame, imu_config)
    stereo = add_stereo_landmark_sensor(
        builder, plant, arm.camera_frame, arm.imu_frame, landmarks,
        stereo_config)
    diagram = builder.Build()
    return diagram, plant, arm, imu, stereo


def _pointing_down_q(plant, arm):
    """A configuration with the tool above the square, pointing down."""
    X_WT = RigidTransform(RotationMatrix.MakeYRotation(np.pi / 2),
                          [3.25, 0.0, 1.0])
    return solve_tool_pose_ik(plant, arm, X_WT, np.zeros(6))


def test_ideal_imu_matches_plant_kinematics():
    diagram, plant, arm, imu, _ = _build(
        ImuConfig(ideal=True), StereoConfig(ideal=True))
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    imu_context = imu.GetMyContextFromRoot(context)
    rng = np.random.default_rng(0)
    g_W = plant.gravity_field().gravity_vector()
    S, W = arm.imu_frame, plant.world_frame()
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, 6)
        v = rng.uniform(-0.5, 0.5, 6)
        tau = rng.uniform(-2e3, 2e3, 6)
        plant.SetPositions(plant_context, q)
        plant.SetVelocities(plant_context, v)
        plant.get_actuation_input_port().FixValue(plant_context, tau)
        # Independent kinematics: v̇ from the plant's dynamics, then
        # a_WS = J_S v̇ + J̇_S v.
        vdot = plant.EvalTimeDerivatives(plant_context).get_vector(
            ).CopyToVector()[6:]
        J = plant.CalcJacobianSpatialVelocity(
            plant_context, JacobianWrtVariable.kV, S, [0, 0, 0], W, W)
        bias = plant.CalcBiasSpatialAcceleration(
            plant_context, JacobianWrtVariable.kV, S, [0, 0, 0], W, W)
        a_WS_W = J[3:] @ vdot + bias.translational()
        w_WS_W = J[:3] @ v
        R_WS = plant.CalcRelativeTransform(plant_context, W, S).rotation()
        gyro = imu.GetOutputPort("gyro").Eval(imu_context)
        accel = imu.GetOutputPort("accel").Eval(imu_context)
        np.testing.assert_allclose(
            gyro, R_WS.inverse() @ w_WS_W, atol=1e-10)
        np.testing.assert_allclose(
            accel, R_WS.inverse() @ (a_WS_W - g_W), atol=1e-8)
        assert np.linalg.norm(accel) > 1.0  # gravity is really there


def test_imu_noise_statistics():
    config = ImuConfig(rate_hz=100.0, gyro_noise_density=1e-3,
                       accel_noise_density=2e-3, gyro_bias_random_walk=1e-2,
                       accel_bias_random_walk=3e-2, sampling="point")
    noise = ImuNoise(config)
    context = noise.CreateDefaultContext()
    truth = np.array([0.1, -0.2, 0.3, 0.0, 0.0, 9.81])
    noise.GetInputPort("gyro_true").FixValue(context, truth[:3])
    noise.GetInputPort("accel_true").FixValue(context, truth[3:])
    rng = np.random.default_rng(1)
    n_runs, n_steps = 400, 25
    final_bias = np.zeros((n_runs, 6))
    first_error = np.zeros((n_runs, 6))
    for run in range(n_runs):
        context.SetDiscreteState(np.zeros(12))
        for step in range(n_steps):
            noise.GetInputPort("noise").FixValue(
                context, rng.standard_normal(12))
            state = noise.EvalUniquePeriodicDiscreteUpdate(context)
            context.SetDiscreteState(state.get_vector().CopyToVector())
            if step == 0:
                first_error[run] = state.get_vector().CopyToVector()[:6] \
                    - truth
        final_bias[run] = context.get_discrete_state_vector(
            ).CopyToVector()[6:]
    dt = 0.01
    white = np.repeat([1e-3, 2e-3], 3) / np.sqrt(dt)
    walk = np.repeat([1e-2, 3e-2], 3) * np.sqrt(n_steps * dt)
    np.testing.assert_allclose(first_error.std(axis=0), white, rtol=0.15)
    np.testing.assert_allclose(final_bias.std(axis=0), walk, rtol=0.15)


class _Ramp(LeafSystem):
    """gyro_true = t·[1, 2, 3], accel_true = t²·[1, 0, −1]."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("gyro", 3, lambda c, o: o.SetFromVector(
            c.get_time() * np.array([1.0, 2.0, 3.0])))
        self.DeclareVectorOutputPort("accel", 3, lambda c, o: o.SetFromVector(
            c.get_time()**2 * np.array([1.0, 0.0, -1.0])))


@pytest.mark.parametrize("sampling", ["mean", "point"])
def test_an_imu_sample_is_the_mean_of_its_interval(sampling):
    """``mean``: the reading at t_k is the true signal's mean over
    [t_{k−1}, t_k] (for t: its midpoint; for t²: (t_k³ − t_{k−1}³)/3Δt);
    ``point``: the value at t_k."""
    builder = DiagramBuilder()
    ramp = builder.AddSystem(_Ramp())
    noise = builder.AddSystem(ImuNoise(ImuConfig(
        rate_hz=100.0, gyro_noise_density=0.0, accel_noise_density=0.0,
        gyro_bias_random_walk=0.0, accel_bias_random_walk=0.0,
        sampling=sampling)))
    builder.Connect(ramp.GetOutputPort("gyro"), noise.GetInputPort(
        "gyro_true"))
    builder.Connect(ramp.GetOutputPort("accel"), noise.GetInputPort(
        "accel_true"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    noise.GetInputPort("noise").FixValue(
        noise.GetMyMutableContextFromRoot(context), np.zeros(12))
    simulator.get_mutable_integrator().set_maximum_step_size(1e-3)
    simulator.AdvanceTo(0.3 + 1e-9)  # just after the sample at t = 0.3
    reading = noise.GetOutputPort("gyro").Eval(
        noise.GetMyContextFromRoot(context))
    accel = noise.GetOutputPort("accel").Eval(
        noise.GetMyContextFromRoot(context))
    if sampling == "mean":
        np.testing.assert_allclose(reading, 0.295 * np.array([1, 2, 3]),
                                   rtol=1e-9)
        mean_t2 = (0.3**3 - 0.29**3) / (3 * 0.01)
        np.testing.assert_allclose(accel, mean_t2 * np.array([1, 0, -1]),
                                   rtol=1e-6, atol=1e-12)
    else:
        np.testing.assert_allclose(reading, 0.3 * np.array([1, 2, 3]),
                                   rtol=1e-9)


def test_noise_free_stereo_equals_true_landmarks_in_imu_frame():
    diagram, plant, arm, _, stereo = _build(
        ImuConfig(ideal=True), StereoConfig(ideal=True))
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, _pointing_down_q(plant, arm))
    stereo_context = stereo.GetMyContextFromRoot(context)
    # Before initialization no frame has been taken: all invalid.
    assert stereo.GetOutputPort("landmark_valid").Eval(
        stereo_context).sum() == 0
    assert stereo.GetOutputPort("capture_time").Eval(
        stereo_context)[0] == -np.inf
    diagram.ExecuteInitializationEvents(context)
    y = stereo.GetOutputPort("landmarks").Eval(stereo_context)
    valid = stereo.GetOutputPort("landmark_valid").Eval(stereo_context)
    X_WS = plant.CalcRelativeTransform(
        plant_context, plant.world_frame(), arm.imu_frame)
    expected = (X_WS.inverse().multiply(LANDMARKS_W.T)).T
    assert valid.sum() == len(LANDMARKS_W), "all landmarks should be seen"
    np.testing.assert_allclose(y.reshape(-1, 3), expected, atol=1e-9)


def _first_order_covariance_C(p_C, config):
    """Σ_C = J diag(σ_uv², σ_uv², σ_d²) Jᵀ with J = ∂p_C/∂(u, v, d),
    written out independently of the sensor code."""
    f, b = config.focal_px, config.baseline_m
    x, y, z = p_C
    d = f * b / z
    # z = f b / d, x = (u - cx) z / f, y = (v - cy) z / f.
    dz_dd = -f * b / d**2
    J = np.array([[z / f, 0.0, x / z * dz_dd],
                  [0.0, z / f, y / z * dz_dd],
                  [0.0, 0.0, dz_dd]])
    S = np.diag([config.pixel_noise_px**2, config.pixel_noise_px**2,
                 config.disparity_noise_px**2])
    return J @ S @ J.T


@pytest.mark.parametrize("depth", [1.0, 2.5])
def test_stereo_noise_matches_first_order_covariance(depth):
    config = StereoConfig()
    p_C = np.array([0.2, -0.1, depth])
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(0.3), [1.0, 2.0, 3.0])
    X_CS = RigidTransform(RotationMatrix.MakeZRotation(0.7), [0.1, 0.0, 0.2])
    X_WS = X_WC.multiply(X_CS)
    p_W = X_WC.multiply(p_C)
    others = p_W + np.array([[0.1, 0, 0], [0, 0.1, 0]])
    landmarks = np.vstack([p_W, others])
    camera = StereoLandmarkCamera(0, RigidTransform(), 0, RigidTransform(),
                                  landmarks, config)
    rng = np.random.default_rng(2)
    samples, reported = [], []
    for _ in range(4000):
        y_S, valid, Sigma_S = camera.measure(X_WC, X_WS,
                                             rng.standard_normal((3, 3)))
        assert valid[0]
        samples.append(y_S[0])
        reported.append(Sigma_S[0])
    samples = np.array(samples)
    R_SC = X_CS.rotation().inverse().matrix()
    expected = R_SC @ _first_order_covariance_C(p_C, config) @ R_SC.T
    empirical = np.cov(samples.T)
    # Depth along the camera axis: σ_z ≈ z² σ_d / (f b).
    z_axis_S = R_SC[:, 2]
    sigma_z = np.sqrt(z_axis_S @ empirical @ z_axis_S)
    formula = depth**2 * config.disparity_noise_px / (
        config.focal_px * config.baseline_m)
    assert sigma_z == pytest.approx(formula, rel=0.2)
    np.testing.assert_allclose(np.diag(empirical), np.diag(expected),
                               rtol=0.2)
    np.testing.assert_allclose(np.linalg.eigvalsh(empirical),
                               np.linalg.eigvalsh(expected), rtol=0.2)
    # What the sensor reports with each frame (its landmark_covariance
    # port, evaluated at the measured point) is that covariance too.
    np.testing.assert_allclose(np.linalg.eigvalsh(np.mean(reported, 0)),
                               np.linalg.eigvalsh(empirical), rtol=0.2)
    np.testing.assert_allclose(np.mean(reported, 0), expected, rtol=0.05,
                               atol=1e-3 * np.abs(expected).max())
    # Unbiased to well within the spread.
    y_true = X_WS.inverse().multiply(p_W)
    assert np.linalg.norm(samples.mean(axis=0) - y_true) < 3 * sigma_z / 10


def test_landmarks_outside_the_view_are_invalid():
    config = StereoConfig()
    p_C = np.array([
        [0.0, 0.0, 1.0],        # straight ahead: visible
        [0.0, 0.0, -1.0],       # behind the camera
        [0.0, 0.0, 0.05],       # closer than min_depth_m
        [2.0, 0.0, 1.0],        # right of the left image
        [0.0, 0.6, 1.0],        # below the image
        # inside the left image, but off the right image's left edge:
        # u_L = 700·(−0.87) + 640 = 31 px, u_R = u_L − 84 < 0.
        [-0.87, 0.0, 1.0],
    ])
    expected = [True, False, False, False, False, False]
    np.testing.assert_array_equal(project(p_C, config)[1], expected)
    assert visible(p_C.tolist(), config) == expected


def test_float_visibility_equals_projection():
    """The ideal sensor's point-by-point ``visible`` equals ``project``'s,
    on random points and on points placed at the image borders."""
    config = StereoConfig()
    rng = np.random.default_rng(7)
    p_C = rng.uniform([-3, -2, -0.5], [3, 2, 4], size=(4000, 3))
    f, b, (cx, cy) = config.focal_px, config.baseline_m, \
        config.principal_point_px
    z = 1.5
    borders = np.array([  # u = d, u = width, v = 0, v = height, z = min
        [(b * f / z - cx) * z / f, 0.0, z],
        [(config.width_px - cx) * z / f, 0.0, z],
        [0.0, -cy * z / f, z], [0.0, (config.height_px - cy) * z / f, z],
        [0.0, 0.0, config.min_depth_m]])
    for points in (p_C, borders):
        assert visible(points.tolist(), config) == \
            project(points, config)[1].tolist()


def test_sensor_flags_invalid_and_zeroes_them():
    config = StereoConfig(ideal=True)
    landmarks = np.array([[0, 0, 2.0], [0.1, 0, 2], [0, 0.1, 2],
                          [0, 0, -2.0]])
    camera = StereoLandmarkCamera(0, RigidTransform(), 0, RigidTransform(),
                                  landmarks, config)
    y_S, valid, _ = camera.measure(RigidTransform(), RigidTransform())
    np.testing.assert_array_equal(valid, [True, True, True, False])
    np.testing.assert_array_equal(y_S[3], np.zeros(3))
    np.testing.assert_allclose(y_S[:3], landmarks[:3], atol=1e-12)


def _simulate_sensors(seed, duration=0.1):
    diagram, plant, arm, imu, stereo = _build(ImuConfig(), StereoConfig())
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, _pointing_down_q(plant, arm))
    plant.get_actuation_input_port().FixValue(
        plant_context, -plant.CalcGravityGeneralizedForces(plant_context))
    simulator.AdvanceTo(duration)
    imu_context = imu.GetMyContextFromRoot(context)
    stereo_context = stereo.GetMyContextFromRoot(context)
    return np.concatenate([
        imu.GetOutputPort("gyro").Eval(imu_context),
        imu.GetOutputPort("accel").Eval(imu_context),
        stereo.GetOutputPort("landmarks").Eval(stereo_context)])


def test_identical_seeds_identical_noise_different_seeds_differ():
    a = _simulate_sensors(seed=7)
    b = _simulate_sensors(seed=7)
    c = _simulate_sensors(seed=8)
    np.testing.assert_array_equal(a, b)
    assert np.all(a != c)


def test_stereo_frames_are_held_at_the_frame_rate():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    arm = add_hydraulic_arm(plant)
    plant.Finalize()
    stereo = add_stereo_landmark_sensor(
        builder, plant, arm.camera_frame, arm.imu_frame, LANDMARKS_W,
        StereoConfig(rate_hz=20.0))
    log = LogVectorOutput(stereo.GetOutputPort("capture_time"), builder,
                          publish_period=0.01)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant_context = plant.GetMyMutableContextFromRoot(
        simulator.get_mutable_context())
    plant.SetPositions(plant_context, _pointing_down_q(plant, arm))
    plant.get_actuation_input_port().FixValue(
        plant_context, -plant.CalcGravityGeneralizedForces(plant_context))
    simulator.AdvanceTo(0.2)
    data = log.FindLog(simulator.get_context())
    capture = data.data()[0]
    times = data.sample_times()
    # Frames are taken every 50 ms and held: the logged capture time is a
    # multiple of 50 ms at most one period old. (A publish at exactly t_k
    # still sees the frame of t_k − T: Drake applies the update at t_k at
    # the start of the next step.)
    np.testing.assert_allclose(capture / 0.05, np.round(capture / 0.05),
                               atol=1e-9)
    assert np.all(capture <= times + 1e-12)
    assert np.all(capture >= times - 0.05 - 1e-12)
    assert np.all(np.diff(capture) >= 0)
    assert len(np.unique(capture)) == 4  # 0, 50, 100, 150 ms


@pytest.mark.parametrize("landmarks, match", [
    ([[0, 0, 0], [1, 0, 0]], "at least 3"),
    ([[0, 0, 0], [1, 1, 1], [2, 2, 2], [-1, -1, -1]], "collinear"),
    ([[0, 0, 0], [1, 0, 0], [0, np.nan, 0]], "finite"),
])
def test_bad_landmarks_are_rejected(landmarks, match):
    with pytest.raises(ValueError, match=match):
        StereoLandmarkCamera(0, RigidTransform(), 0, RigidTransform(),
                             landmarks, StereoConfig())


@pytest.mark.parametrize("field, value", [
    ("rate_hz", 0.0), ("rate_hz", -30.0), ("focal_px", 0.0),
    ("focal_px", float("nan")), ("baseline_m", -0.1),
    ("pixel_noise_px", -1.0), ("principal_point_px", [1.0]),
])
def test_bad_stereo_config_is_rejected(field, value):
    config = StereoConfig(**{field: value})
    with pytest.raises(ValueError, match=f"stereo.{field}"):
        StereoLandmarkCamera(0, RigidTransform(), 0, RigidTransform(),
                             LANDMARKS_W, config)


@pytest.mark.parametrize("field, value", [
    ("rate_hz", 0.0), ("gyro_noise_density", -1.0),
    ("accel_bias_random_walk", float("inf")),
])
def test_bad_imu_config_is_rejected(field, value):
    with pytest.raises(ValueError, match=f"imu.{field}"):
        ImuNoise(ImuConfig(**{field: value}))


def test_encoders_ideal_and_noisy():
    ideal = Encoders(6, 6, EncoderConfig(ideal=True))
    context = ideal.CreateDefaultContext()
    x = np.arange(12.0)
    ideal.GetInputPort("state").FixValue(context, x)
    np.testing.assert_array_equal(
        ideal.GetOutputPort("joint_state").Eval(context), x)
    noisy = EncoderNoise(6, 6, EncoderConfig(position_noise_rad=1e-4,
                                             velocity_noise_rad_s=1e-3))
    context = noisy.CreateDefaultContext()
    noisy.GetInputPort("state").FixValue(context, x)
    rng = np.random.default_rng(4)
    errors = []
    for _ in range(3000):
        noisy.GetInputPort("noise").FixValue(context, rng.normal(size=12))
        errors.append(noisy.EvalUniquePeriodicDiscreteUpdate(
            context).get_vector().CopyToVector() - x)
    std = np.std(errors, axis=0)
    np.testing.assert_allclose(std[:6], 1e-4, rtol=0.1)
    np.testing.assert_allclose(std[6:], 1e-3, rtol=0.1)


def test_continuous_ideal_stereo_measures_at_evaluation_time():
    diagram, plant, arm, _, stereo = _build(
        ImuConfig(ideal=True), StereoConfig(ideal=True, rate_hz=0.0))
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, _pointing_down_q(plant, arm))
    context.SetTime(0.37)
    stereo_context = stereo.GetMyContextFromRoot(context)
    assert stereo.GetOutputPort("capture_time").Eval(stereo_context)[0] \
        == 0.37
    X_WS = plant.CalcRelativeTransform(
        plant_context, plant.world_frame(), arm.imu_frame)
    np.testing.assert_allclose(
        stereo.GetOutputPort("landmarks").Eval(stereo_context).reshape(
            -1, 3), X_WS.inverse().multiply(LANDMARKS_W.T).T, atol=1e-9)
    with pytest.raises(ValueError, match="stereo.rate_hz = 0"):
        StereoConfig(rate_hz=0.0).validate()
