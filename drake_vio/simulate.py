"""The main job: run a scenario's closed loop and measure it.

``run(scenario)`` is pure (returns the logs and metrics); ``write_results``
writes them, the figures and the replay all at once or not at all.
"""

import time
from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from drake_vio.actuation.config import BAR, CYLINDER_JOINTS
from drake_vio.actuation.cylinder import CylinderModel
from drake_vio.actuation.geometry import mounts
from drake_vio.actuation.limits import force_demand_metrics
from drake_vio.arm import JOINT_NAMES
from drake_vio.closed_loop import ClosedLoop
from drake_vio.diagram import (
    build_closed_loop,
    plant_states,
    set_actuation_state,
)
from drake_vio.jib import deflection_positions
from drake_vio.lie import orthonormality_error, rotation_angle
from drake_vio.modes import modes_hz
from drake_vio.report import figures, replay
from drake_vio.report.measures import (
    estimated_poses,
    frame_poses,
    frame_velocities,
    limit_metrics,
    pose_errors,
    rise_times,
    settle_time,
)
from drake_vio.report.output import (
    staged_output_dir,
    strict_dumps,
    with_null_reasons,
)
from drake_vio.report.progress import progress_monitor
from drake_vio.report.provenance import provenance
from drake_vio.report.tum import write_tum
from drake_vio.run_status import (
    SPOOL_LIMIT,
    RunMonitor,
    RunStatus,
    engagement_status,
    limits_status,
    one_line,
    status_of_exception,
)
from drake_vio.scenario import dump_scenario
from drake_vio.sensors.rendered import (
    stereo_metrics as rendered_stereo_metrics,
)
from drake_vio.sensors.stereo import visible
from drake_vio.trajectory import square_corners


class RunFailedError(RuntimeError):
    """A run that ended with a status other than ``ok``; the message is
    the one line the CLI prints, ``metrics`` what the run measured."""

    def __init__(self, metrics):
        super().__init__(
            f"the run ended at t = {metrics['status_time_s'] or 0.0:.4g} s "
            f"with status {metrics['status']}: {metrics['reason']}")
        self.metrics = metrics


@dataclass(frozen=True)
class ClosedLoopRun:
    """One run of a closed loop (``run_closed_loop``).

    Attributes:
        loop: The ClosedLoop that ran.
        simulator: Its Simulator, at the end of the run.
        data: Log name → (sample times, samples), copied out of the logs.
        wall: Wall time of ``AdvanceTo`` alone, in seconds.
        status: The run's ``run_status.RunStatus``.
    """

    loop: ClosedLoop
    simulator: Simulator
    data: dict
    wall: float
    status: RunStatus


def simulate(scenario, meshcat=None, progress=True, geometry=None,
             handles: ClosedLoop | None = None):
    """Builds (unless ``handles``, a built ClosedLoop, is given) and runs
    the closed loop; returns (handles, data, wall, status) (the simulator
    too: ``run_closed_loop``).

    The run ends early, cleanly, when the ``RunMonitor`` finds a failure
    or the simulation raises; ``status`` (a ``run_status.RunStatus``)
    says which, and ``data`` holds the logs up to then.
    """
    run = run_closed_loop(scenario, meshcat, progress, geometry, handles)
    return run.loop, run.data, run.wall, run.status


def run_closed_loop(scenario, meshcat=None, progress=True, geometry=None,
                    handles: ClosedLoop | None = None) -> ClosedLoopRun:
    """``simulate``, returning the whole ClosedLoopRun (the Simulator
    with its end-of-run context included)."""
    if handles is None:
        visualize = None if meshcat is None else (
            lambda builder, scene_graph: replay.add_visualizer(
                builder, scene_graph, meshcat))
        handles = build_closed_loop(scenario, visualize, geometry=geometry)
    monitor = RunMonitor(handles, scenario.failure, progress_monitor(
        scenario.duration) if progress else None,
        estimate_in_loop=handles.estimate_in_loop,
        realtime_rate=scenario.simulator.target_realtime_rate)
    simulator, status, started = None, None, []
    try:  # one door: every failure of the run is a status
        simulator = start_simulator(scenario, handles)
        status = _advance(scenario, handles, simulator, monitor, started)
    except (Exception, SystemExit) as error:
        status = status_of_exception(error, simulator.get_context().get_time()
                                     if simulator is not None else 0.0)
    wall = time.perf_counter() - started[0] if started else 0.0
    if status is None:
        status = monitor.status
    data = {}
    for name, log in handles.logs.items():
        if simulator is None:  # it never started: empty logs
            width = log.get_input_port().size()
            data[name] = (np.zeros(0), np.zeros((0, width)))
            continue
        entry = log.FindLog(simulator.get_context())
        data[name] = (entry.sample_times().copy(), entry.data().T.copy())
    if status.status == "ok":
        status = _end_status(scenario, handles, data) or status
    return ClosedLoopRun(handles, simulator, data, wall, status)


