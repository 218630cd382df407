"""Issue 22: a sweep folder owns its state, every spec field is checked
before any work, bounds hold, and an interruption ends everything and
says what was kept (docs/reliability.md, "Sweeps and comparisons").

Most tests replace the process pool by an in-process executor of fake
rows (``_fake_rows``): what they test is the state, the lock and the
messages, not the closed loop. The tests marked slow run the real pool
and the command line in subprocesses."""

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import Future
from pathlib import Path

import pytest

from drake_vio import cli, sweep
from drake_vio.compare import (
    cell_spec,
    load_experiment,
    parse_experiment,
    run_compare,
)

ROOT = Path(__file__).resolve().parents[1]
SPEC = {
    "scenario": "paper",
    "overrides": {"duration": 1.0},
    "samples": 4,
    "seed": 4,
    "vary": {
        "observer.initial_rpy_deg": {"uniform_so3": {}},
        "seed": {"integers": [0, 1000]},
    },
}
WALL = ("wall_time_s", "sample_wall_s", "realtime_factor")


def _spec(**changes):
    return sweep.parse_spec({**SPEC, **changes})


def _fake_rows(stop_after=None, signal_type=KeyboardInterrupt):
    """An executor for ``run_sweep`` (in place of ``_local_rows``): rows
    made from the sample's values, without a run; ``stop_after`` rows,
    then ``signal_type`` is raised as a signal would."""
    def rows(spec, indices, jobs, pool=None):
        for k, index in enumerate(indices):
            if stop_after is not None and k == stop_after:
                raise signal_type
            row = {"index": index, "status": "ok", "reason": None,
                   "success": True, "sample_wall_s": 0.0,
                   "observer.attitude_converged_s": 0.5}
            row.update({k: str(v) for k, v in
                        sweep.sample_values(spec, index).items()})
            yield row
    return rows


@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setattr(sweep, "_local_rows", _fake_rows())


# --------------------------------------------------------------------------
# 1-3: the folder's state and its lock


@pytest.mark.slow
def test_the_order_of_draws_is_part_of_the_state(tmp_path, fake):
    """Defect 1: the same fields in another order draw other samples; the
    digest sorted the keys, so the resume merged two samplings."""
    a = _spec()
    b = _spec(vary=dict(reversed(list(SPEC["vary"].items()))))
    assert sweep.sample_values(a, 0)["seed"] != sweep.sample_values(
        b, 0)["seed"]
    assert a.digest() != b.digest()
    sweep.run_sweep(a, tmp_path, progress=False)
    with pytest.raises(sweep.SpecError, match="another sweep spec: the "
                       "spec differs") as info:
        sweep.run_sweep(b, tmp_path, progress=False)
    assert "\n" not in str(info.value)
    # the same spec resumes (and may ask for more samples)
    summary = sweep.run_sweep(_spec(samples=6), tmp_path, progress=False)
    assert summary["resumed_samples"] == 4 and summary["samples"] == 6


@pytest.mark.slow
def test_an_edited_scenario_file_is_refused(tmp_path, fake):
    """Defect 2: only the path entered the digest; rows of 2 s and 3 s
    runs ended in one table."""
    scenario = tmp_path / "scen.yaml"
    scenario.write_text("duration: 2.0\n")
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text("scenario: scen.yaml\nsamples: 2\nvary: {seed: "
                         "{integers: [0, 9]}}\n")
    out = tmp_path / "out"
    sweep.run_sweep(sweep.load_spec(spec_file), out, progress=False)
    checked = sweep.load_spec(spec_file, samples=3)
    scenario.write_text("duration: 3.0\n")
    # a sample of a spec checked before the edit refuses to run it
    with pytest.raises(ValueError, match="scen.yaml changed since"):
        sweep.sample_scenario(checked, 0)
    edited = sweep.load_spec(spec_file, samples=3)
    with pytest.raises(sweep.SpecError, match="the scenario's content "
                       "differs"):
        sweep.run_sweep(edited, out, progress=False)
    assert sorted(p.name for p in (out / "rows").glob("[0-9]*")) == [
        "0.json", "1.json"]
    # the content decides, not the path: the file moved, same content
    scenario.write_text("duration: 2.0\n")
    (tmp_path / "elsewhere").mkdir()
    os.replace(scenario, tmp_path / "elsewhere" / "scen.yaml")
    moved = sweep.parse_spec({"scenario": "elsewhere/scen.yaml",
                              "samples": 3,
                              "vary": {"seed": {"integers": [0, 9]}}},
                             base=tmp_path)
    assert sweep.run_sweep(moved, out, progress=False)[
        "resumed_samples"] == 2


