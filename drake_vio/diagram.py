"""The closed loop of the paper's Fig. 1, built from a scenario.

This is the only module that knows how the blocks connect, and the only
reader of the scenario's ``loop`` section (drake_vio/loop.py: which
estimator and controller, the feedback, the forms, the calibration
errors; README, "How the loop is put together")::

    plant ──poses──▶ stereo ──y_i──┐
      │   ──accels─▶ imu ──ω, a────┼─▶ observer ──X̂_WS──▶ controller ──τ──┐
      │   ──q, q̇──▶ encoders ──────────────────────q, q̇──▶     ▲          │
      │                                      trajectory ──X_d, z_d, ż_d    │
      ▲                                                                   │
      └── friction ◀── q̇          (zero-order hold at the control rate) ◀─┘

With ``loop.feedback: proprioceptive`` the controller's X̂_WS comes from
``encoder_pose`` (the encoders through the controller's model) instead of
the observer, which then runs beside the loop; with
``proprioceptive_compensated`` on a flexible hydraulic arm from
``CompensatedEncoderPose`` (the encoders and the jib's deflection from the
tilt cylinder's pressures, docs/arm.md §7).
"""

from dataclasses import replace

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    MultibodyPlant,
)
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    Demultiplexer,
    FirstOrderLowPassFilter,
    Gain,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
    RandomSource,
    ZeroOrderHold,
)

from drake_vio.actuation.config import (
    BAR,
    CYLINDER_JOINTS,
    ROTARY_JOINTS,
)
from drake_vio.actuation.cylinder import CylinderModel, HydraulicCylinder
from drake_vio.actuation.force_control import ActuatorController
from drake_vio.actuation.limits import (
    actuator_effort_limits,
    force_capacity,
    release_cylinder_joints,
)
from drake_vio.arm import (
    JOINT_NAMES,
    UnreachablePoseError,
    add_hydraulic_arm,
    add_payload,
    solve_tool_pose_ik,
)
from drake_vio.calibration import perturbed_landmarks
from drake_vio.closed_loop import ClosedLoop
from drake_vio.controller.deflection import (
    PRESSURE_FILTER_S,
    CompensatedEncoderPose,
)
from drake_vio.controller.dynamics import PinocchioModel
from drake_vio.controller.encoder_pose import EncoderPose
from drake_vio.controller.integral import TaskSpaceIntegral
from drake_vio.controller.joint_space import JointSpaceIkController
from drake_vio.controller.model import make_controller_plant
from drake_vio.controller.system import (
    HybridTaskSpaceController,
)
from drake_vio.controller.weighing import PayloadWeighing
from drake_vio.friction import Friction, FrictionParams, default_friction
from drake_vio.jib import (
    add_flexible_hydraulic_arm,
    compliance_for,
    jib_spring,
    require_resolved,
    require_small_sag,
    static_sag,
    with_flex,
)
from drake_vio.observer.ekf_system import InvariantEkfObserver
from drake_vio.observer.invariant_ekf import IDEAL_IMU_NOISE, AssumedImuNoise
from drake_vio.observer.sampled import SampledHybridObserver
from drake_vio.observer.system import HybridObserver
from drake_vio.sensors.encoders import add_encoders
from drake_vio.sensors.frame_delay import add_frame_delay
from drake_vio.sensors.imu import add_imu
from drake_vio.sensors.rendered import add_rendered_stereo_sensor
from drake_vio.sensors.stereo import add_stereo_landmark_sensor
from drake_vio.sensors.tags import register_tags
from drake_vio.trajectory import SquareTrajectory
from drake_vio.validation import scenario_errors

# Blocks of the block diagram: the names of their systems in the diagram
# and of their ``ClosedLoop`` fields ("scene_graph" only with geometry, see
# build_closed_loop).
BLOCKS = ("plant", "scene_graph", "friction", "imu", "stereo", "encoders",
          "observer", "trajectory", "controller")

# The observer's inputs, by the block they come from.
_IMU_OUTPUTS = ("gyro", "accel")
_STEREO_OUTPUTS = ("landmarks", "landmark_valid", "capture_time",
                   "landmark_covariance")


def observer_config(scenario):
    """The scenario's observer section, with the held-frame prediction off
    for a continuous camera (nothing is held, and its per-step update would
    cost for nothing)."""
    config = scenario.observer
    return replace(config, predict_held_measurements=(
        config.predict_held_measurements and scenario.stereo.rate_hz > 0))


def sampled_observer_pickup(scenario):
    """How long after each IMU sample the SampledHybridObserver ticks: one
    control period when the controller is sampled faster than the IMU
    (its ticks are step boundaries the simulator takes anyway, so the
    observer's tick adds none; docs/observer.md, "The sampled form"), else
    1 µs (the InvariantEkfObserver's pickup)."""
    imu_period = 1.0 / scenario.imu.rate_hz
    rate = scenario.controller.rate_hz
    if rate > 0 and 1.0 / rate < imu_period:
        return 1.0 / rate
    return 1e-6


