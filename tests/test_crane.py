"""The crane as crane engineers know it (docs/hydraulics.md §10,
docs/arm.md §6-§7): the cylinders, not the URDF, set the torque the plant
receives; a payload at the tool; the encoders' deflection compensation from
the chamber pressures."""

import functools

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from drake_vio.actuation.config import BAR, ActuationConfig
from drake_vio.actuation.cylinder import CylinderModel
from drake_vio.actuation.limits import (
    demand_fractions,
    force_capacity,
    force_demand_metrics,
)
from drake_vio.arm import PayloadConfig, add_hydraulic_arm, add_payload
from drake_vio.controller.deflection import CompensatedEncoderPose
from drake_vio.controller.model import make_controller_plant
from drake_vio.diagram import (
    build_closed_loop,
    hold_torques,
    payload_hold_limit,
    set_actuation_state,
)
from drake_vio.jib import jib_spring, static_sag
from drake_vio.scenario import load_scenario
from drake_vio.simulate import metrics, series, simulate
from drake_vio.validation import ScenarioError

TILT_TORQUE_NM = 25e3  # above the URDF's 20 kN·m


def _hydraulic(text=""):
    return load_scenario(name="hydraulic", text="{duration: 1.0%s}" % text)


def test_the_plant_passes_a_25_knm_tilt_torque_on():
    """The tilt cylinder's chambers set to make 25 kN·m at rest: the
    plant's acceleration is M(q)⁻¹ (τ + τ_g) with that torque (Drake's
    mass matrix, solved apart from its forward dynamics), not the clipped
    20 kN·m's."""
    loop = build_closed_loop(_hydraulic(), log=False)
    plant, arm = loop.plant, loop.arm
    context = loop.diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, loop.q0)
    plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))
    tilt = loop.tilt_cylinder
    model = tilt.model
    lever = model.lever(loop.q0[arm.joints[2].position_start()])
    p_b = 20 * BAR
    p_a = (TILT_TORQUE_NM / lever + p_b * model.area_b) / model.area_a
    tilt.set_state(tilt.GetMyMutableContextFromRoot(context), 0.0,
                   (p_a, p_b))
    u = plant.get_actuation_input_port().Eval(plant_context)
    assert u[2] == pytest.approx(TILT_TORQUE_NM, rel=1e-9)
    applied = plant.get_applied_generalized_force_input_port().Eval(
        plant_context)
    vdot = plant.EvalTimeDerivatives(plant_context).CopyToVector()[
        plant.num_positions():]
    check = MultibodyPlant(0.0)
    add_hydraulic_arm(check)
    check.Finalize()
    check_context = check.CreateDefaultContext()
    check.SetPositions(check_context, loop.q0)
    M = check.CalcMassMatrix(check_context)
    expected = np.linalg.solve(
        M, u + applied + check.CalcGravityGeneralizedForces(check_context))
    clipped = u.copy()
    clipped[2] = 20e3
    clipped = np.linalg.solve(
        M, clipped + applied
        + check.CalcGravityGeneralizedForces(check_context))
    np.testing.assert_allclose(vdot, expected, rtol=1e-9, atol=1e-9)
    assert abs(vdot[2] - clipped[2]) > 10.0  # rad/s², the clip's gap
    # The law's bound is still the URDF's.
    assert loop.effort_limit_nm[2] == 20e3


def test_torque_actuation_keeps_the_urdf_limits():
    loop = build_closed_loop(load_scenario(name="paper", text="{duration: "
                                           "1}"), log=False)
    limits = [loop.plant.get_joint_actuator(i).effort_limit()
              for i in loop.plant.GetJointActuatorIndices(
                  loop.arm.model_instance)]
    assert limits == [10e3, 30e3, 20e3, 3e3, 3e3, 1.5e3]
    assert list(loop.effort_limit_nm) == limits


