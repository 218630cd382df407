"""``drake-vio compare``: experiments are checked, every cell is a sweep on
the same seeds, and the table, figure and report say what the cells hold."""

import copy
import csv
import json
from concurrent.futures import ProcessPoolExecutor

import matplotlib.image
import numpy as np
import pytest
import yaml
from headless_chromium import CHROMIUM, SKIP_REASON, screenshot
from scenario_runs import run_metrics

from drake_vio import compare
from drake_vio.compare import (
    cell_rows,
    cell_spec,
    load_experiment,
    parse_experiment,
    run_compare,
    table_markdown,
    write_outputs,
)
from drake_vio.scenario import dump_scenario
from drake_vio.sweep import (
    SpecError,
    flatten,
    parse_spec,
    sample_scenario,
    sample_values,
)
from drake_vio.validation import ScenarioError

TINY = {
    "scenario": "paper",
    "overrides": {"duration": 3.5, "trajectory": {"start_s": 0.5}},
    "seeds": 2,
    "methods": {"vi": {},
                "proprioceptive": {"loop": {"feedback": "proprioceptive"}}},
    "conditions": {
        "exact": {"group": ["links"], "level": 0.0},
        "links_1pct": {"group": "links", "level": 1.0, "vary": {
            "controller.model_errors.link_length_fraction": {
                "random_signs": {"magnitude": 0.01, "size": 6}}}},
    },
}


@pytest.mark.parametrize("change, match", [
    ({"colour": 1}, "unknown experiment field 'colour'"),
    ({"methods": {}}, "at least one method"),
    ({"seeds": 0}, "seeds must be a whole number"),
    ({"conditions": {"x": {"lvl": 1}}}, "unknown field 'conditions.x.lvl'"),
    ({"conditions": {"x": {"group": 3}}}, "conditions.x.group"),
    ({"conditions": {"x": {"level": "high"}}}, "conditions.x.level"),
    ({"conditions": {"x": {"vary": {"controller.k_q": {"uniform": [1, 2]}}}}},
     "controller.k_q"),
    ({"methods": {"m": {"controller": {"feedback": "sonar"}}}},
     "controller.feedback"),
    ({"methods": {"m": {"loop": {"feedback": "sonar"}}}}, "loop.feedback"),
    ({"methods": {"m": {"loop": {"feedback": "proprioceptive"},
                        "controller": {"feedback": "proprioceptive"}}}},
     "give loop.feedback or its old spelling controller.feedback"),
    ({"conditions": {"x": {"vary": {
        "loop.calibration.landmark_map_error_m": {"uniform": [-1, -0.5]}}}}},
     "loop.calibration.landmark_map_error_m must not be negative"),
    ({"conditions": {"x": {"methods": ["vi", "sonar"]}}},
     "conditions.x.methods names 'sonar'"),
    ({"conditions": {"x": {"methods": []}}}, "conditions.x.methods must"),
    ({"conditions": {"x": {"methods": "vi"}}}, "conditions.x.methods must"),
    # the headline: every name it uses is one of the experiment's
    ({"headline": {"method": "sonar"}}, "headline.method names 'sonar'"),
    ({"headline": {}}, "headline.method: name the method"),
    ({"headline": {"method": "vi", "against": "sonar"}},
     "headline.against names 'sonar'"),
    ({"headline": {"method": "vi", "against": ["vi"]}},
     "headline.against names 'vi', the headline's own method"),
    ({"headline": {"method": "vi", "metric": "speed"}},
     "headline.metric names 'speed', which is not a metric"),
    ({"headline": {"method": "vi", "statistic": "mean"}},
     "headline.statistic names 'mean'"),
    ({"headline": {"method": "vi", "conditions": ["links_2pct"]}},
     "headline.conditions names 'links_2pct', which is not a condition"),
    ({"headline": {"method": "vi", "conditions": []}},
     "headline.conditions must be a name or a non-empty list"),
    ({"headline": {"method": "vi", "colour": "red"}},
     "unknown experiment field 'headline.colour'"),
    ({"headline": "vi"}, "headline must be a mapping"),
    ({"headline": {"method": "vi", "against": "proprioceptive",
                   "conditions": ["only_vi"]}, "conditions": {
        **TINY["conditions"], "only_vi": {"methods": ["vi"]}}},
     "headline.conditions names 'only_vi', which has no cell of "
     "proprioceptive"),
])
def test_experiment_errors_name_the_field(change, match):
    with pytest.raises((SpecError, ScenarioError), match=match) as info:
        parse_experiment({**TINY, **change})
    assert "\n" not in str(info.value)


