"""The HybridTaskSpaceController LeafSystem and the controller's model
(docs/math.md §3, §4).

References are independent of the code under test: the plant's own forward
dynamics (EvalTimeDerivatives), finite differences of the tool's body
twist, the numpy law functions and ``simulate_rigid_body`` (the
closed loop ż = ż_cmd of docs/math.md §6.2, integrated separately), an SVD
written here, and Drake's context-parameter API for the model errors.
"""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    DiagramBuilder,
    EventStatus,
    LeafSystem,
)
from pydrake.systems.primitives import ConstantVectorSource
from rigid_body_closed_loop import simulate_rigid_body

from drake_vio.arm import add_hydraulic_arm
from drake_vio.controller import reference
from drake_vio.controller.encoder_pose import EncoderPose
from drake_vio.controller.gains import ControllerGains
from drake_vio.controller.model import (
    LINK_OFFSET_JOINTS,
    ModelErrors,
    make_controller_plant,
)
from drake_vio.controller.paper_literal import (
    paper_literal_twist_rate,
)
from drake_vio.controller.system import (
    ControllerConfig,
    HybridTaskSpaceController,
)
from drake_vio.friction import Friction, FrictionParams, default_friction
from drake_vio.lie import psi, rodrigues, rotation_angle, se3_exp

# A configuration near the paper's square (tool roughly pointing down),
# well inside the joint limits and away from singularities (σ_min ≈ 0.54).
Q0 = np.array([0.1, 0.8, -1.0, 0.2, 1.2, 0.3])
EFFORT = np.array([1e4, 3e4, 2e4, 3e3, 3e3, 1.5e3])  # URDF effort limits
AXIS_111 = np.ones(3) / math.sqrt(3.0)
AXIS_RANDOM = np.array([0.2, -0.5, 0.84])  # docs/math.md §6.2's "random" axis
# Gains for this 1.2 t crane: the paper's k_c = 300 saturates the
# actuators for errors beyond a few degrees (the plant clamps actuation at
# the effort limits). ζ ≈ 0.99 (position) / 0.7 (attitude); δ = gap*/2.
GAINS = ControllerGains(k_c=[50.0] * 4, k_d=14.0, gamma=20.0,
                            k_theta=2.0)


def _arm_plant():
    plant = MultibodyPlant(time_step=0.0)
    arm = add_hydraulic_arm(plant)
    plant.Finalize()
    return plant, arm


def _X_ST(plant, arm):
    context = plant.CreateDefaultContext()
    return plant.CalcRelativeTransform(context, arm.imu_frame,
                                       arm.tool_frame)


def _controller(sampled_period=None, **config):
    plant, arm = make_controller_plant()
    config = {**vars(GAINS), "startup": "none", **config}
    controller = HybridTaskSpaceController(
        plant, arm, _X_ST(plant, arm), ControllerConfig(**config),
        sampled_period=sampled_period)
    return controller, plant, arm


def _pose_error(R, p):
    return RigidTransform(RotationMatrix(R), p)


def _body_twist_jacobian(plant, context, frame):
    return plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kV, frame, np.zeros(3),
        plant.world_frame(), frame)


def _X_e_matrix(X_WTd, X_WT):
    return X_WTd.InvertAndCompose(X_WT).GetAsMatrix4()


# --------------------------------------------------------------------------
# the controller's model


def test_mass_scale_scales_the_mass_matrix_and_gravity():
    nominal, _ = make_controller_plant()
    scaled, _ = make_controller_plant(mass_scale=1.05)
    assert scaled.time_step() == 0.0 and scaled.is_finalized()
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = Q0 + rng.uniform(-0.3, 0.3, 6)
        v = rng.uniform(-0.5, 0.5, 6)
        values = []
        for plant in (nominal, scaled):
            context = plant.CreateDefaultContext()
            plant.SetPositionsAndVelocities(context, np.r_[q, v])
            values.append((plant.CalcMassMatrix(context),
                           plant.CalcBiasTerm(context),
                           plant.CalcGravityGeneralizedForces(context)))
        for a, b in zip(values[0], values[1], strict=True):
            np.testing.assert_allclose(b, 1.05 * a, rtol=1e-12,
                                       atol=1e-12 * np.abs(a).max())


def test_inertia_scale_matches_drakes_parameter_api():
    """make_controller_plant(m, i) equals the nominal plant with every
    body's spatial inertia replaced on a context (SetSpatialInertiaIn
    BodyFrame): mass × m, centre of mass kept, central inertia × i."""
    nominal, arm = make_controller_plant()
    scaled, scaled_arm = make_controller_plant(mass_scale=0.9,
                                               inertia_scale=1.2)
    reference = nominal.CreateDefaultContext()
    for index in nominal.GetBodyIndices(arm.model_instance):
        body = nominal.get_body(index)
        mass = body.default_mass()
        if not mass > 0.0:
            continue
        com = body.default_com()
        central = body.default_spatial_inertia().Shift(com) \
            .CalcRotationalInertia()
        body.SetSpatialInertiaInBodyFrame(
            reference, SpatialInertia.MakeFromCentralInertia(
                0.9 * mass, com, central * 1.2))
    context = scaled.CreateDefaultContext()
    q = Q0 + 0.1
    nominal.SetPositions(reference, q)
    scaled.SetPositions(context, q)
    M_reference = nominal.CalcMassMatrix(reference)
    np.testing.assert_allclose(scaled.CalcMassMatrix(context), M_reference,
                               rtol=1e-12, atol=1e-12)
    default = nominal.CreateDefaultContext()
    nominal.SetPositions(default, q)
    assert np.abs(nominal.CalcMassMatrix(default) - M_reference).max() > 1.0
    # the frames are untouched
    np.testing.assert_allclose(
        _X_ST(scaled, scaled_arm).GetAsMatrix4(),
        _X_ST(nominal, arm).GetAsMatrix4(), atol=1e-15)


