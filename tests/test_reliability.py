"""Bad inputs and interruptions end in one clear line, and leave nothing
behind (docs/reliability.md has the table of cases)."""

import os
import signal
import subprocess
import sys
import time

import pytest
from scenario_runs import start_simulate

from drake_vio import cli

CASES = [
    (["--scenario-name", "realistic", "--scenario-text",
      "{controller: {rate_hz: 0}}"], "needs a sampled controller"),
    (["--out", "/"], "--out: / is the root folder"),
    (["--out", ""], "--out: give a folder name"),
    (["--out", "."], "is the working directory itself"),
    (["--scenario-text", "{stereo: {rate_hz: 1.0e+9}}"],
     "stereo.rate_hz must be <= 10000 Hz"),
    (["--scenario-text", "{log_period_s: 1.0e-9}"],
     "log_period_s must be in [0.0001, 0.1] s"),
    (["--scenario-text", "{duration: 1e308}"], "pass --long"),
    (["--scenario-text", "{seed: -1}"], "seed must be a whole number in"),
    (["--scenario-text", "{seed: 1e23}"], "scenario field 'seed'"),
    (["--scenario-text", "{simulator: {start_time: 10}}"],
     "simulator.start_time must be 0"),
    (["--scenario-text", "{landmarks: [[1,2,3],[1,2],[3,4,5]]}"],
     r"landmarks[1] must be a point"),
    (["--scenario-text", "{controller: {k_d: -1}}"], "controller.k_d"),
    (["--scenario-text", "{controller: 3}"], "controller must be a mapping"),
    (["--scenario-text", "{landmarks: [[3.2,-0.5,0],[3.54,-0.45,0],"
      "[3.2,-0.5,0],[3.37,0.25,0.3]]}"], "landmarks[2] repeats landmarks[0]"),
    (["--scenario-text", "{observer: {k_v1: -1}}"], "observer.k_v1"),
    (["--scenario-text", "duration: 3.0\nduration: 4.0"],
     "the key 'duration' is given twice"),
    (["--scenario-name", "../scenarios/paper"], "no built-in scenario"),
]


def _simulate(cwd, *args):
    return subprocess.run(
        [sys.executable, "-m", "drake_vio.cli", "simulate", "--no-replay",
         *args], capture_output=True, text=True, timeout=300, cwd=cwd)


@pytest.mark.parametrize("args, message", CASES)
def test_bad_input_is_one_line(tmp_path, monkeypatch, capsys, args,
                               message):
    """In process (cli.main), fast; the same cases through a subprocess in
    test_bad_input_exits_2_without_a_traceback."""
    if "--out" not in args:
        args = [*args, "--out", "X"]
    monkeypatch.chdir(tmp_path)
    status = cli.main(["simulate", "--no-replay", *args])
    err = capsys.readouterr().err
    assert status == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("drake-vio: error: ")
    assert message in lines[0]
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.slow
@pytest.mark.parametrize("args, message", CASES[:3] + CASES[-3:])
def test_bad_input_exits_2_without_a_traceback(tmp_path, args, message):
    if "--out" not in args:
        args = [*args, "--out", "X"]
    result = _simulate(tmp_path, *args)
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert message in lines[0] and "Traceback" not in result.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_binary_scenario_file_is_named(tmp_path):
    (tmp_path / "bin.yaml").write_bytes(b"\x00\x01\x02binary")
    result = _simulate(tmp_path, "--scenario", "bin.yaml", "--out", "X")
    assert result.returncode == 2
    assert "bin.yaml is not a text YAML file" in result.stderr


@pytest.mark.slow
def test_a_symlink_out_is_refused(tmp_path):
    (tmp_path / "target").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "target")
    result = _simulate(tmp_path, "--out", "link")
    assert result.returncode == 2 and "symbolic link" in result.stderr
    assert list((tmp_path / "target").iterdir()) == []


@pytest.mark.slow
def test_a_file_with_only_a_duration_runs(tmp_path):
    (tmp_path / "m.yaml").write_text("duration: 0.5\n")
    result = _simulate(tmp_path, "--scenario", "m.yaml", "--out", "X")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "X" / "metrics.json").is_file()


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_signal_leaves_no_staging_folder(tmp_path, signum):
    process = start_simulate(tmp_path, "{duration: 60.0}")
    time.sleep(1.0)
    process.send_signal(signum)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 128 + signum
    assert "nothing written" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_meshcat_without_replay_writes_no_replay(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "drake_vio.cli", "simulate", "--meshcat",
         "--no-replay", "--out", "X", "--scenario-text", "{duration: 0.3}"],
        capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert not (tmp_path / "X" / "replay.html").exists()
    assert (tmp_path / "X" / "metrics.json").is_file()


@pytest.mark.slow
def test_demo_seeds_and_speeds_are_checked(tmp_path):
    for args, message in ((["sensors-demo", "--seed", "-1"], "--seed"),
                          (["observer-demo", "--seed", "4294967296"],
                           "--seed"),
                          (["sensors-demo", "--seconds-per-side", "inf"],
                           "must be finite")):
        result = subprocess.run(
            [sys.executable, "-m", "drake_vio.cli", *args, "--out", "X"],
            capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert result.returncode == 2 and message in result.stderr
        assert "Traceback" not in result.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_lost_landmarks_are_reported_with_their_spans():
    from drake_vio.scenario import load_scenario
    from drake_vio.simulate import metrics, series, simulate
    # Four landmarks that leave the view while the tool goes round the
    # square (at ~9.4 s); the failure bound is raised to see the report.
    scenario = load_scenario(text=(
        "{duration: 12.0, landmarks: [[2.77,-0.05,0],[2.87,-0.05,0],"
        "[2.82,0.05,0],[2.82,0,0.1]], failure: {max_lost_landmarks_s: 10.0,"
        " max_tracking_error_m: 100.0, max_estimate_error_m: 1000.0}}"))
    handles, data, wall, status = simulate(scenario, progress=False)
    m = metrics(scenario, handles, data, wall,
                series(scenario, handles, data), status)
    spans = m["observer"]["lost_landmark_spans_s"]
    assert spans and all(b > a for a, b in spans)
    assert 9.0 < spans[0][0] < 10.0
    assert any("fewer than 3 landmarks" in w for w in m["warnings"])
    assert m["observer"]["min_landmarks_in_use"] < 3


@pytest.mark.slow
def test_a_failed_final_move_leaves_nothing_hidden(tmp_path, monkeypatch,
                                                   capsys):
    """The results are complete but cannot be moved into --out: the
    staging folder goes too, and the line says where they were meant to
    go."""
    from drake_vio.report import output
    real_replace = os.replace

    def failing(src, dst):
        if ".partial-" in str(src):
            raise OSError(13, "Permission denied")
        return real_replace(src, dst)

    monkeypatch.setattr(output.os, "replace", failing)
    monkeypatch.chdir(tmp_path)
    status = cli.main(["simulate", "--no-replay", "--out", "X",
                       "--scenario-text", "{duration: 0.2}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert err[-1].startswith("drake-vio: error: --out: could not move the "
                              "results into X")
    assert "nothing was written" in err[-1]
    assert list(tmp_path.iterdir()) == []
