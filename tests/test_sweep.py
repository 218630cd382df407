"""drake-vio sweep: the spec, the samples, both executors, resuming, the
table, and what the sweeps show about global convergence."""

import csv
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from pydrake.math import RollPitchYaw

from drake_vio import sweep
from drake_vio.scenario import dump_scenario, load_scenario
from drake_vio.simulate import metrics, series, simulate

SPEC = {
    "scenario": "paper",
    "overrides": {"duration": 3.0},
    "samples": 6,
    "seed": 4,
    "vary": {
        "observer.initial_rpy_deg": {"uniform_so3": {}},
        "observer.initial_position": {"uniform_box": {
            "center": [3.6, 0.0, 1.0], "half_width": [1.0, 1.0, 1.0]}},
        "seed": {"integers": [0, 1000]},
    },
    "success": {"observer.attitude_converged_s": {"max": 1.0},
                "observer.position_converged_s": {"max": 3.0}},
}
# Columns that measure the machine, not the run.
WALL = ("wall_time_s", "sample_wall_s", "realtime_factor")


def _spec(**changes):
    data = dict(SPEC)
    data.update(changes)
    return sweep.parse_spec(data)


def _rows(folder):
    with open(folder / "runs.csv") as f:
        return [{k: v for k, v in row.items() if k not in WALL}
                for row in csv.DictReader(f)]


@pytest.mark.parametrize("change, match", [
    ({"samples": 0}, "samples must be a whole number > 0"),
    ({"samples": -3}, "samples must be"),
    ({"colour": 1}, "unknown sweep field 'colour'"),
    ({"vary": {"observer.initial_rpy_deg": {"gaussian": {}}}},
     "vary.observer.initial_rpy_deg: unknown distribution 'gaussian'"),
    ({"vary": {"seed": {"integers": [5, 1]}}}, "vary.seed: needs low"),
    ({"vary": {"observer.k_q": {"uniform": [1.0, 2.0]}}},
     "unknown scenario field 'observer.k_q'"),
    ({"vary": {"controller.k_d": {"uniform": [1.0]}}}, "needs \\[low, high\\]"),
    ({"success": {"observer.jumps": {"below": 3}}}, "success.observer.jumps"),
    ({"scenario": "nonexistent"}, "no built-in scenario 'nonexistent'"),
])
def test_spec_errors_name_the_field(change, match):
    with pytest.raises(sweep.SpecError, match=match):
        _spec(**change)


def test_samples_are_pure_functions_of_seed_and_index():
    spec = _spec()
    assert sweep.sample_values(spec, 3) == sweep.sample_values(spec, 3)
    assert sweep.sample_values(spec, 3) != sweep.sample_values(spec, 4)
    other = _spec(seed=5)
    assert sweep.sample_values(other, 3) != sweep.sample_values(spec, 3)
    values = sweep.sample_values(spec, 2)
    scenario = sweep.sample_scenario(spec, 2)
    assert scenario.observer.initial_rpy_deg == values[
        "observer.initial_rpy_deg"]
    assert scenario.duration == 3.0 and scenario.seed == values["seed"]
    box = np.array(values["observer.initial_position"])
    assert np.all(np.abs(box - [3.6, 0.0, 1.0]) <= 1.0)