def make_observer(scenario, landmarks_W, gravity):
    """The estimator of ``loop.estimator``: for hybrid and flow_only (no
    jumps) the HybridObserver, or with ``loop.observer_form: sampled`` the
    SampledHybridObserver stepping at the IMU's rate (docs/observer.md,
    "The sampled form"); for invariant_ekf the InvariantEkfObserver,
    which assumes the IMU's datasheet noise (``imu.*``; an ideal IMU's
    floor if ideal) and is a discrete filter at the IMU's rate under
    either form (``loop.observer_form`` does not change it)."""
    config = observer_config(scenario)
    frame_rate_hz = scenario.stereo.rate_hz or None
    latency = scenario.stereo.latency_s
    estimator = scenario.loop.estimator
    if estimator != "invariant_ekf":
        jumps = estimator == "hybrid"
        if scenario.loop.sampled_observer:
            return SampledHybridObserver(
                landmarks_W, gravity, config, frame_rate_hz=frame_rate_hz,
                imu_period=1.0 / scenario.imu.rate_hz,
                pickup_s=sampled_observer_pickup(scenario), jumps=jumps,
                frame_latency_s=latency)
        return HybridObserver(landmarks_W, gravity, config,
                              frame_rate_hz=frame_rate_hz, jumps=jumps,
                              frame_latency_s=latency)
    imu = scenario.imu
    densities = None if imu.ideal else {
        name: getattr(imu, source) for name, source in zip(
            IDEAL_IMU_NOISE, ("gyro_noise_density", "accel_noise_density",
                              "gyro_bias_random_walk",
                              "accel_bias_random_walk"), strict=True)}
    return InvariantEkfObserver(
        landmarks_W, gravity, config,
        imu_noise=AssumedImuNoise.assumed(config.ekf, densities),
        imu_period=None if imu.ideal else 1.0 / imu.rate_hz,
        frame_latency_s=latency)


def build_draws_from_seed(scenario):
    """Whether ``build_closed_loop`` draws from the scenario's seed: the
    landmark map the observer is given, perturbed by
    ``loop.calibration.landmark_map_error_m`` (a sweep reuses a built
    diagram across seeds only when it does not)."""
    return bool(scenario.loop.calibration.landmark_map_error_m)


def controller_config(scenario):
    """The scenario's controller section, compensating its friction model
    scaled by 1 + ``loop.calibration.model_errors.friction_error``."""
    config = scenario.controller
    scale = 1.0 + scenario.loop.calibration.model_errors.friction_error
    friction = config.friction
    return replace(config, friction=FrictionParams(
        coulomb=[scale * f for f in friction.coulomb],
        viscous=[scale * b for b in friction.viscous],
        epsilon=friction.epsilon))


def build_closed_loop(scenario, visualize=None, log=True, geometry=None,
                      estimation=True, friction=True):
    """``_build_closed_loop`` (below), with every rejected value raised as
    a ``ScenarioError`` naming its field (a square the arm cannot reach
    names the trajectory's fields)."""
    with scenario_errors():
        try:
            return _build_closed_loop(scenario, visualize, log, geometry,
                                      estimation, friction)
        except UnreachablePoseError as e:
            raise ValueError(
                f"trajectory: the arm cannot reach the square "
                f"(trajectory.center, side, plane, seconds_per_side; or "
                f"arm.initial_joint_offset_deg): {e}") from None