def test_force_capacity_and_the_demand_fraction():
    """Capacity at supply pressure on one side, return on the other, by
    hand from the bore, rod and pressures (docs/hydraulics.md §10)."""
    model = CylinderModel(ActuationConfig(kind="hydraulic"), "tilt")
    a_a = np.pi * 0.080 ** 2 / 4
    a_b = a_a - np.pi * 0.045 ** 2 / 4
    extend, retract = force_capacity(model)
    assert extend == pytest.approx(190e5 * a_a - 10e5 * a_b, rel=1e-12)
    assert retract == pytest.approx(190e5 * a_b - 10e5 * a_a, rel=1e-12)
    assert 91e3 < extend < 93e3  # the "about 92 kN"
    demand = np.array([[extend / 2, -retract], [-retract * 1.5, 0.0]])
    np.testing.assert_allclose(demand_fractions([model, model], demand),
                               [[0.5, 1.0], [1.5, 0.0]])
    metrics = force_demand_metrics([model, model], demand)
    assert metrics["peak_force_demand_fraction"] == pytest.approx([1.5, 1.0])
    assert metrics["force_demand_beyond_capacity_fraction"] == [0.5, 0.0]


def test_a_payload_is_a_body_at_the_tool():
    """The payload's gravity torque on the lift is m·g times the
    horizontal distance of its centre of mass from the lift's axis (a
    closed form), and its mass is in the plant's total."""
    q = np.array([0.3, 0.9, -1.2, 0.1, 0.8, 0.2])
    torques = []
    for mass in (0.0, 500.0):
        plant = MultibodyPlant(0.0)
        arm = add_hydraulic_arm(plant)
        add_payload(plant, arm, PayloadConfig(mass_kg=mass,
                                              com_m=[0.1, 0.0, -0.2],
                                              inertia=[2.0, 3.0, 4.0]))
        plant.Finalize()
        context = plant.CreateDefaultContext()
        plant.SetPositions(context, q)
        torques.append(plant.CalcGravityGeneralizedForces(context))
        if mass:
            X_WT = plant.CalcRelativeTransform(
                context, plant.world_frame(), arm.tool_frame)
            p_WP = X_WT.multiply(np.array([0.1, 0.0, -0.2]))
            X_WL = plant.CalcRelativeTransform(
                context, plant.world_frame(),
                arm.joints[1].frame_on_child())
            p_LP = p_WP - X_WL.translation()
            # lift turns about -y: gravity's torque on it is -(r × F)·y
            axis = X_WL.rotation().multiply(np.array([0.0, -1.0, 0.0]))
            tau = np.cross(p_LP, [0.0, 0.0, -9.81 * mass]) @ axis
    assert torques[1][1] - torques[0][1] == pytest.approx(tau, rel=1e-9)


