"""The mobile valve circuit's options (``actuation.valve``,
docs/hydraulics.md §3a) against their definitions in closed form: the
overlap, the pressure compensator, the counterbalance valve, the pump's
flow limit, the make-up check valve from the return line; the force
loop's inversion with each on; the shipped hydraulic_mobile scenario."""

import math
from dataclasses import replace

import numpy as np
import pytest

from drake_vio.actuation.config import BAR, ActuationConfig, ValveParams
from drake_vio.actuation.cylinder import CylinderModel
from drake_vio.actuation.force_control import valve_command, with_deadband
from drake_vio.scenario import load_scenario
from drake_vio.validation import ScenarioError

Q_N = 100 / 60e3  # m³/s at 70 bar [S]
C = Q_N / math.sqrt(70e5)


def _model(joint="lift", **valve):
    config = ActuationConfig(kind="hydraulic",
                             valve=replace(ValveParams(), **valve))
    return CylinderModel(config.validate(), joint)


def test_the_defaults_are_petrovic_s_circuit():
    valve = ValveParams()
    assert valve.deadband == 0.0
    assert not valve.pressure_compensated and not valve.counterbalance
    assert valve.pump_flow_l_min is None
    plain = _model()
    # No option changes a flow: the orifice law of docs/hydraulics.md §3.
    for u in (-0.7, -0.05, 0.0, 0.02, 0.4, 1.0):
        q_a = plain.flows(u, 90e5, 40e5)[0]
        if u >= 0:
            expected = C * u * (100e5 / ((100e5) ** 2 + 1e10) ** 0.25)
        else:
            expected = C * u * (80e5 / ((80e5) ** 2 + 1e10) ** 0.25)
        assert q_a == pytest.approx(expected, rel=1e-12)


def test_the_overlap_passes_nothing_inside_it_and_full_flow_at_the_end():
    model = _model(deadband=0.15)
    p_a, p_b = model.p_s - 70e5, model.p_r + 70e5
    for u in (-0.15, -0.1, 0.0, 0.1, 0.15):
        assert model.flows(u, p_a, p_b)[:4] == (0.0, 0.0, 0.0, 0.0)
    assert model.flows(1.0, p_a, p_b)[0] == pytest.approx(Q_N, rel=1e-4)
    half = 0.15 + 0.85 / 2
    assert model.flows(half, p_a, p_b)[0] == pytest.approx(Q_N / 2,
                                                            rel=1e-4)
    # The force loop's command adds the overlap back.
    for u in (-0.6, -0.01, 0.0, 0.3, 1.0):
        assert model.opening(with_deadband(model, u)) == pytest.approx(
            u, abs=1e-15)


def test_the_compensator_holds_the_meter_in_flow_against_the_load():
    model = _model(pressure_compensated=True, compensator_margin_bar=14.0)
    at_margin = C * 0.5 * math.sqrt(14e5)
    for p_a in (60e5, 120e5, 170e5):  # supply 190 bar: drops 130-20 bar
        q_a, q_b = model.flows(0.5, p_a, 50e5)[:2]
        assert q_a == pytest.approx(at_margin, rel=2e-3)
        # The meter-out edge is not compensated.
        assert -q_b == pytest.approx(C * 0.5 * math.sqrt(40e5), rel=1e-3)
    # Less drop than the margin: the orifice alone.
    assert model.flows(0.5, 180e5, 50e5)[0] == pytest.approx(
        C * 0.5 * math.sqrt(10e5), rel=1e-2)


def test_the_counterbalance_valve_holds_the_load_until_piloted():
    model = _model(counterbalance=True, counterbalance_setting_bar=210.0,
                   counterbalance_pilot_ratio=3.0,
                   counterbalance_span_bar=20.0)
    plain = _model()
    p_a = 100e5
    # Lowering (u < 0: supply → B, A → return): no flow out of A below
    # p_A + 3 p_B = 210 bar, all of it 20 bar above, linear between.
    for p_b, share in ((30e5, 0.0), (36e5, 0.0), (40e5, 0.5), (45e5, 1.0),
                       (60e5, 1.0)):
        assert model.flows(-0.3, p_a, p_b)[0] == pytest.approx(
            share * plain.flows(-0.3, p_a, p_b)[0], rel=1e-12, abs=0.0)
        # The rod side is fed as without it.
        assert model.flows(-0.3, p_a, p_b)[1] == plain.flows(-0.3, p_a,
                                                             p_b)[1]
    # Lifting: flow into A passes its check valve.
    assert model.flows(0.3, p_a, 20e5) == plain.flows(0.3, p_a, 20e5)