def _build_closed_loop(scenario, visualize, log, geometry, estimation=True,
                       friction=True):
    """Builds the closed-loop diagram of ``scenario``.

    ``visualize``: None, or ``visualize(builder, scene_graph)`` that adds a
    visualizer and returns it (the run that wants one passes it; this
    module knows nothing about drawing).

    SceneGraph (and the arm's geometry, with the landmarks' tags) is there
    to draw the arm: with ``geometry`` (default: when there is
    ``visualize``), and always for ``stereo.model: rendered``, whose
    cameras render it (docs/camera.md). Without it the
    plant has no geometry, which changes nothing along the scenarios (the
    arm touches nothing: no other body, no self-collision on the square,
    tests/test_arm.py) but saves the continuous plant's contact queries at
    every derivative evaluation and SceneGraph's state in every state copy
    (about 14 % of a run).

    ``log``: True (every log), False (none), or the names of the logs to
    keep (``logs`` below; e.g. ``("state",)``).

    ``estimation`` False leaves out the IMU, the stereo camera and the
    observer (their blocks are None): only for ``loop.controller_law:
    joint_space_ik``, whose controller reads the encoders alone, so that
    the loop left is the joint-space one a Drake user would write (the
    bench's yardstick, drake_vio/bench.py). ``friction`` False leaves out
    the plant's joint friction and the controller's compensation of it
    (``friction`` None): not a physical arm, the bench's measure of what
    the friction blocks cost.

    Returns:
        ClosedLoop (drake_vio/closed_loop.py): ``diagram``, ``plant``,
        ``arm``, the blocks (``BLOCKS``; ``scene_graph`` None without
        geometry; the hydraulic blocks None with torque actuation), ``q0``
        (the arm's start: the trajectory's first pose by inverse
        kinematics), ``X_ST`` (the tool in the IMU frame), ``logs`` (name →
        VectorLogSink), ``visualizer`` (or None), ``jib`` (or None),
        ``encoder_pose`` (proprioceptive feedback, else None) and
        ``estimate_in_loop`` (whether the controller acts on the
        observer's estimate).
    """
    scenario.validate()
    wiring = scenario.loop
    calibration = wiring.calibration
    joint_space = wiring.controller_law == "joint_space_ik"
    # The controller acts on the observer's estimate: the task-space law
    # on visual-inertial feedback (else the observer, if there is one,
    # runs beside the loop for the estimate's figures only).
    estimate_in_loop = (not joint_space
                        and wiring.feedback == "visual_inertial")
    builder = DiagramBuilder()
    rendered = estimation and scenario.stereo.model == "rendered"
    if geometry is None or rendered:  # a rendered camera sees the arm
        geometry = rendered or visualize is not None
    if geometry:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder,
                                                         time_step=0.0)
        plant.set_name("plant")
        scene_graph.set_name("scene_graph")
    elif visualize is not None:
        raise ValueError("build_closed_loop: a visualizer needs geometry")
    else:
        plant = builder.AddNamedSystem("plant", MultibodyPlant(0.0))
        scene_graph = None
    trajectory = SquareTrajectory(scenario.trajectory)
    flexibility = scenario.arm.flexibility
    jib = None
    if flexibility.enabled:
        jib = compliance_for(flexibility, trajectory.motion(0.0)[0],
                             _IK_GUESS, scenario.arm.payload)
        require_resolved(jib, scenario.simulator.max_step_size)
        arm = add_flexible_hydraulic_arm(plant, jib)
    else:
        arm = add_hydraulic_arm(plant)
    add_payload(plant, arm, scenario.arm.payload)
    # The law's torque bounds are the URDF's; with hydraulic actuation
    # the plant passes on every torque a cylinder makes (docs/hydraulics.md
    # §10).
    effort_limits = (release_cylinder_joints(plant, arm.model_instance)
                     if scenario.actuation.hydraulic else
                     actuator_effort_limits(plant, arm.model_instance))
    plant.Finalize()
    if scene_graph is not None:  # the landmarks' tags (docs/camera.md)
        register_tags(scene_graph, scenario.landmarks,
                      scenario.stereo.tag_size_m, plant.get_source_id())
    gravity = plant.gravity_field().gravity_vector()
    state = plant.get_state_output_port(arm.model_instance)
    jib_logs = {}
    if jib is not None:
        # Everything downstream reads the six actuated joints' [q; v]; the
        # compliant joint is logged on its own (docs/arm.md §5).
        state, jib_logs["jib_deflection"] = _split_state(builder, plant,
                                                         arm, state)

    if not estimation and not joint_space:
        raise ValueError("build_closed_loop: only loop.controller_law: "
                         "joint_space_ik runs without the estimation")
    friction_block = None
    if friction:
        friction_block = builder.AddNamedSystem(
            "friction", Friction(plant, arm.model_instance,
                                 joint_friction(scenario.actuation),
                                 joints=None if jib is None else arm.joints))
        builder.Connect(state, friction_block.GetInputPort("state"))
        builder.Connect(friction_block.GetOutputPort("generalized_force"),
                        plant.get_applied_generalized_force_input_port())
    X_err = calibration.extrinsic_error.transform()
    observer = imu = stereo = None
    if estimation:
        imu = add_imu(builder, plant, arm.imu_frame, scenario.imu)
        X_SC = arm.pose_in_gripper(plant, arm.imu_frame).InvertAndCompose(
            arm.pose_in_gripper(plant, arm.camera_frame))
        miscalibration = (
            None if calibration.extrinsic_error.is_zero()
            else X_SC.multiply(X_err).multiply(X_SC.inverse()))
        if rendered:
            stereo = add_rendered_stereo_sensor(
                builder, plant, scene_graph, arm.camera_frame,
                arm.imu_frame, scenario.landmarks, scenario.stereo,
                miscalibration=miscalibration)
        else:
            stereo = add_stereo_landmark_sensor(
                builder, plant, arm.camera_frame, arm.imu_frame,
                scenario.landmarks, scenario.stereo,
                miscalibration=miscalibration)
    encoders = add_encoders(builder, plant, arm.model_instance,
                            scenario.encoders,
                            state=None if jib is None else state)
    if estimation:
        observer = builder.AddNamedSystem("observer", make_observer(
            scenario, perturbed_landmarks(
                scenario.landmarks, calibration.landmark_map_error_m,
                scenario.seed), gravity))
        frames = add_frame_delay(builder, stereo, len(scenario.landmarks),
                                 scenario.stereo)
        for source, ports in ((imu, _IMU_OUTPUTS),
                              (frames, _STEREO_OUTPUTS)):
            for port in ports:
                builder.Connect(source.GetOutputPort(port),
                                observer.GetInputPort(port))

    builder.AddNamedSystem("trajectory", trajectory)

    errors = calibration.model_errors
    known_payload = (scenario.arm.payload if calibration.payload_known
                     else None)
    controller_plant, controller_arm = make_controller_plant(
        mass_scale=1.0 + errors.mass_error,
        link_scales=errors.link_scales(), payload=known_payload)
    joint_offsets = np.radians(errors.joint_offset_deg)
    X_ST = arm.pose_in_gripper(plant, arm.imu_frame).InvertAndCompose(
        arm.pose_in_gripper(plant, arm.tool_frame))
    # The task-space law's sampled form holds its own torque between
    # samples (the joint-space baseline has no sampled form).
    sampled = wiring.sampled_controller and not joint_space
    encoder_pose = integral = None
    if joint_space:
        config = controller_config(scenario)
        if not friction:
            config = replace(config, compensate_friction=False)
        controller = builder.AddNamedSystem(
            "controller", JointSpaceIkController(
                controller_plant, controller_arm, scenario.trajectory,
                config, _IK_GUESS, joint_offsets=joint_offsets))
        builder.Connect(encoders.GetOutputPort("joint_state"),
                        controller.GetInputPort("joint_state"))
    else:
        X_ST_model = X_ST.multiply(X_err)
        controller = builder.AddNamedSystem(
            "controller", HybridTaskSpaceController(
                controller_plant, controller_arm, X_ST_model,
                controller_config(scenario), sampled_period=(
                    1.0 / scenario.controller.rate_hz if sampled
                    else None), joint_offsets=joint_offsets,
                estimate_in_loop=estimate_in_loop,
                model=PinocchioModel.with_errors(
                    mass_scale=1.0 + errors.mass_error,
                    link_scales=errors.link_scales(),
                    joint_offsets=joint_offsets, payload=known_payload)))
        if estimate_in_loop:
            pose = observer.GetOutputPort("pose")
            builder.Connect(pose, controller.GetInputPort("estimated_pose"))
            builder.Connect(observer.GetOutputPort("residual"),
                            controller.GetInputPort("observer_residual"))
            builder.Connect(
                observer.GetOutputPort("landmark_count"),
                controller.GetInputPort("observer_landmark_count"))
            builder.Connect(
                observer.GetOutputPort("normalized_residual"),
                controller.GetInputPort("observer_normalized_residual"))
            if (scenario.loop.estimator != "invariant_ekf"
                    and scenario.observer.schedule.k_R is not None):
                # Engage on the settled estimate: the third entry of the
                # hybrid observer's mode, [jumps, last q, settled].
                settled = builder.AddNamedSystem(
                    "observer_settled", MatrixGain(np.array([[0., 0., 1.]])))
                builder.Connect(observer.GetOutputPort("mode"),
                                settled.get_input_port())
                builder.Connect(settled.get_output_port(),
                                controller.GetInputPort("observer_settled"))
        else:
            # Proprioceptive: the pose is the controller's model's forward
            # kinematics of the encoders; the controller engages at their
            # first sample, and the observer runs beside the loop.
            compensated = (wiring.feedback == "proprioceptive_compensated"
                           and jib is not None)
            encoder_pose = builder.AddNamedSystem(
                "encoder_pose", _compensated_encoder_pose(
                    scenario, jib, X_ST_model, joint_offsets, known_payload)
                if compensated else EncoderPose(
                    controller_plant, controller_arm, X_ST_model,
                    joint_offsets=joint_offsets))
            builder.Connect(encoders.GetOutputPort("joint_state"),
                            encoder_pose.GetInputPort("joint_state"))
            pose = encoder_pose.GetOutputPort("pose")
            builder.Connect(pose, controller.GetInputPort("estimated_pose"))
        builder.Connect(encoders.GetOutputPort("joint_state"),
                        controller.GetInputPort("joint_state"))
        reference = trajectory
        if scenario.controller.integral.enabled:
            reference = integral = _add_integral(
                builder, scenario, trajectory, controller, pose, X_ST_model)
        for port in ("desired_pose", "desired_twist", "desired_twist_rate"):
            builder.Connect(reference.GetOutputPort(port),
                            controller.GetInputPort(port))
        if reference is trajectory:
            # The path's pose as a vector too, from Drake's blocks: the
            # controller reads it instead (no Python crossing).
            builder.Connect(trajectory.GetOutputPort("desired_pose_vector"),
                            controller.GetInputPort("desired_pose_vector"))
    torque = controller.GetOutputPort("torque")
    hold = None
    demand = torque
    if scenario.controller.rate_hz > 0 and not sampled:
        hold = builder.AddNamedSystem("control_hold", ZeroOrderHold(
            1.0 / scenario.controller.rate_hz, plant.num_actuators()))
        builder.Connect(torque, hold.get_input_port())
        demand = hold.get_output_port()
    hydraulic_logs = {}
    lift_cylinder = tilt_cylinder = actuator_controller = None
    rotary_actuators = pressure_filter = weighing = demand_sum = None
    if calibration.payload_weighed:
        # The load weighed at rest, its gravity added to the demand
        # (docs/arm.md §6).
        weighing = builder.AddNamedSystem("payload_weighing", PayloadWeighing(
            controller_plant, controller_arm,
            [(name, CylinderModel(scenario.actuation, name))
             for name in CYLINDER_JOINTS], 1.0 / scenario.controller.rate_hz,
            joint_offsets=joint_offsets))
        demand_sum = builder.AddNamedSystem("torque_demand", Adder(
            2, plant.num_actuators()))
        builder.Connect(demand, demand_sum.get_input_port(0))
        builder.Connect(weighing.GetOutputPort("torque"),
                        demand_sum.get_input_port(1))
        builder.Connect(encoders.GetOutputPort("joint_state"),
                        weighing.GetInputPort("joint_state"))
        demand = demand_sum.get_output_port()
    if scenario.actuation.hydraulic:
        (hydraulic_logs, (lift_cylinder, tilt_cylinder), actuator_controller,
         rotary_actuators, measured) = _add_hydraulic_actuation(
            builder, scenario, plant, state, demand, encoders)
        if weighing is not None:
            builder.Connect(measured, weighing.GetInputPort("pressures"))
            hydraulic_logs["payload_weighed_kg"] = weighing.GetOutputPort(
                "payload_kg")
        if isinstance(encoder_pose, CompensatedEncoderPose):
            pressure_filter = _filtered_tilt_pressures(builder, measured)
            builder.Connect(pressure_filter.get_output_port(),
                            encoder_pose.GetInputPort("pressures"))
    else:
        builder.Connect(demand, plant.get_actuation_input_port())

    logs = {}
    if log:
        ports = {"state": state}
        if observer is not None:
            ports.update({
                "estimate": observer.GetOutputPort("estimate"),
                "observer_mode": observer.GetOutputPort("mode"),
                "landmark_count": observer.GetOutputPort("landmark_count"),
                "normalized_residual":
                    observer.GetOutputPort("normalized_residual")})
        if rendered:
            ports["stereo_stats"] = stereo.GetOutputPort("frame_stats")
        ports.update({"torque": torque if demand_sum is None else demand,
                      "controller_mode": controller.GetOutputPort("mode"),
                      "sigma_min": controller.GetOutputPort("sigma_min"),
                      **hydraulic_logs, **jib_logs})
        for name in ports if log is True else log:
            logs[name] = LogVectorOutput(ports[name], builder,
                                         scenario.log_period_s)
        if stereo is not None and (log is True or "landmarks_seen" in log):
            # The ids each frame saw, once per frame (at its capture).
            rate = scenario.stereo.rate_hz
            logs["landmarks_seen"] = LogVectorOutput(
                stereo.GetOutputPort("landmark_valid"), builder,
                1.0 / rate if rate > 0 else scenario.log_period_s)
    visualizer = (visualize(builder, scene_graph)
                  if visualize is not None else None)
    diagram = builder.Build()
    diagram.set_name("drake_vio_closed_loop")
    q0 = start_configuration(scenario, plant, arm, trajectory)
    check_payload(scenario, plant, arm, q0, effort_limits)
    return ClosedLoop(
        diagram=diagram, plant=plant, arm=arm, q0=q0, X_ST=X_ST, logs=logs,
        visualizer=visualizer, jib=jib, scene_graph=scene_graph,
        friction=friction_block, imu=imu, stereo=stereo, encoders=encoders,
        observer=observer, trajectory=trajectory, controller=controller,
        control_hold=hold, encoder_pose=encoder_pose, integral=integral,
        estimate_in_loop=estimate_in_loop, lift_cylinder=lift_cylinder,
        tilt_cylinder=tilt_cylinder, actuator_controller=actuator_controller,
        rotary_actuators=rotary_actuators, effort_limit_nm=effort_limits,
        pressure_filter=pressure_filter, payload_weighing=weighing,
        torque_demand=demand_sum)