def set_initial_estimate(scenario, handles, context):
    """Sets the estimator's estimate in the root ``context`` to the
    scenario's initial estimate (``observer.initial_*``). It comes from the
    scenario, not from the diagram's defaults, so that a diagram built for
    another sample can be reused."""
    o, observer = scenario.observer, handles.observer
    observer.set_estimate(
        observer.GetMyMutableContextFromRoot(context),
        o.initial_rotation().matrix(), o.initial_velocity,
        o.initial_position)


def _advance(scenario, handles, simulator, monitor, started):
    """Runs a started simulator to the scenario's duration under
    ``monitor``; returns None (the monitor's status holds the outcome),
    or ``lost_landmarks`` at t = 0 when the camera sees fewer than 3
    landmarks from the start pose (the run is not started). Appends the
    wall time at which the run started to ``started``."""
    context = simulator.get_mutable_context()
    set_initial_estimate(scenario, handles, context)
    simulator.set_monitor(monitor)
    if handles.visualizer is not None:
        handles.visualizer.StartRecording()
    started.append(time.perf_counter())
    seen = visible_landmarks(scenario, handles)
    if sum(seen) < 3 and handles.estimate_in_loop:  # nothing to run on
        hidden = [i for i, v in enumerate(seen) if not v]
        simulator.Initialize()
        return RunStatus(
            "lost_landmarks",
            f"from the start pose the camera sees {sum(seen)} of the "
            f"{len(seen)} landmarks (fewer than 3): landmarks {hidden} are "
            f"out of view", 0.0)
    simulator.AdvanceTo(scenario.duration)
    return None


def _end_status(scenario, handles, data):
    """The status judged on the logs of a run that reached its end:
    ``limits_exceeded`` (``run_status.limits_status``), then
    ``not_engaged``; None when neither."""
    arm, plant = handles.arm, handles.plant
    n = len(arm.joints)
    t_state, states = data["state"]
    t_torque, torque = data["torque"]
    # The law's torque bounds (with hydraulic actuation the plant's own
    # lift and tilt limits are lifted: docs/hydraulics.md §10).
    effort = (np.asarray(handles.effort_limit_nm)
              if handles.effort_limit_nm is not None else
              np.array([plant.get_joint_actuator(i).effort_limit()
                        for i in plant.GetJointActuatorIndices(
                            arm.model_instance)]))
    status = limits_status(
        scenario.limits, t_state, states[:, n:2 * n],
        [j.velocity_upper_limits()[0] for j in arm.joints],
        [j.name() for j in arm.joints], t_torque, torque, effort)
    if status is None and "controller_mode" in data:
        tr = scenario.trajectory
        status = engagement_status(
            *data["controller_mode"], tr.start_s,
            tr.start_s + 4 * tr.seconds_per_side)
    return status


def start_simulator(scenario, handles: ClosedLoop):
    """The Simulator of a built loop (``handles``) as every run starts it:
    the scenario's integrator (``ApplySimulatorConfig`` of its
    ``simulator`` section) and accuracy, the random context of its seed,
    the arm at ``q0`` and the actuators holding it there."""
    diagram, plant = handles.diagram, handles.plant
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    # The RunMonitor paces the run (in Python, so that signals end it):
    # Drake's own pacing would sleep in C++ (docs/reliability.md).
    simulator.set_target_realtime_rate(0.0)
    context = simulator.get_mutable_context()
    context.SetAccuracy(scenario.simulator.accuracy)
    diagram.SetRandomContext(context, RandomGenerator(scenario.seed))
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context),
                       handles.q0)
    set_actuation_state(scenario, handles, context, handles.q0)
    return simulator