def test_rows_of_other_code_are_refused(tmp_path, fake):
    spec = _spec()
    sweep.run_sweep(spec, tmp_path, progress=False)
    state = json.loads((tmp_path / "rows" / "state.json").read_text())
    state["code"] = "0" * 16  # rows run by another version
    (tmp_path / "rows" / "state.json").write_text(json.dumps(state))
    with pytest.raises(sweep.SpecError, match="the code differs"):
        sweep.run_sweep(spec, tmp_path, progress=False)
    (tmp_path / "rows" / "state.json").unlink()  # an older drake-vio
    with pytest.raises(sweep.SpecError, match="without a recorded state"):
        sweep.run_sweep(spec, tmp_path, progress=False)


def _hold_lock(folder):
    """A process holding ``folder``'s lock until killed."""
    code = ("import sys, time; from drake_vio.sweep import FolderLock\n"
            "with FolderLock(sys.argv[1], 'sweep'):\n"
            "    print('held', flush=True); time.sleep(600)\n")
    process = subprocess.Popen([sys.executable, "-c", code, str(folder)],
                               stdout=subprocess.PIPE, text=True,
                               cwd=ROOT, env=_env())
    assert process.stdout.readline().strip() == "held"
    return process


def _env():
    return {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.mark.slow
def test_a_folder_in_use_is_refused_and_freed_by_kill_9(tmp_path, fake):
    """Defect 3: two sweeps into one --out both exited 0, B's rows under
    A's spec. The lock names its holder; kill -9 of the holder frees it
    (flock), and the stale file is taken over."""
    holder = _hold_lock(tmp_path / "out")
    try:
        with pytest.raises(sweep.SpecError) as info:
            sweep.run_sweep(_spec(), tmp_path / "out", progress=False)
        message = str(info.value)
        assert f"pid {holder.pid}" in message and "in use by" in message
        assert "\n" not in message
        assert not (tmp_path / "out" / "rows").exists()
    finally:
        holder.kill()
        holder.wait()
    assert (tmp_path / "out" / sweep.LOCK_NAME).exists()  # stale, unlocked
    sweep.run_sweep(_spec(), tmp_path / "out", progress=False)
    assert not (tmp_path / "out" / sweep.LOCK_NAME).exists()
    assert (tmp_path / "out" / "runs.csv").is_file()


@pytest.mark.slow
def test_two_sweeps_into_one_folder_the_second_is_refused(tmp_path):
    """The concurrency test: two real sweeps (command line) into one
    folder; the second is refused in one line, the first completes."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(json.dumps({**SPEC, "overrides": {"duration": 6.0},
                                "samples": 2}))
    out = tmp_path / "out"
    first = _popen("sweep", str(spec), "--out", str(out), "--jobs", "1")
    deadline = time.time() + 60
    while not (out / sweep.LOCK_NAME).exists():
        assert time.time() < deadline and first.poll() is None
        time.sleep(0.1)
    second = _cli("sweep", str(spec), "--out", str(out), "--jobs", "1",
                  "--samples", "3")
    assert second.returncode == 2
    assert second.stderr.strip().count("\n") == 0, second.stderr
    assert f"in use by another drake-vio sweep, pid {first.pid}" \
        in second.stderr
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    with open(out / "runs.csv") as f:
        assert len(list(csv.DictReader(f))) == 2


# --------------------------------------------------------------------------
# 4-5: compare's paths and names


def test_compare_resolves_a_relative_scenario_beside_the_experiment(
        tmp_path, monkeypatch):
    """Defect 4: the check resolved `scenario: short.yaml` beside the
    experiment, the run against the working directory."""
    (tmp_path / "exp").mkdir()
    (tmp_path / "exp" / "short.yaml").write_text("duration: 0.5\n")
    (tmp_path / "short.yaml").write_text("duration: 0.7\n")  # a decoy
    monkeypatch.chdir(tmp_path)
    experiment = parse_experiment(
        {"scenario": "short.yaml", "seeds": 1, "methods": {"vi": {}},
         "conditions": {"exact": {}}}, "e.yaml", base=tmp_path / "exp")
    ran = []
    monkeypatch.setattr("drake_vio.compare.run_sweep",
                        lambda spec, cell, **_: ran.append(spec))
    monkeypatch.setattr("drake_vio.compare._read_rows", lambda folder, n: [
        {"success": True, "tracking.rms_position_error_m": 1e-3}] * n)
    run_compare(experiment, tmp_path / "out", progress=False)
    assert [s.scenario for s in ran] == [
        str((tmp_path / "exp" / "short.yaml").resolve())]
    assert sweep.sample_scenario(ran[0], 0).duration == 0.5
    assert cell_spec(experiment, "vi", "exact").scenario == ran[0].scenario


@pytest.mark.parametrize("methods, conditions, match", [
    ({"../../escaped": {}}, {"c": {}}, "method name '../../escaped'"),
    ({"a__b": {}}, {"c": {}}, "method name 'a__b'"),
    ({"m": {}}, {"b__c": {}}, "condition name 'b__c'"),
    ({".hidden": {}}, {"c": {}}, "method name '.hidden'"),
    ({"m": {}}, {"x/y": {}}, "condition name 'x/y'"),
    ({"m": {}}, {"": {}}, "condition name ''"),
    ({1: {}}, {"c": {}}, "method name 1"),
    ({"Vi": {}, "vi": {}}, {"c": {}}, "differ only in case"),
])
def test_compare_names_are_safe_folder_names(methods, conditions, match):
    """Defect 5: a method named ../../escaped wrote outside --out, and
    a__b × c and a × b__c shared one folder."""
    with pytest.raises(sweep.SpecError, match=match) as info:
        parse_experiment({"seeds": 1, "methods": methods,
                          "conditions": conditions})
    assert "\n" not in str(info.value)


# --------------------------------------------------------------------------
# 7, 10: bounds


def test_samples_are_capped_unless_asked(tmp_path, monkeypatch):
    """Defect 7: --samples 1e12 reached 5.7 GB in 30 s, then a bare
    MemoryError. The cap is a one-line error; with --many-samples nothing
    is allocated per sample up front (a fake executor stops after 2
    rows, as an interruption would)."""
    with pytest.raises(sweep.SpecError, match="samples: 1000000000000 is "
                       "more than 100000.*--many-samples"):
        sweep.parse_spec({**SPEC, "samples": 10**12})
    with pytest.raises(sweep.SpecError, match="--samples: 100001"):
        sweep.parse_spec(SPEC, samples=100_001)
    spec = sweep.parse_spec(SPEC, samples=10**12, allow_many=True)
    monkeypatch.setattr(sweep, "_local_rows", _fake_rows(stop_after=2))
    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(spec, tmp_path, progress=False)
    assert time.perf_counter() - start < 10
    assert sweep.kept_rows(tmp_path) == 2


class _Pool:
    """A stand-in pool whose futures are done at once; counts submits."""

    def __init__(self):
        self.submitted = 0

    def submit(self, fn, data, index):
        self.submitted += 1
        future = Future()
        future.set_result({"index": index})
        return future

    def shutdown(self, wait=True, cancel_futures=False):
        pass


def test_the_pool_is_fed_a_window_of_samples_not_all_of_them():
    pool = _Pool()
    spec = sweep.parse_spec(SPEC, samples=10**12, allow_many=True)
    stream = sweep._local_rows(spec, iter(range(10**12)), 2, pool)
    got = {next(stream)["index"] for _ in range(3)}
    assert len(got) == 3 and got <= set(range(7))
    stream.close()
    assert pool.submitted <= 3 + 4


def test_jobs_are_bounded_by_the_cores_and_the_samples(tmp_path, fake):
    """Defect 10: --jobs 1000 on 2 cores was accepted (~180 MB a
    worker)."""
    cores = os.cpu_count()
    assert sweep.check_jobs(None) == cores
    with pytest.raises(sweep.SpecError, match=f"--jobs: {cores + 1} "
                       f"workers on {cores} cores.*--oversubscribe"):
        sweep.check_jobs(cores + 1)
    assert sweep.check_jobs(cores + 1, oversubscribe=True) == cores + 1
    with pytest.raises(sweep.SpecError, match="per core"):
        sweep.check_jobs(1000 * cores, oversubscribe=True)
    summary = sweep.run_sweep(_spec(samples=2), tmp_path, jobs=64,
                              progress=False)
    assert summary["jobs"] == 2  # never more workers than samples


# --------------------------------------------------------------------------
# 11-16: every spec field checked before any work


@pytest.mark.parametrize("change, match", [
    # defect 11
    ({"success": {"observer.attitude_convergd_s": {"max": 1.0}}},
     "success.observer.attitude_convergd_s is not a metric; did you mean "
     "observer.attitude_converged_s"),
    # defect 12
    ({"success": {"status": {"max": 1}}}, "success.status: status is text"),
    ({"success": {"tracking.rms_position_error_m": {"max": "low"}}},
     "success.tracking.rms_position_error_m.max must be a number"),
    ({"success": {"tracking.rms_position_error_m": {"min": 2, "max": 1}}},
     "min must be <= max"),
    # defect 14
    # (sample 0 draws 'corrected' here: the typo is found all the same)
    ({"vary": {"controller.variant": {"choice": [
        "corrected", "corrected", "corrected", "corected"]}}},
     "vary.controller.variant can draw 'corected'"),
    # defect 15
    ({"vary": {"seed": {"integers": [0, 10**23]}}},
     r"vary.seed.integers: \[low, high\] must lie within"),
    ({"vary": {"seed": {"integers": [0, "1e23"]}}},
     r"vary.seed.integers\[1\] must be a whole number"),
    ({"vary": {"controller.k_d": {"uniform": [-1e308, 1e308]}}},
     "vary.controller.k_d.uniform: high - low overflows a float"),
    # the ends of a range, not only sample 0
    ({"vary": {"controller.k_d": {"uniform": [-1.0, 5.0]}}},
     "vary.controller.k_d can draw -1.0"),
    ({"vary": {"seed": {"integers": [0, 2**32]}}},
     "vary.seed can draw 4294967296"),
    ({"vary": {"observer.initial_position": {"uniform_box": {
        "center": [0, 0, 1e308], "half_width": [1, 1, 1e308]}}}},
     "center ± half_width overflows"),
    ({"vary": {"seed": {"random_signs": {"magnitude": 1, "size": 10**6}}}},
     r"size must be a whole number in \[1, 1000\]"),
    # defect 16: the hint names a flag sweep has
    ({"overrides": {"duration": 5000}}, "pass --long"),
    ({"scenario": "nonexistent"}, "scenario: no built-in scenario"),
    ({"scenario": "missing.yaml"}, "scenario: cannot read"),
])
def test_every_spec_field_is_checked_before_any_work(change, match):
    with pytest.raises(sweep.SpecError, match=match) as info:
        _spec(**change)
    assert "\n" not in str(info.value)


def test_numbers_as_yaml_text_are_read_as_numbers():
    spec = _spec(vary={"controller.k_d": {"uniform": ["3e0", 8]}},
                 success={"tracking.rms_position_error_m": {"max": "1e-3"}})
    assert spec.vary["controller.k_d"] == {"uniform": [3.0, 8.0]}
    assert spec.success["tracking.rms_position_error_m"] == {"max": 1e-3}
    assert 3.0 <= sweep.sample_values(spec, 0)["controller.k_d"] <= 8.0


def test_long_runs_need_and_take_long():
    """Defect 16: a sweep with duration 5000 said "pass --long", which
    sweep did not accept; it does now, and compare too."""
    spec = sweep.parse_spec({**SPEC, "overrides": {"duration": 5000}},
                            allow_long=True)
    assert sweep.sample_scenario(spec, 0).duration == 5000
    parser = cli.make_parser()
    for command in ("sweep", "compare"):
        args = parser.parse_args([command, "x.yaml", "--out", "o", "--long",
                                  "--many-samples", "--oversubscribe"])
        assert args.long and args.many_samples and args.oversubscribe


@pytest.mark.slow
def test_the_metrics_schema_is_the_metrics_of_a_run():
    """What ``success`` is checked against: every column of a real run's
    flattened metrics, numeric or text as declared (a metric added to
    metrics.json must be added to sweep.NUMERIC_METRICS too)."""
    from scenario_runs import run_metrics
    row = sweep.flatten(run_metrics("{duration: 3.2}"))
    declared = set(sweep.numeric_metrics()) | set(sweep.TEXT_METRICS)
    hydraulic = set(sweep.HYDRAULIC_METRICS)
    flexible = set(sweep.FLEXIBILITY_METRICS)
    rigid = declared - flexible
    assert set(row) == rigid - hydraulic, set(row) ^ (rigid - hydraulic)
    hydraulic_row = sweep.flatten(run_metrics("{duration: 3.2}",
                                              name="hydraulic"))
    assert set(hydraulic_row) == rigid, set(hydraulic_row) ^ rigid
    flexible_row = sweep.flatten(run_metrics(
        "{duration: 3.2, arm: {flexibility: {mode_hz: 4, damping_ratio: "
        "0.02}}}", name="hydraulic"))
    assert set(flexible_row) == declared, set(flexible_row) ^ declared
    assert all(isinstance(flexible_row[name], float) for name in flexible)
    assert all(isinstance(hydraulic_row[name], float)
               for name in hydraulic - {"hydraulics.force_tracking_rms_n",
                                        "hydraulics.spool_saturated_fraction",
                                        "hydraulics.relief_open_fraction"})
    for name in set(sweep.numeric_metrics()) - hydraulic - flexible:
        assert row[name] is None or (
            isinstance(row[name], (int, float))
            and not isinstance(row[name], bool)), name
    assert all(isinstance(row[name], (str, type(None)))
               for name in sweep.TEXT_METRICS)


def test_a_stalled_run_is_a_failure_row():
    """Defect 6 in a sweep: the stiff gain's sample is a row with status
    stalled, counted as a failure."""
    spec = _spec(samples=1, overrides={
        "duration": 3.0, "controller": {"k_c": [1.0e+9] * 4},
        "failure": {"stall_window_s": 1.0}})
    row = sweep.run_sample(spec, 0, reuse=False)
    assert row["status"] == "stalled" and row["success"] is False
    assert "% of real time" in row["reason"]


# --------------------------------------------------------------------------
# 8, 17: interruptions and their one line


@pytest.mark.parametrize("stop_after, signal_type, code, words", [
    (0, KeyboardInterrupt, 130,
     "interrupted before any sample finished; nothing written"),
    (2, KeyboardInterrupt, 130,
     "interrupted; 2 finished samples are kept in"),
    (0, cli.Terminated(signal.SIGTERM), 143,
     "stopped by SIGTERM before any sample finished; nothing written"),
    (3, cli.Terminated(signal.SIGTERM), 143,
     "stopped by SIGTERM; 3 finished samples are kept in"),
])
def test_an_interruption_says_what_was_kept_and_where(
        tmp_path, monkeypatch, capsys, stop_after, signal_type, code,
        words):
    """Defect 17: SIGTERM said "nothing written" while rows were kept;
    Ctrl-C before any row named a folder that did not exist."""
    monkeypatch.setattr(sweep, "_local_rows", _fake_rows(stop_after,
                                                         signal_type))
    spec = tmp_path / "spec.yaml"
    spec.write_text(json.dumps(SPEC))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as info:
        cli.main(["sweep", str(spec), "--out", str(out), "--jobs", "1"])
    assert info.value.code == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    if stop_after:
        assert f"kept in {out / 'rows'}" in err[0]
        assert sweep.kept_rows(out) == stop_after
        assert sorted(p.name for p in out.iterdir()) == ["rows"]
    else:
        assert not out.exists()  # nothing, not even the lock


def _cli(*args, **kwargs):
    return subprocess.run([sys.executable, "-m", "drake_vio.cli", *args],
                          capture_output=True, text=True, timeout=600,
                          cwd=ROOT, env=_env(), **kwargs)


def _popen(*args, new_session=False):
    return subprocess.Popen(
        [sys.executable, "-m", "drake_vio.cli", *args], cwd=ROOT,
        env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=new_session)


def _children(pid):
    """The pids of the processes whose parent is ``pid`` (from /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid):
    """Whether ``pid`` runs (a zombie does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1]
    except OSError:
        return False
    return state.split()[0] != "Z"


def _rows(folder):
    with open(folder / "runs.csv") as f:
        return [{k: v for k, v in row.items() if k not in WALL}
                for row in csv.DictReader(f)]


INTERRUPTED = {**SPEC, "scenario": "realistic",
               "overrides": {"duration": 2.5}}


@pytest.mark.slow
def test_two_sigterms_end_a_pool_sweep_and_a_resume_completes_it(tmp_path):
    """Defect 8: a second SIGTERM hung a sweep forever. A 4-sample sweep
    on the pool gets SIGTERM twice, 1 s apart, once its first row is
    kept: it ends within 15 s, no worker is left, the line says how many
    rows were kept; the same command then completes it, with the rows of
    an uninterrupted run."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(json.dumps(INTERRUPTED))
    out = tmp_path / "out"
    args = ("sweep", str(spec), "--out", str(out), "--jobs", "2")
    process = _popen(*args)
    deadline = time.time() + 120
    while not (out / "rows" / "state.json").exists():
        assert time.time() < deadline and process.poll() is None
        time.sleep(0.05)
    workers = _children(process.pid)
    assert workers
    process.send_signal(signal.SIGTERM)
    start = time.monotonic()
    time.sleep(1.0)
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=15)
    assert time.monotonic() - start < 15
    assert process.returncode == 128 + signal.SIGTERM
    lines = err.strip().splitlines()
    assert "Traceback" not in err
    assert lines[-1].startswith("drake-vio: stopped by SIGTERM; ")
    kept = sweep.kept_rows(out)
    assert 1 <= kept < 4 and f"{kept} finished sample" in lines[-1]
    time.sleep(0.5)
    assert not [pid for pid in workers if _alive(pid)]
    assert not list(out.glob("**/.*tmp-*"))  # no partial row
    resumed = _cli(*args)
    assert resumed.returncode == 0, resumed.stderr
    whole = tmp_path / "whole"
    assert _cli("sweep", str(spec), "--out", str(whole), "--jobs",
                "2").returncode == 0
    assert _rows(out) == _rows(whole) and len(_rows(whole)) == 4


