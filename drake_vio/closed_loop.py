"""``ClosedLoop``: what ``diagram.build_closed_loop`` returns, by name."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import MeshcatVisualizer, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram
from pydrake.systems.primitives import (
    Adder,
    FirstOrderLowPassFilter,
    VectorLogSink,
    ZeroOrderHold,
)

from drake_vio.actuation.cylinder import HydraulicCylinder
from drake_vio.actuation.force_control import ActuatorController
from drake_vio.arm import Arm
from drake_vio.controller.deflection import CompensatedEncoderPose
from drake_vio.controller.encoder_pose import EncoderPose
from drake_vio.controller.integral import TaskSpaceIntegral
from drake_vio.controller.joint_space import JointSpaceIkController
from drake_vio.controller.system import HybridTaskSpaceController
from drake_vio.controller.weighing import PayloadWeighing
from drake_vio.friction import Friction
from drake_vio.jib import JibCompliance
from drake_vio.observer.ekf_system import InvariantEkfObserver
from drake_vio.observer.sampled import SampledHybridObserver
from drake_vio.observer.system import HybridObserver
from drake_vio.sensors.encoders import Encoders
from drake_vio.sensors.imu import Imu
from drake_vio.sensors.stereo import StereoLandmarkSensor
from drake_vio.trajectory import SquareTrajectory


@dataclass(frozen=True)
class ClosedLoop:
    """The built closed loop of a scenario: the diagram and its blocks.

    Frozen: nothing is added to it after the build (the simulator of a run
    is ``simulate.run_closed_loop``'s; a sweep that reuses a built diagram
    for another start takes a ``dataclasses.replace`` of it with that
    ``q0``).

    Attributes:
        diagram: The whole closed loop.
        plant: The arm's MultibodyPlant (continuous).
        arm: The arm's handles in ``plant`` (``arm.Arm``; its
            ``flex_joint`` on a flexible arm).
        q0: The plant's start positions: the trajectory's first pose by
            inverse kinematics, plus ``arm.initial_joint_offset_deg`` (on a
            flexible arm with the jib at its static sag).
        X_ST: The tool in the IMU frame (the true, unperturbed one).
        logs: Log name → VectorLogSink. A dict, not fields: which logs
            there are is data (``build_closed_loop``'s ``log``, and the
            scenario: the observer's, hydraulic and jib logs only where
            those blocks are); empty with ``log=False``.
        visualizer: The visualizer ``visualize`` added, or None.
        jib: The jib's compliance (``jib.JibCompliance``) on a flexible
            arm, else None.
        scene_graph: SceneGraph, or None without geometry.
        friction: The plant's joint friction, or None (``friction=False``).
        imu: The IMU, or None without the estimation.
        stereo: The stereo landmark sensor, or None without the
            estimation.
        encoders: The joint encoders.
        observer: The observer (continuous or sampled hybrid, or the
            invariant EKF), or None without the estimation.
        trajectory: The desired square.
        controller: The task-space or the joint-space controller.
        control_hold: The zero-order hold of the torque at the control
            rate, or None (continuous control, or the sampled controller,
            which holds its own torque).
        encoder_pose: The controller's pose from the encoders (``loop.
            feedback: proprioceptive``), or None (the observer's estimate,
            or the joint-space law).
        integral: The integral action's reference offset (``controller.
            integral``), or None (off, or the joint-space law).
        estimate_in_loop: Whether the controller acts on the observer's
            estimate (the task-space law on visual-inertial feedback), as
            ``build_closed_loop`` decided it from the scenario's ``loop``
            section; False: the observer, if any, runs beside the loop.
        lift_cylinder, tilt_cylinder: The hydraulic cylinders, or None with
            torque actuation.
        actuator_controller: The cylinders' force loop, or None with torque
            actuation.
        rotary_actuators: The rotary joints' first-order actuators, or None
            with torque actuation.
        effort_limit_nm: The law's torque bounds, the URDF's effort limits
            (per actuator); with hydraulic actuation the plant's own lift
            and tilt limits are lifted (docs/hydraulics.md §10).
        pressure_filter: The compensated encoder scheme's filter of the
            tilt pressures, or None (docs/arm.md §7).
        payload_weighing: The load weighed at rest and its torque
            (``loop.calibration.payload_weighed``), or None (docs/arm.md
            §6).
        torque_demand: With a weighed load, the sum of the controller's
            demand and the load's torque, what the actuation receives (its
            output is the run's torque demand); None: the controller's
            demand goes to the actuation as it is.
    """

    diagram: Diagram
    plant: MultibodyPlant
    arm: Arm
    q0: np.ndarray
    X_ST: RigidTransform
    logs: dict[str, VectorLogSink]
    visualizer: MeshcatVisualizer | None
    jib: JibCompliance | None
    scene_graph: SceneGraph | None
    friction: Friction | None
    imu: Imu | None
    stereo: StereoLandmarkSensor | None
    encoders: Encoders
    observer: (HybridObserver | SampledHybridObserver
               | InvariantEkfObserver | None)
    trajectory: SquareTrajectory
    controller: HybridTaskSpaceController | JointSpaceIkController
    control_hold: ZeroOrderHold | None
    encoder_pose: EncoderPose | CompensatedEncoderPose | None
    integral: TaskSpaceIntegral | None
    estimate_in_loop: bool
    lift_cylinder: HydraulicCylinder | None
    tilt_cylinder: HydraulicCylinder | None
    actuator_controller: ActuatorController | None
    rotary_actuators: FirstOrderLowPassFilter | None
    effort_limit_nm: np.ndarray | None = None
    pressure_filter: FirstOrderLowPassFilter | None = None
    payload_weighing: PayloadWeighing | None = None
    torque_demand: Adder | None = None

    @property
    def cylinders(self) -> tuple[HydraulicCylinder, ...]:
        """The hydraulic cylinders there are (lift, tilt; none with
        torque actuation), in ``CYLINDER_JOINTS`` order."""
        return tuple(c for c in (self.lift_cylinder, self.tilt_cylinder)
                     if c is not None)
