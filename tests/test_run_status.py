"""How a run ends: statuses instead of exceptions, short runs, far starts
(the controller engaging far from the path within the limits)."""

import json
import subprocess
import sys
import time
from collections import deque

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from scenario_runs import run_metrics

from drake_vio.run_status import (
    STATUSES,
    FailureConfig,
    RunMonitor,
    engagement_status,
    status_of_exception,
)
from drake_vio.scenario import load_scenario
from drake_vio.simulate import simulate

# Four landmarks far outside the camera's view.
UNSEEN = "[[9.0, 9.0, 0.0], [9.5, 9.0, 0.0], [9.0, 9.5, 0.0], [9.2, 9.2, 0.4]]"


_run = run_metrics


@pytest.mark.slow
def test_a_run_shorter_than_the_lap_window_is_valid():
    m = _run("{duration: 2.0}")
    assert m["status"] == "ok" and m["reason"] is None
    assert m["tracking"]["window_s"] is None
    assert m["tracking"]["rms_position_error_m"] is None
    assert any("before the lap window" in w for w in m["warnings"])
    clipped = _run("{duration: 3.5}")
    assert clipped["tracking"]["window_s"] == [3.0, 3.5]
    assert any("clipped" in w for w in clipped["warnings"])


def test_landmarks_never_in_view_end_with_lost_landmarks():
    """Rejected up front: the run ends at t = 0 and names the landmarks."""
    m = _run(f"{{duration: 6.0, landmarks: {UNSEEN}}}")
    assert m["status"] == "lost_landmarks"
    assert "sees 0 of the 4 landmarks" in m["reason"]
    assert "landmarks [0, 1, 2, 3] are out of view" in m["reason"]
    assert m["status_time_s"] == 0.0
    assert m["tracking"]["engaged_at_s"] is None  # it never engaged


def test_a_diverging_estimate_is_a_status_not_an_exception():
    m = _run("{duration: 3.5, observer: {k_p: 1.0e+300}}")
    assert m["status"] == "diverged"
    assert m["status_time_s"] < 0.5
    assert m["reason"]


def test_a_diverging_invariant_ekf_is_a_status_not_an_exception():
    """The filter raises on a covariance that is no longer finite, and
    that exception is the status ``diverged``."""
    from drake_vio.observer.ekf_system import InvariantEkfObserver
    from drake_vio.observer.system import ObserverConfig
    landmarks = [[2, 0, 0.2], [0, 2, 0.5], [-1.5, -1, 0], [0.5, -1.5, 1.5]]
    observer = InvariantEkfObserver(landmarks, [0, 0, -9.81],
                                    ObserverConfig())
    simulator = Simulator(observer)
    context = simulator.get_mutable_context()
    for name, value in (("gyro", [0, 0, 0]), ("accel", [0, 0, 9.81]),
                        ("landmarks", [0.0] * 12),
                        ("landmark_valid", [0.0] * 4),
                        ("capture_time", [0.0])):
        observer.GetInputPort(name).FixValue(context, value)
    observer.set_estimate(context, np.eye(3), np.zeros(3), np.zeros(3),
                          P=np.full((9, 9), np.inf))
    with pytest.raises(RuntimeError, match="non-finite") as info:
        simulator.AdvanceTo(0.01)
    assert status_of_exception(info.value, 0.01).status == "diverged"


def test_a_huge_initial_sigma_is_a_one_line_error():
    with pytest.raises(ValueError, match=r"observer\.ekf\.position_sigma_m "
                       r"must be at most"):
        load_scenario(text="observer: {ekf: {position_sigma_m: 1.0e+200}}")


def test_effort_limits_exceeded_for_long_end_saturated():
    """The task-space law from t = 0 on the paper's initial estimate
    (90° and 0.65 m off) demands far more than the effort limits."""
    m = _run("{duration: 3.0, controller: {startup: none}, "
             "failure: {max_saturated_s: 0.2}}")
    assert m["status"] == "saturated", m["reason"]
    assert "effort limit" in m["reason"]
    assert m["status_time_s"] < 1.0


def test_exception_statuses():
    assert status_of_exception(RuntimeError(
        "Detected NaN in the actuation input port"), 1.5).status == \
        "diverged"
    other = status_of_exception(ValueError("solver failed\nmore"), 2.0)
    assert (other.status, other.reason, other.time_s) == (
        "error", "solver failed", 2.0)