def _split_state(builder, plant, arm, state):
    """(the six actuated joints' [q; v], the compliant joint's [θ; θ̇]) of
    the arm's state port ``state``, by Drake's state selector matrices."""
    ports = []
    for name, joints in (("actuated_state", arm.joints),
                         ("jib_state", [arm.flex_joint])):
        select = builder.AddNamedSystem(name, MatrixGain(
            plant.MakeStateSelectorMatrix([j.index() for j in joints])))
        builder.Connect(state, select.get_input_port())
        ports.append(select.get_output_port())
    return tuple(ports)


def plant_states(loop: ClosedLoop, data):
    """The plant's [q; v] at each logged sample: ``state`` (the actuated
    joints) with, on a flexible arm, ``jib_deflection`` put back."""
    states = data["state"][1]
    arm = loop.arm
    if arm.flex_joint is None:
        return states
    plant = loop.plant
    flex = data["jib_deflection"][1]
    n = min(len(states), len(flex))
    nq = plant.num_positions()
    out = np.zeros((n, nq + plant.num_velocities()))
    for k, joint in enumerate(arm.joints):
        out[:, joint.position_start()] = states[:n, k]
        out[:, nq + joint.velocity_start()] = states[:n, len(arm.joints) + k]
    out[:, arm.flex_joint.position_start()] = flex[:n, 0]
    out[:, nq + arm.flex_joint.velocity_start()] = flex[:n, 1]
    return out


