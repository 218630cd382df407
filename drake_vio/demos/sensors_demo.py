"""Arm-and-sensors demo: the arm moves along a joint-space path through the
square's corners while the IMU and the stereo landmark sensor record.

The arm is driven by Drake's ``InverseDynamicsController`` (computed torque
with gravity compensation) on true joint states, plus feed-forward friction
compensation F(q̇_d), along a joint path that inverse kinematics finds for
points of the square (tool pointing down).

Each sensor is built twice, noisy and ideal, so that the measurement errors
can be shown against exact values taken at the same instants.
"""

import json
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import (
    Adder,
    Gain,
    LogVectorOutput,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from drake_vio.arm import Friction, add_hydraulic_arm, solve_tool_pose_ik
from drake_vio.landmarks import DEFAULT_LANDMARKS_W
from drake_vio.report import figures, replay
from drake_vio.report.output import staged_output_dir
from drake_vio.sensors.imu import ImuConfig, add_imu
from drake_vio.sensors.stereo import StereoConfig, add_stereo_landmark_sensor
from drake_vio.trajectory import R_W_TOOL_DOWN, square_position


@dataclass
class SensorsDemoConfig:
    """What the demo runs.

    Attributes:
        seconds_per_side: time for each side of the square.
        hold_s: rest at the first corner before and after the lap.
        seed: seed of the diagram's random context (sensor noise).
        log_period_s: sampling period of the logged joint state.
    """

    seconds_per_side: float = 5.0
    hold_s: float = 1.0
    seed: int = 0
    log_period_s: float = 0.01
    imu: ImuConfig = field(default_factory=ImuConfig)
    stereo: StereoConfig = field(default_factory=StereoConfig)
    landmarks: list = field(
        default_factory=lambda: DEFAULT_LANDMARKS_W.tolist())

    @property
    def duration(self):
        return 4 * self.seconds_per_side + 2 * self.hold_s


def joint_path(plant, arm, config, samples_per_side=10):
    """Joint path that keeps the tool on the square, pointing down.

    Inverse kinematics at ``samples_per_side`` points per side (the
    rest-to-rest time scaling of ``square_position``), joined by a cubic
    spline with zero end velocities; the arm rests at the first corner for
    ``hold_s`` before and after the lap.
    """
    T, h = config.seconds_per_side, config.hold_s
    lap_times = np.linspace(0.0, 4 * T, 4 * samples_per_side + 1)
    q = np.zeros(plant.num_positions())
    knots = []
    for t in lap_times:
        p_WT = square_position(t, seconds_per_side=T)[0]
        q = solve_tool_pose_ik(plant, arm, RigidTransform(R_W_TOOL_DOWN, p_WT),
                               q)
        knots.append(q)
    times = np.concatenate([[0.0], h + lap_times, [config.duration]])
    knots = np.array([knots[0], *knots, knots[-1]]).T
    zero = np.zeros(plant.num_positions())
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        times, knots, zero, zero)


