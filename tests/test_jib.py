"""The jib's compliant joint (docs/arm.md §5): the split keeps the rigid
arm's dynamics, the sag is gravity torque over stiffness, the mode has
its frequency, the encoders and the controller do not see it, and with
``arm.flexibility`` off nothing changes."""

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator

from drake_vio.arm import add_hydraulic_arm
from drake_vio.diagram import _IK_GUESS, build_closed_loop
from drake_vio.jib import (
    JIB_FLEX_POSITION_M,
    FlexibilityConfig,
    JibCompliance,
    add_flexible_hydraulic_arm,
    compliance_for,
    effective_inertia,
    jib_spring,
    split_jib_inertia,
    static_sag,
    with_flex,
)
from drake_vio.scenario import load_scenario
from drake_vio.trajectory import SquareConfig, SquareTrajectory
from drake_vio.validation import ScenarioError

FOUR_HZ = FlexibilityConfig(mode_hz=4.0, damping_ratio=0.02)
CONFIGURATIONS = [_IK_GUESS, np.array([0.3, 0.4, -0.9, 0.5, -0.7, 1.0]),
                  np.array([-1.0, 1.2, -2.2, -2.0, 1.5, -0.4])]


def _plants(compliance=None, time_step=0.0):
    rigid = MultibodyPlant(0.0)
    rigid_arm = add_hydraulic_arm(rigid)
    rigid.Finalize()
    flexible = MultibodyPlant(time_step)
    flexible_arm = add_flexible_hydraulic_arm(flexible, compliance)
    flexible.Finalize()
    return rigid, rigid_arm, flexible, flexible_arm


def _start_pose():
    return SquareTrajectory(SquareConfig()).motion(0.0)[0]


def test_the_split_is_exact_on_a_linear_density():
    """Both parts' masses, moments and inertias add up to the whole (the
    parallel-axis theorem by hand)."""
    mass, com, diag, length = 64.0, 0.9, (0.35, 21.55, 21.47), 2.0
    inner, outer = split_jib_inertia(mass, com, diag, length,
                                     JIB_FLEX_POSITION_M)
    assert inner[0] + outer[0] == pytest.approx(mass)
    coms = (inner[1], outer[1] + JIB_FLEX_POSITION_M)
    assert (inner[0] * coms[0] + outer[0] * coms[1]) / mass == (
        pytest.approx(com))
    for axis in range(3):
        total = sum(part[2][axis] + (part[0] * (c - com) ** 2
                                     if axis else 0.0)
                    for part, c in zip((inner, outer), coms, strict=True))
        assert total == pytest.approx(diag[axis], rel=1e-12)


def test_the_flexible_arm_at_zero_is_the_rigid_arm():
    """With jib_flex = 0: the same tool pose, M(q) and τ_g(q) on the six
    joints (Drake's, for both plants), the same total mass."""
    rigid, rigid_arm, flexible, arm = _plants()
    assert flexible.num_positions() == 7 and rigid.num_positions() == 6
    assert flexible.num_actuators() == rigid.num_actuators() == 6
    rc, fc = rigid.CreateDefaultContext(), flexible.CreateDefaultContext()
    v = [j.velocity_start() for j in arm.joints]
    for q in CONFIGURATIONS:
        rigid.SetPositions(rc, q)
        flexible.SetPositions(fc, with_flex(flexible, arm, q, 0.0))
        np.testing.assert_allclose(
            flexible.CalcMassMatrix(fc)[np.ix_(v, v)],
            rigid.CalcMassMatrix(rc), atol=1e-9)
        np.testing.assert_allclose(
            flexible.CalcGravityGeneralizedForces(fc)[v],
            rigid.CalcGravityGeneralizedForces(rc), atol=1e-9)
        for a, b in ((rigid_arm.tool_frame, arm.tool_frame),
                     (rigid_arm.imu_frame, arm.imu_frame)):
            X_r = rigid.CalcRelativeTransform(rc, rigid.world_frame(), a)
            X_f = flexible.CalcRelativeTransform(fc, flexible.world_frame(),
                                                 b)
            np.testing.assert_allclose(X_f.GetAsMatrix4(),
                                       X_r.GetAsMatrix4(), atol=1e-12)
    assert flexible.CalcTotalMass(fc) == pytest.approx(
        rigid.CalcTotalMass(rc), rel=1e-12)