def visible_landmarks(scenario, handles):
    """Which landmarks the camera sees from the start pose q(0) (the
    stereo sensor's own visibility test on the exact geometry)."""
    plant, arm = handles.plant, handles.arm
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, handles.q0)
    X_CW = plant.CalcRelativeTransform(context, arm.camera_frame,
                                       plant.world_frame())
    p_C = X_CW.multiply(np.asarray(scenario.landmarks, dtype=float).T).T
    return visible(p_C.tolist(), scenario.stereo)


def series(scenario, handles, data):
    """Time series behind the metrics and figures."""
    plant, arm = handles.plant, handles.arm
    t, states = data["state"][0], plant_states(handles, data)
    n = min(len(t), len(states), len(data["estimate"][0]))  # (stopped early)
    t, states = t[:n], states[:n]
    X_WS = frame_poses(plant, arm.imu_frame, states)
    X_WT = frame_poses(plant, arm.tool_frame, states)
    estimate = data["estimate"][1][:n]
    X_WS_hat = estimated_poses(estimate)
    X_WT_hat = [X.multiply(handles.X_ST) for X in X_WS_hat]
    trajectory = handles.trajectory
    X_WT_desired = [trajectory.motion(ti)[0] for ti in t]
    est_att, est_pos = pose_errors(X_WS, X_WS_hat)
    v_true = frame_velocities(plant, arm.imu_frame, states)
    track_att, track_pos = pose_errors(X_WT_desired, X_WT)
    extra = {}
    if arm.flex_joint is not None:
        extra["tool_deflection_m"] = deflection_positions(
            plant, arm, arm.tool_frame, states)
    return dict(t=t, X_WS=X_WS, X_WT=X_WT, X_WS_hat=X_WS_hat, **extra,
                X_WT_hat=X_WT_hat, X_WT_desired=X_WT_desired,
                estimation_attitude_deg=est_att,
                estimation_position_m=est_pos,
                estimation_velocity_m_s=np.linalg.norm(
                    v_true - estimate[:, 9:12], axis=1),
                tracking_attitude_deg=track_att,
                tracking_position_m=track_pos)


def _initial_errors(scenario, handles):
    """(attitude [°], position [m]) of the initial estimate against the
    true IMU pose at q(0)."""
    plant, arm = handles.plant, handles.arm
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, handles.q0)
    X_WS = plant.CalcRelativeTransform(context, plant.world_frame(),
                                       arm.imu_frame)
    o = scenario.observer
    R_hat = o.initial_rotation()
    angle = rotation_angle(X_WS.rotation().matrix().T @ R_hat.matrix())
    return (float(np.degrees(angle)),
            float(np.linalg.norm(X_WS.translation()
                                 - np.asarray(o.initial_position))))


def _spans(t, flags):
    """[[start, end], …] of the runs of True in ``flags`` at the log times
    ``t`` (end: the first sample after the run, or the last sample)."""
    spans, start = [], None
    for k, flag in enumerate(flags):
        if flag and start is None:
            start = float(t[k])
        elif not flag and start is not None:
            spans.append([start, float(t[k])])
            start = None
    if start is not None:
        spans.append([start, float(t[-1])])
    return spans


def _engagement_errors(t, att, pos, mode_t, engaged):
    """The true estimation error at each engagement (the larger of the two
    log samples around it), as (times, attitude [°], position [m])."""
    rises = np.flatnonzero(np.diff(engaged.astype(int)) > 0) + 1
    times = list(mode_t[rises])
    if engaged.size and engaged[0]:
        times.insert(0, float(mode_t[0]))
    out_att, out_pos = [], []
    for te in times:
        k = int(np.searchsorted(t, te))
        window = slice(max(k - 1, 0), min(k + 1, len(t)))
        out_att.append(float(np.max(att[window])) if len(t) else None)
        out_pos.append(float(np.max(pos[window])) if len(t) else None)
    return [float(x) for x in times], out_att, out_pos