def test_random_signs_draw_plus_or_minus_the_magnitude():
    spec = parse_spec({"scenario": "paper", "samples": 50, "vary": {
        "controller.model_errors.joint_offset_deg": {
            "random_signs": {"magnitude": 0.25, "size": 6}}}})
    values = np.array([sample_values(spec, i)[
        "controller.model_errors.joint_offset_deg"] for i in range(50)])
    assert set(np.unique(values)) == {-0.25, 0.25}
    with pytest.raises(SpecError, match="random_signs needs magnitude"):
        parse_spec({"vary": {"seed": {"random_signs": {"size": 2}}}})


@pytest.mark.slow
def test_the_shipped_experiments_load():
    experiment = load_experiment("models/experiments/calibration.yaml")
    assert experiment.seeds >= 20 and len(experiment.conditions) >= 8
    assert load_experiment("models/experiments/calibration.yaml",
                           quick=True).seeds == 2
    hydraulic = load_experiment("models/experiments/hydraulic.yaml")
    assert hydraulic.seeds == 10 and list(hydraulic.methods) == [
        "vi_hybrid", "vi_invariant_ekf", "proprioceptive", "joint_space_ik",
        "proprioceptive_compensated"]
    assert list(hydraulic.conditions) == [
        "torque_rigid", "hydraulic_rigid", "hydraulic_flexible",
        "hydraulic_flexible_link_1pct", "hydraulic_flexible_500kg"]
    flexible = cell_spec(hydraulic, "vi_hybrid", "hydraulic_flexible")
    assert sample_scenario(flexible, 0).arm.flexibility.mode_hz == 4.0
    # The compensated encoders on the jib, at 0 and 500 kg (the rigid arm
    # has nothing to compensate: no cell).
    assert {c for m, c in hydraulic.cells()
            if m == "proprioceptive_compensated"} == {
        "hydraulic_flexible", "hydraulic_flexible_link_1pct",
        "hydraulic_flexible_500kg"}
    loaded = sample_scenario(cell_spec(
        hydraulic, "proprioceptive_compensated",
        "hydraulic_flexible_500kg"), 0)
    assert loaded.arm.payload.mass_kg == 500.0
    assert loaded.loop.feedback == "proprioceptive_compensated"
    assert loaded.arm.flexibility.mode_hz == 4.0
    rigid = cell_spec(hydraulic, "proprioceptive", "torque_rigid")
    assert not sample_scenario(rigid, 0).arm.flexibility.enabled
    assert not sample_scenario(rigid, 0).actuation.hydraulic


@pytest.mark.slow
def test_a_small_comparison_end_to_end(tmp_path):
    experiment = parse_experiment(TINY)
    table = run_compare(experiment, tmp_path, jobs=2, progress=False)
    assert len(table) == 4
    with open(tmp_path / "table.csv") as f:
        csv_rows = list(csv.DictReader(f))
    assert [(r["method"], r["condition"]) for r in csv_rows] == [
        ("vi", "exact"), ("vi", "links_1pct"),
        ("proprioceptive", "exact"), ("proprioceptive", "links_1pct")]
    seeds = {}
    for entry, row in zip(table, csv_rows, strict=True):
        cell = tmp_path / "cells" / f"{entry['method']}__{entry['condition']}"
        rows = [json.loads((cell / "rows" / f"{i}.json").read_text())
                for i in range(2)]
        seeds[entry["method"], entry["condition"]] = [r["seed"]
                                                      for r in rows]
        errors = [1e3 * r["tracking.rms_position_error_m"] for r in rows]
        assert entry["tracking_position_median"] == pytest.approx(
            float(np.median(errors)))
        assert float(row["tracking_position_median"]) == pytest.approx(
            float(np.median(errors)))
        assert entry["success_rate"] == 1.0
    # Every cell ran the same seeds.
    assert len({tuple(v) for v in seeds.values()}) == 1
    by_cell = {(r["method"], r["condition"]): r for r in table}
    assert (by_cell["proprioceptive", "links_1pct"]
            ["tracking_position_median"]
            > 2 * by_cell["vi", "links_1pct"]["tracking_position_median"])
    report = (tmp_path / "report.html").read_text()
    assert "<svg" in report and "<img" not in report
    # no resource from the network (the SVG namespace is a name, not a
    # fetch)
    assert "http" not in report.replace("http://www.w3.org/", "")
    assert "links_1pct" in report
    assert (tmp_path / "table.md").read_text().count("\n") == 6


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason=SKIP_REASON)
def test_the_report_renders_offline_with_its_figure(tmp_path):
    """report.html in headless Chromium, offline: the embedded figure's
    first line colour (matplotlib's tab:blue) shows."""
    experiment = parse_experiment(TINY)
    table = []
    for k, method in enumerate(experiment.methods):
        for condition in experiment.conditions:
            row = cell_rows([{"success": True,
                              "tracking.rms_position_error_m": 1e-3 * (
                                  1 + k + experiment.conditions[
                                      condition].level)}],
                            method, condition, experiment)
            table.append(row)
    write_outputs(experiment, table, tmp_path)
    shot = tmp_path / "shot.png"
    screenshot(tmp_path / "report.html", shot, window="1280,900")
    rgb = (matplotlib.image.imread(shot)[..., :3] * 255).astype(int)
    blue = ((np.abs(rgb[..., 0] - 31) < 25) & (np.abs(rgb[..., 1] - 119) < 25)
            & (np.abs(rgb[..., 2] - 180) < 25))
    assert blue.sum() > 50, f"{blue.sum()} tab:blue pixels"