def test_stiffness_and_damping_from_the_mode():
    """k = ω²I, d = 2ζωI; the built spring and damping are those."""
    jib = compliance_for(FOUR_HZ, _start_pose(), _IK_GUESS)
    omega = 2 * np.pi * 4.0
    assert jib.stiffness_nm_per_rad == pytest.approx(
        omega ** 2 * jib.inertia_kgm2)
    assert jib.damping_nms_per_rad == pytest.approx(
        2 * 0.02 * omega * jib.inertia_kgm2)
    assert (jib.mode_hz, jib.damping_ratio) == pytest.approx((4.0, 0.02))
    # The inertia outboard of the joint, by hand from Drake's bodies: at
    # least the wrist and gripper (130 kg) at ≥ 1.3 m.
    assert 130 * 1.3 ** 2 < jib.inertia_kgm2 < 200 * 2.2 ** 2
    _, _, plant, arm = _plants(jib)
    assert jib_spring(plant, arm).default_stiffness() == (
        jib.stiffness_nm_per_rad)
    assert arm.flex_joint.default_damping() == jib.damping_nms_per_rad
    given = JibCompliance.of(FlexibilityConfig(
        stiffness_nm_per_rad=2e5, damping_nms_per_rad=300.0), 400.0)
    assert given.mode_hz == pytest.approx(np.sqrt(2e5 / 400) / (2 * np.pi))


def test_the_static_sag_is_gravity_torque_over_stiffness():
    """The sag at rest: θ = τ_g/k to first order, τ_g the moment of the
    outboard bodies' weights about the joint's axis by hand (their masses
    and centres of mass from Drake); and Drake's full dynamics (spring
    element, gravity, the six joints held by their gravity torque) has no
    acceleration there."""
    jib = compliance_for(FOUR_HZ, _start_pose(), _IK_GUESS)
    _, _, plant, arm = _plants(jib)
    context = plant.CreateDefaultContext()
    q = with_flex(plant, arm, _IK_GUESS, 0.0)
    theta = static_sag(plant, arm, q, jib.stiffness_nm_per_rad)
    assert -0.02 < theta < -0.002  # it sags, by about g/(ω² r)
    plant.SetPositions(context, q)
    joint_frame = arm.flex_joint.frame_on_child()
    X_WJ = plant.CalcRelativeTransform(context, plant.world_frame(),
                                       joint_frame)
    axis = X_WJ.rotation().multiply(np.array([0.0, -1.0, 0.0]))
    g = plant.gravity_field().gravity_vector()
    outboard = plant.GetBodiesKinematicallyAffectedBy(
        [arm.flex_joint.index()])
    torque = 0.0
    for index in outboard:
        body = plant.get_body(index)
        p = body.EvalPoseInWorld(context).multiply(body.default_com())
        torque += axis @ np.cross(p - X_WJ.translation(),
                                  body.default_mass() * g)
    first_order = torque / jib.stiffness_nm_per_rad
    assert theta == pytest.approx(first_order, rel=3 * abs(theta))
    assert theta != pytest.approx(first_order, rel=1e-9)  # (not linear)
    q[arm.flex_joint.position_start()] = theta
    plant.SetPositions(context, q)
    hold = -plant.CalcGravityGeneralizedForces(context)
    plant.get_actuation_input_port().FixValue(
        context, hold[[j.velocity_start() for j in arm.joints]])
    vdot = plant.EvalTimeDerivatives(context).CopyToVector()[7:]
    np.testing.assert_allclose(vdot, 0.0, atol=1e-9)
    q[arm.flex_joint.position_start()] = 0.0  # the unsprung jib falls
    plant.SetPositions(context, q)
    vdot = plant.EvalTimeDerivatives(context).CopyToVector()[7:]
    assert abs(vdot[arm.flex_joint.velocity_start()]) > 1.0


