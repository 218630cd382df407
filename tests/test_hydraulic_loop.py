"""The hydraulic closed loop: the shipped scenario tracks within its
bounds, its logs and metrics are there, its failures are statuses that
name the cylinder, and torque actuation builds the loop it always did."""

import numpy as np
import pytest

from drake_vio.diagram import build_closed_loop
from drake_vio.scenario import load_scenario
from drake_vio.simulate import metrics, series, simulate

CYLINDER_BLOCKS = ("lift_cylinder", "tilt_cylinder", "actuator_controller",
                   "rotary_actuators")


def _run(text, name="hydraulic"):
    scenario = load_scenario(name=name, text=text)
    handles, data, wall, status = simulate(scenario, progress=False)
    return scenario, data, metrics(scenario, handles, data, wall,
                                   series(scenario, handles, data), status)


def test_torque_actuation_builds_no_actuator_blocks():
    handles = build_closed_loop(load_scenario(name="realistic"), log=True)
    assert all(getattr(handles, name) is None for name in CYLINDER_BLOCKS)
    assert handles.cylinders == ()
    names = {handles.diagram.GetSystems()[i].get_name()
             for i in range(len(handles.diagram.GetSystems()))}
    assert not names & set(CYLINDER_BLOCKS)
    assert handles.friction._coulomb == [500.0, 1300.0, 1300.0, 50.0,
                                            50.0, 20.0]


def test_hydraulic_actuation_moves_lift_and_tilt_friction_to_the_cylinders():
    handles = build_closed_loop(load_scenario(name="hydraulic"), log=False)
    assert all(getattr(handles, name) is not None
               for name in CYLINDER_BLOCKS)
    assert handles.cylinders == (handles.lift_cylinder,
                                 handles.tilt_cylinder)
    assert handles.friction._coulomb[1:3] == [0.0, 0.0]
    assert handles.friction._viscous[1:3] == [0.0, 0.0]


@pytest.mark.slow
def test_the_hydraulic_scenario_tracks_within_its_bounds():
    scenario, data, m = _run("{duration: 8.0}")
    assert m["status"] == "ok", m["reason"]
    assert m["tracking"]["rms_position_error_m"] <= 0.010
    assert m["tracking"]["rms_attitude_error_deg"] <= 0.5
    h = m["hydraulics"]
    a = scenario.actuation
    assert a.cavitation_pressure_bar <= h["min_pressure_bar"]
    assert h["peak_pressure_bar"] <= a.relief_pressure_bar
    assert h["spool_saturated_fraction"] <= 0.05
    assert h["min_stroke_margin_m"] >= 0.010
    assert h["relief_open_fraction"] == 0.0
    assert 0.0 < h["force_tracking_rms_n"] < 10e3
    t_state = data["state"][0]
    for name, width in (("cylinder_stroke_m", 2), ("cylinder_force_n", 2),
                        ("chamber_pressure_pa", 4), ("spool_position", 2)):
        t, values = data[name]
        np.testing.assert_array_equal(t, t_state)
        assert values.shape == (len(t_state), width)
    # Lift and tilt hold the arm up: their forces are the piston side's.
    assert np.all(data["cylinder_force_n"][1] > 0.0)


@pytest.mark.slow
def test_a_valve_that_cannot_deliver_ends_saturated_naming_it():
    _, _, m = _run("{duration: 2.0, actuation: {supply_pressure_bar: 40}}")
    assert m["status"] == "saturated"
    assert "lift valve's spool has been at its limit" in m["reason"]
    assert m["status_time_s"] == pytest.approx(1.2, abs=0.1)


@pytest.mark.slow
def test_a_piston_at_its_end_ends_the_run_saturated_naming_the_cylinder():
    # 20 bar cannot carry the arm: it sinks until the lift piston bottoms.
    _, _, m = _run("{duration: 8.0, actuation: {supply_pressure_bar: 20}, "
                   "failure: {max_saturated_s: 100, max_tracking_error_m: "
                   "100}, loop: {feedback: proprioceptive}}")
    assert m["status"] == "saturated"
    assert "the lift cylinder hit its retracted end" in m["reason"]
