"""The test rig the demos share: the arm following the square in joint
space on true states, with its sensors.

The arm is driven by Drake's ``InverseDynamicsController`` (computed torque
with gravity compensation) plus feed-forward friction compensation F(q̇_d),
along a joint path that inverse kinematics finds for points of the square
(tool pointing down). This is the reference motion that the observer is
tested on before the task-space controller closes the loop.
"""

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.primitives import Adder, Gain, TrajectorySource

from drake_vio.arm import add_hydraulic_arm
from drake_vio.friction import Friction
from drake_vio.landmarks import DEFAULT_LANDMARKS_W
from drake_vio.report.progress import progress_monitor
from drake_vio.sensors.imu import ImuConfig, add_imu
from drake_vio.sensors.stereo import StereoConfig, add_stereo_landmark_sensor
from drake_vio.trajectory import SquareConfig, square_joint_path


@dataclass
class RigConfig:
    """What a demo on the rig runs (realistic sensors by default).

    Attributes:
        seconds_per_side: time for each side of the square.
        hold_s: rest at the first corner before and after the lap.
        seed: seed of the diagram's random context (sensor noise).
        log_period_s: sampling period of the logs.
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


def add_arm_on_joint_path(builder, seconds_per_side, hold_s):
    """Adds plant, scene graph, friction and the joint-space tracking
    controller; returns the handles (``plant``, ``scene_graph``, ``arm``,
    ``path``, ``actuation`` — the output port of the commanded torque)."""
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    arm = add_hydraulic_arm(plant)
    plant.Finalize()
    path = square_joint_path(plant, arm, SquareConfig(
        seconds_per_side=seconds_per_side, start_s=hold_s))
    state = plant.get_state_output_port(arm.model_instance)

    friction = builder.AddNamedSystem(
        "friction", Friction(plant, arm.model_instance))
    builder.Connect(state, friction.GetInputPort("state"))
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
    builder.Connect(state, controller.get_input_port_estimated_state())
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
    return dict(plant=plant, scene_graph=scene_graph, arm=arm, path=path,
                actuation=actuation.get_output_port())


def add_sensors(builder, plant, arm, imu_config, stereo_config, landmarks,
                with_truth=True):
    """Adds the IMU and stereo sensor (names ``imu``, ``stereo``) and, with
    ``with_truth``, exact copies (``imu_truth``, ``stereo_truth``) sampled at
    the same instants."""
    variants = [("", imu_config, stereo_config)]
    if with_truth:
        variants.append((
            "_truth", ImuConfig(**{**vars(imu_config), "ideal": True}),
            StereoConfig(**{**vars(stereo_config), "ideal": True})))
    sensors = {}
    for suffix, imu, stereo in variants:
        sensors["imu" + suffix] = add_imu(
            builder, plant, arm.imu_frame, imu, name="imu" + suffix)
        sensors["stereo" + suffix] = add_stereo_landmark_sensor(
            builder, plant, arm.camera_frame, arm.imu_frame, landmarks,
            stereo, name="stereo" + suffix)
    return sensors


def simulate(diagram, handles, logs, duration, seed, visualizer=None,
             progress=True, configure=None, accuracy=1e-5):
    """Runs ``diagram`` from the path's start with error-controlled
    integration (needed by witness functions); returns the logs as
    name → (times, values) and the wall time."""
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    context.SetAccuracy(accuracy)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    diagram.SetRandomContext(context, RandomGenerator(seed))
    plant = handles["plant"]
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context),
                       handles["path"].value(0.0).ravel())
    if configure is not None:
        configure(simulator, context)
    if progress:
        simulator.set_monitor(progress_monitor(duration))
    if visualizer is not None:
        visualizer.StartRecording()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    data = {}
    for name, log in logs.items():
        entry = log.FindLog(context)
        data[name] = (entry.sample_times().copy(), entry.data().T.copy())
    return data, wall