def test_failure_bounds_are_validated():
    with pytest.raises(ValueError, match="failure.max_saturated_s"):
        FailureConfig(max_saturated_s=0.0).validate()
    with pytest.raises(ValueError, match="failure.check_period_s"):
        load_scenario(text="{failure: {check_period_s: -1.0}}")
    for name in ("stall_window_s", "min_realtime_fraction"):
        with pytest.raises(ValueError, match=f"failure.{name}"):
            load_scenario(text=f"{{failure: {{{name}: 0.0}}}}")


def _watchdog(window=10.0, fraction=0.01):
    """A RunMonitor's watchdog alone (no diagram): ``_stalled(t, wall)``."""
    monitor = RunMonitor.__new__(RunMonitor)
    monitor._config = FailureConfig(stall_window_s=window,
                                    min_realtime_fraction=fraction)
    monitor._checkpoints = deque()
    return monitor


def test_the_watchdog_fires_after_its_window_below_its_rate():
    """Simulated time at 2x real time never stalls; at 0.5 % of real time
    the run stalls once the slow stretch has lasted the window (10 s of
    wall time), not before, and the reason names the rate and the
    bounds."""
    fast = _watchdog()
    assert all(fast._stalled(2.0 * k * 0.05, k * 0.05) is None
               for k in range(2000))  # 100 s of wall time
    slow = _watchdog()
    # 1 s at 2x real time, then 0.5 % of real time from wall time 1 s on.
    reasons = []
    for k in range(400):
        wall = 0.05 * k
        t = 2 * wall if wall <= 1.0 else 2.0 + 0.005 * (wall - 1.0)
        reasons.append(slow._stalled(t, wall))
    first = next(k for k, r in enumerate(reasons) if r is not None)
    assert 11.0 <= 0.05 * first <= 12.2  # 1 s fast, then the 10 s window
    assert "0.5 % of real time" in reasons[first]
    assert "failure.min_realtime_fraction = 0.01" in reasons[first]
    assert "failure.stall_window_s = 10" in reasons[first]
    assert "stalled" in STATUSES


def test_a_stiff_loop_ends_stalled_instead_of_hanging():
    """Issue 22, defect 6: k_c = 1e9 passes the scenario checks, then
    simulated time sticks near 1.37 s (it ran for more than 300 s before
    the watchdog). With a 1 s window the run ends ``stalled`` within a few
    seconds, its reason naming the rate."""
    start = time.perf_counter()
    m = _run("{duration: 3.0, controller: {k_c: [1.0e+9, 1.0e+9, 1.0e+9, "
             "1.0e+9]}, failure: {stall_window_s: 1.0}}")
    assert m["status"] == "stalled", m["reason"]
    assert "% of real time" in m["reason"]
    assert 1.3 < m["status_time_s"] < 1.5
    assert time.perf_counter() - start < 30.0


def test_an_offset_outside_a_joint_range_is_rejected():
    with pytest.raises(ValueError,
                       match=r"arm.initial_joint_offset_deg\[1\]"):
        simulate(load_scenario(text=(
            "{duration: 0.1, arm: {initial_joint_offset_deg: "
            "[0, 120, 0, 0, 0, 0]}}")), progress=False)


def _cli(tmp_path, *args):
    return subprocess.run(
        [sys.executable, "-m", "drake_vio.cli", "simulate", "--no-replay",
         *args], capture_output=True, text=True, timeout=600, cwd=tmp_path)


@pytest.mark.slow
def test_a_failed_run_exits_with_one_line_and_writes_nothing(tmp_path):
    text = f"{{duration: 4.0, landmarks: {UNSEEN}}}"
    result = _cli(tmp_path, "--scenario-text", text, "--out", "x")
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    line = [s for s in result.stderr.splitlines() if "error" in s]
    assert len(line) == 1 and "lost_landmarks" in line[0]
    assert "t = 0 s" in line[0] and "out of view" in line[0]
    assert not (tmp_path / "x").exists()
    assert not list(tmp_path.glob(".x.partial*"))
    result = _cli(tmp_path, "--scenario-text", text, "--out", "x",
                  "--keep-failed")
    assert result.returncode == 2
    saved = json.loads((tmp_path / "x" / "metrics.json").read_text())
    assert saved["status"] == "lost_landmarks"
    assert (tmp_path / "x" / "log.npz").is_file()
    assert (tmp_path / "x" / "tracking_error.png").is_file()