def test_a_convergence_that_never_came_counts_as_never():
    experiment = parse_experiment(TINY)
    rows = [{"success": False, "observer.attitude_converged_s": None},
            {"success": True, "observer.attitude_converged_s": 0.5},
            {"success": False, "observer.attitude_converged_s": None}]
    row = cell_rows(rows, "vi", "exact", experiment)
    assert row["attitude_converged_median"] == float("inf")
    assert row["success_rate"] == pytest.approx(1 / 3)
    assert "never" in table_markdown([row])


def test_a_condition_may_name_its_own_scenario():
    experiment = parse_experiment({**TINY, "conditions": {
        "noisy": {"scenario": "realistic", "level": 1.0}}})
    spec = cell_spec(experiment, "vi", "noisy")
    assert spec.scenario == "realistic"
    assert load_experiment("models/experiments/estimators.yaml") \
        .conditions["realistic"].scenario == "realistic"


def test_convergence_times_get_their_ecdf_figure(tmp_path):
    experiment = parse_experiment(TINY)
    table = []
    for k, method in enumerate(experiment.methods):
        for condition in experiment.conditions:
            # the methods' position times agree on links_1pct only
            scale = 1 if condition == "links_1pct" else k + 1
            rows = [{"success": True, "observer.attitude_converged_s":
                     0.1 * (i + 1) * (k + 1),
                     "observer.position_converged_s": None if i == 0
                     else 0.2 * i * scale} for i in range(4)]
            table.append(cell_rows(rows, method, condition, experiment))
    assert table[0]["attitude_converged_values"] == pytest.approx(
        [0.1, 0.2, 0.3, 0.4])
    assert table[0]["position_converged_values"][0] == float("inf")
    write_outputs(experiment, table, tmp_path)
    # one panel per condition where the methods' times differ
    attitude = (tmp_path / "attitude_converged_ecdf.svg").read_text()
    assert ">exact</text>" in attitude and ">links_1pct</text>" in attitude
    position = (tmp_path / "position_converged_ecdf.svg").read_text()
    assert ">exact</text>" in position
    assert ">links_1pct</text>" not in position
    report = (tmp_path / "report.html").read_text()
    assert report.count('<figure id="ecdf-') == 2
    # without convergence times there is no such figure
    plain = [{k: v for k, v in r.items() if not k.endswith("_values")}
             for r in table]
    write_outputs(experiment, plain, tmp_path / "plain")
    assert not list((tmp_path / "plain").glob("*_ecdf.svg"))
    assert '<figure id="ecdf-' not in (tmp_path / "plain" /
                                       "report.html").read_text()


