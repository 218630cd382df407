"""The cylinder friction against Petrović & Mattila's Zhu–Piedboeuf
regressor, written out here as their Simulink model's
``frictionRegressor`` function and parameter vector (docs/hydraulics.md
§2), and the bristle state's response against the closed-form solution
of its equation."""

import math
from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from drake_vio.actuation.config import ActuationConfig, CylinderFriction
from drake_vio.actuation.cylinder import CylinderModel, HydraulicCylinder
from drake_vio.scenario import load_scenario
from drake_vio.validation import ScenarioError
from tests.hydraulic_rig import Q_SQUARE

# initializeFrictionData.m (frictionRS1): z_ss, δ₁, F_C±, k0, b±, F_S±;
# φ_v = 5 is the regressor's phivp/phivn (the file's phiv = 10 is not
# read by the model).
Z_SS, DELTA1, PHI_V = 0.0005, 30000.0, 5.0
THETA = np.array([4000.0, 4000.0, 0.0, 3000.0, 3000.0, 0.0, 0.0])


def _step(x):
    return 1.0 if x > 0 else 0.0


def _g(z, zss):
    return 1.0 if z >= zss else (0.0 if z <= 0 else z / zss)


def _phi_f(f, delta):
    return f / (1 + delta * abs(f))


def _regressor(v, z, fade, force_demand=0.0):
    """Yf of their frictionRegressor(v, z, L, Fd, friction)."""
    return np.array([
        (1 - fade) * _g(z, Z_SS) * _step(z),
        -(1 - fade) * _g(-z, Z_SS) * _step(-z),
        1 - fade,
        (1 - fade) * _step(v) * PHI_V * v,
        (1 - fade) * _step(-v) * PHI_V * v,
        _step(force_demand) * fade * _phi_f(force_demand, 1.0),
        _step(-force_demand) * fade * _phi_f(force_demand, 1.0)])


def _fade(speed):
    """Their L: 1/(1 + (δ₁·v̄)³)."""
    return 1.0 / (1.0 + (DELTA1 * speed) ** 3)


MODEL = CylinderModel(ActuationConfig(kind="hydraulic"), "lift")


def test_the_defaults_are_petrovic_s_constants():
    friction = CylinderFriction()
    assert friction.model == "zhu_piedboeuf"
    assert (friction.bristle_m, friction.fade_s_per_m,
            friction.viscous_gain) == (Z_SS, DELTA1, PHI_V)
    assert (friction.coulomb_n, friction.viscous_n_s_per_m) == (4000.0,
                                                                 3000.0)


@pytest.mark.parametrize("v", [-0.2, -0.005, -2e-5, 0.0, 1e-5, 3.3e-5,
                               0.0005, 0.005, 0.05])
@pytest.mark.parametrize("z", [-7e-4, -Z_SS, -1e-4, 0.0, 2e-4, Z_SS, 9e-4])
@pytest.mark.parametrize("speed", [0.0, 1e-5, 3.3e-5, 1e-4, 0.01])
def test_the_force_is_their_regressor_times_their_parameters(v, z, speed):
    expected = float(_regressor(v, z, _fade(speed)) @ THETA)
    got = MODEL.friction(v, z / Z_SS, speed)
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-9)


def test_at_5_mm_s_it_is_full_coulomb_where_tanh_gives_76_percent():
    v = 0.005
    zhu = MODEL.friction(v)
    assert zhu == pytest.approx(float(_regressor(v, Z_SS, _fade(v))
                                      @ THETA), rel=1e-12)
    assert zhu == pytest.approx(4000.0 + 5 * 3000.0 * v, rel=1e-6)
    tanh = CylinderModel(ActuationConfig(
        kind="hydraulic", friction=CylinderFriction(model="tanh")), "lift")
    coulomb_share = (tanh.friction(v) - 3000.0 * v) / 4000.0
    assert coulomb_share == pytest.approx(math.tanh(1.0), abs=1e-12)
    assert 0.76 < coulomb_share < 0.77
    # At rest their model carries no friction at all (L = 1).
    assert MODEL.friction(0.0, 0.7, 0.0) == 0.0


