"""The command line: results written, bad input reported in one line."""

import base64
import json
import re

import numpy as np
import pytest

from drake_vio import cli
from drake_vio.report import figures


def _replay_commands(html):
    """The msgpack commands a StaticHtml replay feeds its viewer."""
    payloads = re.findall(
        r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [base64.b64decode(p) for p in payloads]


@pytest.mark.slow
def test_sensors_demo_writes_its_results(tmp_path, capsys):
    out = tmp_path / "sensors"
    status = cli.main(["sensors-demo", "--out", str(out),
                       "--seconds-per-side", "2.5"])
    assert status == 0
    assert {p.name for p in out.iterdir()} == {
        "metrics.json", "sensors.npz", "sensors.png", "replay.html"}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["stereo"]["min_valid_landmarks"] == 6
    assert metrics["warnings"] == []
    assert 0 < metrics["torque"]["peak_demand_fraction"] < 1
    # Pixel noise really reaches the measurements, at the stereo model's
    # scale (depth σ of a few mm at ~1 m).
    assert 1e-4 < metrics["stereo"]["rms_error_m"] < 2e-2
    commands = _replay_commands((out / "replay.html").read_text())
    assert any(b"/drake/landmarks/5" in c for c in commands)
    animation = [c for c in commands if b"set_animation" in c]
    assert len(animation) == 1
    assert b"/drake/camera" in animation[0]  # the frustum moves
    log = np.load(out / "sensors.npz")
    assert log["gyro"].shape[1] == 3 and log["landmarks"].shape[1] == 18
    # The IMU holds a real sample from t = 0 (no zero reading).
    assert np.linalg.norm(log["accel"][0]) > 9.0
    assert list(tmp_path.glob(".*partial*")) == []


def test_missing_output_parent_is_one_line_error(tmp_path, capsys):
    out = tmp_path / "no" / "such" / "folder"
    status = cli.main(["sensors-demo", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1 and err[0].startswith("drake-vio: error: --out")
    assert not (tmp_path / "no").exists()


@pytest.mark.slow
def test_failed_run_leaves_nothing_behind(tmp_path, capsys, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(figures, "sensors_figure", broken)
    out = tmp_path / "sensors"
    status = cli.main(["sensors-demo", "--out", str(out), "--no-replay",
                       "--seconds-per-side", "0.2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert err[-1] == "drake-vio: error: figure failed"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_too_fast_a_lap_is_reported(tmp_path, capsys):
    status = cli.main(["sensors-demo", "--out", str(tmp_path / "fast"),
                       "--no-replay", "--seconds-per-side", "0.3"])
    assert status == 0
    metrics = json.loads((tmp_path / "fast" / "metrics.json").read_text())
    assert metrics["joints"]["peak_speed_fraction"] > 1
    assert any("velocity limit" in w for w in metrics["warnings"])
    assert "warning: joint speed" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["sensors-demo", "--seconds-per-side", "-1"], "must be positive"),
    (["bench", "--repeat", "0"], "--repeat: must be positive"),
    (["bench", "--repeat", "2.5"], "--repeat: expected a whole number"),
])
def test_bad_number_is_rejected_by_the_parser(capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.slow
def test_observer_demo_writes_figures_and_replay(tmp_path):
    out = tmp_path / "observer"
    status = cli.main(["observer-demo", "--out", str(out),
                       "--seconds-per-side", "2.5"])
    assert status == 0
    assert {p.name for p in out.iterdir()} == {
        "metrics.json", "observer.npz", "estimation_error.png",
        "flow_only_vs_hybrid.png", "replay.html"}
    metrics = json.loads((out / "metrics.json").read_text())
    contrast = metrics["from_180_deg"]
    assert contrast["hybrid"]["jumps"] >= 1
    assert contrast["flow"]["jumps"] == 0
    assert (contrast["flow"]["seconds_above_179_deg"]
            > 10 * max(contrast["hybrid"]["seconds_above_179_deg"], 0.01))
    commands = _replay_commands((out / "replay.html").read_text())
    animation = [c for c in commands if b"set_animation" in c]
    assert b"/drake/imu_estimate" in animation[0]
    assert b"/drake/imu_true" in animation[0]