def joint_friction(actuation):
    """The plant's joint friction: docs/arm.md §2's, except that with
    hydraulic actuation lift and tilt have none of their own (their
    friction is the cylinders', in ``HydraulicCylinder``)."""
    friction = default_friction()
    if actuation.hydraulic:
        for joint in CYLINDER_JOINTS:
            i = JOINT_NAMES.index(joint)
            friction.coulomb[i] = friction.viscous[i] = 0.0
    return friction


def _add_hydraulic_actuation(builder, scenario, plant, state, demand,
                             encoders):
    """Puts the valves, cylinders, rotary actuators and the force loop
    between the held torque ``demand`` and the plant (docs/hydraulics.md
    §6)::

        demand ─▶ actuator_controller ─u─▶ lift_cylinder, tilt_cylinder ─τ─┐
          │            ▲ pressures (+ noise), encoders                     │
          └─▶ rotary_actuators (first-order lag) ─τ──────────▶ actuation_mux
                                                                   │
                                                      plant actuation ◀┘

    Returns (the ports to log by log name, the cylinders in
    ``CYLINDER_JOINTS`` order, the actuator controller, the rotary
    actuators, the measured chamber pressures' port)."""
    actuation = scenario.actuation
    # ``state`` holds the six actuated joints' [q; v] (in JOINT_NAMES order,
    # also on a flexible arm).
    nq = len(JOINT_NAMES)
    indices = [JOINT_NAMES.index(j) for j in CYLINDER_JOINTS]
    cylinders = []
    for joint_name, index in zip(CYLINDER_JOINTS, indices, strict=True):
        cylinder = builder.AddNamedSystem(
            f"{joint_name}_cylinder", HydraulicCylinder(
                actuation, joint_name, index, nq))
        builder.Connect(state, cylinder.GetInputPort("state"))
        cylinders.append(cylinder)
    pressures = builder.AddNamedSystem("chamber_pressures",
                                       Multiplexer([2, 2]))
    for i, cylinder in enumerate(cylinders):
        builder.Connect(cylinder.GetOutputPort("pressures"),
                        pressures.get_input_port(i))
    measured = pressures.get_output_port()
    sigma = actuation.force_loop.pressure_noise_bar * BAR
    period = 1.0 / scenario.controller.rate_hz
    if sigma > 0:
        noise = builder.AddNamedSystem("pressure_noise", RandomSource(
            RandomDistribution.kGaussian, 4, period))
        scale = builder.AddNamedSystem("pressure_noise_sigma",
                                       Gain(sigma, 4))
        sensors = builder.AddNamedSystem("pressure_sensors", Adder(2, 4))
        builder.Connect(noise.get_output_port(), scale.get_input_port())
        builder.Connect(measured, sensors.get_input_port(0))
        builder.Connect(scale.get_output_port(), sensors.get_input_port(1))
        measured = sensors.get_output_port()
    control = builder.AddNamedSystem("actuator_controller",
                                     ActuatorController(
                                         actuation, indices, nq, period))
    builder.Connect(demand, control.GetInputPort("torque_demand"))
    builder.Connect(encoders.GetOutputPort("joint_state"),
                    control.GetInputPort("joint_state"))
    builder.Connect(measured, control.GetInputPort("pressures"))
    spools = builder.AddNamedSystem("spool_commands", Demultiplexer(2, 1))
    builder.Connect(control.GetOutputPort("spool_command"),
                    spools.get_input_port())
    for i, cylinder in enumerate(cylinders):
        builder.Connect(spools.get_output_port(i),
                        cylinder.GetInputPort("spool_command"))

    rotary_index = [JOINT_NAMES.index(j) for j in ROTARY_JOINTS]
    select = np.zeros((len(ROTARY_JOINTS), plant.num_actuators()))
    select[range(len(ROTARY_JOINTS)), rotary_index] = 1.0
    rotary_demand = builder.AddNamedSystem("rotary_demand",
                                           MatrixGain(select))
    rotary = builder.AddNamedSystem(
        "rotary_actuators", FirstOrderLowPassFilter(
            1.0 / (2.0 * np.pi * np.asarray(actuation.rotary_bandwidth_hz))))
    builder.Connect(demand, rotary_demand.get_input_port())
    builder.Connect(rotary_demand.get_output_port(), rotary.get_input_port())
    rotary_out = builder.AddNamedSystem(
        "rotary_torques", Demultiplexer(len(ROTARY_JOINTS), 1))
    builder.Connect(rotary.get_output_port(), rotary_out.get_input_port())
    mux = builder.AddNamedSystem("actuation_mux",
                                 Multiplexer(plant.num_actuators()))
    for k, i in enumerate(rotary_index):
        builder.Connect(rotary_out.get_output_port(k), mux.get_input_port(i))
    for joint_name, cylinder in zip(CYLINDER_JOINTS, cylinders, strict=True):
        builder.Connect(cylinder.GetOutputPort("joint_torque"),
                        mux.get_input_port(JOINT_NAMES.index(joint_name)))
    builder.Connect(mux.get_output_port(), plant.get_actuation_input_port())

    logs = {}
    for name, port, size in (("cylinder_stroke_m", "stroke", 1),
                             ("cylinder_force_n", "force", 1),
                             ("spool_position", "spool", 1)):
        both = builder.AddNamedSystem(f"{name}_mux", Multiplexer(
            [size] * len(cylinders)))
        for i, cylinder in enumerate(cylinders):
            builder.Connect(cylinder.GetOutputPort(port),
                            both.get_input_port(i))
        logs[name] = both.get_output_port()
    logs["chamber_pressure_pa"] = pressures.get_output_port()
    logs["force_demand_n"] = control.GetOutputPort("force_demand")
    return logs, tuple(cylinders), control, rotary, measured