def test_link_scales_lengthen_each_joint_to_joint_offset():
    """Each origin of LINK_OFFSET_JOINTS, read from Drake's plant, is the
    nominal one times its factor; the other joints and the masses are
    unchanged."""
    factors = [1.01, 0.98, 1.02, 1.0, 0.99, 1.05]
    nominal, _ = make_controller_plant()
    scaled, _ = make_controller_plant(link_scales=factors)

    def offset(plant, name):
        return plant.GetJointByName(name).frame_on_parent() \
            .GetFixedPoseInBodyFrame().translation()

    for name, factor in zip(LINK_OFFSET_JOINTS, factors, strict=True):
        np.testing.assert_allclose(offset(scaled, name),
                                   factor * offset(nominal, name),
                                   rtol=1e-15)
        assert np.linalg.norm(offset(nominal, name)) > 0.1
    for name in ("slew", "imu_weld", "camera_weld"):
        np.testing.assert_array_equal(offset(scaled, name),
                                      offset(nominal, name))
    context_n, context_s = (p.CreateDefaultContext()
                            for p in (nominal, scaled))
    assert scaled.CalcTotalMass(context_s) == nominal.CalcTotalMass(
        context_n)
    assert ModelErrors(link_length_fraction=[0.01]).link_scales() == \
        [1.01] * 6


def _proprioceptive_loop(offsets, startup="hold_until_observer_converged"):
    """The controller on proprioceptive feedback as diagram.py wires it:
    its ``estimated_pose`` from an EncoderPose on the same model and
    offsets, no observer (``estimate_in_loop`` False). Returns (diagram,
    controller, plant, arm)."""
    plant, arm = make_controller_plant()
    X_ST = _X_ST(plant, arm)
    offsets = np.radians(offsets)
    builder = DiagramBuilder()
    controller = builder.AddSystem(HybridTaskSpaceController(
        plant, arm, X_ST, ControllerConfig(
            **vars(GAINS), startup=startup, engage_blend=False),
        joint_offsets=offsets, estimate_in_loop=False))
    pose = builder.AddSystem(EncoderPose(plant, arm, X_ST,
                                         joint_offsets=offsets))
    builder.Connect(pose.GetOutputPort("pose"),
                    controller.GetInputPort("estimated_pose"))
    builder.ExportInput(controller.GetInputPort("joint_state"),
                        "joint_state")
    builder.ConnectInput("joint_state", pose.GetInputPort("joint_state"))
    for port in ("desired_pose", "desired_twist", "desired_twist_rate"):
        builder.ExportInput(controller.GetInputPort(port), port)
    builder.ExportOutput(controller.GetOutputPort("tracking_error"),
                         "tracking_error")
    return builder.Build(), controller, plant, arm


@pytest.mark.parametrize("startup", ["hold_until_observer_converged",
                                     "none"])
def test_joint_offsets_and_proprioceptive_feedback_read_the_model(startup):
    """With proprioceptive feedback the controller's pose is its model's
    forward kinematics at q + joint_offset_deg: the tracking error output
    equals X_WTd⁻¹ X_WT(model, q + offset) computed here with Drake. With
    no estimate to wait for it engages at the encoders' first sample,
    whatever ``startup`` says."""
    offsets = [0.5, -0.3, 0.2, 0.0, 0.4, -0.1]
    diagram, controller, plant, arm = _proprioceptive_loop(offsets, startup)
    root = diagram.CreateDefaultContext()
    context = controller.GetMyMutableContextFromRoot(root)
    assert not controller.get_mode(context).engaged
    x = np.r_[Q0, [0.0] * 6]
    diagram.GetInputPort("joint_state").FixValue(root, x)
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, Q0)
    X_WTd = plant.CalcRelativeTransform(
        plant_context, plant.world_frame(), arm.tool_frame)
    diagram.GetInputPort("desired_pose").FixValue(root, X_WTd)
    for port in ("desired_twist", "desired_twist_rate"):
        diagram.GetInputPort(port).FixValue(root, np.zeros(6))
    diagram.ExecuteInitializationEvents(root)  # engages at once
    assert controller.get_mode(context).engaged
    plant.SetPositions(plant_context, Q0 + np.radians(offsets))
    X_e = X_WTd.InvertAndCompose(plant.CalcRelativeTransform(
        plant_context, plant.world_frame(), arm.tool_frame))
    attitude, position = diagram.GetOutputPort("tracking_error").Eval(root)
    assert position == pytest.approx(np.linalg.norm(X_e.translation()),
                                     rel=1e-9)
    assert attitude == pytest.approx(
        rotation_angle(X_e.rotation().matrix()), rel=1e-9)
    assert position > 1e-3  # the offsets move the tool by millimetres


@pytest.mark.parametrize("kwargs, field", [
    (dict(link_scales=[1.0] * 5), "link_scales"),
    (dict(link_scales=[1.0] * 5 + [0.0]), "link_scales"),
    (dict(mass_scale=0.0), "mass_scale"),
    (dict(mass_scale=float("nan")), "mass_scale"),
    (dict(inertia_scale=-1.0), "inertia_scale"),
])
def test_bad_model_scale_raises(kwargs, field):
    with pytest.raises(ValueError, match=field):
        make_controller_plant(**kwargs)


# --------------------------------------------------------------------------
# the torque law (docs/math.md §4)


def _fixed_inputs(controller, context, plant, arm, x, X_WTd, z_d, zdot_d):
    """Fixes the controller's inputs with the true X_WS of ``plant`` at
    ``x``; returns (X_WT, J_E, A_bias_E, z) computed here."""
    plant_context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant_context, x)
    world = plant.world_frame()
    X_WS = plant.CalcRelativeTransform(plant_context, world, arm.imu_frame)
    controller.GetInputPort("estimated_pose").FixValue(context, X_WS)
    controller.GetInputPort("joint_state").FixValue(context, x)
    controller.GetInputPort("desired_pose").FixValue(context, X_WTd)
    controller.GetInputPort("desired_twist").FixValue(context, z_d)
    controller.GetInputPort("desired_twist_rate").FixValue(context, zdot_d)
    J = _body_twist_jacobian(plant, plant_context, arm.tool_frame)
    bias = plant.CalcBiasSpatialAcceleration(
        plant_context, JacobianWrtVariable.kV, arm.tool_frame, np.zeros(3),
        world, arm.tool_frame).get_coeffs()
    X_WT = plant.CalcRelativeTransform(plant_context, world, arm.tool_frame)
    return X_WT, J, bias, J @ x[6:]


def _tool_body_twist(plant, frame, q, v):
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, np.r_[q, v])
    return _body_twist_jacobian(plant, context, frame) @ v


@pytest.mark.parametrize("variant, friction", [
    ("corrected", False), ("corrected", True), ("paper_literal", False)])