def test_a_condition_runs_only_the_methods_it_names(tmp_path, monkeypatch):
    """The cells a condition's ``methods`` leaves out are not run, are
    absent from the table and are named as not run in table.md and the
    report."""
    experiment = parse_experiment({**TINY, "conditions": {
        **TINY["conditions"],
        "vi_map": {"group": "VI", "level": 2.0, "methods": ["vi"],
                   "overrides": {"loop": {"calibration": {
                       "landmark_map_error_m": 0.002}}}}}})
    assert experiment.skipped() == [("proprioceptive", "vi_map")]
    ran, pools = [], []

    def fake_sweep(spec, cell, pool=None, **_):
        ran.append(cell.name)
        pools.append(pool)

    monkeypatch.setattr("drake_vio.compare.run_sweep", fake_sweep)
    monkeypatch.setattr("drake_vio.compare._read_rows", lambda folder, n: [
        {"success": True, "tracking.rms_position_error_m": 1e-3}] * n)
    table = run_compare(experiment, tmp_path, progress=False)
    assert ran == ["vi__exact", "vi__links_1pct", "vi__vi_map",
                   "proprioceptive__exact", "proprioceptive__links_1pct"]
    # every cell on one process pool (its workers import and build once)
    assert isinstance(pools[0], ProcessPoolExecutor)
    assert all(pool is pools[0] for pool in pools)
    assert [(r["method"], r["condition"]) for r in table] == [
        tuple(name.split("__")) for name in ran]
    note = "Not run (their condition names the methods it enters): " \
           "proprioceptive × vi_map."
    assert (tmp_path / "table.md").read_text().rstrip().endswith(note)
    assert "proprioceptive × vi_map" in (tmp_path / "report.html").read_text()
    with open(tmp_path / "table.csv") as f:
        assert len(list(csv.DictReader(f))) == 5


def _scenario_fields(scenario):
    """A loaded scenario as {dotted field: value}."""
    return flatten(yaml.safe_load(dump_scenario(scenario)))


@pytest.mark.slow
def test_the_calibration_experiment_skips_only_what_cannot_matter():
    """Each cell calibration.yaml leaves out pairs a method whose loop does
    not read the estimate (proprioceptive feedback, or the joint-space law)
    with a condition that changes only the VI scheme's own calibration
    (extrinsics, landmark map); and the VI methods run every condition."""
    experiment = load_experiment("models/experiments/calibration.yaml")
    skipped = experiment.skipped()
    assert len(skipped) == 4 and len(experiment.cells()) == 28
    vi_calibration = ("loop.calibration.extrinsic_error.",
                      "loop.calibration.landmark_map_error_m")
    for method, condition in skipped:
        loop = sample_scenario(cell_spec(experiment, method, "exact"),
                               0).loop
        assert (loop.feedback == "proprioceptive"
                or loop.controller_law == "joint_space_ik")
        exact, erred = (_scenario_fields(sample_scenario(cell_spec(
            experiment, "vi_hybrid", c), 0)) for c in ("exact", condition))
        changed = [f for f in exact if exact[f] != erred[f]]
        assert changed and all(f.startswith(vi_calibration)
                               for f in changed), changed
    for method in ("vi_hybrid", "vi_invariant_ekf"):
        assert all(cell.method != method for cell in skipped)


# The shipped experiments' methods and fixed overrides as they were
# written before the loop section held them (their draws still are).
_OLD_SPELLING = {
    "methods": {
        "vi_invariant_ekf": {"observer": {"kind": "invariant_ekf"}},
        "proprioceptive": {"controller": {"feedback": "proprioceptive"}},
        "joint_space_ik": {"controller": {"law": "joint_space_ik"}},
        "flow_only": {"observer": {"kind": "flow_only"}},
        "invariant_ekf": {"observer": {
            "kind": "invariant_ekf", "ekf": {"attitude_sigma_deg": 90.0,
                                             "position_sigma_m": 0.6}}},
        "invariant_ekf_kabsch": {"observer": {
            "kind": "invariant_ekf", "initialization": "kabsch",
            "ekf": {"attitude_sigma_deg": 90.0, "position_sigma_m": 0.6}}},
        "invariant_ekf_bias": {"observer": {
            "kind": "invariant_ekf", "ekf": {
                "attitude_sigma_deg": 90.0, "position_sigma_m": 0.6,
                "bias_states": True}}},
    },
    "conditions": {
        "vi_map_2mm": {"overrides": {"observer": {
            "landmark_map_error_m": 0.002}}},
        # a draw in the new spelling, as a user may now write it
        "joints_0.5deg": {"vary": {
            "loop.calibration.model_errors.joint_offset_deg": {
                "random_signs": {"magnitude": 0.5, "size": 6}}}},
    },
}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["calibration", "estimators", "hydraulic"])
def test_a_shipped_experiment_in_the_old_spelling_runs_the_same(name):
    """Written the old way, every cell of the experiment loads the same
    scenarios as the shipped file's (samples 0 and 1: seeds and signs)."""
    path = compare.EXPERIMENT_DIR / f"{name}.yaml"
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    old = copy.deepcopy(data)
    rewritten = 0
    for section in ("methods", "conditions"):
        for key, fields in _OLD_SPELLING[section].items():
            if key not in old[section]:
                continue
            if section == "methods":
                old[section][key] = fields
            elif "vary" in fields:
                old[section][key]["vary"] = fields["vary"]
            else:
                old[section][key].update(fields)
            rewritten += 1
    assert rewritten >= 1
    new, old = parse_experiment(data), parse_experiment(old)
    assert new.cells() == old.cells()
    for cell in new.cells():
        for i in (0, 1):
            assert dump_scenario(sample_scenario(
                cell_spec(new, *cell), i)) == dump_scenario(sample_scenario(
                    cell_spec(old, *cell), i)), (cell, i)