def set_actuation_state(scenario, loop: ClosedLoop, root_context, q0):
    """Starts the actuators holding the arm still at ``q0``: the rotary
    actuators' torque and each cylinder's pressures (``hold_pressures``)
    give the gravity torque there, with the spools closed."""
    if not scenario.actuation.hydraulic:
        return
    plant, arm = loop.plant, loop.arm
    plant_context = plant.GetMyMutableContextFromRoot(root_context)
    plant.SetPositions(plant_context, q0)
    gravity = -plant.CalcGravityGeneralizedForces(plant_context)
    hold = gravity[[j.velocity_start() for j in arm.joints]]
    q0 = np.asarray(q0)[[j.position_start() for j in arm.joints]]
    rotary = loop.rotary_actuators
    rotary.set_initial_output_value(
        rotary.GetMyMutableContextFromRoot(root_context),
        hold[[JOINT_NAMES.index(j) for j in ROTARY_JOINTS]])
    forces = []
    for joint_name, cylinder in zip(CYLINDER_JOINTS, loop.cylinders,
                                    strict=True):
        i = JOINT_NAMES.index(joint_name)
        force = hold[i] / cylinder.model.lever(q0[i])
        cylinder.set_state(cylinder.GetMyMutableContextFromRoot(root_context),
                           0.0, cylinder.model.hold_pressures(force))
        forces.append(force)
    control = loop.actuator_controller
    control.set_state(control.GetMyMutableContextFromRoot(root_context),
                      forces)
    if loop.pressure_filter is not None:
        tilt = loop.cylinders[CYLINDER_JOINTS.index("tilt")]
        loop.pressure_filter.set_initial_output_value(
            loop.pressure_filter.GetMyMutableContextFromRoot(root_context),
            tilt.model.hold_pressures(forces[CYLINDER_JOINTS.index(
                "tilt")]))


