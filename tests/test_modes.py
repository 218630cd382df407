"""The coupled modes (drake_vio/modes.py, docs/hydraulics.md §10) against
a separate linearisation: the undamped modes of M_ff·q̈ = −K·q with Drake's
mass matrix over the free joints and K the oil columns' stiffness
β(A_A²/V_A + A_B²/V_B)·(∂x/∂q)² less the pressure force's geometric term
F·∂²x/∂q², gravity's stiffness (central differences of Drake's gravity
torques) and the jib's spring."""

import numpy as np
import pytest
from pydrake.multibody.tree import SpatialInertia, UnitInertia

from drake_vio.actuation.config import CYLINDER_JOINTS
from drake_vio.arm import JOINT_NAMES
from drake_vio.cli import main
from drake_vio.jib import jib_spring
from drake_vio.modes import (
    build_open_loop,
    modes_hz,
    modes_of,
    rest_positions,
)
from drake_vio.scenario import load_scenario

FLEXIBLE = "{arm: {flexibility: {mode_hz: 4, damping_ratio: 0.02}}}"


def _closed_form_hz(loop, scenario, prepare=None):
    plant, arm = loop.plant, loop.arm
    context = plant.CreateDefaultContext()
    if prepare is not None:
        prepare(plant, context)
    q0 = rest_positions(loop, context)
    plant.SetPositions(context, q0)
    if arm.flex_joint is not None:  # an equilibrium: the spring holds
        v = arm.flex_joint.velocity_start()
        assert jib_spring(plant, arm).default_stiffness() * q0[
            arm.flex_joint.position_start()] == pytest.approx(
            plant.CalcGravityGeneralizedForces(context)[v], rel=1e-9)
    qi = [j.position_start() for j in loop.free]
    vi = [j.velocity_start() for j in loop.free]
    mass = plant.CalcMassMatrix(context)[np.ix_(vi, vi)]
    stiffness = np.zeros((len(qi), len(qi)))
    h = 1e-6
    for col, i in enumerate(qi):
        torques = []
        for sign in (1, -1):
            q = q0.copy()
            q[i] += sign * h
            plant.SetPositions(context, q)
            torques.append(plant.CalcGravityGeneralizedForces(context)[vi])
        stiffness[:, col] -= (torques[0] - torques[1]) / (2 * h)
    plant.SetPositions(context, q0)
    hold = -plant.CalcGravityGeneralizedForces(context)
    actuation = scenario.actuation
    for cylinder in loop.cylinders:
        model = cylinder.model
        joint = arm.joints[JOINT_NAMES.index(model.joint)]
        k = [j.index() for j in loop.free].index(joint.index())
        c = actuation.cylinder(model.joint)
        q = q0[joint.position_start()]
        x = model.stroke(q)
        lever = (model.stroke(q + h) - model.stroke(q - h)) / (2 * h)
        curvature = (model.stroke(q + 1e-4) - 2 * x
                     + model.stroke(q - 1e-4)) / 1e-8
        area_a = np.pi * c.bore_m ** 2 / 4
        area_b = area_a - np.pi * c.rod_m ** 2 / 4
        v_a = c.dead_volume_a_m3 + area_a * x
        v_b = c.dead_volume_b_m3 + area_b * (c.stroke_m - x)
        force = hold[joint.velocity_start()] / lever
        stiffness[k, k] += (actuation.bulk_modulus_pa
                            * (area_a ** 2 / v_a + area_b ** 2 / v_b)
                            * lever ** 2 - force * curvature)
    if arm.flex_joint is not None:
        k = [j.index() for j in loop.free].index(arm.flex_joint.index())
        stiffness[k, k] += jib_spring(plant, arm).default_stiffness()
    omega2 = np.linalg.eigvals(np.linalg.solve(mass, stiffness))
    return np.sort(np.sqrt(omega2.real)) / (2 * np.pi)


def _payload(arm, mass_kg):
    """``prepare`` for modes_of: a point mass at the tool point, added to
    the gripper body's spatial inertia (a payload in this test only)."""
    def prepare(plant, context):
        body = arm.gripper_body
        # T is a frame of its own body, welded to the gripper G.
        p_GT = plant.CalcRelativeTransform(
            context, body.body_frame(), arm.tool_frame).translation()
        inertia = body.CalcSpatialInertiaInBodyFrame(context)
        inertia += SpatialInertia(mass_kg, p_GT, UnitInertia.PointMass(p_GT))
        body.SetSpatialInertiaInBodyFrame(context, inertia)
    return prepare


