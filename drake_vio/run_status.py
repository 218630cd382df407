"""How a closed-loop run ends: ``ok``, or a failure with a reason and a
time (docs/reliability.md, "How a run ends").

A ``RunMonitor`` is the simulator's monitor. Every ``check_period_s`` of
simulated time it looks at the plant state, the estimate, the landmarks in
use and the torque demand, and stops the simulation
cleanly (``EventStatus.ReachedTermination``) when

* ``diverged``: the plant state or the estimate is not finite, the
  estimate is farther than ``max_estimate_error_m`` from the true IMU
  position, or the engaged tool is farther than ``max_tracking_error_m``
  from the desired pose;
* ``lost_landmarks`` (besides the start check in ``simulate``: fewer than
  3 landmarks in view from the start pose): the observer has used fewer
  than 3 landmarks for
  ``max_lost_landmarks_s`` in a row (also a start from which the camera
  never sees enough of them), or the estimate drifted past
  ``max_estimate_error_m`` while it had fewer than 3 (the IMU alone);
* ``saturated``: the torque demand has exceeded an effort limit for
  ``max_saturated_s`` in a row; with hydraulic actuation also a cylinder
  at the end of its stroke, a chamber's relief valve open or a chamber
  at its cavitation floor for ``max_hydraulic_fault_s`` in a row, or a
  valve's spool at its limit for ``max_saturated_s`` in a row (the reason
  names the cylinder and the chamber);
* ``stalled`` (a wall-clock watchdog, checked at every step rather than
  every ``check_period_s``: simulated time may never reach the next
  check): over the last ``stall_window_s`` seconds of wall time, simulated
  time advanced by less than ``min_realtime_fraction`` of them (defaults:
  below 1 % of real time for 10 s; the slowest shipped loop runs at about
  2x real time). A stiff loop (very large controller gains, accepted by
  the scenario's checks) makes the integrator crawl instead of failing;
  the watchdog ends such a run with a status instead of a hang.

After the run, ``limits_exceeded`` (``limits_status``): a joint's speed or
its torque demand was above ``LimitsConfig``'s tolerance of its limit for
``for_s`` in all (judged on the logged samples: the run's figures are those
of an arm the machine cannot be); a speed far beyond any motion of the
machine (``DIVERGED_SPEED_FRACTION``) is ``diverged`` at once, in the
monitor.

After the run, ``not_engaged`` (``engagement_status``): the run reached
the lap window, but the task-space controller never engaged, or was back
in its joint-space hold when the lap window ended (the arm did not
follow the path, whatever its other figures say).

An exception raised inside the simulation (Drake's NaN checks, a block's
own error, Drake's assertions, which pydrake raises as ``SystemExit``,
numpy's ``LinAlgError``, a division by zero, an overflow) ends the run as
``diverged`` when it is numerical or about a non-finite value, else as
``error``; either way with its first line (cut to ``MAX_REASON_CHARS``)
and the time (``status_of_exception``: one door for every failure).
"""

import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import EventStatus

from drake_vio.validation import (
    one_line,
    require_finite,
    require_positive,
)

# A spool this close to ±1 is at its limit (the run monitor, and the
# hydraulics metrics' spool_saturated_fraction).
SPOOL_LIMIT = 0.99
STATUSES = ("ok", "diverged", "lost_landmarks", "saturated", "stalled",
            "not_engaged", "limits_exceeded", "error")
_NONFINITE_WORDS = ("nan", "not finite", "infinite", "non-finite",
                    "allfinite", "overflow", "did not converge")
# Exceptions that are numerical failures whatever their text.
_NUMERICAL = (FloatingPointError, OverflowError, ZeroDivisionError,
              np.linalg.LinAlgError)
PACE_SLICE_S = 0.05
DIVERGED_SPEED_FRACTION = 100.0
"""A joint faster than this many times its URDF velocity limit is not a
motion of the machine but a numerical blow-up: ``diverged`` at once [A].
The fastest real motion seen: 12x, the law started 90° off with the
torque clamped at the effort limits (``controller.startup: none``); the
4 Hz jib on ``hydraulic`` peaks at 2.8x; the 4 Hz jib on ``paper`` (10 ms
steps) passes 127x at 0.1 s on its way to 1e19x."""


