"""A results folder explains itself: the full scenario (which reproduces
the metrics), the provenance, and nothing of an older run."""

import json

import pytest

from drake_vio.scenario import dump_scenario, load_scenario
from drake_vio.simulate import write_results

WALL = ("wall_time_s", "realtime_factor")


def _strip(metrics):
    return {k: v for k, v in metrics.items() if k not in WALL}


@pytest.mark.slow
def test_scenario_yaml_reproduces_the_metrics(tmp_path):
    scenario = load_scenario(name="realistic", text=(
        "{duration: 1.5, seed: 7, observer: {initial_rpy_deg: [10, 20, 150]}}"))
    first = write_results(scenario, tmp_path / "a", progress=False)
    saved = tmp_path / "a" / "scenario.yaml"
    again = write_results(load_scenario(filename=saved), tmp_path / "b",
                          progress=False)
    assert _strip(again) == _strip(first)
    # The dump is a fixed point, null optional fields included.
    assert dump_scenario(load_scenario(filename=saved)) == saved.read_text()
    paper = load_scenario(name="paper")
    assert paper.controller.friction_compensation_epsilon is None
    (tmp_path / "p.yaml").write_text(dump_scenario(paper))
    loaded = load_scenario(filename=tmp_path / "p.yaml")
    assert loaded.controller.friction_compensation_epsilon is None
    assert loaded.observer == paper.observer
    assert dump_scenario(loaded) == dump_scenario(paper)


@pytest.mark.slow
def test_provenance_and_a_folder_replaced_whole(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    # an older run's folder (a run replaces only a run's own folder)
    (out / "metrics.json").write_text('{"status": "ok"}')
    (out / "replay.html").write_text("an older run's replay")
    write_results(load_scenario(text="{duration: 0.3}"), out,
                  progress=False)
    assert not (out / "replay.html").exists()  # no file of the older run
    names = {p.name for p in out.iterdir()}
    assert {"metrics.json", "scenario.yaml", "provenance.json",
            "log.npz"} <= names
    info = json.loads((out / "provenance.json").read_text())
    for key in ("drake_vio_version", "git_commit", "python", "drake",
                "numpy", "platform", "command_line"):
        assert key in info
    assert info["drake"].startswith("1.") and info["numpy"]
    assert list(tmp_path.glob(".run.*")) == []  # no staging left
