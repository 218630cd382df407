"""Issue 32's hostile cases, one test each (docs/reliability.md, "The
cases of issue 32"), and issue 30's honest status (``limits_exceeded``).

Most run in process; the few that need a process of their own (signals,
exit statuses) are short."""

import copy
import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import yaml
from scenario_runs import start_simulate

from drake_vio import cli, simulate, sweep
from drake_vio.report.output import (
    check_output_dir,
    json_ready,
    staged_output_dir,
    strict_dumps,
)
from drake_vio.run_status import (
    DIVERGED_SPEED_FRACTION,
    STATUSES,
    LimitsConfig,
    RunStatus,
    limits_status,
    status_of_exception,
)
from drake_vio.scenario import MAX_YAML_VALUES, load_scenario, load_yaml
from drake_vio.validation import ScenarioError

REPO = Path(__file__).resolve().parents[1]


def _reject(constant):
    raise ValueError(f"bare {constant} in JSON")


def _strict(text):
    """``json.loads`` that refuses NaN and Infinity."""
    return json.loads(text, parse_constant=_reject)


def _thread_pool():
    """An executor for run_sweep that runs in this process (no spawn)."""
    return ThreadPoolExecutor(max_workers=1)


def _spec(tmp_path, **fields):
    data = {"scenario": "paper", "overrides": {"duration": 0.05},
            "samples": 2, "seed": 3, **fields}
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(data))
    return sweep.load_spec(path)


# --------------------------------------------------------------------------
# 1, 8, 14: one door for every failure


@pytest.mark.parametrize("error, status, words", [
    (SystemExit("Failure at multibody_plant.cc:1 in SetPositions(): "
                "condition 'AllFinite(q)' failed."), "diverged",
     "Drake assertion: Failure at"),
    (SystemExit("Failure at x.cc:2 in Foo(): condition 'a < b' failed."),
     "error", "Drake assertion"),
    (np.linalg.LinAlgError("SVD did not converge"), "diverged",
     "LinAlgError: SVD did not converge"),
    (ZeroDivisionError("float division by zero"), "diverged",
     "ZeroDivisionError"),
    (FloatingPointError("overflow encountered"), "diverged",
     "FloatingPointError"),
    (KeyError("x"), "error", "'x'"),
])
def test_every_failure_is_a_status(error, status, words):
    got = status_of_exception(error, 0.25)
    assert (got.status, got.time_s) == (status, 0.25)
    assert words in got.reason and "\n" not in got.reason


def test_a_huge_reason_is_cut_to_one_readable_line():
    got = status_of_exception(RuntimeError("x" * 10_000_000 + "\nmore"), 1)
    assert len(got.reason) < 600 and "10000000 characters" in got.reason


def test_a_failure_before_the_first_step_is_a_status_with_its_files(
        tmp_path, monkeypatch):
    """A numerical failure where the simulator starts (numpy's
    LinAlgError, as ``observer.schedule.k_R: 1e300`` gave): status
    ``diverged`` at t = 0 with the reason; empty logs give null metrics,
    not numpy's broadcast error; --keep-failed writes what there is, as
    strict JSON."""
    def fail(*args):
        raise np.linalg.LinAlgError("SVD did not converge")
    monkeypatch.setattr(simulate, "start_simulator", fail)
    scenario = load_scenario(text="{duration: 0.5}")
    with pytest.raises(simulate.RunFailedError) as info:
        simulate.write_results(scenario, tmp_path / "out", progress=False,
                               keep_failed=True)
    m = info.value.metrics
    assert (m["status"], m["status_time_s"]) == ("diverged", 0.0)
    assert "SVD did not converge" in m["reason"]
    assert "status diverged" in str(info.value)
    written = _strict((tmp_path / "out" / "metrics.json").read_text())
    assert written["status"] == "diverged"
    assert written["realtime_factor"] is None
    assert any("the metrics could not be computed" in w
               for w in written["warnings"]), written["warnings"]
    with np.load(tmp_path / "out" / "log.npz") as log:
        assert log["state"].shape[0] == 0
    for path in (tmp_path / "out").glob("*.json"):
        _strict(path.read_text())