def _compensated_encoder_pose(scenario, jib, X_ST_model, joint_offsets,
                              known_payload):
    """The CompensatedEncoderPose of ``loop.feedback:
    proprioceptive_compensated`` on the flexible arm (docs/arm.md §7): the
    controller's model split at the jib's hinge, the compliance of the
    one-time calibration (the jib's, × (1 + ``loop.calibration.
    jib_compliance_error``))."""
    if not scenario.actuation.hydraulic:
        raise ValueError(
            "loop.feedback: proprioceptive_compensated on a flexible jib "
            "reads the tilt cylinder's pressures: set actuation.kind: "
            "hydraulic (or use proprioceptive)")
    calibration = scenario.loop.calibration
    errors = calibration.model_errors
    model, model_arm = make_controller_plant(
        mass_scale=1.0 + errors.mass_error,
        link_scales=errors.link_scales(), payload=known_payload,
        flex_at=jib.position_m)
    compliance = ((1.0 + calibration.jib_compliance_error)
                  / jib.stiffness_nm_per_rad)
    return CompensatedEncoderPose(
        model, model_arm, X_ST_model,
        CylinderModel(scenario.actuation, "tilt"), compliance,
        joint_offsets=joint_offsets)


def _filtered_tilt_pressures(builder, measured):
    """The tilt cylinder's two measured pressures through the compensated
    scheme's low-pass filter (``deflection.PRESSURE_FILTER_S``)."""
    k = 2 * CYLINDER_JOINTS.index("tilt")
    select = np.zeros((2, 4))
    select[[0, 1], [k, k + 1]] = 1.0
    tilt = builder.AddNamedSystem("tilt_pressures", MatrixGain(select))
    builder.Connect(measured, tilt.get_input_port())
    filtered = builder.AddNamedSystem(
        "deflection_pressure_filter",
        FirstOrderLowPassFilter(PRESSURE_FILTER_S, 2))
    builder.Connect(tilt.get_output_port(), filtered.get_input_port())
    return filtered