def test_torque_reproduces_the_commanded_tool_acceleration(variant,
                                                           friction):
    rng = np.random.default_rng(7 + friction)
    params = default_friction()
    controller, _, _ = _controller(
        variant=variant, compensate_friction=friction, friction=params,
        friction_compensation_epsilon=None)  # = the plant's ε: exact
    context = controller.CreateDefaultContext()
    theta, j = 0.07, 2
    controller.set_hybrid_state(context, theta, j)

    # the plant: a separate model of the arm, with friction in a diagram
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(time_step=0.0))
    arm = add_hydraulic_arm(plant)
    plant.Finalize()
    if friction:
        block = builder.AddSystem(Friction(plant, arm.model_instance,
                                           params))
        builder.Connect(plant.get_state_output_port(),
                        block.GetInputPort("state"))
        builder.Connect(block.GetOutputPort("generalized_force"),
                        plant.get_applied_generalized_force_input_port())
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(root)

    q = Q0 + rng.uniform(-0.2, 0.2, 6)
    v = rng.uniform(-0.3, 0.3, 6)
    x = np.r_[q, v]
    plant.SetPositionsAndVelocities(plant_context, x)
    X_WT_true = plant.CalcRelativeTransform(
        plant_context, plant.world_frame(), arm.tool_frame)
    X_e0 = RigidTransform(RotationMatrix(rodrigues(0.2, rng.normal(size=3))),
                          rng.uniform(-0.02, 0.02, 3))
    X_WTd = X_WT_true.multiply(X_e0.inverse())
    z_d = rng.uniform(-0.1, 0.1, 6)
    zdot_d = rng.uniform(-0.1, 0.1, 6)
    X_WT, J, bias, z = _fixed_inputs(controller, context, plant, arm, x,
                                     X_WTd, z_d, zdot_d)

    tau = controller.GetOutputPort("torque").Eval(context)
    assert np.all(np.abs(tau) < EFFORT)  # else the plant clamps it
    plant.get_actuation_input_port().FixValue(plant_context, tau)
    vdot = plant.EvalTimeDerivatives(plant_context).CopyToVector()[6:]

    X_e = _X_e_matrix(X_WTd, X_WT)
    if variant == "corrected":
        zdot_cmd = reference.commanded_twist_rate(X_e, z, z_d, zdot_d, theta, j,
                                            GAINS)
    else:
        zdot_cmd = paper_literal_twist_rate(X_e, z, z_d, theta, j,
                                  GAINS)
    omega_cross_v = np.r_[np.zeros(3), np.cross(z[:3], z[3:])]
    zdot = J @ vdot + bias - omega_cross_v
    np.testing.assert_allclose(zdot, zdot_cmd, rtol=0, atol=1e-9)
    # Without the −[0; ω × v] correction the tool acceleration is off by
    # ω × v (docs/math.md §4).
    assert np.linalg.norm(J @ vdot + bias - zdot_cmd) > 1e-2
    # Independent of Drake's bias semantics: differentiate the body twist
    # along q(t) = q + v t + v̇ t²/2 by central differences.
    h = 1e-5
    zdot_fd = (_tool_body_twist(plant, arm.tool_frame,
                                q + h * v + 0.5 * h * h * vdot,
                                v + h * vdot)
               - _tool_body_twist(plant, arm.tool_frame,
                                  q - h * v + 0.5 * h * h * vdot,
                                  v - h * vdot)) / (2 * h)
    np.testing.assert_allclose(zdot_fd, zdot_cmd, rtol=0,
                               atol=1e-6 * (1 + np.abs(zdot_cmd).max()))


def test_outputs_at_a_fixed_state():
    """θ̇, Φ, V, the tracking error and σ_min against the numpy law and an
    SVD computed here."""
    controller, plant, arm = _controller()
    context = controller.CreateDefaultContext()
    theta, j = -0.1, 3
    controller.set_hybrid_state(context, theta, j)
    x = np.r_[Q0, 0.1, -0.2, 0.1, 0.3, -0.1, 0.2]
    X_e0 = psi(rodrigues(0.4, [1.0, -2.0, 0.5]), [0.01, 0.03, -0.02])
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, Q0)
    X_WTd = plant.CalcRelativeTransform(
        plant_context, plant.world_frame(), arm.tool_frame).multiply(
            RigidTransform(X_e0).inverse())
    z_d = np.array([0.0, 0.1, 0.2, 0.05, 0.0, -0.03])
    X_WT, J, _, z = _fixed_inputs(controller, context, plant, arm, x,
                                  X_WTd, z_d, np.zeros(6))
    X_e = _X_e_matrix(X_WTd, X_WT)
    np.testing.assert_allclose(X_e, X_e0, atol=1e-12)
    derivative = controller.EvalTimeDerivatives(context).CopyToVector()
    assert derivative[0] == pytest.approx(
        reference.theta_rate(X_e, theta, j, GAINS), abs=1e-10)
    np.testing.assert_allclose(
        controller.GetOutputPort("lyapunov").Eval(context),
        [reference.potential(X_e, theta, j, GAINS),
         reference.lyapunov(X_e, z, z_d, theta, j, GAINS)], rtol=1e-12)
    np.testing.assert_allclose(
        controller.GetOutputPort("tracking_error").Eval(context),
        [0.4, np.linalg.norm([0.01, 0.03, -0.02])], rtol=1e-12)
    assert controller.GetOutputPort("sigma_min").Eval(context)[0] == \
        pytest.approx(np.linalg.svd(J, compute_uv=False)[-1], rel=1e-12)
    np.testing.assert_array_equal(
        controller.GetOutputPort("mode").Eval(context), [theta, j, 0, 1, 0])


# --------------------------------------------------------------------------
# the sampled form (loop.controller_form: sampled)