def test_a_drake_assertion_in_a_sweep_is_a_row_and_the_sweep_goes_on(
        tmp_path, monkeypatch):
    """Issue 32 case 1: pydrake raises Drake's assertions as SystemExit,
    which ``except Exception`` does not catch; one such sample ended
    every sweep. Now it is a row, and the other rows are run."""
    spec = _spec(tmp_path, vary={"controller.k_d": {"uniform": [4.0, 6.0]}})
    bad = sweep.sample_values(spec, 0)["controller.k_d"]
    real = simulate.simulate

    def asserting(scenario, *args, **kwargs):
        if scenario.controller.k_d == bad:
            raise SystemExit("Failure at multibody_plant.cc:1 in "
                             "SetPositions(): condition 'AllFinite(q)' "
                             "failed.")
        return real(scenario, *args, **kwargs)
    monkeypatch.setattr(simulate, "simulate", asserting)
    with _thread_pool() as pool:
        summary = sweep.run_sweep(spec, tmp_path / "out", jobs=1,
                                  progress=False, pool=pool)
    rows = [_strict((tmp_path / "out" / "rows" / f"{i}.json").read_text())
            for i in range(2)]
    assert rows[0]["status"] == "diverged"
    assert "Drake assertion: Failure at" in rows[0]["reason"]
    assert rows[1]["status"] == "ok"
    assert summary["statuses"] == {"diverged": 1, "ok": 1}


def test_a_jib_too_soft_to_hold_itself_is_refused_in_one_line():
    """Issue 32 case 1's value, stiffness 1e-310: its sag overflowed into
    Drake's SetPositions assertion; now the build refuses it by name."""
    from drake_vio.diagram import build_closed_loop
    scenario = load_scenario(text="{arm: {flexibility: {damping_ratio: "
                             "0.02, stiffness_nm_per_rad: 1.0e-310}}}")
    with pytest.raises(ValueError, match="arm.flexibility: the jib sags"):
        build_closed_loop(scenario, log=False)


# --------------------------------------------------------------------------
# 2: pacing that listens; 9, 13, 14: bounds


@pytest.mark.parametrize("text, message", [
    ("{simulator: {target_realtime_rate: 1e-6}}",
     "simulator.target_realtime_rate must be 0"),
    ("{simulator: {target_realtime_rate: .inf}}",
     "simulator.target_realtime_rate must be finite"),
    ("{log_period_s: 5}", "log_period_s must be in [0.0001, 0.1]"),
    ("{trajectory: {seconds_per_side: 1e-300}}",
     "trajectory.seconds_per_side must be in [0.1, 3600]"),
    ("{trajectory: {start_s: 1e300}}", "trajectory.start_s must be <="),
    ("{arm: {flexibility: {mode_hz: 0.5, damping_ratio: 0.1}}}",
     "arm.flexibility.mode_hz must be in [2, 50]"),
    ("{limits: {speed_fraction: 0}}", "limits.speed_fraction must be"),
    ("{limits: {demand_fraction: 1e300}}", "limits.demand_fraction must be"),
    ("{limits: {for_s: -1}}", "limits.for_s must be in [0, 3600]"),
])
def test_bounds_are_one_line(text, message):
    with pytest.raises(ScenarioError) as error:
        load_scenario(text=text)
    assert str(error.value).startswith(message), str(error.value)


@pytest.mark.parametrize("text, message", [
    # The documented extremes on the 1 ms step: they diverged in 25 ms.
    ("{arm: {flexibility: {mode_hz: 4, damping_nms_per_rad: 1e8}}}",
     "the jib's damping (1e+08 N·m·s/rad"),
    ("{arm: {flexibility: {stiffness_nm_per_rad: 1e9, damping_ratio: "
     "0.02}}}", "the jib's mode"),
])
def test_a_jib_the_step_cannot_resolve_is_refused(text, message):
    from drake_vio.diagram import build_closed_loop
    scenario = load_scenario(name="hydraulic", text=text)
    with pytest.raises(ValueError, match="too") as error:
        build_closed_loop(scenario, log=False)
    assert message in str(error.value)
    assert "simulator.max_step_size = 0.001" in str(error.value)