def metrics(scenario, handles, data, wall, s, status=None):
    """metrics.json: status, observer, tracking over the lap (clipped to
    the run), torque demand and joint speed against the limits, warnings.
    """
    status = status or RunStatus()
    t = s["t"]
    start = scenario.trajectory.start_s
    lap_end = start + 4 * scenario.trajectory.seconds_per_side
    end = min(lap_end, float(t[-1]) if len(t) else 0.0)

    def lap_of(times):
        return (times >= start) & (times <= end)

    lap = lap_of(t)
    torque_t, torque = data["torque"]
    warnings, limits = limit_metrics(handles.plant, handles.arm,
                                     data["state"][1], torque,
                                     handles.effort_limit_nm)
    effort = np.array(limits["torque"]["effort_limit_nm"])
    saturated = np.any(np.abs(torque) > effort, axis=1)
    limits["torque"]["saturated_fraction"] = (float(saturated.mean())
                                              if saturated.size else 0.0)
    mode_t, mode = data["controller_mode"]
    engaged_column = mode[:, 3] > 0.5
    engaged = np.flatnonzero(engaged_column)
    obs_t, obs_mode = data["observer_mode"]
    ctrl_jumps = rise_times(mode_t, mode[:, 2])
    obs_jumps = rise_times(obs_t, obs_mode[:, 0])
    # The attitude gain schedule (docs/observer.md): when the settled gain
    # came into use, and for what share of the lap window.
    settled = obs_mode[:, 2] > 0.5
    settled_at = (float(obs_t[np.argmax(settled)]) if settled.any()
                  else None)
    in_lap = (obs_t >= start) & (obs_t <= end)  # the lap, on obs_t
    att, pos = s["estimation_attitude_deg"], s["estimation_position_m"]
    t_att = settle_time(t, att, 1.0)
    t_pos = settle_time(t, pos, 0.01)
    estimate = data["estimate"][1]
    for name, values in (("estimate", estimate), ("torque", torque)):
        if not np.all(np.isfinite(values)):
            warnings.append(f"the {name} became NaN or infinite")
    if status.status != "ok":
        warnings.append(f"the run ended at t = {status.time_s:.4g} s with "
                        f"status {status.status}: {status.reason}")
    if t_att is None or t_pos is None:
        warnings.append("the observer did not settle within 1° and 1 cm")
    if engaged.size == 0:
        warnings.append("the task-space controller never engaged")
    elif mode_t[engaged[0]] > start:
        warnings.append(
            f"the controller engaged at {mode_t[engaged[0]]:.2f} s, after "
            f"the lap had started ({start:.2f} s)")
    if saturated.any():
        warnings.append(f"torque demand exceeded an effort limit in "
                        f"{100 * saturated.mean():.1f} % of the samples")
    if not lap.any():
        warnings.append(
            f"the run ended at {end:.3g} s, before the lap window starts "
            f"({start:.3g} s): the lap metrics are null")
    elif end < lap_end:
        warnings.append(
            f"the lap window is clipped to the run: [{start:.3g}, "
            f"{end:.3g}] s of [{start:.3g}, {lap_end:.3g}] s")
    count_t, count = data["landmark_count"]
    lost_spans = _spans(count_t, count[:, 0] < 3)
    seen = visible_landmarks(scenario, handles)
    # (a tag layout is laid out for the view to slide over it: the tags
    # seen frame by frame are metrics.stereo's)
    if not all(seen) and scenario.stereo.visibility == "point":
        warnings.append(
            f"landmarks {[i for i, v in enumerate(seen) if not v]} are out "
            f"of the camera's view at the start pose")
    if lost_spans:
        total = sum(b - a for a, b in lost_spans)
        warnings.append(
            f"the observer had fewer than 3 landmarks in view for "
            f"{total:.3g} s in {len(lost_spans)} span(s), from "
            f"{lost_spans[0][0]:.3g} s (IMU only then)")
    fallbacks = int(mode[-1, 4]) if mode.shape[1] > 4 and len(mode) else 0
    if fallbacks:
        warnings.append(f"the controller fell back to the joint-space hold "
                        f"{fallbacks} time(s): the estimate stopped being "
                        f"consistent")
    engage_times, engage_att, engage_pos = _engagement_errors(
        t, att, pos, mode_t[:len(t)], engaged_column[:len(t)])
    R_rows = estimate[:, :9].reshape(-1, 3, 3)
    finite = np.all(np.isfinite(R_rows), axis=(1, 2))
    orthonormality = (orthonormality_error(R_rows[finite])
                      if finite.any() else None)
    initial_att, initial_pos = _initial_errors(scenario, handles)

    def rms(x, mask=lap):
        return float(np.sqrt(np.mean(x[mask] ** 2))) if mask.any() else None

    def peak(x, mask=lap):
        return float(x[mask].max()) if mask.any() else None

    hydraulics = ({"hydraulics": hydraulic_metrics(scenario, data, lap_of)}
                  if "chamber_pressure_pa" in data else {})
    arm = (jib_metrics(handles, data, s, lap)
           if "tool_deflection_m" in s else {})
    if scenario.actuation.hydraulic or scenario.arm.flexibility.enabled:
        # The plant's coupled modes at the start (drake_vio/modes.py).
        arm["modes_hz"] = modes_hz(scenario)
    flexible = {"arm": arm} if arm else {}
    # The rendered camera's own measures (docs/camera.md).
    camera = (rendered_stereo_metrics(data["stereo_stats"][1][-1])
              if "stereo_stats" in data and len(data["stereo_stats"][1])
              else {})
    return {
        "status": status.status,
        "reason": status.reason,
        "status_time_s": status.time_s,
        "scenario_duration_s": scenario.duration,
        "wall_time_s": wall,
        "realtime_factor": (scenario.duration if status.time_s is None
                            else status.time_s) / wall,
        "warnings": warnings,
        "observer": {
            "jumps": int(obs_mode[-1, 0]),
            "jump_times_s": obs_jumps.tolist(),
            "attitude_converged_s": t_att,
            "position_converged_s": t_pos,
            "rms_position_error_m": rms(pos),
            "rms_attitude_error_deg": rms(att),
            "rms_velocity_error_m_s": rms(s["estimation_velocity_m_s"]),
            "max_orthonormality_error": orthonormality,
            "initial_attitude_error_deg": initial_att,
            "initial_position_error_m": initial_pos,
            "min_landmarks_in_use": int(count.min()) if len(count) else None,
            "lost_landmark_spans_s": lost_spans,
            "settled_gain_at_s": settled_at,
            "settled_gain_fraction": (float(settled[in_lap].mean())
                                      if in_lap.any() else None),
        },
        "tracking": {
            "window_s": [start, end] if lap.any() else None,
            "rms_position_error_m": rms(s["tracking_position_m"]),
            "max_position_error_m": peak(s["tracking_position_m"]),
            "rms_attitude_error_deg": rms(s["tracking_attitude_deg"]),
            "max_attitude_error_deg": peak(s["tracking_attitude_deg"]),
            "controller_jumps": int(mode[-1, 2]),
            "controller_jump_times_s": ctrl_jumps.tolist(),
            "engaged_at_s": float(mode_t[engaged[0]]) if engaged.size
            else None,
            "engaged_estimation_error_deg": max(engage_att, default=None),
            "engaged_estimation_error_m": max(engage_pos, default=None),
            "engagement_times_s": engage_times,
            "fallbacks": fallbacks,
            "min_sigma_J": float(np.min(data["sigma_min"][1])),
        },
        "stereo": {**stereo_metrics(scenario, data), **camera},
        **limits,
        **hydraulics,
        **flexible,
    }