@pytest.mark.parametrize("engaged", [True, False])
def test_the_sampled_form_is_one_update_of_the_continuous_law(engaged):
    """One sample at a fixed state: the held torque is the continuous
    form's torque output and θ steps by h θ̇ with θ̇ the continuous form's
    derivative (forward Euler); the outputs read the new state."""
    h = 1e-3
    x = np.r_[Q0, 0.1, -0.2, 0.1, 0.3, -0.1, 0.2]
    X_e0 = psi(rodrigues(0.3, [1.0, -2.0, 0.5]), [0.01, 0.03, -0.02])
    # (θ, j) at the argmin over the candidates: outside the jump set, so
    # the sample does not jump
    theta, j = reference.jump_target(X_e0, 0.0, 1, GAINS)[1]
    theta += 1e-3
    assert reference.jump_target(X_e0, theta, j, GAINS)[0] < 0.1 * \
        _controller()[0].delta
    plant_context = None
    results = {}
    for period in (None, h):
        # not engaged: the hold, kept by a residual far above the rule's
        controller, plant, arm = _controller(
            sampled_period=period, startup="none" if engaged else
            "hold_until_observer_converged")
        context = controller.CreateDefaultContext()
        controller.set_hybrid_state(context, theta, j, engaged=engaged)
        controller.GetInputPort("observer_residual").FixValue(context, [1.0])
        if plant_context is None:
            plant_context = plant.CreateDefaultContext()
            plant.SetPositions(plant_context, Q0)
            X_WTd = plant.CalcRelativeTransform(
                plant_context, plant.world_frame(), arm.tool_frame).multiply(
                    RigidTransform(X_e0).inverse())
        _fixed_inputs(controller, context, plant, arm, x, X_WTd,
                      np.array([0.0, 0.1, 0.2, 0.05, 0.0, -0.03]),
                      np.array([0.01, 0.0, -0.02, 0.0, 0.03, 0.0]))
        if period is None:
            results["tau"] = controller.GetOutputPort("torque").Eval(
                context).copy()
            results["thetadot"] = controller.EvalTimeDerivatives(
                context).CopyToVector()[0]
            continue
        assert controller.sampled and controller.num_continuous_states() == 0
        assert controller.GetWitnessFunctions(context) == []
        after = context.Clone()
        controller.CalcForcedUnrestrictedUpdate(
            context, after.get_mutable_state())
        context = after
        np.testing.assert_allclose(
            controller.GetOutputPort("torque").Eval(context),
            results["tau"], rtol=1e-12, atol=1e-9)
        expected = theta + h * results["thetadot"] if engaged else theta
        assert controller.get_theta(context) == pytest.approx(expected,
                                                              abs=1e-15)
        if engaged:
            assert results["thetadot"] != 0.0
        mode = controller.GetOutputPort("mode").Eval(context)
        np.testing.assert_array_equal(mode[1:4], [j, 0, float(engaged)])


@pytest.mark.slow
def test_the_sampled_form_jumps_from_180_degrees_and_converges():
    """From 180° about z the sampled controller jumps at its first sample,
    to reference.jump_target's (θ, j), counts it, and moves on the arm as
    the continuous form does."""
    X_e0 = _X_e(180.0, [0.0, 0.0, 1.0], [0.02, 0.0, 0.0])
    config = ControllerConfig(**vars(GAINS), startup="none",
                              compensate_friction=False)
    finals = {}
    for period in (None, 1e-3):
        simulator, controller, _ = _closed_loop(config, X_e0,
                                                sampled_period=period)
        context = controller.GetMyContextFromRoot(simulator.get_context())
        simulator.Initialize()
        mode = controller.GetOutputPort("mode").Eval(context)
        assert mode[2] >= 1
        if period is not None:  # at initialization: no θ step yet
            margin, (theta, j) = reference.jump_target(X_e0, 0.0, 1, GAINS)
            assert margin >= controller.delta
            assert (mode[0], mode[1]) == (theta, j)
        simulator.AdvanceTo(2.0)
        finals[period] = controller.GetOutputPort("tracking_error").Eval(
            context).copy()
        finals[period, "jumps"] = controller.GetOutputPort("mode").Eval(
            context)[2]
    # After 2 s both are at ~15.6° and < 0.1 mm (the attitude converges
    # slowly from the jump's far side), within 1 % of each other.
    assert finals[None, "jumps"] == finals[1e-3, "jumps"]
    assert finals[1e-3][0] == pytest.approx(finals[None][0], rel=0.01)
    assert finals[1e-3][0] < math.radians(20.0)
    assert finals[1e-3][1] < 1e-4 and finals[None][1] < 1e-4


def test_the_sampled_form_needs_the_check_times_on_its_samples():
    with pytest.raises(ValueError, match="startup_check_hz must divide"):
        _controller(sampled_period=1.0 / 150.0)


def _dls_torque_reference(plant, arm, x, zdot_cmd, threshold, max_damping):
    """τ of docs/math.md §4 with the damped least squares written out here."""
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, x)
    J = _body_twist_jacobian(plant, context, arm.tool_frame)
    bias = plant.CalcBiasSpatialAcceleration(
        context, JacobianWrtVariable.kV, arm.tool_frame, np.zeros(3),
        plant.world_frame(), arm.tool_frame).get_coeffs()
    z = J @ x[6:]
    b = zdot_cmd - bias + np.r_[np.zeros(3), np.cross(z[:3], z[3:])]
    U, S, Vt = np.linalg.svd(J)
    lam2 = max(0.0, 1.0 - (S[-1] / threshold) ** 2) * max_damping ** 2
    vdot = Vt.T @ (S / (S**2 + lam2) * (U.T @ b))
    tau = (plant.CalcMassMatrix(context) @ vdot + plant.CalcBiasTerm(context)
           - plant.CalcGravityGeneralizedForces(context))
    # ‖v̇‖ damped and undamped
    return tau, S[-1], (np.linalg.norm(vdot),
                        np.linalg.norm(Vt.T @ (U.T @ b / S)))


def test_damped_least_squares_near_the_wrist_singularity():
    """wrist_pitch = 0 aligns the wrist-roll and tool-roll axes."""
    controller, plant, arm = _controller(compensate_friction=False)
    context = controller.CreateDefaultContext()
    threshold = controller.config.singular_value_threshold
    plant_context = plant.CreateDefaultContext()
    q_ref = Q0.copy()
    q_ref[4] = 0.0
    plant.SetPositions(plant_context, q_ref)
    X_WTd = plant.CalcRelativeTransform(
        plant_context, plant.world_frame(), arm.tool_frame).multiply(
            RigidTransform(RotationMatrix.MakeXRotation(0.1),
                           [0.01, 0.0, 0.0]))
    torques = {}
    for pitch in (0.3, 1e-2, 1e-4, 1e-7, 0.0):
        q = q_ref.copy()
        q[4] = pitch
        x = np.r_[q, 0.05, -0.05, 0.05, 0.1, 0.1, 0.1]
        X_WT, _, _, z = _fixed_inputs(controller, context, plant, arm, x,
                                      X_WTd, np.zeros(6), np.zeros(6))
        zdot_cmd = reference.commanded_twist_rate(
            _X_e_matrix(X_WTd, X_WT), z, np.zeros(6), np.zeros(6), 0.0, 1,
            GAINS)
        tau = controller.GetOutputPort("torque").Eval(context)
        sigma = controller.GetOutputPort("sigma_min").Eval(context)[0]
        expected, sigma_ref, (damped, undamped) = _dls_torque_reference(
            plant, arm, x, zdot_cmd, threshold,
            controller.config.max_damping)
        assert sigma == pytest.approx(sigma_ref, rel=1e-9, abs=1e-12)
        assert np.all(np.isfinite(tau))
        np.testing.assert_allclose(tau, expected, rtol=1e-9,
                                   atol=1e-9 * np.abs(expected).max())
        torques[pitch] = tau
        if pitch == 1e-4:
            assert sigma < 1e-3 < threshold
            # ‖J⁻¹ b‖ blows up (~1/σ_min), the damped v̇ does not
            assert undamped > 50 * damped
    # The damped torque converges as σ_min → 0 (σ/(σ² + λ²) → 0) and stays
    # of the order of the regular one.
    np.testing.assert_allclose(torques[1e-7], torques[0.0], rtol=1e-4,
                               atol=1e-3)
    assert np.abs(torques[0.0]).max() < 3 * np.abs(torques[0.3]).max()