@pytest.mark.slow
def test_a_diverged_run_keeps_its_figures(tmp_path):
    """--keep-failed on a run whose estimate overflows: the figures draw
    the non-finite samples as gaps instead of failing on them."""
    result = _cli(tmp_path, "--scenario-text",
                  "{duration: 1.0, observer: {k_p: 1.0e+300}}", "--out",
                  "x", "--keep-failed")
    assert result.returncode == 2 and "diverged" in result.stderr
    assert "Traceback" not in result.stderr
    for name in ("metrics.json", "path_3d.png", "estimation_error.png",
                 "tracking_error.png", "torques.png"):
        assert (tmp_path / "x" / name).stat().st_size > 0, name


@pytest.mark.slow
def test_importing_leaves_the_matplotlib_backend_alone():
    code = ("import matplotlib; matplotlib.use('svg'); "
            "import drake_vio.simulate, drake_vio.sweep, drake_vio.cli; "
            "print(matplotlib.get_backend())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True,
                         text=True, timeout=120)
    assert out.stdout.strip() == "svg", out.stderr


# --------------------------------------------------------------------------
# far starts: slew within ±8°, wrist_pitch ±15°, tool_roll ±60° (the
# joints slew, lift, tilt, wrist_roll, wrist_pitch, tool_roll). With the
# shipped landmarks the camera sees ≥ 3 of them from these; the lap waits
# 5 s as in models/sweeps/far_starts.yaml.

FAR_STARTS = [[0.0, 0.0, 0.0, 0.0, -15.0, 60.0],
              [0.0, 0.0, 0.0, 0.0, -15.0, -60.0],
              [2.0, 0.0, 0.0, 0.0, -10.0, 40.0],
              [-2.0, 0.0, 0.0, 0.0, -15.0, -60.0]]


@pytest.mark.slow
@pytest.mark.parametrize("offset", FAR_STARTS)
def test_a_far_start_engages_within_the_limits(offset):
    m = _run(f"{{duration: 10.0, trajectory: {{start_s: 5.0}}, arm: "
             f"{{initial_joint_offset_deg: {offset}}}}}")
    assert m["status"] == "ok", m["reason"]
    assert m["joints"]["peak_speed_fraction"] <= 1.0
    assert m["torque"]["peak_demand_fraction"] <= 1.0
    assert m["tracking"]["rms_position_error_m"] <= 1e-4
    assert m["tracking"]["engaged_estimation_error_deg"] <= 1.0
    assert m["tracking"]["controller_jumps"] == 0  # the transition's job


def test_a_start_that_sees_no_landmark_ends_with_lost_landmarks():
    """Slew +8°: the camera sees 2 of the 6 landmarks; the run is not
    started and says why."""
    m = _run("{duration: 4.0, arm: {initial_joint_offset_deg: "
             "[8, 0, 0, 0, 0, 0]}}")
    assert m["status"] == "lost_landmarks"
    assert "sees 2 of the 6 landmarks (fewer than 3)" in m["reason"]
    assert m["status_time_s"] == 0.0


def _mode(engaged):
    t = np.arange(len(engaged)) * 0.5
    mode = np.zeros((len(engaged), 5))
    mode[:, 3] = engaged
    return t, mode


def test_engagement_is_judged_at_the_end_of_the_lap_window():
    # Engaged before the lap and through it: ok.
    assert engagement_status(*_mode([0, 1, 1, 1, 1]), 1.0, 2.0) is None
    # Never engaged: not_engaged, at the last sample of the window.
    status = engagement_status(*_mode([0, 0, 0, 0, 0]), 1.0, 1.5)
    assert status.status == "not_engaged" and status.time_s == 1.5
    assert "never engaged" in status.reason
    # Back in the hold when the window ended (later samples do not count).
    status = engagement_status(*_mode([0, 1, 1, 0, 1]), 0.5, 1.5)
    assert status.status == "not_engaged"
    assert "back in its joint-space hold" in status.reason
    # A run that ended before the lap window is not judged.
    assert engagement_status(*_mode([0, 0, 0]), 5.0, 10.0) is None


def test_a_run_that_never_engages_ends_not_engaged():
    m = run_metrics("{duration: 3.5, controller: {engage_residual_m: "
                    "1.0e-9, engage_normalized_residual: null}}")
    assert m["status"] == "not_engaged"
    assert m["tracking"]["engaged_at_s"] is None
    assert "never engaged" in m["reason"]