def stereo_metrics(scenario, data):
    """The camera's frames: how many (None for a continuous camera), the
    landmarks each saw (mean, min; the sensor's own ``landmark_valid``,
    at capture) and the frames' latency."""
    frames = seen_mean = seen_min = None
    if data is not None and "landmarks_seen" in data:
        seen = data["landmarks_seen"][1].sum(axis=1)
        if scenario.stereo.rate_hz > 0:
            frames = int(seen.size)
        if seen.size:
            seen_mean, seen_min = float(seen.mean()), int(seen.min())
    return {"frames": frames, "landmarks_seen_mean": seen_mean,
            "landmarks_seen_min": seen_min,
            "latency_s": scenario.stereo.latency_s}


VIBRATION_WINDOW_S = 0.5
"""The moving mean ``vibration_of`` removes: longer than a period of the
modes that ring (≥ 2 Hz), shorter than a side of the square."""


def vibration_of(t, x, window):
    """``x`` minus its centred moving mean over ``window`` seconds (the
    part of the deflection that oscillates; the quasi-static sag along the
    path is removed). Ends use the samples there are."""
    if len(t) < 2:
        return np.zeros_like(x)
    half = max(int(round(window / (2.0 * (t[1] - t[0])))), 1)
    cumulative = np.concatenate([[0.0], np.cumsum(x)])
    k = np.arange(len(x))
    lo, hi = np.maximum(k - half, 0), np.minimum(k + half + 1, len(x))
    return x - (cumulative[hi] - cumulative[lo]) / (hi - lo)