def test_the_plant_clamps_actuation_at_the_effort_limits():
    """Not in docs/math.md §4: pydrake 1.51.1's continuous MultibodyPlant clamps
    the actuation input at the URDF effort limits, so a torque beyond them
    is not applied and ż ≠ ż_cmd (the tests keep |τ| below the limits)."""
    plant, _ = _arm_plant()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, Q0)
    vdot = {}
    for slew in (0.5 * EFFORT[0], EFFORT[0], 2 * EFFORT[0], 4 * EFFORT[0]):
        plant.get_actuation_input_port().FixValue(context,
                                                  np.r_[slew, [0.0] * 5])
        vdot[slew] = plant.EvalTimeDerivatives(context).CopyToVector()[6:]
    np.testing.assert_array_equal(vdot[2 * EFFORT[0]], vdot[EFFORT[0]])
    np.testing.assert_array_equal(vdot[4 * EFFORT[0]], vdot[EFFORT[0]])
    assert np.abs(vdot[EFFORT[0]] - vdot[0.5 * EFFORT[0]]).max() > 1.0


# --------------------------------------------------------------------------
# closed loop on the arm


class _TruePose(LeafSystem):
    """X_WF of a frame of ``plant`` from its state (the exact pose)."""

    def __init__(self, plant, frame):
        super().__init__()
        self._plant, self._frame = plant, frame
        self._context = plant.CreateDefaultContext()
        self._state = self.DeclareVectorInputPort(
            "state", plant.num_multibody_states())
        self.DeclareAbstractOutputPort(
            "pose", lambda: AbstractValue.Make(RigidTransform()), self._calc,
            prerequisites_of_calc={self._state.ticket()})

    def _calc(self, context, output):
        self._plant.SetPositionsAndVelocities(self._context,
                                              self._state.Eval(context))
        output.set_value(self._plant.CalcRelativeTransform(
            self._context, self._plant.world_frame(), self._frame))


class _Screw(LeafSystem):
    """X_WTd(t) = X_WTd(0) exp(t wedge(z_d)), constant z_d, ż_d = 0."""

    def __init__(self, X_WTd0, z_d):
        super().__init__()
        self._X0 = X_WTd0.GetAsMatrix4()
        self._z_d = np.asarray(z_d, dtype=float)
        self.DeclareAbstractOutputPort(
            "pose", lambda: AbstractValue.Make(RigidTransform()), self._pose,
            prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort(
            "twist", 6, lambda context, out: out.SetFromVector(self._z_d),
            prerequisites_of_calc={self.nothing_ticket()})

    def _pose(self, context, output):
        output.set_value(RigidTransform(
            self._X0 @ se3_exp(context.get_time() * self._z_d)))


class _PoseChangedAtInitialization(LeafSystem):
    """Outputs X0 until its own initialization event sets X1 (like an
    observer that jumps at t = 0)."""

    def __init__(self, X0, X1):
        super().__init__()
        self._X1 = X1
        self._index = self.DeclareAbstractState(AbstractValue.Make(X0))
        self.DeclareStateOutputPort("pose", self._index)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)

    def _initialize(self, context, state):
        state.get_mutable_abstract_state(self._index).set_value(self._X1)
        return EventStatus.Succeeded()