@pytest.mark.slow
def test_the_observer_calibration_does_not_reach_a_proprioceptive_loop():
    """What the skip relies on, measured: the observer's extrinsic and map
    errors move the VI loop's tracking by about their size, and leave the
    proprioceptive loop's as it is (to rounding: ideal encoders, exact
    model, so its error is ~1e-14)."""
    errors = ("{landmark_map_error_m: 0.002, extrinsic_error: {position_m: "
              "[0.001, -0.001, 0.001], rpy_deg: [0.1, 0.1, -0.1]}}")
    for feedback, moved in (("visual_inertial", True),
                            ("proprioceptive", False)):
        text = ("duration: 2.5\ntrajectory: {start_s: 1.0}\n"
                f"loop: {{feedback: {feedback}")
        exact = run_metrics(text + "}")["tracking"]["rms_position_error_m"]
        erred = run_metrics(text + f", calibration: {errors}}}")[
            "tracking"]["rms_position_error_m"]
        assert (abs(erred - exact) > 2e-4) == moved, (feedback, exact, erred)
        if not moved:
            assert erred == pytest.approx(exact, abs=1e-9)


def _durations(experiment):
    return {cell: sample_scenario(cell_spec(experiment, *cell), 0).duration
            for cell in experiment.cells()}


@pytest.mark.slow
def test_quick_keeps_two_seeds_and_short_runs(tmp_path):
    quick = load_experiment("models/experiments/calibration.yaml", quick=True)
    full = load_experiment("models/experiments/calibration.yaml")
    assert (quick.seeds, full.seeds) == (2, 20)
    assert set(_durations(quick).values()) == {8.0}
    assert min(_durations(full).values()) > 8.0
    # An experiment with shorter runs keeps them, its numbers read as the
    # full run reads them (issue 22, defect 13: `3e0` is YAML text, and
    # --quick raised a TypeError on it).
    (tmp_path / "e.yaml").write_text(
        "overrides: {duration: 3e0}\nseeds: 3\nmethods: {vi: {}}\n"
        "conditions: {exact: {}, long: {overrides: {duration: 12}}}\n")
    quick = load_experiment(tmp_path / "e.yaml", quick=True)
    assert _durations(quick) == {("vi", "exact"): 3.0, ("vi", "long"): 8.0}
    assert _durations(load_experiment(tmp_path / "e.yaml")) == {
        ("vi", "exact"): 3.0, ("vi", "long"): 12.0}


def test_a_shipped_experiment_is_found_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert compare.experiment_file("calibration") == \
        compare.EXPERIMENT_DIR / "calibration.yaml"
    assert compare.experiment_file("estimators.yaml") == \
        compare.EXPERIMENT_DIR / "estimators.yaml"
    # A file of that name here wins; a path is never looked up.
    (tmp_path / "calibration.yaml").write_text("x")
    assert compare.experiment_file("calibration.yaml").resolve() == \
        (tmp_path / "calibration.yaml").resolve()
    assert compare.experiment_file("sub/estimators") == \
        compare.Path("sub/estimators")
    assert compare.load_experiment("estimators").cells()