def test_the_mode_has_its_frequency():
    """Free vibration with the six joints locked (Drake's SAP plant, 0.1
    ms steps, no damping): the period is 1/mode_hz within 1 %."""
    config = FlexibilityConfig(mode_hz=4.0, damping_ratio=0.0)
    jib = compliance_for(config, _start_pose(), _IK_GUESS)
    _, _, plant, arm = _plants(jib, time_step=1e-4)
    q = with_flex(plant, arm, _IK_GUESS, 0.0)
    theta = static_sag(plant, arm, q, jib.stiffness_nm_per_rad)
    simulator = Simulator(plant)
    context = simulator.get_mutable_context()
    q[arm.flex_joint.position_start()] = theta + 0.002
    plant.SetPositions(context, q)
    plant.get_actuation_input_port().FixValue(context, np.zeros(6))
    for joint in arm.joints:
        joint.Lock(context)
    times, angles = [], []
    for k in range(1, 801):
        simulator.AdvanceTo(k * 1e-3)
        times.append(k * 1e-3)
        angles.append(plant.GetPositions(context)[
            arm.flex_joint.position_start()] - theta)
    angles = np.array(angles)
    up = np.flatnonzero((angles[:-1] < 0) & (angles[1:] >= 0))
    crossings = [times[i] - angles[i] * 1e-3 / (angles[i + 1] - angles[i])
                 for i in up]
    period = np.diff(crossings).mean()
    assert 1.0 / period == pytest.approx(4.0, rel=0.01)
    assert effective_inertia(plant, arm, q) == pytest.approx(
        jib.inertia_kgm2, rel=1e-3)


@pytest.mark.parametrize("text, message", [
    ("{mode_hz: 4}", "arm.flexibility: give exactly one of damping_ratio"),
    ("{mode_hz: 4, stiffness_nm_per_rad: 1e5, damping_ratio: 0.1}",
     "arm.flexibility: give exactly one of mode_hz"),
    ("{mode_hz: 0.1, damping_ratio: 0.1}", "arm.flexibility.mode_hz must be"),
    ("{stiffness_nm_per_rad: 0, damping_ratio: 0.1}",
     "arm.flexibility.stiffness_nm_per_rad must be in (0"),
    ("{mode_hz: 4, damping_ratio: -0.1}",
     "arm.flexibility.damping_ratio must be in [0"),
    ("{damping_nms_per_rad: 10}", "arm.flexibility.damping_nms_per_rad "
     "needs"),
    ("{mode_hz: 4, damping_ratio: 0.1, position_m: 2.0}",
     "arm.flexibility.position_m must be in [0.1, 1.9]"),
    ("{position_m: 1.0}", "arm.flexibility.position_m needs"),
    ("{mode_hz: 4, damping_ratio: 0.1, bogus: 1}",
     "unknown scenario field 'arm.flexibility.bogus'"),
])
def test_bad_flexibility_is_one_line_naming_the_field(text, message):
    with pytest.raises(ScenarioError) as error:
        load_scenario(text=f"arm: {{flexibility: {text}}}")
    assert str(error.value).startswith(message), str(error.value)
    assert "\n" not in str(error.value)


def test_a_too_soft_jib_is_refused_by_name():
    scenario = load_scenario(text="arm: {flexibility: {stiffness_nm_per_rad: "
                             "1000, damping_ratio: 0.05}}")
    with pytest.raises(ScenarioError, match="arm.flexibility: the jib sags"):
        build_closed_loop(scenario, log=False)