def test_uniform_so3_is_uniform():
    """The rotation angle of a uniform rotation has density
    (1 − cos θ)/π: mean π/2 + 2/π, P(θ < π/2) = (π/2 − 1)/π."""
    spec = _spec(vary={"observer.initial_rpy_deg": {"uniform_so3": {}}})
    angles = []
    for i in range(2000):
        rpy = sweep.sample_values(spec, i)["observer.initial_rpy_deg"]
        R = RollPitchYaw(np.radians(rpy)).ToRotationMatrix().matrix()
        angles.append(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
    angles = np.array(angles)
    assert abs(angles.mean() - (np.pi / 2 + 2 / np.pi)) < 0.05
    assert abs(np.mean(angles < np.pi / 2) - (np.pi / 2 - 1) / np.pi) < 0.03


def test_wilson_interval():
    low, high = sweep.wilson_interval(1000, 1000)
    assert high == 1.0 and 0.996 < low < 0.9963  # 3.84/(1000 + 3.84)
    low, high = sweep.wilson_interval(50, 100)
    assert low == pytest.approx(0.4038, abs=1e-4)
    assert high == pytest.approx(0.5962, abs=1e-4)


def test_success_needs_ok_and_every_bound():
    bounds = {"a": {"max": 1.0}, "b": {"min": 2.0}}
    assert sweep.succeeded({"status": "ok", "a": 0.5, "b": 2.0}, bounds)
    assert not sweep.succeeded({"status": "ok", "a": None, "b": 2.0},
                               bounds)  # never converged
    assert not sweep.succeeded({"status": "ok", "a": 1.5, "b": 2.0}, bounds)
    assert not sweep.succeeded({"status": "diverged", "a": 0.5, "b": 3.0},
                               bounds)


def test_a_sample_that_raises_is_a_row():
    spec = _spec()
    spec.overrides = {"duration": 3.0, "stereo": {"rate_hz": -1.0}}
    row = sweep.run_sample(spec, 0)
    assert row["status"] == "error" and "stereo.rate_hz" in row["reason"]
    assert row["success"] is False


@pytest.mark.slow
def test_a_reused_diagram_gives_the_run_of_a_fresh_one():
    spec = _spec()
    first = sweep.run_sample(spec, 0)  # builds (and keeps) the diagram
    reused = sweep.run_sample(spec, 1)
    fresh = sweep.run_sample(spec, 1, reuse=False)
    assert first["status"] == "ok"
    for key in fresh:
        if key not in WALL:
            assert reused[key] == fresh[key], key


@pytest.mark.slow
def test_both_executors_give_the_same_rows(tmp_path):
    spec = _spec()
    sweep.run_sweep(spec, tmp_path / "local", jobs=2, progress=False)
    sweep.run_sweep(spec, tmp_path / "dask", jobs=2, scheduler="local",
                    progress=False)
    local, dask = _rows(tmp_path / "local"), _rows(tmp_path / "dask")
    assert len(local) == 6 and local == dask
    # on a pool that ran another sweep first (as compare's cells share one)
    with sweep.process_pool(2) as pool:
        sweep.run_sweep(_spec(samples=2, seed=5), tmp_path / "other",
                        jobs=2, progress=False, pool=pool)
        sweep.run_sweep(spec, tmp_path / "shared", jobs=2, progress=False,
                        pool=pool)
    assert _rows(tmp_path / "shared") == local
    summary = json.loads((tmp_path / "dask" / "summary.json").read_text())
    assert summary["executor"] == "dask:local"
    assert summary["samples"] == 6 and (tmp_path / "dask" /
                                        "summary.png").stat().st_size > 0


@pytest.mark.slow
def test_a_resumed_sweep_equals_an_uninterrupted_one(tmp_path):
    spec = _spec(samples=4)
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    sweep.run_sweep(spec, whole, jobs=2, progress=False)
    sweep.run_sweep(spec, cut, jobs=2, progress=False)
    # An interruption: two rows never finished, the table never written.
    for name in ("1.json", "3.json"):
        (cut / "rows" / name).unlink()
    (cut / "rows" / "2.json").write_text('{"index": 2, "sta')  # half
    for name in ("runs.csv", "summary.json", "summary.png"):
        (cut / name).unlink()
    summary = sweep.run_sweep(spec, cut, jobs=2, progress=False)
    assert summary["resumed_samples"] == 1
    assert _rows(cut) == _rows(whole)
    with pytest.raises(sweep.SpecError, match="another sweep spec"):
        sweep.run_sweep(_spec(samples=4, seed=9), cut, progress=False)


@pytest.mark.slow
def test_a_failed_sample_is_reproduced_by_its_scenario_file(tmp_path):
    """A bound no run meets marks every sample failed; samples/<i>.yaml
    then reproduces the row's metrics through load_scenario."""
    spec = _spec(samples=2, success={
        "tracking.rms_position_error_m": {"max": 1e-12}})
    sweep.run_sweep(spec, tmp_path, jobs=1, progress=False)
    rows = _rows(tmp_path)
    assert [r["success"] for r in rows] == ["False", "False"]
    scenario = load_scenario(filename=tmp_path / "samples" / "1.yaml")
    handles, data, wall, status = simulate(scenario, progress=False)
    again = sweep.flatten(metrics(scenario, handles, data, wall,
                                  series(scenario, handles, data), status))
    for key, value in again.items():
        if key not in WALL and key in rows[1]:
            assert rows[1][key] == ("" if value is None else str(value)), key


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "drake_vio.cli", *args],
                          capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("extra, match", [
    (["--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask scheduler"),
    (["--samples", "0"], "must be positive"),
])
@pytest.mark.slow
def test_sweep_cli_errors_are_one_line(tmp_path, extra, match):
    spec = tmp_path / "spec.yaml"
    spec.write_text(json.dumps(SPEC))
    out = tmp_path / "out"
    result = _cli("sweep", str(spec), "--out", str(out), *extra)
    assert result.returncode != 0
    assert match in result.stderr
    assert "Traceback" not in result.stderr
    assert not out.exists()  # nothing, not even the rows folder


@pytest.mark.slow
def test_sweep_cli_rejects_a_bad_spec_and_an_unwritable_out(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text("scenario: paper\nvary: {observer.k_z: {uniform: [0, 1]}}")
    result = _cli("sweep", str(spec), "--out", str(tmp_path / "o"))
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0
    assert "observer.k_z" in result.stderr
    blocker = tmp_path / "file"
    blocker.write_text("x")
    good = tmp_path / "good.yaml"
    good.write_text(json.dumps(SPEC))
    result = _cli("sweep", str(good), "--out", str(blocker / "out"))
    assert result.returncode == 2 and "--out" in result.stderr


# --------------------------------------------------------------------------
# what the sweeps show (docs/sweep.md)


def _summary_rows(tmp_path, spec):
    summary = sweep.run_sweep(spec, tmp_path, jobs=2, progress=False)
    with open(tmp_path / "runs.csv") as f:
        return summary, list(csv.DictReader(f))


@pytest.mark.slow
def test_the_estimate_stays_a_rotation_from_random_starts_paper(tmp_path):
    """40 random initial estimates, paper (RK2 on 10 ms): every logged R̂
    is a rotation to 1e-9, every run ends ok, no run engages above
    1° / 1 cm of true estimation error (the 1000 of global_convergence
    are the sweep's own evidence, docs/evidence.md)."""
    spec = _spec(samples=40, seed=11, overrides={"duration": 3.0})
    summary, rows = _summary_rows(tmp_path, spec)
    assert summary["statuses"] == {"ok": 40}, summary["failed_indices"]
    for r in rows:
        assert float(r["observer.max_orthonormality_error"]) <= 1e-9
        assert float(r["tracking.engaged_estimation_error_deg"]) <= 1.0
        assert float(r["tracking.engaged_estimation_error_m"]) <= 0.01
    assert summary["success_rate"] == 1.0


@pytest.mark.slow
def test_the_estimate_stays_a_rotation_from_random_starts_realistic(
        tmp_path):
    """The same under the realistic scenario's integrator (semi-explicit
    Euler on 1 ms), 40 starts of 1.5 s."""
    spec = _spec(samples=40, seed=12, scenario="realistic",
                 overrides={"duration": 1.5}, success={})
    summary, rows = _summary_rows(tmp_path, spec)
    assert summary["errors"] == 0
    assert summary["statuses"].get("diverged", 0) == 0
    for r in rows:
        assert float(r["observer.max_orthonormality_error"]) <= 1e-9


@pytest.mark.slow
def test_rk2_at_10_ms_from_170_degrees(tmp_path):
    """From 170° the logged R̂ stays a rotation under each scenario's own
    integrator (paper: RK2 on 10 ms; realistic: semi-explicit Euler on
    1 ms) and under RK2 at 10 ms (bounded to 1 ms by realistic's 1 kHz
    hold)."""
    rk2 = ("simulator: {integration_scheme: runge_kutta2, "
           "max_step_size: 0.01, use_error_control: false}, ")
    for name, integrator in (("paper", ""), ("realistic", ""),
                             ("realistic", rk2)):
        scenario = load_scenario(name=name, text=(
            "{duration: 1.0, " + integrator
            + "observer: {initial_rpy_deg: [170.0, 0, 0]}}"))
        handles, data, wall, status = simulate(scenario, progress=False)
        m = metrics(scenario, handles, data, wall,
                    series(scenario, handles, data), status)
        assert m["observer"]["max_orthonormality_error"] <= 1e-9, name
        assert m["status"] == "ok", (name, m["reason"])


def test_shipped_specs_load():
    for name in ("global_convergence", "realistic_convergence"):
        spec = sweep.load_spec(sweep_spec_path(name))
        assert spec.samples in (1000, 200)
    for path in sorted(sweep_spec_path("x").parent.glob("*.yaml")):
        sweep.load_spec(path)


def test_the_sampled_sweep_draws_the_continuous_sweeps_samples():
    """realistic_convergence_sampled differs from realistic_convergence
    only by the forms of the two hybrid blocks: the same draws, seed and
    bounds, so the two compare sample by sample."""
    continuous = sweep.load_spec(sweep_spec_path("realistic_convergence"))
    sampled = sweep.load_spec(sweep_spec_path(
        "realistic_convergence_sampled"))
    assert (sampled.samples, sampled.seed, sampled.success) == (
        continuous.samples, continuous.seed, continuous.success)
    for index in (0, 7, 199):
        assert sweep.sample_values(sampled, index) == \
            sweep.sample_values(continuous, index)
        a = sweep.sample_scenario(continuous, index)
        b = sweep.sample_scenario(sampled, index)
        assert not a.loop.sampled_observer and b.loop.sampled_observer
        assert b.loop.sampled_controller
        assert a.observer.initial_position == b.observer.initial_position


@pytest.mark.parametrize("overrides, field", [
    ({"controller": {"feedback": "proprioceptive", "law": "joint_space_ik"},
      "observer": {"kind": "flow_only", "landmark_map_error_m": 0.001}},
     "controller.model_errors.joint_offset_deg"),
    ({"loop": {"feedback": "proprioceptive",
               "controller_law": "joint_space_ik", "estimator": "flow_only",
               "calibration": {"landmark_map_error_m": 0.001}}},
     "loop.calibration.model_errors.joint_offset_deg"),
])
def test_a_spec_overrides_and_draws_the_loop_in_either_spelling(overrides,
                                                                field):
    """A spec's overrides and draws reach the scenario in the old spelling
    as in the new, to the same scenarios; a draw's columns keep the name
    the spec gives it."""
    new = {"overrides": {"loop": {
        "feedback": "proprioceptive", "controller_law": "joint_space_ik",
        "estimator": "flow_only",
        "calibration": {"landmark_map_error_m": 0.001}}},
        "vary": {"loop.calibration.model_errors.joint_offset_deg": {
            "random_signs": {"magnitude": 0.5, "size": 6}}}}
    given = {"overrides": overrides, "vary": {field: {
        "random_signs": {"magnitude": 0.5, "size": 6}}}}
    spec, reference = (sweep.parse_spec({"scenario": "paper", "samples": 3,
                                         **data}) for data in (given, new))
    for index in range(3):
        scenario = sweep.sample_scenario(spec, index)
        assert dump_scenario(scenario) == dump_scenario(
            sweep.sample_scenario(reference, index))
        assert scenario.loop.feedback == "proprioceptive"
        assert np.any(scenario.loop.calibration.model_errors.joint_offset_deg)
    assert list(sweep.sample_values(spec, 0)) == [field]


def sweep_spec_path(name):
    from drake_vio.arm import MODELS_DIR
    return MODELS_DIR / "sweeps" / f"{name}.yaml"


def test_copy_of_the_spec_folder_is_not_needed(tmp_path):
    """A spec names its scenario file relative to itself."""
    from drake_vio.arm import MODELS_DIR
    shutil.copy(MODELS_DIR / "scenarios" / "paper.yaml", tmp_path / "p.yaml")
    (tmp_path / "s.yaml").write_text("scenario: p.yaml\nsamples: 2\n")
    spec = sweep.load_spec(tmp_path / "s.yaml")
    assert spec.scenario == str((tmp_path / "p.yaml").resolve())


def test_a_diagram_is_reused_across_seeds_unless_its_build_uses_the_seed():
    """The seed is a context field (noise), except that the perturbed
    landmark map of loop.calibration.landmark_map_error_m is drawn from it at
    build time: a worker that reused the first sample's diagram gave every
    later sample that sample's map (the calibration experiment's map-error
    cells then depended on which worker ran what)."""
    from drake_vio.calibration import perturbed_landmarks
    from drake_vio.sweep import _handles_for

    def observer_map(text):
        scenario = load_scenario(text=text)
        handles = _handles_for(scenario)
        return handles.diagram, handles.observer._p_W, scenario

    plain_1, _, _ = observer_map("{seed: 1}")
    plain_2, _, _ = observer_map("{seed: 2}")
    assert plain_1 is plain_2
    maps = {}
    for seed in (1, 2):
        diagram, p_W, scenario = observer_map(
            f"{{seed: {seed}, loop: {{calibration: "
            f"{{landmark_map_error_m: 0.002}}}}}}")
        np.testing.assert_array_equal(p_W, perturbed_landmarks(
            scenario.landmarks, 0.002, seed))
        maps[seed] = (diagram, p_W)
    assert maps[1][0] is not maps[2][0]
    assert not np.array_equal(maps[1][1], maps[2][1])