def jib_metrics(handles, data, s, lap):
    """metrics.json's ``arm`` on a flexible arm (docs/arm.md §5): the tool's
    displacement by the compliance (against the rigid arm at the same
    joint angles) at its peak over the lap, and its RMS; the deflection
    angle's peak; the compliant joint's numbers as built."""
    deflection = s["tool_deflection_m"]
    theta = data["jib_deflection"][1][:len(deflection), 0]
    jib = handles.jib
    any_lap = bool(lap.any())
    vibration = vibration_of(s["t"], deflection, VIBRATION_WINDOW_S)
    return {
        "peak_deflection_mm": (1e3 * float(deflection[lap].max())
                               if any_lap else None),
        "rms_deflection_mm": (1e3 * float(np.sqrt(np.mean(
            deflection[lap] ** 2))) if any_lap else None),
        "vibration_rms_mm": (1e3 * float(np.sqrt(np.mean(
            vibration[lap] ** 2))) if any_lap else None),
        "start_deflection_mm": 1e3 * float(deflection[0]),
        "peak_deflection_deg": (float(np.degrees(np.abs(theta[lap]).max()))
                                if any_lap else None),
        "mode_hz": jib.mode_hz,
        "damping_ratio": jib.damping_ratio,
        "stiffness_nm_per_rad": jib.stiffness_nm_per_rad,
        "damping_nms_per_rad": jib.damping_nms_per_rad,
        "effective_inertia_kgm2": jib.inertia_kgm2,
        "position_m": jib.position_m,
    }


def hydraulic_metrics(scenario, data, lap_of):
    """metrics.json's ``hydraulics``: the chamber pressures' extremes over
    the run, the smallest distance of a piston from its stroke ends, and
    over the lap the share of samples with a spool at its limit or a
    relief valve open, and the RMS of the cylinder force against its
    demand (docs/hydraulics.md §8); over the run the force demand against
    each cylinder's capacity (``limits.force_demand_metrics``,
    docs/hydraulics.md §10)."""
    actuation = scenario.actuation
    t, pressure = data["chamber_pressure_pa"]
    stroke = data["cylinder_stroke_m"][1]
    spool = data["spool_position"][1]
    force = data["cylinder_force_n"][1]
    demand = data["force_demand_n"][1]
    lap = lap_of(t)
    strokes = np.array([actuation.cylinder(j).stroke_m
                        for j in CYLINDER_JOINTS])
    margin = np.minimum(stroke, strokes - stroke)
    relief_open = np.any(pressure > actuation.relief_pressure_bar * BAR,
                         axis=1)
    saturated = np.any(np.abs(spool) >= SPOOL_LIMIT, axis=1)

    def fraction(flags):
        return float(flags[lap].mean()) if lap.any() else None

    return {
        "peak_pressure_bar": float(pressure.max() / BAR),
        "min_pressure_bar": float(pressure.min() / BAR),
        "spool_saturated_fraction": fraction(saturated),
        "force_tracking_rms_n": (float(np.sqrt(np.mean(
            (force[lap] - demand[lap]) ** 2, axis=0)).max())
            if lap.any() else None),
        "min_stroke_margin_m": float(margin.min()),
        "relief_open_fraction": fraction(relief_open),
        **force_demand_metrics([CylinderModel(actuation, j)
                                for j in CYLINDER_JOINTS], demand),
    }