def test_the_flexible_loop_hides_the_joint_and_starts_at_rest():
    """The encoders measure six joints, the controller's model has six;
    the run starts at the sag with the true tool on the path, and before
    the law engages the jib barely moves (no jolt)."""
    from drake_vio.simulate import metrics, series, simulate
    scenario = load_scenario(name="hydraulic", text=(
        "{duration: 1.0, arm: {flexibility: {mode_hz: 4, damping_ratio: "
        "0.02}}}"))
    handles, data, wall, status = simulate(scenario, progress=False)
    plant, arm = handles.plant, handles.arm
    assert plant.num_positions() == 7
    assert handles.encoders.GetInputPort("state").size() == 12
    controller_state = handles.controller.GetInputPort("joint_state")
    assert controller_state.size() == 12
    assert data["state"][1].shape[1] == 12
    sag = handles.q0[arm.flex_joint.position_start()]
    theta = data["jib_deflection"][1][:, 0]
    # (what moves it: the hold's 5 % mass error and the encoder noise; a
    # start at θ = 0 would swing it by 2·|sag|)
    assert np.abs(theta - sag).max() < 0.1 * abs(sag)
    s = series(scenario, handles, data)
    assert s["tracking_position_m"][0] < 1e-6  # the bent tool on the path
    m = metrics(scenario, handles, data, wall, s, status)
    assert m["status"] == "ok"
    assert m["arm"]["start_deflection_mm"] == pytest.approx(
        1e3 * s["tool_deflection_m"][0])
    assert 10.0 < m["arm"]["start_deflection_mm"] < 25.0  # ≈ g/ω² = 15.5


# The 2c47d46 (before arm.flexibility) start of the paper scenario and a
# 3.5 s paper run's figures: with flexibility off they are unchanged (the
# whole metrics of paper, realistic and hydraulic 3.5 s runs were compared
# bit for bit when this was written, docs/arm.md §5).
_PAPER_Q0 = [-4.408938615936504e-28, 0.9579275539249149, -1.3495513283490845,
             6.38182010804761e-25, 1.1791725523707268, -4.5985845629187926e-24]


def test_flexibility_off_changes_nothing():
    from drake_vio.simulate import metrics, series, simulate
    scenario = load_scenario(text="{duration: 3.5}")
    assert not scenario.arm.flexibility.enabled
    handles, data, wall, status = simulate(scenario, progress=False)
    assert handles.plant.num_positions() == 6
    assert handles.jib is None and handles.arm.flex_joint is None
    assert "jib_deflection" not in data
    np.testing.assert_allclose(handles.q0, _PAPER_Q0, rtol=0, atol=1e-15)
    m = metrics(scenario, handles, data, wall,
                series(scenario, handles, data), status)
    assert "arm" not in m
    assert m["tracking"]["rms_position_error_m"] == pytest.approx(
        1.7449888430084181e-06, rel=1e-9)
    assert m["observer"]["rms_position_error_m"] == pytest.approx(
        1.0096850414643702e-07, rel=1e-9)


def test_the_joint_may_sit_elsewhere_on_the_jib():
    """``position_m``: the split there keeps the rigid arm (M, τ_g at 0)
    and the mode's frequency is still k = ω²·M_ff there."""
    config = FlexibilityConfig(mode_hz=4.0, damping_ratio=0.02,
                               position_m=1.9)
    jib = compliance_for(config, _start_pose(), _IK_GUESS)
    default = compliance_for(FOUR_HZ, _start_pose(), _IK_GUESS)
    assert jib.position_m == 1.9 and default.position_m == (
        pytest.approx(2.0 / 3.0))
    assert jib.inertia_kgm2 < default.inertia_kgm2
    rigid, _, plant, arm = _plants(jib)
    assert arm.flex_joint.frame_on_parent().GetFixedPoseInBodyFrame() \
        .translation()[0] == pytest.approx(1.9)
    rc, fc = rigid.CreateDefaultContext(), plant.CreateDefaultContext()
    rigid.SetPositions(rc, _IK_GUESS)
    plant.SetPositions(fc, with_flex(plant, arm, _IK_GUESS, 0.0))
    v = [j.velocity_start() for j in arm.joints]
    np.testing.assert_allclose(plant.CalcMassMatrix(fc)[np.ix_(v, v)],
                               rigid.CalcMassMatrix(rc), atol=1e-9)
    assert jib.stiffness_nm_per_rad == pytest.approx(
        (2 * np.pi * 4.0) ** 2 * jib.inertia_kgm2)