def test_the_lowest_documented_mode_holds_its_sag_at_every_position():
    """mode_hz 0.5, the old documented minimum, was always refused for
    sag; the new minimum (2 Hz, derived) builds at the farthest joint."""
    from drake_vio.diagram import build_closed_loop
    for position in (0.1, 1.9):
        scenario = load_scenario(text=f"{{arm: {{flexibility: {{mode_hz: "
                                 f"2, damping_ratio: 0.1, position_m: "
                                 f"{position}}}}}}}")
        handles = build_closed_loop(scenario, log=False)
        sag = handles.q0[handles.arm.flex_joint.position_start()]
        assert 0.0 < abs(sag) < 0.1


def test_a_blow_up_is_diverged_not_lost_landmarks():
    """Issue 32 case 9: the 4 Hz jib on ``paper``'s 10 ms steps reaches
    1e19x the speed limit by 0.16 s and was reported lost_landmarks."""
    scenario = load_scenario(text="{duration: 0.4, arm: {flexibility: "
                             "{mode_hz: 4, damping_ratio: 0.02}}}")
    _, _, _, status = simulate.simulate(scenario, progress=False)
    assert status.status == "diverged", status
    assert f"more than {DIVERGED_SPEED_FRACTION:g}x" in status.reason
    assert status.time_s <= 0.2


def _paced_run(tmp_path, signum):
    process = start_simulate(
        tmp_path, "{duration: 2, simulator: {target_realtime_rate: 0.05}}")
    time.sleep(1.5)  # inside the paced run (2 s take 40 s)
    sent = time.monotonic()
    process.send_signal(signum)
    _, err = process.communicate(timeout=30)
    return time.monotonic() - sent, process.returncode, err


@pytest.mark.parametrize("signum", [
    signal.SIGTERM, pytest.param(signal.SIGINT, marks=pytest.mark.slow)])