def test_the_pump_limit_caps_the_meter_in_flow():
    model = _model(pump_flow_l_min=40.0)
    cap = 40 / 60e3
    for u in (0.2, 0.6, 1.0):
        assert 0.0 < model.flows(u, 20e5, 20e5)[0] < cap
        assert 0.0 < model.flows(-u, 20e5, 20e5)[1] < cap
    assert model.flows(1.0, 20e5, 20e5)[0] > 0.99 * cap
    # Far below the cap, the valve's own flow.
    small = model.flows(0.01, 120e5, 50e5)[0]
    assert small == pytest.approx(_model().flows(0.01, 120e5, 50e5)[0],
                                  rel=1e-3)


def test_the_make_up_valve_opens_below_the_return_pressure():
    model = _model()
    k = 10 / 60e3 / BAR
    assert model.check_valves(9.6e5) == (0.0, 0.0)
    assert model.check_valves(5e5)[1] == pytest.approx(k * 4.5e5)
    old = CylinderModel(ActuationConfig(kind="hydraulic",
                                        makeup="cavitation_floor"), "lift")
    assert old.check_valves(5e5) == (0.0, 0.0)
    assert old.check_valves(0.5e5)[1] == pytest.approx(k * 0.5e5)


@pytest.mark.parametrize("valve", [
    {"deadband": 0.12},
    {"pressure_compensated": True},
    {"pump_flow_l_min": 60.0},
    {"deadband": 0.1, "pressure_compensated": True,
     "pump_flow_l_min": 60.0}])
def test_the_force_loop_still_makes_the_force_rate_asked_for(valve):
    """valve_command inverts each option (the counterbalance valve aside,
    which the loop does not model): the pressure rates at the command it
    gives are Ḟ_p = λ(F_d − F_p)."""
    model = _model("tilt", **valve)
    x, xdot, lam = 0.28, 0.01, 120.0
    p_a, p_b = model.hold_pressures(10e3)
    for demand in (7e3, 10.2e3, 12e3):
        u = valve_command(model, demand, p_a, p_b, x, xdot, lam)
        if valve.get("pump_flow_l_min"):
            continue  # the pump's cap is not inverted
        dp_a, dp_b = model.pressure_rates(with_deadband(model, u), p_a,
                                          p_b, x, xdot)
        rate = dp_a * model.area_a - dp_b * model.area_b
        assert rate == pytest.approx(
            lam * (demand - model.pressure_force(p_a, p_b)), rel=1e-9,
            abs=1e-6)


def test_the_mobile_scenario_turns_the_options_on():
    scenario = load_scenario(name="hydraulic_mobile")
    valve = scenario.actuation.valve
    assert valve.deadband > 0 and valve.pressure_compensated
    assert valve.counterbalance and valve.pump_flow_l_min is not None
    assert scenario.actuation.makeup == "return_line"


def test_bad_valve_fields_name_the_field():
    for text, field in (
            ("{actuation: {valve: {deadband: 0.7}}}",
             "actuation.valve.deadband"),
            ("{actuation: {valve: {deadband: -0.1}}}",
             "actuation.valve.deadband"),
            ("{actuation: {valve: {pump_flow_l_min: 0}}}",
             "actuation.valve.pump_flow_l_min"),
            ("{actuation: {valve: {compensator_margin_bar: -3}}}",
             "actuation.valve.compensator_margin_bar"),
            ("{actuation: {valve: {counterbalance_span_bar: 0}}}",
             "actuation.valve.counterbalance_span_bar"),
            ("{actuation: {makeup: tank}}", "actuation.makeup"),
            ("{actuation: {makeup_cracking_bar: 9.5}}",
             "actuation.makeup_cracking_bar")):
        with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
            load_scenario(text=text)


def test_flows_are_finite_over_the_whole_range():
    model = _model(deadband=0.1, pressure_compensated=True,
                   counterbalance=True, pump_flow_l_min=30.0)
    for u in np.linspace(-1.2, 1.2, 25):
        for p_a in (0.0, 50e5, 250e5):
            for p_b in (0.0, 120e5, 230e5):
                assert np.all(np.isfinite(model.flows(u, p_a, p_b)))


@pytest.mark.slow
def test_the_mobile_scenario_tracks_its_lap():
    """hydraulic_mobile in closed loop, 5 s (lap window 3-5 s): ok, within
    the hydraulic sweep's bounds, the spools travelling through their
    overlap."""
    from scenario_runs import run_metrics
    m = run_metrics("{duration: 5.0}", name="hydraulic_mobile")
    assert m["status"] == "ok", m["reason"]
    assert m["tracking"]["rms_position_error_m"] < 0.005
    assert m["hydraulics"]["relief_open_fraction"] == 0.0
    assert m["hydraulics"]["min_pressure_bar"] > 9.0