def _constant_speed_run(xdot, duration):
    """The lift cylinder block alone, its joint moving at the constant
    speed that gives the piston ``xdot`` (the state input held, so the
    stroke stays put), spool closed; RK3 with tight error control. Returns
    (t, friction force = pressure force − applied force)."""
    config = ActuationConfig(kind="hydraulic")
    builder = DiagramBuilder()
    cylinder = builder.AddSystem(HydraulicCylinder(config, "lift", 1, 6))
    qdot = np.zeros(6)
    qdot[1] = xdot / cylinder.model.lever(Q_SQUARE[1])
    state = builder.AddSystem(ConstantVectorSource(
        np.concatenate([Q_SQUARE, qdot])))
    command = builder.AddSystem(ConstantVectorSource([0.0]))
    builder.Connect(state.get_output_port(), cylinder.GetInputPort("state"))
    builder.Connect(command.get_output_port(),
                    cylinder.GetInputPort("spool_command"))
    force = LogVectorOutput(cylinder.GetOutputPort("force"), builder, 1e-3)
    pressures = LogVectorOutput(cylinder.GetOutputPort("pressures"),
                                builder, 1e-3)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(
        integration_scheme="runge_kutta3", max_step_size=1e-3,
        accuracy=1e-9, use_error_control=True), simulator)
    context = simulator.get_mutable_context()
    cylinder.set_state(cylinder.GetMyMutableContextFromRoot(context), 0.0,
                       cylinder.model.hold_pressures(0.0))
    simulator.AdvanceTo(duration)
    f = force.FindLog(context)
    p = pressures.FindLog(context).data()
    pressure_force = p[0] * config.lift.area_a - p[1] * config.lift.area_b
    return f.sample_times(), pressure_force - f.data()[0]


@pytest.mark.parametrize(("xdot", "duration"), [(0.005, 1.0), (-0.02, 0.3)])
def test_the_bristle_state_follows_its_closed_form(xdot, duration):
    """From rest at a constant speed: z = z_ss·(1 − e^{−|v|t/z_ss}) sign v
    and v̄ = |v|(1 − e^{−10 t}) solve their equations; the force is the
    regressor's at those states."""
    t, friction = _constant_speed_run(xdot, duration)
    sign = math.copysign(1.0, xdot)
    for k in range(1, len(t), 7):
        z = Z_SS * (1 - math.exp(-abs(xdot) * t[k] / Z_SS)) * sign
        speed = abs(xdot) * (1 - math.exp(-10.0 * t[k]))
        expected = float(_regressor(xdot, z, _fade(speed)) @ THETA)
        assert friction[k] == pytest.approx(expected, rel=1e-5, abs=1e-3)
    # It has reached the sliding friction by the end.
    assert abs(friction[-1]) == pytest.approx(
        4000.0 + 15000.0 * abs(xdot), rel=1e-3)


def test_the_tanh_option_is_today_s_model():
    config = ActuationConfig(kind="hydraulic")
    config.friction = replace(config.friction, model="tanh")
    model = CylinderModel(config, "tilt")
    for v in (-0.1, -0.003, 0.0, 0.002, 0.04):
        assert model.friction(v) == 4000.0 * math.tanh(v / 0.005) + 3000 * v


def test_bad_friction_fields_name_the_field():
    for text, field in (
            ("{actuation: {friction: {model: stribeck}}}",
             "actuation.friction.model"),
            ("{actuation: {friction: {bristle_m: 0}}}",
             "actuation.friction.bristle_m"),
            ("{actuation: {friction: {bristle_m: 2e-4}}}",
             "actuation.friction.bristle_m"),
            ("{actuation: {friction: {fade_s_per_m: -1}}}",
             "actuation.friction.fade_s_per_m"),
            ("{actuation: {friction: {viscous_gain: -2}}}",
             "actuation.friction.viscous_gain"),
            ("{actuation: {friction: {fade_filter_rad_s: 1e4}}}",
             "actuation.friction.fade_filter_rad_s")):
        with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
            load_scenario(text=text)