@dataclass
class FailureConfig:
    """When a run counts as failed (module docstring). Times in seconds,
    distances in metres."""

    check_period_s: float = 0.05
    max_lost_landmarks_s: float = 2.0
    max_saturated_s: float = 1.0
    max_estimate_error_m: float = 10.0
    max_tracking_error_m: float = 2.0
    max_hydraulic_fault_s: float = 0.2
    # The watchdog: ``stalled`` when simulated time advances by less than
    # min_realtime_fraction × the wall time over stall_window_s of wall
    # time.
    stall_window_s: float = 10.0
    min_realtime_fraction: float = 0.01

    def validate(self, prefix="failure"):
        for name in ("check_period_s", "max_lost_landmarks_s",
                     "max_saturated_s", "max_estimate_error_m",
                     "max_tracking_error_m", "max_hydraulic_fault_s",
                     "stall_window_s", "min_realtime_fraction"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        return self


@dataclass
class LimitsConfig:
    """The scenario's ``limits``: when a run that reached its end still
    fails (``limits_exceeded``, docs/reliability.md): a joint's speed above
    ``speed_fraction`` x its velocity limit, or its torque demand above
    ``demand_fraction`` x its effort limit, for ``for_s`` seconds of the
    logged samples in all (0: a single sample).

    The defaults are the limits themselves, with 50 ms (five samples of
    the 10 ms log) of slack for a single transient [A]: "ok" means within
    the limits. They leave the shipped scenarios (24 s peaks 0.34x-0.43x
    speed, 0.26x-0.29x demand) a factor of 2.3 or more, and end the 4 Hz
    jib on ``hydraulic`` with the shipped gains (issue 30: the tilt's
    torque demand above its limit for 0.1 s of its 4 s, peak 1.26x; the
    wrist's speed 1.47x)."""

    speed_fraction: float = 1.0
    demand_fraction: float = 1.0
    for_s: float = 0.05

    def validate(self, prefix="limits"):
        for name in ("speed_fraction", "demand_fraction"):
            value = require_positive(f"{prefix}.{name}", getattr(self, name))
            if not 0.1 <= value <= MAX_LIMIT_FRACTION:
                raise ValueError(
                    f"{prefix}.{name} must be in [0.1, "
                    f"{MAX_LIMIT_FRACTION:g}] (got {value:.6g})")
        for_s = require_finite(f"{prefix}.for_s", self.for_s)
        if not 0.0 <= float(for_s) <= 3600.0:
            raise ValueError(f"{prefix}.for_s must be in [0, 3600] s (got "
                             f"{float(for_s):.6g})")
        return self


MAX_LIMIT_FRACTION = 10.0
"""The largest tolerance: beyond it the limit means nothing [A]."""


def _time_above(t, flags):
    """(the total time of the samples where ``flags`` holds, each counting
    its interval to the next sample, and the cumulative time at each
    sample)."""
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return 0.0, np.zeros(len(t))
    dt = np.append(np.diff(t), t[-1] - t[-2])
    cumulative = np.cumsum(np.where(flags, dt, 0.0))
    return float(cumulative[-1]), cumulative


def limits_status(config: LimitsConfig, t_state, v, speed_limit, names,
                  t_torque, torque, effort):
    """``limits_exceeded`` (a RunStatus naming the joint, the limit and
    the time) when a logged joint speed ``v`` (rows at ``t_state``,
    columns ``names`` with ``speed_limit``) or torque demand ``torque``
    (rows at ``t_torque``, against ``effort``) spends ``config.for_s`` in
    all above ``config``'s tolerance (a vibration crosses the limit
    twice a period: the time above is summed, not required in one
    piece); None otherwise. The status time is when that sum reached
    ``for_s``."""
    found = []
    for what, t, values, limit, fraction, field in (
            ("speed", t_state, v, speed_limit, config.speed_fraction,
             "speed_fraction"),
            ("torque demand", t_torque, torque, effort,
             config.demand_fraction, "demand_fraction")):
        values = np.abs(np.asarray(values, dtype=float))
        if not values.size:
            continue
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = values / np.asarray(limit, dtype=float)
        for j, name in enumerate(names):
            above = ratio[:, j] > fraction
            total, cumulative = _time_above(t, above)
            reached = config.for_s - 1e-9  # (a sum of log periods)
            if not above.any() or total < reached:
                continue
            k = int(np.argmax(cumulative >= reached))
            peak = float(np.nanmax(ratio[:, j]))
            found.append((float(t[k]), (
                f"the {name} joint's {what} was above limits.{field} = "
                f"{fraction:g} x its limit ({float(limit[j]):g}) for "
                f"{total:.3g} s in all, from t = "
                f"{float(t[np.argmax(above)]):.4g} s (more than "
                f"limits.for_s = {config.for_s:g}; peak {peak:.3g}x)")))
    if not found:
        return None
    time_s, reason = min(found)
    return RunStatus("limits_exceeded", reason, time_s)


@dataclass
class RunStatus:
    """``status`` (one of STATUSES), ``reason`` (None when ok) and the
    simulated ``time_s`` at which the run ended."""

    status: str = "ok"
    reason: str | None = None
    time_s: float | None = None


def engagement_status(mode_t, mode, lap_start_s, lap_end_s):
    """``not_engaged`` (a RunStatus) when the run reached ``lap_start_s``
    and the controller's logged ``mode`` ([θ, j, jumps, engaged,
    fallbacks] rows at ``mode_t``) was not engaged at the last sample up
    to ``lap_end_s``; None otherwise (a run that ended before the lap
    window is not judged)."""
    mode_t = np.asarray(mode_t)
    if not len(mode_t) or mode_t[-1] < lap_start_s:
        return None
    last = int(np.searchsorted(mode_t, lap_end_s, side="right")) - 1
    if mode[last, 3] > 0.5:
        return None
    t = float(mode_t[last])
    if not np.any(mode[:last + 1, 3] > 0.5):
        return RunStatus("not_engaged", (
            f"the task-space controller never engaged by t = {t:.4g} s "
            f"(the lap started at {lap_start_s:.4g} s): the observer's "
            f"estimate never met the engagement rule, and the arm held "
            f"still"), t)
    return RunStatus("not_engaged", (
        f"the task-space controller was back in its joint-space hold at "
        f"t = {t:.4g} s, the end of the lap window (the estimate stopped "
        f"being consistent)"), t)


def status_of_exception(error, time_s):
    """The RunStatus of an exception raised by a run (inside ``AdvanceTo``
    or around it): ``diverged`` for a numerical failure or one about a
    non-finite value, ``error`` otherwise; the reason is its first line,
    cut to ``MAX_REASON_CHARS``. A pydrake assertion arrives as
    ``SystemExit`` whose code is Drake's message."""
    if isinstance(error, SystemExit):
        text = str(error.code if error.code is not None else "")
        name = "Drake assertion"
    else:
        text = str(error)
        name = type(error).__name__
    first = one_line(text) or name
    if isinstance(error, (SystemExit, *_NUMERICAL)):
        first = f"{name}: {first}" if first != name else name
    numerical = isinstance(error, _NUMERICAL) or any(
        word in text.lower() for word in _NONFINITE_WORDS)
    return RunStatus("diverged" if numerical else "error", first,
                     None if time_s is None else float(time_s))


class RunMonitor:
    """The simulator monitor of one closed-loop run.

    Args:
        handles: ``build_closed_loop``'s ClosedLoop.
        config: FailureConfig.
        progress: None, or a monitor to call first (progress lines).
        estimate_in_loop: the controller acts on the observer's estimate;
            False (proprioceptive feedback, the joint-space law) = the
            observer runs beside the loop for its figures only, so its
            losing the landmarks or drifting does not end the run.
        realtime_rate: the scenario's ``simulator.target_realtime_rate``
            (0: as fast as it goes). The monitor paces the run itself, in
            Python, in sleeps of at most ``PACE_SLICE_S``, so that a
            signal ends a paced run at once (Drake's own pacing sleeps in
            C++ for as long as it takes); the watchdog leaves those
            sleeps out.
    """

    def __init__(self, handles, config: FailureConfig, progress=None,
                 estimate_in_loop=True, realtime_rate=0.0):
        self._config = config
        self._estimate_in_loop = estimate_in_loop
        self._progress = progress
        self._plant = handles.plant
        self._arm = handles.arm
        self._observer = handles.observer
        self._controller = handles.controller
        self._trajectory = handles.trajectory
        self._torque = (
            handles.torque_demand.get_output_port()
            if handles.torque_demand is not None else
            handles.control_hold.get_output_port()
            if handles.control_hold is not None else
            self._controller.GetOutputPort("torque"))
        self._X_ST = handles.X_ST
        # The law's torque bounds (the URDF's: with hydraulic actuation the
        # plant's own lift and tilt limits are lifted).
        self._effort = (np.asarray(handles.effort_limit_nm)
                        if handles.effort_limit_nm is not None else
                        np.array([
                            self._plant.get_joint_actuator(i).effort_limit()
                            for i in self._plant.GetJointActuatorIndices(
                                self._arm.model_instance)]))
        nq = self._plant.num_positions()
        self._speed_index = np.array([nq + j.velocity_start()
                                      for j in self._arm.joints])
        self._speed_limit = np.array([j.velocity_upper_limits()[0]
                                      for j in self._arm.joints])
        self._cylinders = list(handles.cylinders)
        self._fault_since = {}
        self._next_check = 0.0
        self._lost_since = None
        self._saturated_since = None
        # (wall time, simulated time) checkpoints of the watchdog, one per
        # tenth of its window.
        self._checkpoints = deque()
        self.status = RunStatus()
        self._rate = float(realtime_rate)
        self._paced_from = None
        self._slept = 0.0

    def _pace(self, t):
        """Sleeps until the wall time since the first call reaches t /
        rate, ``PACE_SLICE_S`` at a time (signals are handled between
        slices, and a handler's exception ends the run)."""
        now = time.perf_counter()
        if self._paced_from is None:
            self._paced_from = (now, t)
        wall_0, t_0 = self._paced_from
        due = wall_0 + (t - t_0) / self._rate
        while now < due:
            pause = min(PACE_SLICE_S, due - now)
            time.sleep(pause)
            after = time.perf_counter()
            self._slept += after - now
            now = after

    def __call__(self, root):
        if self._progress is not None:
            self._progress(root)
        t = root.get_time()
        if self._rate > 0.0:
            self._pace(t)
        stall = self._stalled(t, time.perf_counter() - self._slept)
        if stall is not None:
            self.status = RunStatus("stalled", stall, t)
            return EventStatus.ReachedTermination(self._controller,
                                                  f"stalled: {stall}")
        if t < self._next_check:
            return EventStatus.Succeeded()
        self._next_check = t + self._config.check_period_s
        failure = self._check(root, t)
        if failure is None:
            return EventStatus.Succeeded()
        self.status = RunStatus(failure[0], failure[1], t)
        return EventStatus.ReachedTermination(self._controller,
                                              f"{failure[0]}: {failure[1]}")

    def _stalled(self, t, now):
        """The watchdog's reason when simulated time has advanced too
        slowly over the last ``stall_window_s`` of wall time, else None."""
        config = self._config
        window = config.stall_window_s
        points = self._checkpoints
        if not points or now - points[-1][0] >= 0.1 * window:
            points.append((now, t))
        # Keep the newest checkpoint at least a window old as the oldest.
        while len(points) > 1 and now - points[1][0] >= window:
            points.popleft()
        wall_0, t_0 = points[0]
        elapsed = now - wall_0
        if elapsed < window:
            return None
        rate = (t - t_0) / elapsed
        if rate >= config.min_realtime_fraction:
            return None
        return (f"simulated time advanced {t - t_0:.3g} s in {elapsed:.3g} s "
                f"of wall time ({100 * rate:.3g} % of real time; below "
                f"failure.min_realtime_fraction = "
                f"{config.min_realtime_fraction:g} for "
                f"failure.stall_window_s = {window:g}): the integrator is "
                f"crawling (a stiff loop, e.g. very large gains)")

    def _check(self, root, t):
        config = self._config
        plant_context = self._plant.GetMyContextFromRoot(root)
        x = self._plant.GetPositionsAndVelocities(plant_context)
        if not np.all(np.isfinite(x)):
            return "diverged", "the arm's state became NaN or infinite"
        speed = np.abs(x[self._speed_index]) / self._speed_limit
        fastest = int(np.argmax(speed))
        if speed[fastest] > DIVERGED_SPEED_FRACTION:
            return "diverged", (
                f"the {self._arm.joints[fastest].name()} joint moves at "
                f"{speed[fastest]:.3g}x its velocity limit (more than "
                f"{DIVERGED_SPEED_FRACTION:g}x: a numerical blow-up, not a "
                f"motion of the arm)")
        if not self._estimate_in_loop:
            return self._check_tracking(root, t, plant_context)
        observer_context = self._observer.GetMyContextFromRoot(root)
        estimate = self._observer.GetOutputPort("estimate").Eval(
            observer_context)
        if not np.all(np.isfinite(estimate)):
            return "diverged", "the estimate became NaN or infinite"
        count = self._observer.GetOutputPort("landmark_count").Eval(
            observer_context)[0]
        if count >= 3:
            self._lost_since = None
        elif self._lost_since is None:
            self._lost_since = t
        lost = (None if self._lost_since is None else
                f"the observer has had fewer than 3 landmarks since t = "
                f"{self._lost_since:.3g} s")
        X_WS = self._plant.CalcRelativeTransform(
            plant_context, self._plant.world_frame(), self._arm.imu_frame)
        error = float(np.linalg.norm(X_WS.translation() - estimate[12:15]))
        if error > config.max_estimate_error_m:
            drift = (f"the position estimate is {error:.3g} m from the truth "
                     f"(more than failure.max_estimate_error_m = "
                     f"{config.max_estimate_error_m:g})")
            if lost is not None:  # the cause: the IMU alone drifts
                return "lost_landmarks", f"{lost}, and {drift}"
            return "diverged", drift
        if lost is not None and (t - self._lost_since
                                 >= config.max_lost_landmarks_s):
            return "lost_landmarks", (
                f"{lost} (more than failure.max_lost_landmarks_s = "
                f"{config.max_lost_landmarks_s:g})")
        return self._check_tracking(root, t, plant_context)

    def _check_tracking(self, root, t, plant_context):
        """The tool's distance from the desired pose while engaged, then
        the torque."""
        config = self._config
        # [θ, j, jumps, engaged, fallbacks]: any law's mode output.
        engaged = self._controller.GetOutputPort("mode").Eval(
            self._controller.GetMyContextFromRoot(root))[3] > 0.5
        if engaged:
            X_WTd = self._trajectory.GetOutputPort("desired_pose").Eval(
                self._trajectory.GetMyContextFromRoot(root))
            X_WT = self._plant.CalcRelativeTransform(
                plant_context, self._plant.world_frame(),
                self._arm.tool_frame)
            distance = float(np.linalg.norm(X_WT.translation()
                                            - X_WTd.translation()))
            if distance > config.max_tracking_error_m:
                return "diverged", (
                    f"the tool is {distance:.3g} m from the desired pose "
                    f"(more than failure.max_tracking_error_m = "
                    f"{config.max_tracking_error_m:g})")
        return self._check_torque(root, t)

    def _check_hydraulics(self, root, t):
        """A cylinder at a stroke end (at once), or a chamber whose relief
        valve is open or whose pressure is at the cavitation floor (for
        ``max_hydraulic_fault_s`` in a row)."""
        for cylinder in self._cylinders:
            context = cylinder.GetMyContextFromRoot(root)
            model = cylinder.model
            name = f"the {model.joint} cylinder"
            x = float(cylinder.GetOutputPort("stroke").Eval(context)[0])
            if not 0.0 <= x <= model.s:
                end = "retracted" if x < 0.0 else "extended"
                return "saturated", (
                    f"{name} hit its {end} end (stroke {x:.4g} m of "
                    f"[0, {model.s:g}] m)")
            spool = float(cylinder.GetOutputPort("spool").Eval(context)[0])
            if abs(spool) >= SPOOL_LIMIT:
                since = self._fault_since.setdefault((model.joint, "u"), t)
                if t - since >= self._config.max_saturated_s:
                    return "saturated", (
                        f"the {model.joint} valve's spool has been at its "
                        f"limit (u = {spool:+.3g}) since t = {since:.3g} s "
                        f"(failure.max_saturated_s = "
                        f"{self._config.max_saturated_s:g})")
            else:
                self._fault_since.pop((model.joint, "u"), None)
            pressures = cylinder.GetOutputPort("pressures").Eval(context)
            for chamber, p in zip("AB", pressures, strict=True):
                if p > model.p_relief:
                    fault = (f"{name}'s {chamber} chamber has had its relief "
                             f"valve open ({model.p_relief / 1e5:g} bar)")
                elif p < model.p_cav + 0.5e5:
                    fault = (f"{name}'s {chamber} chamber has been at its "
                             f"cavitation floor ({model.p_cav / 1e5:g} bar)")
                else:
                    self._fault_since.pop((model.joint, chamber), None)
                    continue
                since = self._fault_since.setdefault((model.joint, chamber),
                                                     t)
                if t - since >= self._config.max_hydraulic_fault_s:
                    return "saturated", (
                        f"{fault} since t = {since:.3g} s "
                        f"(failure.max_hydraulic_fault_s = "
                        f"{self._config.max_hydraulic_fault_s:g})")
        return None

    def _check_torque(self, root, t):
        failure = self._check_hydraulics(root, t)
        if failure is not None:
            return failure
        torque = self._torque.Eval(
            self._torque.get_system().GetMyContextFromRoot(root))
        if not np.all(np.isfinite(torque)):
            return "diverged", "the torque demand became NaN or infinite"
        demand = float(np.max(np.abs(torque) / self._effort))
        if demand <= 1.0:
            self._saturated_since = None
            return None
        if self._saturated_since is None:
            self._saturated_since = t
        if t - self._saturated_since >= self._config.max_saturated_s:
            return "saturated", (
                f"the torque demand has exceeded an effort limit since t = "
                f"{self._saturated_since:.3g} s (now {demand:.3g}x; "
                f"failure.max_saturated_s = "
                f"{self._config.max_saturated_s:g})")
        return None