def _record_scene(meshcat, scenario, handles, s, states, data=None):
    """The replay's scene: ``states``, the plant's [q; v] at each logged
    sample (``plant_states``); the landmarks each frame saw from
    ``data`` (the run's logs), if given."""
    replay.add_landmarks(meshcat, scenario.landmarks)
    replay.add_frustum(meshcat, scenario.stereo, depth=1.2, path="camera")
    desired = np.array([X.translation() for X in s["X_WT_desired"]]).T
    replay.add_polyline(meshcat, "desired_square", desired,
                        replay.DESIRED_COLOR)
    replay.add_triad(meshcat, "tool_true", length=0.3)
    replay.add_triad(meshcat, "tool_estimate", length=0.3, opacity=0.4)
    plant, arm = handles.plant, handles.arm
    t = s["t"]
    cameras = frame_poses(plant, arm.camera_frame, states)
    step = 3
    replay.animate(meshcat, "camera", t[::step], cameras[::step])
    replay.animate(meshcat, "tool_true", t[::step], s["X_WT"][::step])
    replay.animate(meshcat, "tool_estimate", t[::step],
                   s["X_WT_hat"][::step])
    if data is not None and "landmarks_seen" in data:
        # What the camera detected, frame by frame.
        replay.add_detections(meshcat, scenario.landmarks)
        replay.animate_detections(meshcat, *data["landmarks_seen"])
    if scenario.actuation.hydraulic:
        _record_cylinders(meshcat, scenario, handles, t[::step],
                          states[::step])
    # The view takes in the arm (its bodies along the run), the whole
    # square, the landmarks and the camera.
    tr = scenario.trajectory
    bodies = [frame_poses(plant, plant.get_body(index).body_frame(),
                          states[::50])
              for index in plant.GetBodyIndices(arm.model_instance)]
    replay.frame_workspace(meshcat, np.vstack([
        square_corners(tr.center, tr.side, tr.plane),
        np.asarray(scenario.landmarks),
        [X.translation() for X in cameras],
        [X.translation() for poses in bodies for X in poses]]))


def _record_cylinders(meshcat, scenario, handles, times, states):
    """The lift and tilt cylinders between their mounts, moving with the
    joints (``geometry.mounts``)."""
    plant, arm = handles.plant, handles.arm
    for name in CYLINDER_JOINTS:
        params = scenario.actuation.cylinder(name)
        joint = arm.joints[JOINT_NAMES.index(name)]
        frames = frame_poses(plant, joint.frame_on_parent(), states)
        ends = ([], [])
        for X_WJ, x in zip(frames, states, strict=True):
            for k, (a, b) in enumerate(mounts(
                    name, float(x[joint.position_start()]),
                    *params.loop_sides_m, params.loop_offset_rad)):
                ends[k].append(X_WJ.multiply(np.array([a, 0.0, b])))
        path = f"cylinders/{name}"
        replay.add_hydraulic_cylinder(meshcat, path, params.bore_m,
                                      params.rod_m, params.retracted_length_m)
        barrels, rods = replay.hydraulic_cylinder_poses(
            ends[0], ends[1], params.retracted_length_m)
        replay.animate(meshcat, f"{path}/barrel", times, barrels)
        replay.animate(meshcat, f"{path}/rod", times, rods)


def write_results(scenario, out_dir, meshcat=None, progress=True,
                  keep_failed=False, replay_file=True):
    """Runs ``scenario`` and writes metrics.json, log.npz, the figures,
    scenario.yaml (the full scenario: ``drake-vio simulate --scenario``
    reproduces the metrics), provenance.json and (with a Meshcat, unless
    not ``replay_file``) replay.html into ``out_dir``, which is replaced
    whole; returns the metrics.

    Raises:
        RunFailedError: the run did not end ``ok``; nothing is written unless
            ``keep_failed`` (then the partial results are, and the error
            is still raised).
    """
    with staged_output_dir(out_dir) as stage:
        run = None
        try:
            run = run_closed_loop(scenario, meshcat, progress)
            status = run.status
        except ValueError:  # a scenario the build refuses: one line
            raise
        except (Exception, SystemExit) as error:  # the build failed
            status = status_of_exception(error, 0.0)
        if run is None:
            s, result = None, failed_metrics(scenario, status, 0.0)
        else:
            s, result = measure(scenario, run.loop, run.data, run.wall,
                                status)
            status = RunStatus(result["status"], result["reason"],
                               result["status_time_s"])
        if status.status != "ok" and not keep_failed:
            raise RunFailedError(result)
        kept = []
        if run is not None:
            kept = _write_outputs(scenario, run, s, result, stage, meshcat,
                                  replay_file)
        if kept:
            result["warnings"].append(
                f"--keep-failed: not written: {'; '.join(kept)}")
        (stage / "scenario.yaml").write_text(dump_scenario(scenario))
        (stage / "provenance.json").write_text(
            strict_dumps(provenance(), indent=2))
        (stage / "metrics.json").write_text(strict_dumps(result, indent=2))
    if status.status != "ok":
        raise RunFailedError(result)
    return result


