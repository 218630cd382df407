"""``drake-vio bench``'s pieces that run fast: the kernel timings, the
--against guard, the joint-space yardstick's diagram and simulator, and
the results' keys on a short run (the figures themselves are measured by
the command, not in tests)."""

import math
from pathlib import Path

import pytest
from pydrake.systems.analysis import ExtractSimulatorConfig

from drake_vio import bench
from drake_vio.bench import (
    AGAINST_LOOPS,
    REALISTIC_RATES,
    YARDSTICKS,
    against,
    estimator_costs,
    joint_space_yardstick,
    kernel_costs,
    python_leaf_systems,
    run,
)
from drake_vio.controller.joint_space import JointSpaceIkController
from drake_vio.diagram import build_closed_loop
from drake_vio.scenario import load_scenario


def test_kernel_costs_time_every_formula_pair():
    costs = kernel_costs(calls=3)
    assert set(costs) == {"controller_flow", "controller_jump_test",
                          "observer_flow", "observer_jump_test"}
    for entry in costs.values():
        for key in ("reference_us", "kernel_us", "reference_over_kernel"):
            assert math.isfinite(entry[key]) and entry[key] > 0


def test_estimator_costs_add_up_to_the_per_second_budget():
    costs = estimator_costs(calls=3)
    assert set(costs) == {"hybrid", "invariant_ekf", "invariant_ekf_bias"}
    ekf = costs["invariant_ekf"]
    rates = REALISTIC_RATES
    assert ekf["per_simulated_s_ms"] == pytest.approx(1e-3 * (
        rates["imu"] * ekf["propagate_us"] + rates["frames"]
        * ekf["update_us"] + rates["steps"] * ekf["carry_us"]))
    for entry in costs.values():
        assert all(math.isfinite(v) and v > 0 for v in entry.values())


def test_against_needs_a_checkout(tmp_path):
    with pytest.raises(ValueError, match="is not a drake-vio checkout"):
        against(tmp_path, repeat=1)
    # A tree with only the package's __init__.py is not one either
    # (issue 32: it timed nothing and exited 0).
    (tmp_path / "drake_vio").mkdir()
    (tmp_path / "drake_vio" / "__init__.py").write_text("")
    with pytest.raises(ValueError, match=r"not a drake-vio checkout \(no "
                       r"drake_vio/scenario.py, drake_vio/simulate.py\)"):
        against(tmp_path, repeat=1)