def _closed_loop(config, X_e0, z_d=None, residual=None, pose_at_init=None,
                 landmark_count=None, sampled_period=None, settled=None):
    """Arm plant (= the controller's model, no friction, gravity on), true
    pose and encoder inputs; returns (simulator, controller, plant)."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(time_step=0.0))
    arm = add_hydraulic_arm(plant)
    plant.Finalize()
    controller_plant, controller_arm = make_controller_plant()
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, Q0)
    X_WT0 = plant.CalcRelativeTransform(plant_context, plant.world_frame(),
                                        arm.tool_frame)
    X_WTd0 = X_WT0.multiply(RigidTransform(X_e0).inverse())
    controller = builder.AddSystem(HybridTaskSpaceController(
        controller_plant, controller_arm, _X_ST(plant, arm), config,
        sampled_period=sampled_period))
    state = plant.get_state_output_port(arm.model_instance)
    builder.Connect(state, controller.GetInputPort("joint_state"))
    if pose_at_init is None:
        pose = builder.AddSystem(_TruePose(plant, arm.imu_frame))
        builder.Connect(state, pose.get_input_port())
    else:
        pose = builder.AddSystem(_PoseChangedAtInitialization(
            *pose_at_init))
    builder.Connect(pose.get_output_port(),
                    controller.GetInputPort("estimated_pose"))
    desired = builder.AddSystem(_Screw(X_WTd0, np.zeros(6) if z_d is None
                                       else z_d))
    builder.Connect(desired.GetOutputPort("pose"),
                    controller.GetInputPort("desired_pose"))
    builder.Connect(desired.GetOutputPort("twist"),
                    controller.GetInputPort("desired_twist"))
    if residual is not None:
        builder.Connect(builder.AddSystem(residual).get_output_port(),
                        controller.GetInputPort("observer_residual"))
    if landmark_count is not None:
        builder.Connect(builder.AddSystem(landmark_count).get_output_port(),
                        controller.GetInputPort("observer_landmark_count"))
    if settled is not None:
        builder.Connect(builder.AddSystem(settled).get_output_port(),
                        controller.GetInputPort("observer_settled"))
    builder.Connect(controller.GetOutputPort("torque"),
                    plant.get_actuation_input_port())
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), Q0)
    context.SetAccuracy(1e-6)
    simulator.get_mutable_integrator().set_target_accuracy(1e-6)
    return simulator, controller, plant


def _run(simulator, controller, duration):
    """Advances to ``duration``; returns the per-step log: t, θ, j, jumps,
    engaged, Φ, V, attitude error, position error, τ (6), fallbacks."""
    context = controller.GetMyContextFromRoot(simulator.get_context())
    ports = [controller.GetOutputPort(name) for name in
             ("mode", "lyapunov", "tracking_error", "torque")]
    rows = []

    def monitor(root):
        mode = ports[0].Eval(context)
        rows.append(np.concatenate([[root.get_time()], mode[:4]]
                                   + [p.Eval(context) for p in ports[1:]]
                                   + [mode[4:]]))
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    return np.array(rows)


def _run_engaging_at(simulator, controller, duration, t_engage,
                     rounding=1e-9):
    """Runs to ``duration`` and checks that the controller engaged at the
    first 10 ms check at or after ``t_engage`` (less ``rounding`` for a
    check time that float arithmetic puts just below it): held before,
    engaged from the next step on. Returns (the log, the final mode)."""
    log = _run(simulator, controller, duration)
    t, engaged = log[:, 0], log[:, 4]
    assert np.all(engaged[t < t_engage - 1e-9] == 0)
    assert np.all(engaged[t >= t_engage + 0.01] == 1)
    mode = controller.get_mode(
        controller.GetMyContextFromRoot(simulator.get_context()))
    assert t_engage - rounding <= mode.engage_time < t_engage + 0.01
    return log, mode


def _X_e(angle_deg, axis, p):
    return psi(rodrigues(math.radians(angle_deg), axis), p)


@pytest.mark.parametrize("hybrid, z_d", [
    (True, np.zeros(6)),
    (False, np.zeros(6)),
    (True, np.array([0.0, 0.0, 0.05, 0.02, 0.0, 0.0])),
], ids=["hybrid", "smooth", "hybrid-moving"])
@pytest.mark.slow
def test_closed_loop_converges_on_the_arm(hybrid, z_d):
    X_e0 = _X_e(15.0, AXIS_111, [0.03, -0.02, 0.01])
    config = ControllerConfig(**vars(GAINS), hybrid=hybrid, startup="none",
                              compensate_friction=False)
    simulator, controller, _ = _closed_loop(config, X_e0, z_d)
    log = _run(simulator, controller, 3.0)
    t, jumps, V = log[:, 0], log[:, 3], log[:, 6]
    attitude, position, tau = log[:, 7], log[:, 8], log[:, 9:15]
    assert position[-1] < 1e-3
    assert t[np.flatnonzero(position >= 1e-3)[-1] + 1] < 1.5
    assert math.degrees(attitude[-1]) < 0.5
    assert np.all(np.abs(tau) < EFFORT)
    # V is non-increasing on flows (docs/math.md §3.4), up to integrator noise.
    flow = np.diff(jumps) == 0
    assert np.diff(V)[flow].max() <= 1e-9 * V[0]
    if not hybrid:
        assert jumps[-1] == 0
    # The same closed loop as a rigid body ż = ż_cmd, integrated by
    # simulate_rigid_body from X_e(0), z(0) = 0.
    rigid = simulate_rigid_body(X_e0, np.zeros(6), z_d, None, GAINS, 3.0,
                                hybrid=hybrid)
    assert math.degrees(attitude[-1]) == pytest.approx(
        rigid["att_deg"][-1], abs=1e-3)
    assert jumps[-1] == len(rigid["jump_times"])


@pytest.mark.slow
def test_paper_literal_law_does_not_converge_where_the_corrected_does():
    """Erratum E8: K_c = k_c (I − X_h) has no position term and vanishes at
    θ_h = 0; from 60° and 5 cm the paper's law only damps the motion."""
    X_e0 = _X_e(60.0, AXIS_RANDOM, [0.05, -0.02, 0.01])
    finals = {}
    for variant in ("corrected", "paper_literal"):
        config = ControllerConfig(**vars(GAINS), variant=variant,
                                  startup="none", compensate_friction=False)
        simulator, controller, _ = _closed_loop(config, X_e0)
        log = _run(simulator, controller, 3.0)
        finals[variant] = (math.degrees(log[-1, 7]), log[-1, 8])
        assert np.all(np.abs(log[:, 9:15]) < EFFORT)
    attitude, position = finals["corrected"]
    assert attitude < 1.5 and position < 1e-3
    attitude, position = finals["paper_literal"]
    assert attitude > 59.0 and position > 0.05


def test_jumps_at_initialization_from_180_degrees():
    X_e0 = _X_e(180.0, [0.0, 0.0, 1.0], [0.02, 0.0, 0.0])
    config = ControllerConfig(**vars(GAINS), startup="none",
                              compensate_friction=False)
    simulator, controller, _ = _closed_loop(config, X_e0)
    context = controller.GetMyContextFromRoot(simulator.get_context())
    lyapunov = controller.GetOutputPort("lyapunov")
    phi_before = reference.potential(X_e0, 0.0, 1, GAINS)
    assert lyapunov.Eval(context)[0] == pytest.approx(phi_before)
    simulator.Initialize()
    mode = controller.GetOutputPort("mode").Eval(context)
    assert mode[2] >= 1
    assert phi_before - lyapunov.Eval(context)[0] >= controller.delta
    # the reset target is reference.jump_target's argmin
    margin, (theta, j) = reference.jump_target(X_e0, 0.0, 1, GAINS)
    assert margin >= controller.delta
    assert (mode[0], mode[1]) == (theta, j)
    simulator.AdvanceTo(1e-3)
    mode = controller.GetOutputPort("mode").Eval(context)
    assert mode[2] >= 1
    assert phi_before - lyapunov.Eval(context)[0] >= controller.delta