def build(config, meshcat=None):
    """Builds the demo diagram; returns it with the handles ``run`` needs."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    arm = add_hydraulic_arm(plant)
    plant.Finalize()
    path = joint_path(plant, arm, config)

    friction = builder.AddNamedSystem(
        "friction", Friction(plant, arm.model_instance))
    builder.Connect(plant.get_state_output_port(arm.model_instance),
                    friction.GetInputPort("state"))
    builder.Connect(friction.GetOutputPort("generalized_force"),
                    plant.get_applied_generalized_force_input_port())

    nq = plant.num_positions()
    controller = builder.AddNamedSystem(
        "joint_controller", InverseDynamicsController(
            plant, kp=np.full(nq, 400.0), ki=np.zeros(nq),
            kd=np.full(nq, 40.0), has_reference_acceleration=True))
    desired = builder.AddNamedSystem(
        "joint_path", TrajectorySource(path, output_derivative_order=1))
    desired_accel = builder.AddNamedSystem(
        "joint_path_acceleration", TrajectorySource(path.derivative(2)))
    builder.Connect(plant.get_state_output_port(arm.model_instance),
                    controller.get_input_port_estimated_state())
    builder.Connect(desired.get_output_port(),
                    controller.get_input_port_desired_state())
    builder.Connect(desired_accel.get_output_port(),
                    controller.get_input_port_desired_acceleration())
    # Feed-forward friction compensation F(q̇_d) from the desired state.
    friction_ff = builder.AddNamedSystem(
        "friction_feedforward", Friction(plant, arm.model_instance))
    negate = builder.AddNamedSystem("negate", Gain(-1.0, nq))
    actuation = builder.AddNamedSystem("actuation", Adder(2, nq))
    builder.Connect(desired.get_output_port(),
                    friction_ff.GetInputPort("state"))
    builder.Connect(friction_ff.GetOutputPort("generalized_force"),
                    negate.get_input_port())
    builder.Connect(negate.get_output_port(), actuation.get_input_port(0))
    builder.Connect(controller.get_output_port_control(),
                    actuation.get_input_port(1))
    builder.Connect(actuation.get_output_port(),
                    plant.get_actuation_input_port())

    ideal_imu = ImuConfig(**{**vars(config.imu), "ideal": True})
    ideal_stereo = StereoConfig(**{**vars(config.stereo), "ideal": True})
    sensors = {}
    for suffix, imu_config, stereo_config in (
            ("", config.imu, config.stereo),
            ("_truth", ideal_imu, ideal_stereo)):
        sensors["imu" + suffix] = add_imu(
            builder, plant, arm.imu_frame, imu_config, name="imu" + suffix)
        sensors["stereo" + suffix] = add_stereo_landmark_sensor(
            builder, plant, arm.camera_frame, arm.imu_frame,
            config.landmarks, stereo_config, name="stereo" + suffix)

    logs = {"state": LogVectorOutput(
        plant.get_state_output_port(arm.model_instance), builder,
        config.log_period_s),
        "torque": LogVectorOutput(actuation.get_output_port(), builder,
                                  config.log_period_s)}
    imu_period = 1.0 / config.imu.rate_hz
    frame_period = 1.0 / config.stereo.rate_hz
    for suffix in ("", "_truth"):
        for port in ("gyro", "accel"):
            logs[port + suffix] = LogVectorOutput(
                sensors["imu" + suffix].GetOutputPort(port), builder,
                imu_period)
        for port in ("landmarks", "landmark_valid", "capture_time"):
            logs[port + suffix] = LogVectorOutput(
                sensors["stereo" + suffix].GetOutputPort(port), builder,
                frame_period)
    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat,
            MeshcatVisualizerParams(publish_period=1.0 / 30.0))
    diagram = builder.Build()
    diagram.set_name("sensors_demo")
    return dict(diagram=diagram, plant=plant, arm=arm, logs=logs,
                path=path, visualizer=visualizer)


def _progress_monitor(duration, stream=sys.stderr, every_s=5.0):
    next_report = [every_s]

    def monitor(context):
        t = context.get_time()
        if t >= next_report[0]:
            print(f"  simulated {t:5.1f} / {duration:.1f} s", file=stream)
            next_report[0] += every_s
        return EventStatus.Succeeded()
    return monitor


def simulate(config, meshcat=None, progress=True):
    """Runs the demo; returns the handles, the logs as arrays and timing."""
    handles = build(config, meshcat)
    diagram, plant = handles["diagram"], handles["plant"]
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(config.seed))
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, handles["path"].value(0.0).ravel())
    if progress:
        simulator.set_monitor(_progress_monitor(config.duration))
    if handles["visualizer"] is not None:
        handles["visualizer"].StartRecording()
    start = time.perf_counter()
    simulator.AdvanceTo(config.duration)
    wall = time.perf_counter() - start
    data = {}
    for name, log in handles["logs"].items():
        entry = log.FindLog(context)
        data[name] = (entry.sample_times().copy(), entry.data().T.copy())
    return handles, data, wall


def sensor_metrics(config, handles, data, wall):
    """Figures of merit of the run (all measured, none assumed)."""
    plant, arm = handles["plant"], handles["arm"]
    gyro_error = data["gyro"][1] - data["gyro_truth"][1]
    accel_error = data["accel"][1] - data["accel_truth"][1]
    valid = data["landmark_valid"][1] > 0.5
    both = valid & (data["landmark_valid_truth"][1] > 0.5)
    n = valid.shape[1]
    y = data["landmarks"][1].reshape(-1, n, 3)
    y_true = data["landmarks_truth"][1].reshape(-1, n, 3)
    stereo_error = np.linalg.norm(y - y_true, axis=2)[both]
    depth = np.linalg.norm(y_true, axis=2)[both]
    torque = data["torque"][1]
    effort = np.array([a.effort_limit() for a in (
        plant.get_joint_actuator(i)
        for i in plant.GetJointActuatorIndices(arm.model_instance))])
    v = data["state"][1][:, plant.num_positions():]
    speed_limit = np.array([j.velocity_upper_limits()[0]
                            for j in arm.joints])
    demand = float((np.abs(torque).max(axis=0) / effort).max())
    speed = float((np.abs(v).max(axis=0) / speed_limit).max())
    warnings = []
    if demand > 1.0:
        warnings.append(f"torque demand reached {demand:.2f}× the effort "
                        f"limit (the plant clamps it)")
    if speed > 1.0:
        warnings.append(f"joint speed reached {speed:.2f}× the velocity "
                        f"limit (the plant does not enforce it)")
    if not np.all(np.isfinite(data["state"][1])):
        warnings.append("the joint state became NaN or infinite")
    return {
        "warnings": warnings,
        "duration_s": config.duration,
        "realtime_factor": config.duration / wall,
        "imu": {
            "gyro_rms_error_rad_s": float(np.sqrt(np.mean(gyro_error**2))),
            "accel_rms_error_m_s2": float(np.sqrt(np.mean(accel_error**2))),
        },
        "stereo": {
            "frames": int(valid.shape[0]),
            "mean_valid_landmarks": float(valid.sum(axis=1).mean()),
            "min_valid_landmarks": int(valid.sum(axis=1).min()),
            "rms_error_m": float(np.sqrt(np.mean(stereo_error**2))),
            "max_error_m": float(stereo_error.max()),
            "mean_range_m": float(depth.mean()),
        },
        "torque": {
            "peak_abs_nm": np.abs(torque).max(axis=0).tolist(),
            "effort_limit_nm": effort.tolist(),
            "peak_demand_fraction": demand,
        },
        "joints": {
            "peak_speed_fraction": speed,
        },
    }


def _record_scene(meshcat, config, handles, data):
    """Adds landmarks and the camera frustum moving with the arm."""
    plant, arm = handles["plant"], handles["arm"]
    replay.add_landmarks(meshcat, config.landmarks)
    replay.add_frustum(meshcat, config.stereo, depth=1.2, path="camera")
    context = plant.CreateDefaultContext()
    times, states = data["state"]
    poses = []
    for x in states:
        plant.SetPositions(context, x[:plant.num_positions()])
        poses.append(plant.CalcRelativeTransform(
            context, plant.world_frame(), arm.camera_frame))
    replay.animate(meshcat, "camera", times[::3], poses[::3])


def run(config, out_dir, meshcat=None, progress=True):
    """Runs the demo and writes its results to ``out_dir``.

    Writes ``metrics.json``, ``sensors.npz``, ``sensors.png`` and (with a
    Meshcat) ``replay.html``. Nothing is written if the run fails.
    """
    with staged_output_dir(out_dir) as stage:
        handles, data, wall = simulate(config, meshcat, progress)
        metrics = sensor_metrics(config, handles, data, wall)
        np.savez_compressed(
            stage / "sensors.npz",
            **{f"{k}_t": v[0] for k, v in data.items()},
            **{k: v[1] for k, v in data.items()})
        figures.sensors_figure(data, config, stage / "sensors.png")
        if meshcat is not None:
            _record_scene(meshcat, config, handles, data)
            replay.write_replay(meshcat, stage / "replay.html")
        with open(stage / "metrics.json", "w") as f:
            json.dump(metrics, f, indent=2)
    return metrics
