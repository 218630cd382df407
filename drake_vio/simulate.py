"""The main job: run a scenario's closed loop and measure it.

``run(scenario)`` is pure (returns the logs and metrics); ``write_results``
writes them, the figures and the replay all at once or not at all.
"""

import json
import time

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from drake_vio.diagram import build_closed_loop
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
from drake_vio.report.output import staged_output_dir
from drake_vio.report.progress import progress_monitor


def simulate(scenario, meshcat=None, progress=True, geometry=None):
    """Builds and runs the closed loop (``build_closed_loop``'s
    ``geometry``); returns (handles, data, wall)."""
    handles = build_closed_loop(scenario, meshcat, geometry=geometry)
    diagram, plant = handles["diagram"], handles["plant"]
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    context.SetAccuracy(scenario.simulator.accuracy)
    diagram.SetRandomContext(context, RandomGenerator(scenario.seed))
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context),
                       handles["q0"])
    if progress:
        simulator.set_monitor(progress_monitor(scenario.duration))
    if handles["visualizer"] is not None:
        handles["visualizer"].StartRecording()
    start = time.perf_counter()
    simulator.AdvanceTo(scenario.duration)
    wall = time.perf_counter() - start
    data = {}
    for name, log in handles["logs"].items():
        entry = log.FindLog(context)
        data[name] = (entry.sample_times().copy(), entry.data().T.copy())
    handles["simulator"] = simulator
    return handles, data, wall


def series(scenario, handles, data):
    """Time series behind the metrics and figures."""
    plant, arm = handles["plant"], handles["arm"]
    t, states = data["state"]
    X_WS = frame_poses(plant, arm.imu_frame, states)
    X_WT = frame_poses(plant, arm.tool_frame, states)
    estimate = data["estimate"][1]
    X_WS_hat = estimated_poses(estimate)
    X_WT_hat = [X.multiply(handles["X_ST"]) for X in X_WS_hat]
    trajectory = handles["trajectory"]
    X_WT_desired = [trajectory.motion(ti)[0] for ti in t]
    est_att, est_pos = pose_errors(X_WS, X_WS_hat)
    v_true = frame_velocities(plant, arm.imu_frame, states)
    track_att, track_pos = pose_errors(X_WT_desired, X_WT)
    return dict(t=t, X_WS=X_WS, X_WT=X_WT, X_WS_hat=X_WS_hat,
                X_WT_hat=X_WT_hat, X_WT_desired=X_WT_desired,
                estimation_attitude_deg=est_att,
                estimation_position_m=est_pos,
                estimation_velocity_m_s=np.linalg.norm(
                    v_true - estimate[:, 9:12], axis=1),
                tracking_attitude_deg=track_att,
                tracking_position_m=track_pos)


def metrics(scenario, handles, data, wall, s):
    """metrics.json of the issue: observer, tracking over the lap, torque
    demand and joint speed against the limits, warnings."""
    t = s["t"]
    start = scenario.trajectory.start_s
    lap = (t >= start) & (t <= start + 4 * scenario.trajectory.seconds_per_side)
    torque_t, torque = data["torque"]
    warnings, limits = limit_metrics(handles["plant"], handles["arm"],
                                     data["state"][1], torque)
    effort = np.array(limits["torque"]["effort_limit_nm"])
    saturated = np.any(np.abs(torque) > effort, axis=1)
    limits["torque"]["saturated_fraction"] = float(saturated.mean())
    mode_t, mode = data["controller_mode"]
    engaged = np.flatnonzero(mode[:, 3] > 0.5)
    obs_t, obs_mode = data["observer_mode"]
    ctrl_jumps = rise_times(mode_t, mode[:, 2])
    obs_jumps = rise_times(obs_t, obs_mode[:, 0])
    att, pos = s["estimation_attitude_deg"], s["estimation_position_m"]
    t_att = settle_time(t, att, 1.0)
    t_pos = settle_time(t, pos, 0.01)
    for name, values in (("estimate", data["estimate"][1]),
                         ("torque", torque)):
        if not np.all(np.isfinite(values)):
            warnings.append(f"the {name} became NaN or infinite")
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

    def rms(x, mask=lap):
        return float(np.sqrt(np.mean(x[mask] ** 2)))

    return {
        "scenario_duration_s": scenario.duration,
        "wall_time_s": wall,
        "realtime_factor": scenario.duration / wall,
        "warnings": warnings,
        "observer": {
            "jumps": int(obs_mode[-1, 0]),
            "jump_times_s": obs_jumps.tolist(),
            "attitude_converged_s": t_att,
            "position_converged_s": t_pos,
            "rms_position_error_m": rms(pos),
            "rms_attitude_error_deg": rms(att),
            "rms_velocity_error_m_s": rms(s["estimation_velocity_m_s"]),
        },
        "tracking": {
            "window_s": [start, start + 4 * scenario.trajectory
                         .seconds_per_side],
            "rms_position_error_m": rms(s["tracking_position_m"]),
            "max_position_error_m": float(
                s["tracking_position_m"][lap].max()),
            "rms_attitude_error_deg": rms(s["tracking_attitude_deg"]),
            "max_attitude_error_deg": float(
                s["tracking_attitude_deg"][lap].max()),
            "controller_jumps": int(mode[-1, 2]),
            "controller_jump_times_s": ctrl_jumps.tolist(),
            "engaged_at_s": float(mode_t[engaged[0]]) if engaged.size
            else None,
            "min_sigma_J": float(np.min(data["sigma_min"][1])),
        },
        **limits,
    }


def _record_scene(meshcat, scenario, handles, s):
    replay.add_landmarks(meshcat, scenario.landmarks)
    replay.add_frustum(meshcat, scenario.stereo, depth=1.2, path="camera")
    desired = np.array([X.translation() for X in s["X_WT_desired"]]).T
    replay.add_polyline(meshcat, "desired_square", desired,
                        replay.DESIRED_COLOR)
    replay.add_triad(meshcat, "tool_true", length=0.3)
    replay.add_triad(meshcat, "tool_estimate", length=0.3, opacity=0.4)
    plant, arm = handles["plant"], handles["arm"]
    t = s["t"]
    cameras = frame_poses(plant, arm.camera_frame, handles["states"])
    step = 3
    replay.animate(meshcat, "camera", t[::step], cameras[::step])
    replay.animate(meshcat, "tool_true", t[::step], s["X_WT"][::step])
    replay.animate(meshcat, "tool_estimate", t[::step],
                   s["X_WT_hat"][::step])


def write_results(scenario, out_dir, meshcat=None, progress=True):
    """Runs ``scenario`` and writes metrics.json, log.npz, the figures and
    (with a Meshcat) replay.html into ``out_dir``; returns the metrics."""
    with staged_output_dir(out_dir) as stage:
        handles, data, wall = simulate(scenario, meshcat, progress)
        s = series(scenario, handles, data)
        result = metrics(scenario, handles, data, wall, s)
        np.savez_compressed(
            stage / "log.npz",
            **{f"{k}_t": v[0] for k, v in data.items()},
            **{k: v[1] for k, v in data.items()},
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
                                 "tracking_position_m")})
        figures.closed_loop_figures(scenario, data, s, result, stage)
        if meshcat is not None:
            handles["states"] = data["state"][1]
            _record_scene(meshcat, scenario, handles, s)
            replay.write_replay(meshcat, stage / "replay.html")
        with open(stage / "metrics.json", "w") as f:
            json.dump(result, f, indent=2)
    return result