def test_jump_at_t0_when_the_pose_source_changes_at_its_initialization():
    """Drake runs all initialization events on the pre-event context: the
    controller's own initialization sees the old pose; the per-step update
    at the start of the first step must catch the jump set."""
    plant, arm = _arm_plant()
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, Q0)
    X_WS = plant.CalcRelativeTransform(plant_context, plant.world_frame(),
                                       arm.imu_frame)
    flipped = X_WS.multiply(RigidTransform(RotationMatrix.MakeZRotation(
        math.pi), [0.0, 0.0, 0.0]))
    config = ControllerConfig(**vars(GAINS), startup="none",
                              compensate_friction=False)
    simulator, controller, _ = _closed_loop(
        config, np.eye(4), pose_at_init=(X_WS, flipped))
    context = controller.GetMyContextFromRoot(simulator.get_context())
    mode = controller.GetOutputPort("mode")
    simulator.Initialize()
    assert mode.Eval(context)[2] == 0  # the controller saw X_e = I
    simulator.AdvanceTo(1e-4)
    assert mode.Eval(context)[2] >= 1
    assert controller.GetOutputPort("tracking_error").Eval(context)[0] == \
        pytest.approx(math.pi, abs=1e-3)


# --------------------------------------------------------------------------
# start-up policy


class _StepResidual(LeafSystem):
    """observer_residual: ``high`` except on [t_low, t_high)."""

    def __init__(self, high, low, t_low, t_high):
        super().__init__()
        self.DeclareVectorOutputPort(
            "residual", 1, lambda context, out: out.SetAtIndex(
                0, low if t_low <= context.get_time() < t_high else high),
            prerequisites_of_calc={self.time_ticket()})


def test_startup_holds_until_the_residual_is_small():
    X_e0 = _X_e(180.0, [0.0, 0.0, 1.0], [0.02, 0.0, 0.0])  # in the jump set
    config = ControllerConfig(**vars(GAINS))
    simulator, controller, plant = _closed_loop(
        config, X_e0, residual=ConstantVectorSource([0.05]))
    context = controller.GetMyContextFromRoot(simulator.get_context())
    simulator.Initialize()
    reference = plant.CreateDefaultContext()
    plant.SetPositions(reference, Q0)
    np.testing.assert_allclose(
        controller.GetOutputPort("torque").Eval(context),
        -plant.CalcGravityGeneralizedForces(reference), rtol=1e-12,
        atol=1e-9)
    log = _run(simulator, controller, 0.3)
    assert np.all(log[:, 3] == 0) and np.all(log[:, 4] == 0)
    assert np.all(np.isnan(log[:, 5:7]))
    np.testing.assert_array_equal(log[:, 1], 0.0)  # θ does not flow
    state = plant.GetPositions(plant.GetMyContextFromRoot(
        simulator.get_context()))
    np.testing.assert_allclose(state, Q0, atol=1e-9)  # held at q(0)


def test_hold_torque_away_from_q_hold():
    """τ = −τ_g(q) + K_p (q_hold − q) − K_d q̇ + F̂(q̇) (wide ε)."""
    params = default_friction()
    controller, plant, _ = _controller(
        startup="hold_until_observer_converged", friction=params,
        friction_compensation_epsilon=0.05)
    context = controller.CreateDefaultContext()
    controller.GetInputPort("observer_residual").FixValue(context, [1.0])
    controller.GetInputPort("joint_state").FixValue(context, np.r_[Q0,
                                                                   [0] * 6])
    controller.ExecuteInitializationEvents(context)
    assert controller.get_mode(context).q_hold == tuple(Q0)
    q, v = Q0 + 0.01, np.array([0.1, -0.1, 0.05, 0.2, -0.2, 0.3])
    controller.GetInputPort("joint_state").FixValue(context, np.r_[q, v])
    reference = plant.CreateDefaultContext()
    plant.SetPositions(reference, q)
    wide = FrictionParams(params.coulomb, params.viscous, epsilon=0.05)
    expected = (-plant.CalcGravityGeneralizedForces(reference)
                + np.array(controller.config.hold_kp) * (Q0 - q)
                - np.array(controller.config.hold_kd) * v
                + np.array(params.coulomb) * np.tanh(v / wide.epsilon)
                + np.array(params.viscous) * v)
    np.testing.assert_allclose(
        controller.GetOutputPort("torque").Eval(context), expected,
        rtol=1e-12)


class _Schedule(LeafSystem):
    """A scalar output that follows ``[(t_from, value), …]`` (the last
    entry whose t_from ≤ t)."""

    def __init__(self, steps):
        super().__init__()
        self.DeclareVectorOutputPort(
            "value", 1, lambda context, out: out.SetAtIndex(0, [
                v for t0, v in steps if t0 <= context.get_time()][-1]),
            prerequisites_of_calc={self.time_ticket()})


def test_a_brief_dip_of_the_residual_does_not_engage():
    """Below the threshold for 0.1 s, less than the 0.25 s dwell."""
    X_e0 = _X_e(180.0, [0.0, 0.0, 1.0], [0.02, 0.0, 0.0])
    config = ControllerConfig(**vars(GAINS), compensate_friction=False)
    simulator, controller, _ = _closed_loop(
        config, X_e0, residual=_StepResidual(0.05, 0.001, 0.2, 0.3))
    log = _run(simulator, controller, 0.6)
    assert np.all(log[:, 4] == 0) and np.all(log[:, 3] == 0)


def test_engages_only_on_a_settled_estimate():
    """Consistent from 0.1 s, but the observer's schedule settles only at
    0.4 s: the dwell (complete at 0.35 s) counts alongside the schedule,
    so the controller engages at 0.4 s, the first check at which both
    hold (docs/controller.md, "Engaging on a settled estimate")."""
    X_e0 = _X_e(20.0, [0.0, 0.0, 1.0], [0.02, 0.0, 0.0])
    config = ControllerConfig(**vars(GAINS), compensate_friction=False)
    simulator, controller, _ = _closed_loop(
        config, X_e0, residual=_StepResidual(0.05, 0.001, 0.1, 10.0),
        settled=_Schedule([(0.0, 0.0), (0.4, 1.0)]))
    _, mode = _run_engaging_at(simulator, controller, 0.6, 0.4)
    assert mode.consistent_since == pytest.approx(0.1, abs=0.011)


@pytest.mark.slow
@pytest.mark.parametrize("blend", [False, True])
def test_engages_after_the_dwell(blend):
    """Consistent from 0.2 s: engaged 0.25 s later. Without the transition
    the 180° error is in the jump set and the law jumps; with it the
    desired pose starts at the estimate (X_e = I), so no jump is needed
    and the error stays small while the desired pose moves to the path."""
    X_e0 = _X_e(180.0, [0.0, 0.0, 1.0], [0.02, 0.0, 0.0])
    config = ControllerConfig(**vars(GAINS), compensate_friction=False,
                              engage_blend=blend)
    simulator, controller, _ = _closed_loop(
        config, X_e0, residual=_StepResidual(0.05, 0.001, 0.2, 10.0))
    log, mode = _run_engaging_at(simulator, controller, 0.8, 0.45,
                                 rounding=0.0)
    t = log[:, 0]
    if blend:
        assert mode.jumps == 0
        assert mode.blend is not None and mode.blend.duration_s > 0.5
        after = t >= 0.46
        assert np.degrees(log[after, 7]).max() < 1.0
    else:
        assert mode.jumps >= 1 and mode.blend is None