def _write_outputs(scenario, run, s, result, stage, meshcat, replay_file):
    """log.npz, the TUM files, the figures and the replay of ``run``; for
    a failed run (``result``'s status not ok) each that cannot be made is
    left out and named in the returned list (an ``ok`` run's failure
    raises)."""
    failed = result["status"] != "ok"
    skipped = []
    handles, data = run.loop, run.data
    steps = [("log.npz", lambda: _write_log(stage, data, s))]
    if s is not None:
        steps += [
            ("truth.tum, estimate.tum", lambda: (
                write_tum(stage / "truth.tum", s["t"], s["X_WS"]),
                write_tum(stage / "estimate.tum", s["t"], s["X_WS_hat"]))),
            ("figures", lambda: figures.closed_loop_figures(
                scenario, data, s, result, stage))]
        if meshcat is not None and replay_file:
            steps.append(("replay.html", lambda: (
                _record_scene(meshcat, scenario, handles, s,
                              plant_states(handles, data), data),
                replay.write_replay(meshcat, stage / "replay.html"))))
    for name, step in steps:
        if not failed:
            step()
            continue
        try:
            with np.errstate(all="ignore"):
                step()
        except Exception as error:
            skipped.append(f"{name} ({one_line(error, 200)})")
    return skipped


def _write_log(stage, data, s):
    """log.npz: the logs, and (when the series could be made) the tool's
    poses and the errors."""
    extra = {}
    if s is not None:
        extra = dict(
            true_tool_position=np.array([X.translation() for X in s["X_WT"]]),
            estimated_tool_position=np.array(
                [X.translation() for X in s["X_WT_hat"]]),
            desired_tool_position=np.array(
                [X.translation() for X in s["X_WT_desired"]]),
            **{f"{name}_tool_pose": np.array(
                [X.GetAsMatrix4() for X in s[key]])
               for name, key in (("true", "X_WT"), ("estimated", "X_WT_hat"),
                                 ("desired", "X_WT_desired"))},
            **{k: s[k] for k in ("estimation_attitude_deg",
                                 "estimation_position_m",
                                 "tracking_attitude_deg",
                                 "tracking_position_m",
                                 "tool_deflection_m") if k in s})
    np.savez_compressed(
        stage / "log.npz",
        **{f"{k}_t": v[0] for k, v in data.items()},
        **{k: v[1] for k, v in data.items()}, **extra)


def measure(scenario, handles, data, wall, status):
    """(the series, metrics.json's content) of a run, never raising: when
    the logs are too short or broken for the figures (a run that failed
    at t = 0), the series is None and the metrics are ``failed_metrics``
    with the run's status (an ``ok`` run whose metrics fail becomes
    ``error``). NaN and infinite values are null (``with_null_reasons``).
    """
    try:
        with np.errstate(all="ignore"):
            s = series(scenario, handles, data)
            result = metrics(scenario, handles, data, wall, s, status)
    except Exception as error:
        why = f"the metrics could not be computed ({one_line(error, 200)})"
        if status.status == "ok":
            status = RunStatus("error", why, scenario.duration)
        return None, failed_metrics(scenario, status, wall, [why])
    return s, with_null_reasons(result)


def failed_metrics(scenario, status, wall, warnings=()):
    """The metrics of a run that has no figures: its status, reason and
    time, the warnings, and null for the rest."""
    return with_null_reasons({
        "status": status.status,
        "reason": status.reason,
        "status_time_s": status.time_s,
        "scenario_duration_s": scenario.duration,
        "wall_time_s": wall,
        "realtime_factor": None,
        "warnings": [*warnings, f"the run ended at t = "
                     f"{status.time_s or 0.0:.4g} s with status "
                     f"{status.status}: {status.reason}"],
    })