@pytest.mark.slow
def test_workers_exit_when_the_sweep_is_killed(tmp_path):
    """Defect 9: kill -9 of a sweep left its pool workers (~180 MB each)
    and the resource tracker behind."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(json.dumps({**INTERRUPTED,
                                "overrides": {"duration": 30.0}}))
    process = _popen("sweep", str(spec), "--out", str(tmp_path / "out"),
                     "--jobs", "2")
    deadline = time.time() + 120
    while len(_children(process.pid)) < 3:  # 2 workers, resource tracker
        assert time.time() < deadline and process.poll() is None
        time.sleep(0.2)
    time.sleep(3.0)  # the workers are running samples
    children = _children(process.pid)
    process.kill()
    process.wait()
    deadline = time.time() + 10
    while [pid for pid in children if _alive(pid)]:
        assert time.time() < deadline, [p for p in children if _alive(p)]
        time.sleep(0.2)


@pytest.mark.slow
def test_ctrl_c_with_dask_is_one_line(tmp_path):
    """Defect 18: Ctrl-C with --scheduler local printed 36 lines of Dask
    worker traceback. Ctrl-C reaches the whole process group (as from a
    terminal), twice."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(json.dumps({**INTERRUPTED,
                                "overrides": {"duration": 30.0}}))
    process = _popen("sweep", str(spec), "--out", str(tmp_path / "out"),
                     "--jobs", "2", "--scheduler", "local",
                     new_session=True)
    deadline = time.time() + 120
    while len(_children(process.pid)) < 3:
        assert time.time() < deadline and process.poll() is None
        time.sleep(0.2)
    time.sleep(8.0)  # the cluster is up and its workers are running
    group = [process.pid, *_children(process.pid)]
    os.killpg(process.pid, signal.SIGINT)
    time.sleep(0.5)
    with contextlib.suppress(ProcessLookupError):  # already ended
        os.killpg(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=30)
    assert process.returncode == 130
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("drake-vio: interrupted")
    time.sleep(1.0)
    assert not [pid for pid in group if _alive(pid)]
    assert not (tmp_path / "out").exists()


def test_the_shipped_specs_keep_their_state():
    """The spec and scenario parts of a shipped sweep's (and an experiment
    cell's) state: the spec parts recorded before the specs were typed,
    the scenario part (the hash of realistic.yaml's content) since its
    camera took the tag rule and the ten-tag layout (issue 29; a folder
    swept before measured another camera and is refused): folders swept
    since still resume (the code part changes with any edit)."""
    state = sweep.load_spec("models/sweeps/realistic_convergence.yaml").state()
    assert (state["spec"], state["scenario"]) == ("0a7c21e9feebcbbb",
                                                  "640ad1bf218a30c6")
    hydraulic = load_experiment("models/experiments/hydraulic.yaml")
    state = cell_spec(hydraulic, "vi_hybrid", "torque_rigid").state()
    assert (state["spec"], state["scenario"]) == ("9c4ef7089fd23490",
                                                  "640ad1bf218a30c6")