def test_against_shares_a_loop_or_refuses(tmp_path):
    for name in ("drake_vio/__init__.py", "drake_vio/scenario.py",
                 "drake_vio/simulate.py"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text("")
    with pytest.raises(ValueError, match="share none of the loops"):
        against(tmp_path, repeat=1)


@pytest.mark.slow
def test_against_refuses_a_run_that_did_not_end_ok():
    """Issue 32: with the estimate diverging at 0.05 s both sides were
    timed as if they ran (127x against 224x real time, exit 0)."""
    from drake_vio.bench import _loop_in_checkout
    here = Path(__file__).resolve().parents[1]
    with pytest.raises(RuntimeError, match=r"ended with status diverged "
                       r"at t = 0.05 s .*only runs that end ok are timed"):
        _loop_in_checkout(here, "paper", 0.5, "{observer: {k_p: 1e300}}")


# The joint-space yardstick (issue 21): the scenario's own plant, friction,
# encoders, hold and integrator under JointSpaceIkController.
def _subsystem_names(diagram):
    return {s.get_name() for s in diagram.GetSystems()}


@pytest.mark.parametrize("name", ["paper", "realistic"])
def test_yardstick_runs_the_scenarios_plant_and_step_grid(name):
    scenario, handles, simulator = joint_space_yardstick(name, duration=1.0)
    loaded = load_scenario(name=name)
    diagram = handles.diagram
    names = _subsystem_names(diagram)
    # The plant's joint friction, and the joint-space controller with its
    # compensation; no estimation beside it.
    assert {"plant", "friction", "encoders", "controller"} <= names
    assert not {"observer", "imu", "stereo"} & names
    assert set(handles.logs) == {"state"}
    assert isinstance(handles.controller, JointSpaceIkController)
    assert "friction_model" in _subsystem_names(handles.controller)
    assert diagram.AreConnected(
        handles.friction.GetOutputPort("generalized_force"),
        handles.plant.get_applied_generalized_force_input_port())
    # The scenario's integrator on its grid, its control hold.
    assert repr(scenario.simulator) == repr(loaded.simulator)
    used = ExtractSimulatorConfig(simulator)
    assert used.integration_scheme == loaded.simulator.integration_scheme
    assert not used.use_error_control
    assert used.max_step_size == loaded.simulator.max_step_size
    assert simulator.get_integrator().get_fixed_step_mode()
    hold = handles.control_hold
    if loaded.controller.rate_hz > 0:
        assert hold.period() == pytest.approx(1.0 / loaded.controller.rate_hz)
    else:
        assert hold is None
    assert "::drake_vio_closed_loop::friction" in python_leaf_systems(diagram)
    simulator.AdvanceTo(scenario.duration)
    assert simulator.get_num_steps_taken() == pytest.approx(
        scenario.duration / loaded.simulator.max_step_size, abs=2)


def test_hydraulic_yardstick_carries_the_scenarios_actuation():
    # The same plant: valves, cylinders and force loop behind the hold.
    _, handles, simulator = joint_space_yardstick("hydraulic", duration=1.0)
    names = _subsystem_names(handles.diagram)
    assert {"lift_cylinder", "tilt_cylinder", "actuator_controller",
            "rotary_actuators", "control_hold", "friction"} <= names
    assert ExtractSimulatorConfig(simulator).max_step_size == \
        load_scenario(name="hydraulic").simulator.max_step_size


def test_yardstick_without_friction_has_neither_friction_block():
    _, handles, _ = joint_space_yardstick("paper", duration=1.0,
                                          friction=False)
    assert "friction" not in _subsystem_names(handles.diagram)
    assert "friction_model" not in _subsystem_names(handles.controller)
    assert not any("friction" in path for path in
                   python_leaf_systems(handles.diagram))


def test_only_the_joint_space_law_runs_without_estimation():
    with pytest.raises(ValueError, match="joint_space_ik"):
        build_closed_loop(load_scenario(name="paper"), estimation=False)


@pytest.mark.slow
def test_run_reports_a_same_grid_ratio_per_scenario():
    results = run(duration=0.3, repeat=1)
    for key in ("cpp_joint_space", "cpp_joint_space_no_friction"):
        assert set(results[key]) == set(YARDSTICKS)
    assert results["cpp_joint_space"]["realistic"]["control_hold_s"] == \
        pytest.approx(1e-3)
    assert results["cpp_inverse_dynamics"]["realtime_factor"] == \
        results["cpp_joint_space"]["paper"]["realtime_factor"]
    ratios = results["ratios"]
    for name in YARDSTICKS:
        for key in (f"{name}_over_cpp_same_grid",
                    f"{name}_over_cpp_same_grid_no_friction",
                    f"cpp_same_grid_{name}_no_friction_over_friction"):
            assert math.isfinite(ratios[key]) and ratios[key] > 0, key
        assert ratios[f"{name}_over_cpp_same_grid"] == pytest.approx(
            results[name]["realtime_factor"]
            / results["cpp_joint_space"][name]["realtime_factor"])
    for key in ("paper_over_cpp", "realistic_over_cpp",
                "realistic_sampled_over_realistic",
                "hydraulic_over_hydraulic_continuous",
                "realistic_rendered_cost_over_realistic"):
        assert math.isfinite(ratios[key]) and ratios[key] > 0


def test_the_form_loops_time_the_other_forms():
    """hydraulic ships the sampled forms and realistic the continuous ones;
    the bench times each with the other forms beside it."""
    forms = {name: bench._scenario(name, None).loop for name in
             ("realistic", "realistic_sampled", "hydraulic",
              "hydraulic_continuous")}
    assert forms["hydraulic"].sampled_observer
    assert forms["hydraulic"].sampled_controller
    assert forms["realistic_sampled"].sampled_observer
    assert forms["realistic_sampled"].sampled_controller
    for name in ("realistic", "hydraulic_continuous"):
        assert not (forms[name].sampled_observer
                    or forms[name].sampled_controller)


def _fake_checkout(root):
    """The files ``against`` asks of a drake-vio checkout, empty."""
    (root / "drake_vio").mkdir()
    for name in ("__init__.py", "scenario.py", "simulate.py"):
        (root / "drake_vio" / name).write_text("")


def test_against_times_hydraulic_only_when_both_checkouts_have_it(
        tmp_path, monkeypatch):
    _fake_checkout(tmp_path)
    scenarios = tmp_path / "models" / "scenarios"
    scenarios.mkdir(parents=True)
    for name in ("paper", "realistic"):
        (scenarios / f"{name}.yaml").write_text("")
    timed = []

    def fake_loop(checkout, name, duration, text=None):
        timed.append((Path(checkout), name))
        return {"wall_s": 1.0, "simulated_s": 2.0, "status": "ok"}

    monkeypatch.setattr(bench, "_loop_in_checkout", fake_loop)
    results = against(tmp_path, repeat=1)
    assert results["loops"] == ["paper", "realistic"]
    assert results["skipped"] == ["hydraulic"]
    (scenarios / "hydraulic.yaml").write_text("")
    timed.clear()
    results = against(tmp_path, repeat=1)
    assert results["loops"] == list(AGAINST_LOOPS)
    assert {name for _, name in timed} == set(AGAINST_LOOPS)
    assert {checkout for checkout, _ in timed} == {
        tmp_path.resolve(), Path(bench.__file__).resolve().parent.parent}
    assert results["hydraulic"]["this_over_other"] == 1.0


def test_against_passes_the_scenario_text_and_loop_choice(tmp_path,
                                                          monkeypatch):
    _fake_checkout(tmp_path)
    (tmp_path / "models" / "scenarios").mkdir(parents=True)
    for name in AGAINST_LOOPS:
        (tmp_path / "models" / "scenarios" / f"{name}.yaml").write_text("")
    calls = []

    def fake_loop(checkout, name, duration, text=None):
        calls.append((name, text))
        return {"wall_s": 1.0, "simulated_s": 2.0, "status": "ok"}

    monkeypatch.setattr(bench, "_loop_in_checkout", fake_loop)
    text = "loop: {controller_form: sampled}"
    results = against(tmp_path, repeat=1, text=text, loops=["realistic"])
    assert results["loops"] == ["realistic"] and results["skipped"] == []
    assert calls == [("realistic", text)] * 2
    with pytest.raises(ValueError, match="--loop: nope"):
        against(tmp_path, repeat=1, loops=["nope"])


def test_the_checkout_run_reads_the_scenario_text():
    # The text reaches load_scenario in the fresh interpreter: a field it
    # does not know fails there, with the scenario's one-line error.
    here = Path(bench.__file__).resolve().parent.parent
    with pytest.raises(RuntimeError, match="no_such_field"):
        bench._loop_in_checkout(here, "paper", 0.1, "no_such_field: 1")
