"""Arm-and-sensors demo: the arm moves around the square (the shared rig of
``rig.py``) while the IMU and the stereo landmark sensor record.

Each sensor is built twice, noisy and ideal, so that the measurement errors
can be shown against exact values taken at the same instants.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_vio.demos import rig
from drake_vio.report import figures, measures, replay
from drake_vio.report.output import staged_output_dir, strict_dumps


@dataclass
class SensorsDemoConfig(rig.RigConfig):
    """What the sensors demo runs (``rig.RigConfig``)."""


def build(config, meshcat=None):
    """Builds the demo diagram; returns it with the handles ``run`` needs."""
    builder = DiagramBuilder()
    handles = rig.add_arm_on_joint_path(builder, config.seconds_per_side,
                                        config.hold_s)
    plant, arm = handles["plant"], handles["arm"]
    sensors = rig.add_sensors(builder, plant, arm, config.imu, config.stereo,
                              config.landmarks)
    logs = {"state": LogVectorOutput(
        plant.get_state_output_port(arm.model_instance), builder,
        config.log_period_s),
        "torque": LogVectorOutput(handles["actuation"], builder,
                                  config.log_period_s)}
    imu_period = 1.0 / config.imu.rate_hz
    frame_period = 1.0 / config.stereo.rate_hz
    for suffix in ("", "_truth"):
        for port in ("gyro", "accel"):
            logs[port + suffix] = LogVectorOutput(
                sensors["imu" + suffix].GetOutputPort(port), builder,
                imu_period)
        for port in ("landmarks", "landmark_valid", "capture_time"):
            logs[port + suffix] = LogVectorOutput(
                sensors["stereo" + suffix].GetOutputPort(port), builder,
                frame_period)
    visualizer = replay.add_visualizer(builder, handles["scene_graph"], meshcat)
    diagram = builder.Build()
    diagram.set_name("sensors_demo")
    return dict(diagram=diagram, logs=logs, visualizer=visualizer, **handles)


def simulate(config, meshcat=None, progress=True):
    """Runs the demo; returns the handles, the logs as arrays and timing."""
    handles = build(config, meshcat)
    data, wall = rig.simulate(handles["diagram"], handles, handles["logs"],
                              config.duration, config.seed,
                              handles["visualizer"], progress)
    return handles, data, wall


def sensor_metrics(config, handles, data, wall):
    """Figures of merit of the run (all measured, none assumed)."""
    gyro_error = data["gyro"][1] - data["gyro_truth"][1]
    accel_error = data["accel"][1] - data["accel_truth"][1]
    valid = data["landmark_valid"][1] > 0.5
    both = valid & (data["landmark_valid_truth"][1] > 0.5)
    n = valid.shape[1]
    y = data["landmarks"][1].reshape(-1, n, 3)
    y_true = data["landmarks_truth"][1].reshape(-1, n, 3)
    stereo_error = np.linalg.norm(y - y_true, axis=2)[both]
    depth = np.linalg.norm(y_true, axis=2)[both]
    warnings, limits = measures.limit_metrics(
        handles["plant"], handles["arm"], data["state"][1],
        data["torque"][1])
    return {
        "warnings": warnings,
        "duration_s": config.duration,
        "realtime_factor": config.duration / wall,
        "imu": {
            "gyro_rms_error_rad_s": float(np.sqrt(np.mean(gyro_error**2))),
            "accel_rms_error_m_s2": float(np.sqrt(np.mean(accel_error**2))),
        },
        "stereo": {
            "frames": int(valid.shape[0]),
            "mean_valid_landmarks": float(valid.sum(axis=1).mean()),
            "min_valid_landmarks": int(valid.sum(axis=1).min()),
            "rms_error_m": float(np.sqrt(np.mean(stereo_error**2))),
            "max_error_m": float(stereo_error.max()),
            "mean_range_m": float(depth.mean()),
        },
        **limits,
    }


def _record_scene(meshcat, config, handles, data):
    """Adds landmarks and the camera frustum moving with the arm."""
    plant, arm = handles["plant"], handles["arm"]
    replay.add_landmarks(meshcat, config.landmarks)
    replay.add_frustum(meshcat, config.stereo, depth=1.2, path="camera")
    times, states = data["state"]
    poses = measures.frame_poses(plant, arm.camera_frame, states)
    replay.animate(meshcat, "camera", times[::3], poses[::3])


def run(config, out_dir, meshcat=None, progress=True):
    """Runs the demo and writes its results to ``out_dir``.

    Writes ``metrics.json``, ``sensors.npz``, ``sensors.png`` and (with a
    Meshcat) ``replay.html``. Nothing is written if the run fails.
    """
    with staged_output_dir(out_dir) as stage:
        handles, data, wall = simulate(config, meshcat, progress)
        metrics = sensor_metrics(config, handles, data, wall)
        np.savez_compressed(
            stage / "sensors.npz",
            **{f"{k}_t": v[0] for k, v in data.items()},
            **{k: v[1] for k, v in data.items()})
        figures.sensors_figure(data, config, stage / "sensors.png")
        if meshcat is not None:
            _record_scene(meshcat, config, handles, data)
            replay.write_replay(meshcat, stage / "replay.html")
        (stage / "metrics.json").write_text(strict_dumps(metrics, indent=2))
    return metrics
