"""Observer demo: the hybrid observer estimates the IMU pose while the arm
moves around the square (the joint-space rig of ``rig.py``, on true
states — the task-space loop is not closed here).

Three observers share the diagram:

* ``observer`` — the one under test, on the noisy sensors, from the
  paper's initial estimate p̂(0) = [3.6, 0, 1.0], R̂(0) = I, v̂(0) = 0;
* ``observer_hybrid_180`` and ``observer_flow_180`` — hybrid and flow-only,
  on exact sensors, started with the attitude error ℜ(π, u3) (the saddle of
  the potential) to show why the jumps are there.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_vio.demos import rig
from drake_vio.lie import rodrigues
from drake_vio.observer.ports import INPUTS
from drake_vio.observer.system import HybridObserver, ObserverConfig
from drake_vio.report import figures, measures, replay
from drake_vio.report.output import staged_output_dir, strict_dumps


@dataclass
class ObserverDemoConfig(rig.RigConfig):
    """What the observer demo runs: ``rig.RigConfig`` with a longer hold
    (the observer converges during it), plus

    Attributes:
        contrast: also run the hybrid / flow-only pair from 180°.
        flow_only: the observer under test without its jumps (the
            closed loop's ``loop.estimator: flow_only``).
        observer: the observer under test.
    """

    hold_s: float = 2.0
    contrast: bool = True
    flow_only: bool = False
    # k_i = 0.5 rather than 1: with 30 Hz stereo the estimate follows each
    # frame's depth noise less (lap RMS 4.3 mm / 0.17° against 5.5 mm /
    # 0.22° for k_i = 1, seed 0), at the price of a slower attitude
    # convergence (0.9 s against 0.47 s); see docs/observer.md.
    observer: ObserverConfig = field(
        default_factory=lambda: ObserverConfig(landmark_weight=0.5))


def _add_observer(builder, name, sensors, suffix, landmarks, gravity,
                  config, jumps=True):
    observer = builder.AddNamedSystem(
        name, HybridObserver(landmarks, gravity, config, jumps=jumps))
    for port in INPUTS:
        source = sensors[("imu" if port in ("gyro", "accel") else "stereo")
                         + suffix]
        builder.Connect(source.GetOutputPort(port),
                        observer.GetInputPort(port))
    return observer


def _contrast_observers(config):
    """name → (config, jumps) of the contrast pair: hybrid and flow-only."""
    return {f"observer_{kind}_180": (config.observer, kind == "hybrid")
            for kind in ("hybrid", "flow")}


def build(config, meshcat=None):
    builder = DiagramBuilder()
    handles = rig.add_arm_on_joint_path(builder, config.seconds_per_side,
                                        config.hold_s)
    plant, arm = handles["plant"], handles["arm"]
    gravity = plant.gravity_field().gravity_vector()
    sensors = rig.add_sensors(builder, plant, arm, config.imu, config.stereo,
                              config.landmarks)
    observers = {"observer": _add_observer(
        builder, "observer", sensors, "", config.landmarks, gravity,
        config.observer, jumps=not config.flow_only)}
    if config.contrast:
        for name, (observer_config, jumps) in _contrast_observers(
                config).items():
            observers[name] = _add_observer(
                builder, name, sensors, "_truth", config.landmarks, gravity,
                observer_config, jumps)
    period = config.log_period_s
    logs = {"state": LogVectorOutput(
        plant.get_state_output_port(arm.model_instance), builder, period),
        "torque": LogVectorOutput(handles["actuation"], builder, period)}
    for name, observer in observers.items():
        logs[name] = LogVectorOutput(observer.GetOutputPort("estimate"),
                                     builder, period)
        logs[name + "_mode"] = LogVectorOutput(
            observer.GetOutputPort("mode"), builder, period)
    logs["degraded"] = LogVectorOutput(
        observers["observer"].GetOutputPort("degraded"), builder, period)
    visualizer = replay.add_visualizer(builder, handles["scene_graph"], meshcat)
    diagram = builder.Build()
    diagram.set_name("observer_demo")
    return dict(diagram=diagram, logs=logs, observers=observers,
                visualizer=visualizer, **handles)


def _set_contrast_start(config, handles):
    """R̂(0) = ℜ(π, u3)ᵀ R(0) for the contrast pair, exact p̂, v̂."""
    plant, arm = handles["plant"], handles["arm"]
    observer = handles["observers"]["observer"]
    u3 = observer.geometry(np.ones(len(config.landmarks))).eigenvectors[:, 2]
    x0 = np.concatenate([handles["path"].value(0.0).ravel(), np.zeros(6)])
    X_WS = measures.frame_poses(plant, arm.imu_frame, [x0])[0]
    R_start = rodrigues(np.pi, u3).T @ X_WS.rotation().matrix()

    def configure(simulator, root_context):
        for name in ("observer_hybrid_180", "observer_flow_180"):
            system = handles["observers"][name]
            system.set_estimate(system.GetMyMutableContextFromRoot(
                root_context), R_start, np.zeros(3), X_WS.translation())
    return configure


def estimation_errors(handles, data, name):
    """Attitude [°], position [m] and velocity [m/s] errors of X̂_WS."""
    plant, arm = handles["plant"], handles["arm"]
    t, estimate = data[name]
    states = data["state"][1]
    poses = measures.frame_poses(plant, arm.imu_frame, states)
    v_true = measures.frame_velocities(plant, arm.imu_frame, states)
    attitude, position = measures.pose_errors(poses, measures.estimated_poses(
        estimate))
    velocity = np.linalg.norm(v_true - estimate[:, 9:12], axis=1)
    return t, attitude, position, velocity, poses


def observer_metrics(config, handles, data, wall):
    """Convergence times (the error stays below 1° / 1 cm from then on) and
    RMS errors over the lap (after the start-up hold)."""
    t, att, pos, vel, _ = estimation_errors(handles, data, "observer")
    mode = data["observer_mode"][1]
    t_att = measures.settle_time(t, att, 1.0)
    t_pos = measures.settle_time(t, pos, 0.01)
    lap = t >= config.hold_s
    first_below = np.flatnonzero((att < 1.0) & (pos < 0.01))
    converged = lap & (first_below.size > 0) & (
        t >= (t[first_below[0]] if first_below.size else np.inf))
    jumps = measures.rise_times(data["observer_mode"][0], mode[:, 0])
    warnings, limits = measures.limit_metrics(
        handles["plant"], handles["arm"], data["state"][1],
        data["torque"][1])
    if not np.all(np.isfinite(data["observer"][1])):
        warnings.append("the observer estimate became NaN or infinite")
    if first_below.size == 0 or t[first_below[0]] > config.hold_s:
        warnings.append("the observer had not converged (1°, 1 cm) by the "
                        "end of the start-up hold")

    def rms(x):
        return float(np.sqrt(np.mean(x[converged] ** 2))) \
            if converged.any() else None

    metrics = {
        "warnings": warnings,
        "duration_s": config.duration,
        "realtime_factor": config.duration / wall,
        "observer": {
            "jumps": int(mode[-1, 0]),
            "jump_times_s": jumps.tolist(),
            "jumps_after_attitude_below_5_deg": int(np.sum(
                jumps > t[np.flatnonzero(att < 5.0)[0]]))
            if (att < 5.0).any() else None,
            "attitude_converged_s": t_att,
            "position_converged_s": t_pos,
            "first_within_1deg_1cm_s": float(t[first_below[0]])
            if first_below.size else None,
            "rms_window_s": [config.hold_s, config.duration],
            "rms_attitude_error_deg": rms(att),
            "rms_position_error_m": rms(pos),
            "rms_velocity_error_m_s": rms(vel),
            "max_position_error_after_convergence_m": float(
                pos[converged].max()) if converged.any() else None,
            "degraded_fraction": float(data["degraded"][1].mean()),
        },
        **limits,
    }
    if config.contrast:
        contrast = {}
        for kind in ("hybrid", "flow"):
            name = f"observer_{kind}_180"
            t_k, att_k, _, _, _ = estimation_errors(handles, data, name)
            contrast[kind] = {
                "jumps": int(data[name + "_mode"][1][-1, 0]),
                "seconds_above_179_deg": float(
                    config.log_period_s * np.sum(att_k > 179.0)),
                "attitude_converged_s": measures.settle_time(t_k, att_k, 1.0),
            }
        metrics["from_180_deg"] = contrast
    return metrics


def _record_scene(meshcat, config, handles, data):
    plant, arm = handles["plant"], handles["arm"]
    replay.add_landmarks(meshcat, config.landmarks)
    replay.add_frustum(meshcat, config.stereo, depth=1.2, path="camera")
    replay.add_triad(meshcat, "imu_true", length=0.3)
    replay.add_triad(meshcat, "imu_estimate", length=0.3, opacity=0.4)
    t, _, _, _, poses = estimation_errors(handles, data, "observer")
    estimated = measures.estimated_poses(data["observer"][1])
    cameras = measures.frame_poses(plant, arm.camera_frame, data["state"][1])
    step = 3
    replay.animate(meshcat, "camera", t[::step], cameras[::step])
    replay.animate(meshcat, "imu_true", t[::step], poses[::step])
    replay.animate(meshcat, "imu_estimate", t[::step], estimated[::step])


def run(config, out_dir, meshcat=None, progress=True):
    """Runs the demo and writes metrics.json, observer.npz,
    estimation_error.png, flow_only_vs_hybrid.png and (with a Meshcat)
    replay.html to ``out_dir``; nothing if the run fails."""
    config.observer.validate()
    with staged_output_dir(out_dir) as stage:
        handles = build(config, meshcat)
        configure = _set_contrast_start(config, handles) \
            if config.contrast else None
        data, wall = rig.simulate(
            handles["diagram"], handles, handles["logs"], config.duration,
            config.seed, handles["visualizer"], progress, configure)
        metrics = observer_metrics(config, handles, data, wall)
        np.savez_compressed(
            stage / "observer.npz",
            **{f"{k}_t": v[0] for k, v in data.items()},
            **{k: v[1] for k, v in data.items()})
        t, att, pos, vel, _ = estimation_errors(handles, data, "observer")
        figures.estimation_figure(t, att, pos, vel,
                                  metrics["observer"]["jump_times_s"],
                                  stage / "estimation_error.png")
        if config.contrast:
            curves = {kind: estimation_errors(
                handles, data, f"observer_{kind}_180")[1]
                for kind in ("hybrid", "flow")}
            figures.contrast_figure(t, curves["hybrid"], curves["flow"],
                                    stage / "flow_only_vs_hybrid.png")
        if meshcat is not None:
            _record_scene(meshcat, config, handles, data)
            replay.write_replay(meshcat, stage / "replay.html")
        (stage / "metrics.json").write_text(strict_dumps(metrics, indent=2))
    return metrics