def test_a_paced_run_ends_within_2_s_of_a_signal(tmp_path, signum):
    """Issue 32 case 2: Drake's pacing slept in C++ and ignored SIGTERM
    and Ctrl-C (9 min 37 s); the monitor paces in Python now."""
    elapsed, code, err = _paced_run(tmp_path, signum)
    assert elapsed < 2.0, elapsed
    assert code == 128 + signum
    assert "nothing written" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_while_pydrake_loads_is_one_line(tmp_path):
    """Issue 32 case 15: the handlers are installed before the parser
    imports pydrake (~0.7 s)."""
    process = subprocess.Popen(
        [sys.executable, "-m", "drake_vio.cli", "simulate", "--no-replay",
         "--out", "X"], cwd=tmp_path, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    # Wait until the process is loading Drake's library (past the
    # interpreter's own start, which a loaded machine makes slow).
    maps = Path(f"/proc/{process.pid}/maps")
    deadline = time.monotonic() + 60
    while ("drake" not in maps.read_text()
           and time.monotonic() < deadline and process.poll() is None):
        time.sleep(0.01)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130
    assert err.strip().splitlines() == [
        "drake-vio: interrupted; nothing written"], err


# --------------------------------------------------------------------------
# 3, 4, 6: folders that know their owner


@pytest.mark.parametrize("entries, message", [
    (["rows/0.json"], "holds a drake-vio sweep or comparison (rows)"),
    (["cells/a/rows/0.json"], "holds a drake-vio sweep or comparison"),
    ([".drake-vio.lock"], "is in use or kept by a drake-vio sweep"),
    (["notes.txt"], "holds files that no drake-vio run wrote"),
])
def test_simulate_refuses_a_folder_it_did_not_write(tmp_path, entries,
                                                    message):
    out = tmp_path / "out"
    for entry in entries:
        (out / entry).parent.mkdir(parents=True, exist_ok=True)
        (out / entry).write_text("{}")
    with pytest.raises(ValueError, match="--out: ") as error:
        check_output_dir(out)
    assert message in str(error.value)
    for entry in entries:
        assert (out / entry).exists()
    # A sweep or a comparison resumes in it.
    assert check_output_dir(out, run=False) == out


def test_simulate_replaces_its_own_run_and_refuses_a_sweep_that_took_it(
        tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text("{}")
    check_output_dir(out)  # a run's own folder: replaced whole
    with pytest.raises(ValueError, match="in use or kept"):
        with staged_output_dir(out) as stage:
            (stage / "metrics.json").write_text("{}")
            with sweep.FolderLock(out):  # a sweep starts meanwhile
                pass
            (out / ".drake-vio.lock").write_text("")
    assert (out / "metrics.json").read_text() == "{}"
    assert not list(tmp_path.glob(".out.partial-*"))


def test_a_held_lock_refuses_simulate(tmp_path):
    out = tmp_path / "out"
    with sweep.FolderLock(out):
        assert cli.main(["simulate", "--no-replay", "--out", str(out)]) == 2
    assert not out.exists()


def test_a_symlinked_lock_never_touches_its_target(tmp_path):
    """Issue 32 case 6: ``ln -s precious.txt out/.drake-vio.lock``."""
    precious = tmp_path / "precious.txt"
    precious.write_text("keep me")
    out = tmp_path / "out"
    out.mkdir()
    (out / sweep.LOCK_NAME).symlink_to(precious)
    with pytest.raises(sweep.SpecError, match="is a symbolic link"):
        with sweep.FolderLock(out):
            pass
    assert precious.read_text() == "keep me"


def test_error_rows_of_a_changed_scenario_are_rerun_once_it_is_back(
        tmp_path):
    """Issue 32 case 4: rows that failed because the scenario file was
    edited mid-sweep stayed errors for good after it was restored."""
    scenario = tmp_path / "scen.yaml"
    scenario.write_text("duration: 0.05\n")
    spec = _spec(tmp_path, scenario="scen.yaml", overrides={})
    out = tmp_path / "out"
    with _thread_pool() as pool:
        sweep.run_sweep(replace_samples(spec, 1), out, jobs=1,
                        progress=False, pool=pool)
        scenario.write_text("duration: 0.06\n")  # edited mid-sweep
        row = sweep.run_sample(spec, 1)
        assert row["status"] == "error" and row["input_changed"]
        assert "changed since the sweep was checked" in row["reason"]
        (out / "rows" / "1.json").write_text(json.dumps(row))
        scenario.write_text("duration: 0.05\n")  # restored
        summary = sweep.run_sweep(spec, out, jobs=1, progress=False,
                                  pool=pool)
    assert summary["statuses"] == {"ok": 2}
    assert summary["resumed_samples"] == 1


def replace_samples(spec, samples):
    other = copy.copy(spec)
    other.samples = samples
    return other


# --------------------------------------------------------------------------
# 5: overlapping vary paths; checking never writes into the spec


@pytest.mark.parametrize("vary", [
    {"controller.k_d": {"uniform": [3, 8]},
     "controller": {"choice": [{"k_p": 1.0}, {"k_p": 2.0}]}},
    {"controller": {"choice": [{"k_p": 1.0}, {"k_p": 2.0}]},
     "controller.k_d": {"uniform": [3, 8]}},
    {"observer.initial_rpy_deg": {"uniform_so3": {}},
     "observer.initial_rpy_deg.x": {"uniform": [0, 1]}},
])
def test_overlapping_vary_paths_are_refused_naming_both(tmp_path, vary):
    first, second = list(vary)
    with pytest.raises(sweep.SpecError) as error:
        sweep.parse_spec({"scenario": "paper", "vary": vary})
    message = str(error.value)
    assert f"vary.{first} and vary.{second} overlap" in message, message
    assert "\n" not in message


def test_checking_a_spec_never_writes_into_it():
    data = {"scenario": "paper", "overrides": {"controller": {"k_d": 4.0}},
            "vary": {"controller.gamma": {"uniform": [1, 2]},
                     "loop.calibration": {"choice": [
                         {"landmark_map_error_m": 0.0},
                         {"landmark_map_error_m": 0.001}]}}}
    before = copy.deepcopy(data)
    spec = sweep.parse_spec(data)
    assert data == before
    sweep.sample_scenario(spec, 0)
    sweep.sample_scenario(spec, 1)
    assert spec.vary["loop.calibration"] == before["vary"][
        "loop.calibration"]


def test_overlap_is_by_whole_names():
    assert sweep.overlapping("controller", "controller.k_d")
    assert sweep.overlapping("a.b", "a.b")
    assert not sweep.overlapping("controller.k_d", "controller.k_d1")
    assert not sweep.overlapping("imu", "imu_x")


# --------------------------------------------------------------------------
# 10: size limits on input


def _bomb(depth, width=9):
    lines = [f"a0: &a0 [{', '.join(['x'] * width)}]"]
    for k in range(1, depth):
        lines.append(f"a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * width)}]")
    return "\n".join(lines) + "\n"


def test_an_alias_bomb_is_refused_before_it_expands(tmp_path):
    """Issue 32 case 10: 677 bytes of aliases inside a ``choice`` gave a
    522 MB error line or a MemoryError after 104 s."""
    started = time.perf_counter()
    with pytest.raises(ValueError, match=f"more than {MAX_YAML_VALUES} "
                       f"values"):
        load_yaml(_bomb(8), "spec.yaml")
    path = tmp_path / "spec.yaml"
    path.write_text(_bomb(8) + "scenario: paper\n"
                    "vary: {controller.k_d: {choice: *a7}}\n")
    with pytest.raises(sweep.SpecError) as error:
        sweep.load_spec(path)
    assert len(str(error.value)) < 300
    assert time.perf_counter() - started < 5.0
    assert load_yaml(_bomb(3), "small") is not None  # 819 values: fine


def test_merge_keys_merge():
    data = load_yaml("base: &b {k_d: 4, k_p: 1}\n"
                     "controller: {<<: *b, k_p: 3}\n", "t")
    assert data["controller"] == {"k_d": 4, "k_p": 3}
    with pytest.raises(ValueError, match="given twice"):
        load_yaml("controller: {k_p: 1, k_p: 2}", "t")


def test_huge_strings_and_lines_are_cut(tmp_path, capsys):
    with pytest.raises(ScenarioError) as error:
        load_scenario(text="{loop: {feedback: " + "x" * 10_000_000 + "}}")
    assert len(str(error.value)) < 300
    assert cli.main(["simulate", "--no-replay", "--out", str(tmp_path / "o"),
                     "--scenario-text",
                     "{controller: {variant: " + "y" * 5000 + "}}"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and len(err) < 700, len(err)


@pytest.mark.parametrize("make", ["fifo", "device", "folder"])
def test_a_scenario_that_is_not_a_regular_file_is_refused(tmp_path, make):
    if make == "fifo":
        path = tmp_path / "fifo.yaml"
        os.mkfifo(path)  # reading it would hang
    elif make == "device":
        path = Path("/dev/zero")  # reading it ran into a MemoryError
    else:
        path = tmp_path
    with pytest.raises(ScenarioError, match="is not a regular file"):
        load_scenario(str(path))
    with pytest.raises(sweep.SpecError, match="is not a regular file"):
        sweep.load_spec(path)


# --------------------------------------------------------------------------
# 12: JSON that parses


def test_json_ready_replaces_every_non_finite_value():
    tree = {"a": float("nan"), "b": [1.0, float("inf")],
            "c": {"d": -float("inf"), "e": np.float64("nan"),
                  "f": np.float32(2.0)}, "g": "NaN"}
    clean, names = json_ready(tree)
    assert names == ["a", "b.1", "c.d", "c.e"]
    assert _strict(strict_dumps(tree)) == {
        "a": None, "b": [1.0, None], "c": {"d": None, "e": None, "f": 2.0},
        "g": "NaN"}


@pytest.mark.slow
def test_every_file_of_a_run_and_a_sweep_parses_strictly(tmp_path):
    """Every JSON file a successful run, a failed run (``controller.k_d:
    1e308`` wrote bare NaN into metrics.json with --keep-failed) and a
    sweep with a diverged row write parses with parse_constant=reject."""
    scenario = load_scenario(text="{duration: 0.2}")
    simulate.write_results(scenario, tmp_path / "ok", progress=False)
    failing = load_scenario(text="{duration: 1.5, controller: {k_d: "
                            "1e308}}")
    with pytest.raises(simulate.RunFailedError):
        simulate.write_results(failing, tmp_path / "failed",
                               progress=False, keep_failed=True)
    failed = _strict((tmp_path / "failed" / "metrics.json").read_text())
    assert failed["status"] == "diverged"
    # (whether this run's figures hold NaN depends on how far it got
    # before the speed rule ended it; the nulling itself is
    # test_json_ready_replaces_every_non_finite_value's)
    assert all(isinstance(name, str) for name in failed.get("non_finite",
                                                            []))
    spec = _spec(tmp_path, samples=1, overrides={"duration": 1.5},
                 vary={"controller.k_d": {"choice": [1e308]}})
    with _thread_pool() as pool:
        summary = sweep.run_sweep(spec, tmp_path / "sweep", jobs=1,
                                  progress=False, pool=pool)
    assert summary["statuses"] == {"diverged": 1}, summary
    files = list(tmp_path.rglob("*.json"))
    # metrics and provenance of each run; the sweep's row, state, summary
    assert len(files) == 2 + 2 + 3, files
    for path in files:
        _strict(path.read_text())
    diverged = [_strict(p.read_text()) for p in
                (tmp_path / "sweep" / "rows").glob("[0-9]*.json")]
    assert diverged and all(row["status"] == "diverged" for row in diverged)


# --------------------------------------------------------------------------
# 16: diagram --out


def test_diagram_writes_the_format_its_suffix_names(tmp_path):
    from drake_vio.block_diagram import closed_loop_dot, write_block_diagram
    out = tmp_path / "x.dot"
    write_block_diagram(out)
    assert out.read_text() == closed_loop_dot()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.dot"]
    with pytest.raises(ValueError, match="must end in .svg"):
        write_block_diagram(tmp_path / "x.png")


def test_diagram_never_writes_through_a_symlink(tmp_path):
    from drake_vio.block_diagram import write_block_diagram
    target = tmp_path / "precious.txt"
    target.write_text("keep me")
    link = tmp_path / "link.svg"
    link.symlink_to(target)
    with pytest.raises(ValueError, match="is a symbolic link"):
        write_block_diagram(link)
    (tmp_path / "other.dot").symlink_to(target)
    with pytest.raises(ValueError, match="other.dot is a symbolic link"):
        write_block_diagram(tmp_path / "other.dot")
    assert target.read_text() == "keep me"


# --------------------------------------------------------------------------
# issue 30, item 2: an honest status, limits_exceeded


LIMIT = np.array([0.5, 0.6, 0.6, 1.0, 1.0, 1.5])
EFFORT = np.array([1e4, 3e4, 2e4, 3e3, 3e3, 1.5e3])
NAMES = ["slew", "lift", "tilt", "wrist_roll", "wrist_pitch", "wrist_yaw"]


# The mechanism at a tolerance of 1.1x for 0.1 s (the defaults are the
# limits themselves for 0.05 s: run_status.LimitsConfig).
_TOLERANCE = LimitsConfig(speed_fraction=1.1, demand_fraction=1.1,
                          for_s=0.1)


def _vibration(peak, joint=4, seconds=4.0, hz=12.0, period=0.01):
    """A speed log: a joint vibrating at ``hz`` with ``peak`` x its
    limit, the others at rest."""
    t = np.arange(0.0, seconds, period)
    v = np.zeros((len(t), 6))
    v[:, joint] = peak * LIMIT[joint] * np.sin(2 * np.pi * hz * t)
    return t, v


def test_a_vibration_beyond_the_limit_is_limits_exceeded():
    """A speed that crosses its limit twice a period is summed: the
    wrist vibrating at 2.8x (issue 30) spends 62 % of the time above
    1.1x (arcsin), far more than 0.1 s."""
    t, v = _vibration(2.8)
    status = limits_status(_TOLERANCE, t, v, LIMIT, NAMES, t,
                           np.zeros_like(v), EFFORT)
    assert status.status == "limits_exceeded"
    assert "wrist_pitch joint's speed" in status.reason
    assert "limits.speed_fraction = 1.1" in status.reason
    share = 1 - 2 / np.pi * np.arcsin(1.1 / 2.8)  # of the time
    above = float(status.reason.split(" x its limit (1) for ")[1].split(
        " s")[0])
    assert above == pytest.approx(share * 4.0, rel=0.05)  # (10 ms samples)
    # It was reached when the time above summed to for_s: within the
    # first two periods.
    assert status.time_s < 2 / 12.0


def test_within_the_tolerance_or_briefly_beyond_is_ok():
    t, v = _vibration(1.05)  # inside the tolerance
    assert limits_status(_TOLERANCE, t, v, LIMIT, NAMES, t,
                         np.zeros_like(v), EFFORT) is None
    t, v = _vibration(2.8, seconds=0.1)  # beyond it, for 0.06 s in all
    assert limits_status(_TOLERANCE, t, v, LIMIT, NAMES, t,
                         np.zeros_like(v), EFFORT) is None


def test_a_torque_demand_beyond_its_limit_is_named():
    t = np.arange(0.0, 1.0, 0.01)
    torque = np.zeros((len(t), 6))
    torque[50:70, 1] = 1.5 * EFFORT[1]  # the lift, 0.2 s at 1.5x
    status = limits_status(_TOLERANCE, t, np.zeros_like(torque), LIMIT,
                           NAMES, t, torque, EFFORT)
    assert status.status == "limits_exceeded"
    assert "lift joint's torque demand" in status.reason
    assert "limits.demand_fraction = 1.1" in status.reason
    assert status.time_s == pytest.approx(0.59)
    loose = LimitsConfig(demand_fraction=2.0)
    assert limits_status(loose, t, np.zeros_like(torque), LIMIT, NAMES, t,
                         torque, EFFORT) is None


def test_limits_exceeded_is_a_status_and_not_a_success():
    assert "limits_exceeded" in STATUSES
    row = {"status": "limits_exceeded"}
    assert not sweep.succeeded(row, {})
    assert sweep.succeeded({"status": "ok"}, {})


@pytest.mark.slow
def test_the_jib_beyond_the_hydraulics_ends_limits_exceeded(tmp_path):
    """Issue 30's Why 2: 2.80x the speed limit, 2.04x the torque demand,
    and it ended ok, exit 0."""
    done = subprocess.run(
        [sys.executable, "-m", "drake_vio.cli", "simulate", "--no-replay",
         "--out", "X", "--scenario-name", "hydraulic", "--scenario-text",
         "{duration: 4, arm: {flexibility: {mode_hz: 4, damping_ratio: "
         "0.02}}}"], cwd=tmp_path, capture_output=True, text=True,
        timeout=600)
    assert done.returncode == 2, done.stderr[-500:]
    line = done.stderr.strip().splitlines()[-1]
    assert "status limits_exceeded" in line
    assert "tilt joint's torque demand" in line
    assert "limits.demand_fraction" in line
    assert not (tmp_path / "X").exists()


def test_a_run_status_is_one_of_the_statuses():
    assert RunStatus().status in STATUSES
    assert status_of_exception(SystemExit(None), 0.0).status == "error"