@pytest.mark.parametrize("text", [None, FLEXIBLE])
def test_the_modes_match_a_separate_linearisation(text):
    scenario = load_scenario(name="hydraulic", text=text)
    loop = build_open_loop(scenario)
    modes = modes_of(loop)
    expected = _closed_form_hz(loop, scenario)
    assert len(modes) == len(expected) == len(loop.free)
    for mode, hz in zip(modes, expected, strict=True):
        assert mode.frequency_hz == pytest.approx(hz, rel=0.02)
    if text is None:
        # Each oil column alone is near 3.1 / 4.2 Hz (docs/hydraulics.md
        # §6); coupled through the arm they split to 2.6 and 8.0 Hz.
        assert 2.3 < modes[0].frequency_hz < 2.9
        assert 7.5 < modes[1].frequency_hz < 8.5
    else:
        # The "4 Hz jib" with the oil columns: 2.2, 6.3 and 46 Hz.
        assert [round(m.frequency_hz, 1) for m in modes] == [2.2, 6.3, 46.1]


@pytest.mark.parametrize("text", [None, FLEXIBLE])
def test_with_a_500_kg_payload_the_modes_drop(text):
    scenario = load_scenario(name="hydraulic", text=text)
    loop = build_open_loop(scenario)
    prepare = _payload(loop.arm, 500.0)
    bare = modes_of(loop)
    loaded = modes_of(loop, prepare)
    expected = _closed_form_hz(loop, scenario, prepare)
    for mode, hz, before in zip(loaded, expected, bare, strict=True):
        assert mode.frequency_hz == pytest.approx(hz, rel=0.02)
        assert mode.frequency_hz < 0.995 * before.frequency_hz
    # The oil-column modes drop by more than a fifth.
    for mode, before in zip(loaded[:2], bare[:2], strict=True):
        assert mode.frequency_hz < 0.8 * before.frequency_hz


def test_torque_actuation_has_the_jib_mode_alone():
    """Every joint held: the jib's own mode, the 4 Hz it was built for
    (k = ω²·M_ff at the unsagged pose; gravity's stiffness at the sagged
    start adds 0.2 %)."""
    scenario = load_scenario(name="realistic", text=FLEXIBLE)
    loop = build_open_loop(scenario)
    (mode,) = modes_of(loop)
    (hz,) = _closed_form_hz(loop, scenario)
    assert mode.frequency_hz == pytest.approx(hz * np.sqrt(1 - 0.02 ** 2),
                                              rel=1e-3)
    assert mode.frequency_hz == pytest.approx(4.0, rel=0.01)
    assert mode.damping_ratio == pytest.approx(0.02, rel=0.01)
    assert modes_hz(load_scenario(name="realistic")) == []


def test_the_modes_command_prints_them(capsys):
    assert main(["modes", "--scenario-name", "hydraulic",
                 "--scenario-text", FLEXIBLE]) == 0
    out = capsys.readouterr().out
    assert "46.1" in out and "jib_flex" in out
    assert main(["modes", "--scenario-text", "{actuation: {kind: x}}"]) == 2
    assert "actuation.kind" in capsys.readouterr().err


def test_the_cylinder_joints_are_the_free_ones():
    loop = build_open_loop(load_scenario(name="hydraulic"))
    assert [j.name() for j in loop.free] == list(CYLINDER_JOINTS)


@pytest.mark.slow
def test_metrics_carry_the_modes():
    from scenario_runs import run_metrics
    m = run_metrics("{duration: 0.3}", name="hydraulic")
    expected = [mode.frequency_hz for mode in modes_of(build_open_loop(
        load_scenario(name="hydraulic")))]
    assert m["arm"]["modes_hz"] == pytest.approx(expected, rel=1e-12)
    assert len(m["arm"]["modes_hz"]) == 2


def test_the_scenario_payload_is_in_the_modes_plant():
    """``arm.payload`` (a body welded at the tool) gives the rigid arm the
    modes of the same mass added to the gripper as a point mass by hand
    (``_payload``), and so drops them."""
    scenario = load_scenario(name="hydraulic",
                             text="{arm: {payload: {mass_kg: 500}}}")
    loaded = modes_of(build_open_loop(scenario))
    bare_loop = build_open_loop(load_scenario(name="hydraulic"))
    by_hand = modes_of(bare_loop, _payload(bare_loop.arm, 500.0))
    bare = modes_of(bare_loop)
    for mode, hand, before in zip(loaded, by_hand, bare, strict=True):
        assert mode.frequency_hz == pytest.approx(hand.frequency_hz,
                                                  rel=1e-6)
        assert mode.frequency_hz < 0.8 * before.frequency_hz