@pytest.mark.parametrize("text, field", [
    ("{mass_kg: -1}", "arm.payload.mass_kg"),
    ("{mass_kg: 2.0e4}", "arm.payload.mass_kg"),
    ("{mass_kg: 10, com_m: [3, 0, 0]}", "arm.payload.com_m"),
    ("{mass_kg: 10, inertia: [1, 1, 5]}", "arm.payload.inertia"),
    ("{mass_kg: 0, inertia: [1, 1, 1]}", "arm.payload.inertia"),
    ("{mass_kg: .nan}", "arm.payload.mass_kg"),
])
def test_payload_bounds_name_the_field(text, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        load_scenario(name="hydraulic", text="{arm: {payload: %s}}" % text)


def test_a_payload_the_cylinders_cannot_hold_is_refused():
    """The hold limit at the start pose, derived from the cylinders'
    capacity: just below it builds, just above it is refused naming the
    field."""
    scenario = _hydraulic()
    loop = build_closed_loop(scenario, log=False)
    limit, *_ = payload_hold_limit(scenario, loop.plant, loop.arm, loop.q0,
                                   loop.effort_limit_nm)
    # The lift holds 92 kN·0.291 m; the arm takes 5.3 kN·m of it; the
    # tool is 3.0 m out from the lift's axis (docs/arm.md §6).
    assert 600.0 < limit < 800.0
    heavy = build_closed_loop(_hydraulic(", arm: {payload: {mass_kg: %r}}"
                                         % (0.98 * limit)), log=False)
    # The check leaves the law's bounds as they are (the URDF's).
    assert list(heavy.effort_limit_nm) == [10e3, 30e3, 20e3, 3e3, 3e3,
                                           1.5e3]
    with pytest.raises(ScenarioError, match=r"arm\.payload\.mass_kg"):
        build_closed_loop(_hydraulic(", arm: {payload: {mass_kg: %r}}"
                                     % (1.02 * limit)), log=False)


def test_the_payload_is_unknown_to_the_controller_unless_calibrated():
    """The plant carries the payload; the controller's model only with
    ``loop.calibration.payload_known``."""
    text = ", arm: {payload: {mass_kg: 300}}"
    for known in (False, True):
        loop = build_closed_loop(_hydraulic(
            text + ", loop: {calibration: {payload_known: %s}}"
            % str(known).lower()), log=False)
        assert loop.plant.HasBodyNamed("payload")
        model = loop.controller._plant
        assert model.HasBodyNamed("payload") == known


def _flexible_plant(payload_kg):
    loop = build_closed_loop(load_scenario(
        name="hydraulic_flexible",
        text="{duration: 1, arm: {payload: {mass_kg: %r}}, loop: "
             "{feedback: proprioceptive_compensated}}" % payload_kg),
        log=False)
    return loop


@pytest.mark.parametrize("payload_kg", [0.0, 500.0])
def test_the_compensation_finds_the_static_sag_from_the_pressures(
        payload_kg):
    """At rest, the tilt cylinder's hold pressures (from Drake's gravity
    torque of the loaded plant) give the scheme, whose model has neither
    the payload nor the spring, the jib's static sag of the true plant
    (``jib.static_sag``) and the payload's mass; the tool's pose then
    matches the bent plant's, the uncompensated one is off by the sag."""
    loop = _flexible_plant(payload_kg)
    plant, arm = loop.plant, loop.arm
    scheme = loop.encoder_pose
    assert isinstance(scheme, CompensatedEncoderPose)
    q = loop.q0
    k = jib_spring(plant, arm).default_stiffness()
    theta = static_sag(plant, arm, q, k)
    assert theta == pytest.approx(q[arm.flex_joint.position_start()],
                                  abs=1e-12)
    hold, _ = hold_torques(plant, arm, q)
    q6 = q[[j.position_start() for j in arm.joints]]
    tilt = loop.tilt_cylinder.model
    # The pressures that make the hold torque (the scheme reads pressures).
    p_a, p_b = tilt.hold_pressures(hold[2] / tilt.lever(q6[2]))
    tau = scheme.tilt_torque(q6[2], 0.0, p_a, p_b)
    assert tau == pytest.approx(hold[2], rel=1e-9)
    # The hydraulic scenario's model is 5 % heavy: compare on an exact one.
    exact, exact_arm = make_controller_plant(flex_at=loop.jib.position_m)
    exact_scheme = CompensatedEncoderPose(exact, exact_arm, loop.X_ST, tilt,
                                          1.0 / k)
    model_context = exact.CreateDefaultContext()
    theta_hat, load, positions = exact_scheme.solve(model_context, q6, tau)
    assert theta_hat == pytest.approx(theta, rel=1e-4)
    assert load == pytest.approx(payload_kg, abs=1e-3 * max(payload_kg, 1))
    X_model = exact.CalcRelativeTransform(model_context, exact.world_frame(),
                                          exact_arm.tool_frame)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    X_true = plant.CalcRelativeTransform(context, plant.world_frame(),
                                         arm.tool_frame)
    error = np.linalg.norm(X_model.translation() - X_true.translation())
    assert error < 1e-4 * (1.0 + abs(theta) * 1e3)
    positions[exact_arm.flex_joint.position_start()] = 0.0
    exact.SetPositions(model_context, positions)
    rigid = exact.CalcRelativeTransform(model_context, exact.world_frame(),
                                        exact_arm.tool_frame)
    sag = np.linalg.norm(rigid.translation() - X_true.translation())
    assert sag > 0.01  # 16 mm unloaded (docs/arm.md §5), more with 500 kg
    assert error < 0.01 * sag


def test_compensation_needs_the_pressures_of_a_hydraulic_arm():
    with pytest.raises(ScenarioError, match="loop.feedback"):
        build_closed_loop(load_scenario(
            name="realistic", text="{duration: 1, arm: {flexibility: "
            "{mode_hz: 4, damping_ratio: 0.02}}, loop: {feedback: "
            "proprioceptive_compensated}}"), log=False)


def test_compensation_on_a_rigid_arm_is_the_plain_encoder_pose():
    loop = build_closed_loop(_hydraulic(
        ", loop: {feedback: proprioceptive_compensated}"), log=False)
    assert not isinstance(loop.encoder_pose, CompensatedEncoderPose)
    assert loop.encoder_pose is not None


def test_the_start_holds_the_payload_in_balance():
    """set_actuation_state's cylinder pressures balance the loaded arm's
    gravity torque from Drake's plant (the run's own hold is the
    slow test_a_weighed_500_kg_payload_is_held_and_tracked)."""
    loop = build_closed_loop(_hydraulic(
        ", arm: {payload: {mass_kg: 500}}"), log=False)
    context = loop.diagram.CreateDefaultContext()
    set_actuation_state(_hydraulic(", arm: {payload: {mass_kg: 500}}"),
                        loop, context, loop.q0)
    hold, _ = hold_torques(loop.plant, loop.arm, loop.q0)
    for i, cylinder in ((1, loop.lift_cylinder), (2, loop.tilt_cylinder)):
        p = cylinder.GetOutputPort("pressures").Eval(
            cylinder.GetMyContextFromRoot(context))
        m = cylinder.model
        q = loop.q0[loop.arm.joints[i].position_start()]
        assert m.pressure_force(*p) * m.lever(q) == pytest.approx(
            hold[i], rel=1e-9)


def _run(text, name="hydraulic"):
    scenario = load_scenario(name=name, text=text)
    handles, data, wall, status = simulate(scenario, progress=False)
    return scenario, handles, data, metrics(
        scenario, handles, data, wall, series(scenario, handles, data),
        status)


@pytest.mark.slow
@pytest.mark.parametrize("weighing", ["payload_known", "payload_weighed"])
def test_a_weighed_500_kg_payload_is_held_and_tracked(weighing):
    """``hydraulic`` with 500 kg at the tool, weighed beforehand (the
    model carries it: ``payload_known``) or at rest by the run itself
    from the hold pressures (``payload_weighed``): ok, tracking within
    10 mm, the force demand within the cylinders' capacity, and while the
    arm holds its start pose before the lap (4.5-6 s) the chamber
    pressures' torque balances the gravity torque of Drake's loaded plant
    within 1 % on the mean (statics, not the valve model: the sensor noise
    keeps the arm jittering at up to 0.03 rad/s, so friction and inertia
    move each sample by a few per cent)."""
    # The lap starts at 6 s, so that the arm holds its start pose from
    # engagement (about 2.2 s) on, still by 4.5 s. The tanh friction
    # vanishes at rest, so the pressures alone hold the load; Petrović's
    # bristle friction (the default) carries about 1 % of the tilt's at
    # standstill (presliding), which the pressures then need not.
    scenario, handles, data, m = _run(
        "{duration: 6.5, trajectory: {start_s: 6.0}, arm: {payload: "
        "{mass_kg: 500}}, loop: {calibration: {%s: true}}, "
        "actuation: {friction: {model: tanh}}}" % weighing)
    assert m["status"] == "ok", m["reason"]
    assert m["tracking"]["rms_position_error_m"] <= 0.010
    assert max(m["hydraulics"]["peak_force_demand_fraction"]) <= 1.0
    t, x = data["state"]
    _, p = data["chamber_pressure_pa"]
    plant, arm = handles.plant, handles.arm
    hold_window = np.flatnonzero((t >= 4.5) & (t <= 6.0))
    assert hold_window.size > 10
    # lift and tilt still (the wrist's own jitter, up to 0.09 rad/s, is
    # the wrist's hold against the sensor noise)
    assert np.abs(x[hold_window, 7:9]).max() < 0.05  # rad/s
    pressure, gravity = np.zeros((2, hold_window.size, 2))
    for n, k in enumerate(hold_window):
        q = handles.q0.copy()
        q[[j.position_start() for j in arm.joints]] = x[k, :6]
        gravity[n] = hold_torques(plant, arm, q)[0][1:3]
        for c, cylinder in enumerate(handles.cylinders):
            model = cylinder.model
            pressure[n, c] = model.pressure_force(
                p[k, 2 * c], p[k, 2 * c + 1]) * model.lever(x[k, 1 + c])
    np.testing.assert_allclose(pressure.mean(axis=0), gravity.mean(axis=0),
                               rtol=0.01)
    # The payload is what the pressures carry: 500 kg is 14.7 kN·m of the
    # lift's 20 kN·m there.
    assert gravity.mean(axis=0)[0] > 19e3


@pytest.mark.slow
def test_the_shipped_flexible_hydraulic_arm_stays_within_its_limits():
    """``hydraulic_flexible`` (the 4 Hz jib and its gains), first side of
    the square: ok, with the joint speed, the torque demand and both
    cylinders' force demand within their limits."""
    _, _, _, m = _run("{duration: 8.0}", name="hydraulic_flexible")
    assert m["status"] == "ok", m["reason"]
    assert m["joints"]["peak_speed_fraction"] <= 1.0
    assert m["torque"]["peak_demand_fraction"] <= 1.0
    assert max(m["hydraulics"]["peak_force_demand_fraction"]) <= 1.0
    assert m["hydraulics"]["force_demand_beyond_capacity_fraction"] == [
        0.0, 0.0]
    assert m["tracking"]["rms_position_error_m"] <= 0.010


@pytest.mark.slow
def test_the_compensated_encoders_put_the_bent_tool_on_the_path():
    """On the 4 Hz jib the plain encoders put the rigid model's tool on
    the path and the real one hangs 16 mm below it; with the sag from the
    pressures compensated the real tool tracks within a third of that
    (3.3 against 16.3 mm in docs/evidence.md)."""
    errors = {}
    for feedback in ("proprioceptive", "proprioceptive_compensated"):
        _, handles, _, m = _run("{duration: 6.0, loop: {feedback: %s}}"
                                % feedback, name="hydraulic_flexible")
        assert m["status"] == "ok", m["reason"]
        errors[feedback] = m["tracking"]["rms_position_error_m"]
    assert isinstance(handles.encoder_pose, CompensatedEncoderPose)
    assert errors["proprioceptive"] > 0.012
    assert errors["proprioceptive_compensated"] < errors[
        "proprioceptive"] / 3


@pytest.mark.parametrize("payload_kg", [0.0, 300.0, 500.0])
def test_the_weighing_finds_the_payload_from_the_hold_pressures(payload_kg):
    """``loop.calibration.payload_weighed`` on an exact model: at rest at
    the start pose, the cylinders' hold pressures (set from Drake's
    gravity torque of the loaded plant) weigh the payload the model lacks
    to 1e-6 kg, and the torque the block then adds is what Drake's loaded
    plant needs beyond the unloaded one to hold still."""
    text = (", loop: {calibration: {model_errors: {mass_error: 0.0, "
            "friction_error: 0.0}, payload_weighed: true}}")
    if payload_kg:
        text += ", arm: {payload: {mass_kg: %r}}" % payload_kg
    scenario = _hydraulic(text)
    loop = build_closed_loop(scenario, log=False)
    context = loop.diagram.CreateDefaultContext()
    set_actuation_state(scenario, loop, context, loop.q0)
    weighing = loop.payload_weighing
    q = np.array([loop.q0[j.position_start()] for j in loop.arm.joints])
    pressures = np.concatenate([
        c.GetOutputPort("pressures").Eval(c.GetMyContextFromRoot(context))
        for c in loop.cylinders])
    own = weighing.GetMyContextFromRoot(context)
    assert weighing.weigh(own, q, pressures) == pytest.approx(
        payload_kg, abs=1e-6)
    # Weighed: the block's state as its first update leaves it.
    own.SetDiscreteState(np.array([1.0, payload_kg]))
    weighing.GetInputPort("joint_state").FixValue(
        own, np.concatenate([q, np.zeros(6)]))
    added = weighing.GetOutputPort("torque").Eval(own)
    loaded, _ = hold_torques(loop.plant, loop.arm, loop.q0)
    np.testing.assert_allclose(added, loaded - _unloaded_hold(), rtol=1e-9,
                               atol=1e-6)


@functools.cache
def _unloaded_hold():
    """The torques that hold ``hydraulic``'s arm, without a payload, still
    at its start pose (Drake's plant)."""
    bare = build_closed_loop(_hydraulic(), log=False)
    return hold_torques(bare.plant, bare.arm, bare.q0)[0]


def test_weighing_is_refused_where_it_cannot_weigh():
    for text, field in (
            (", loop: {calibration: {payload_known: true, "
             "payload_weighed: true}}", "payload_weighed"),
            (", actuation: {kind: torque}, loop: {calibration: "
             "{payload_weighed: true}}", "payload_weighed")):
        with pytest.raises(ScenarioError, match=field):
            _hydraulic(text)