def hold_torques(plant, arm, q):
    """(the torques that hold the arm still at the plant positions ``q``,
    the same per kilogram at the tool) in ``arm.joints`` order [N·m,
    N·m/kg]: −τ_g(q) from Drake's plant, and −J_Tᵀ·g of the tool point."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    v = [j.velocity_start() for j in arm.joints]
    hold = -plant.CalcGravityGeneralizedForces(context)[v]
    J = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, arm.tool_frame, np.zeros(3),
        plant.world_frame(), plant.world_frame())
    per_kg = -(plant.gravity_field().gravity_vector() @ J)[v]
    return hold, per_kg


def payload_hold_limit(scenario, plant, arm, q, effort_limits):
    """The heaviest load at the tool that the actuators can hold still at
    ``q`` beside the plant's own (its payload included) [kg]: lift and
    tilt (hydraulic) at their cylinders' force capacity at supply pressure
    (``limits.force_capacity``), the other joints (all, with torque
    actuation) at their effort limits (docs/arm.md §6)."""
    hold, per_kg = hold_torques(plant, arm, q)
    highs = np.array(effort_limits, dtype=float)  # a copy: set below
    lows = -highs
    if scenario.actuation.hydraulic:
        for joint in CYLINDER_JOINTS:
            i = JOINT_NAMES.index(joint)
            model = CylinderModel(scenario.actuation, joint)
            lever = model.lever(q[arm.joints[i].position_start()])
            extend, retract = force_capacity(model)
            lows[i], highs[i] = -retract * lever, extend * lever
    limit = np.inf
    for a, b, low, high in zip(hold, per_kg, lows, highs, strict=True):
        if b > 0.0:
            limit = min(limit, (high - a) / b)
        elif b < 0.0:
            limit = min(limit, (a - low) / -b)
    return float(limit), hold, lows, highs


def check_payload(scenario, plant, arm, q0, effort_limits):
    """Raises ValueError naming ``arm.payload.mass_kg`` when the actuators
    cannot hold the arm and its payload still at the start pose."""
    payload = scenario.arm.payload
    if not payload.enabled:
        return
    spare, hold, lows, highs = payload_hold_limit(scenario, plant, arm, q0,
                                                  effort_limits)
    if spare >= 0.0 and np.all((lows <= hold) & (hold <= highs)):
        return
    most = float(payload.mass_kg) + spare
    raise ValueError(
        f"arm.payload.mass_kg: the actuators cannot hold "
        f"{float(payload.mass_kg):g} kg at the tool at the start pose (the "
        f"cylinders at supply pressure, the other joints at their effort "
        f"limits); at most {max(most, 0.0):.0f} kg there")


def _add_integral(builder, scenario, trajectory, controller, pose, X_ST):
    """The integral action's reference offset (``controller.integral``,
    docs/controller.md "Integral action") between the path and the law,
    fed with ``pose``, the pose the law acts on (the estimate, or the
    encoders' forward kinematics)."""
    integral = builder.AddNamedSystem("integral", TaskSpaceIntegral(
        X_ST, scenario.controller.integral,
        1.0 / scenario.controller.rate_hz))
    for port in ("desired_pose", "desired_twist", "desired_twist_rate"):
        builder.Connect(trajectory.GetOutputPort(port),
                        integral.GetInputPort(port))
    builder.Connect(pose, integral.GetInputPort("pose"))
    builder.Connect(controller.GetOutputPort("mode"),
                    integral.GetInputPort("controller_mode"))
    return integral


def start_configuration(scenario, plant, arm, trajectory):
    """q(0): the IK solution of the path's first pose plus
    ``arm.initial_joint_offset_deg``; raises ValueError naming the field
    when that leaves a joint's range."""
    if arm.flex_joint is not None:
        return _flexible_start(scenario, plant, arm, trajectory)
    q0 = solve_tool_pose_ik(plant, arm, trajectory.motion(0.0)[0],
                            _IK_GUESS)
    q0 = q0 + np.radians(scenario.arm.initial_joint_offset_deg)
    _check_start(arm, q0)
    return q0


def _check_start(arm, q0):
    for i, joint in enumerate(arm.joints):
        low, high = (joint.position_lower_limits()[0],
                     joint.position_upper_limits()[0])
        value = q0[joint.position_start()]
        if not low <= value <= high:
            raise ValueError(
                f"arm.initial_joint_offset_deg[{i}] puts joint "
                f"{joint.name()} at {np.degrees(value):.1f}°, outside its "
                f"range [{np.degrees(low):.1f}°, {np.degrees(high):.1f}°]")


def _flexible_start(scenario, plant, arm, trajectory):
    """q(0) on a flexible arm: the jib at its static sag (``static_sag``)
    and the six joints by IK such that the true, bent tool is at the
    path's first pose (then offset by ``arm.initial_joint_offset_deg``):
    a fixed point of the two, which the sag's smallness makes converge in
    a few rounds (docs/arm.md §5)."""
    stiffness = jib_spring(plant, arm).default_stiffness()
    index = arm.flex_joint.position_start()
    offsets = np.radians(scenario.arm.initial_joint_offset_deg)
    act = [j.position_start() for j in arm.joints]
    theta = 0.0
    q_guess = with_flex(plant, arm, _IK_GUESS, 0.0)
    for _ in range(20):
        q0 = solve_tool_pose_ik(plant, arm, trajectory.motion(0.0)[0],
                                q_guess, fixed={index: theta})
        q_guess = q0.copy()
        q0[act] += offsets
        new = static_sag(plant, arm, q0, stiffness)
        require_small_sag(new)
        done = abs(new - theta) < 1e-13
        theta = new
        if done:
            break
    q0[index] = theta
    _check_start(arm, q0)
    return q0


# Elbow-up guess for the IK of the start pose (lift up, tilt down, wrist
# pitched down), found for the paper's square.
_IK_GUESS = np.array([0.0, 0.95, -1.35, 0.0, 1.18, 0.0])