@pytest.mark.slow
def test_falls_back_to_the_hold_and_re_engages():
    """Residual above fallback_residual_m at 0.8 s: hold at the current q;
    consistent again from 1.0 s: re-engaged after the dwell."""
    X_e0 = _X_e(20.0, AXIS_111, [0.02, 0.0, 0.0])
    config = ControllerConfig(**vars(GAINS), compensate_friction=False)
    residual = _Schedule([(0.0, 0.001), (0.8, 0.2), (1.0, 0.001)])
    simulator, controller, plant = _closed_loop(config, X_e0,
                                                residual=residual)
    log = _run(simulator, controller, 1.5)
    t, engaged, fallbacks = log[:, 0], log[:, 4], log[:, -1]
    # A discontinuous input is seen at the start of the next step.
    assert np.all(engaged[(t > 0.26) & (t < 0.8)] == 1)
    assert np.all(engaged[(t > 0.85) & (t < 1.25)] == 0)
    assert np.all(engaged[t > 1.35] == 1)
    assert fallbacks[-1] == 1
    mode = controller.get_mode(
        controller.GetMyContextFromRoot(simulator.get_context()))
    assert mode.q_hold is not None and not np.allclose(mode.q_hold, Q0)


@pytest.mark.slow
def test_falls_back_when_landmarks_are_lost():
    X_e0 = _X_e(20.0, AXIS_111, [0.02, 0.0, 0.0])
    config = ControllerConfig(**vars(GAINS), compensate_friction=False,
                              fallback_lost_s=0.3)
    simulator, controller, _ = _closed_loop(
        config, X_e0, residual=ConstantVectorSource([0.001]),
        landmark_count=_Schedule([(0.0, 6.0), (0.5, 2.0)]))
    log = _run(simulator, controller, 1.0)
    t, engaged = log[:, 0], log[:, 4]
    assert np.all(engaged[(t > 0.26) & (t < 0.79)] == 1)
    assert np.all(engaged[t > 0.85] == 0)
    assert log[-1, -1] == 1


def test_engaged_from_the_start_without_a_residual_input():
    config = ControllerConfig(**vars(GAINS), compensate_friction=False)
    simulator, controller, _ = _closed_loop(
        config, _X_e(10.0, AXIS_111, [0.01, 0.0, 0.0]))
    simulator.Initialize()
    mode = controller.get_mode(
        controller.GetMyContextFromRoot(simulator.get_context()))
    assert mode.engaged and mode.engage_time == 0.0


# --------------------------------------------------------------------------
# configuration


def _bad_friction():
    friction = default_friction()  # validated at construction only
    friction.coulomb = [-1.0] * 6
    return friction


@pytest.mark.parametrize("kwargs, field", [
    (dict(k_d=-1.0), "controller.k_d"),
    (dict(rate_hz=-1.0), "controller.rate_hz"),
    (dict(hybrid="yes"), "controller.hybrid"),
    (dict(variant="literal"), "controller.variant"),
    (dict(compensate_friction=1), "controller.compensate_friction"),
    (dict(friction=_bad_friction()), "controller.friction"),
    (dict(friction_compensation_epsilon=0.0),
     "controller.friction_compensation_epsilon"),
    (dict(singular_value_threshold=-0.1),
     "controller.singular_value_threshold"),
    (dict(max_damping=float("nan")), "controller.max_damping"),
    (dict(startup="later"), "controller.startup"),
    (dict(engage_residual_m=0.0), "controller.engage_residual_m"),
    (dict(hold_kp=[1.0] * 5), "controller.hold_kp"),
    (dict(hold_kd=[1.0] * 5 + [-1.0]), "controller.hold_kd"),
])
def test_bad_config_raises_naming_the_field(kwargs, field):
    config = ControllerConfig(**kwargs)
    with pytest.raises(ValueError, match=field.replace(".", r"\.")) as info:
        config.validate()
    assert "\n" not in str(info.value)
    plant, arm = make_controller_plant()
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        HybridTaskSpaceController(plant, arm, RigidTransform(), config)


@pytest.mark.parametrize("errors, field", [
    (ModelErrors(mass_error=-1.0), "loop.calibration.model_errors.mass_error"),
    (ModelErrors(link_length_fraction=[0.1, 0.2]),
     "loop.calibration.model_errors.link_length_fraction"),
    (ModelErrors(joint_offset_deg=[1.0]),
     "loop.calibration.model_errors.joint_offset_deg"),
])
def test_bad_model_errors_raise_naming_the_field(errors, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")) as info:
        errors.validate()
    assert "\n" not in str(info.value)


def test_bad_joint_offsets_raise():
    plant, arm = make_controller_plant()
    with pytest.raises(ValueError, match="joint_offsets"):
        HybridTaskSpaceController(plant, arm, RigidTransform(),
                                  ControllerConfig(), joint_offsets=[0.1])


def test_default_config_is_valid():
    config = ControllerConfig().validate()
    assert config.friction_compensation_epsilon is None  # the plant's ε
    assert config.startup == "hold_until_observer_converged"


@pytest.mark.slow
def test_only_the_hybrid_law_leaves_a_180_degree_error_on_the_arm():
    """From 180° about the tool z axis (an undesired critical point of the
    smooth law, docs/math.md §3.4) the smooth law stays; the hybrid one jumps at
    t = 0 and leaves (its first seconds saturate the slew actuator, which
    the plant clamps at its effort limit)."""
    X_e0 = _X_e(180.0, [0.0, 0.0, 1.0], [0.02, 0.0, 0.0])
    final = {}
    for hybrid in (False, True):
        config = ControllerConfig(**vars(GAINS), hybrid=hybrid, startup="none",
                                  compensate_friction=False)
        simulator, controller, _ = _closed_loop(config, X_e0)
        log = _run(simulator, controller, 1.5)
        final[hybrid] = (math.degrees(log[-1, 7]), log[-1, 3])
    assert final[False][0] > 179.9 and final[False][1] == 0
    assert final[True][0] < 45.0 and final[True][1] >= 1
