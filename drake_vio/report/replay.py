"""Meshcat scene helpers and the standalone replay file.

Uses Drake's own Meshcat (not the separate, unmaintained meshcat
package): the arm comes from a ``MeshcatVisualizer`` recording;
landmarks, the camera frustum, paths and extra frames are added here,
animated with ``time_in_recording`` and saved by ``StaticHtml()`` as one
offline HTML file.
"""

import numpy as np
from pydrake.geometry import (
    Cylinder,
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix

LANDMARK_COLOR = Rgba(0.9, 0.6, 0.1, 1.0)
FRUSTUM_COLOR = Rgba(0.1, 0.4, 0.9, 1.0)
DESIRED_COLOR = Rgba(0.1, 0.7, 0.1, 1.0)


def make_meshcat(port=None):
    """A Meshcat server that listens on localhost only."""
    params = MeshcatParams()
    params.host = "localhost"
    if port is not None:
        params.port = port
    return Meshcat(params)


def add_visualizer(builder, scene_graph, meshcat):
    """Adds a 30 Hz MeshcatVisualizer of ``scene_graph`` (None without a
    Meshcat)."""
    if meshcat is None:
        return None
    return MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat,
        MeshcatVisualizerParams(publish_period=1.0 / 30.0))


def add_landmarks(meshcat, landmarks_W, radius=0.03, path="landmarks"):
    """Draws each landmark p_i as a sphere."""
    for i, p_W in enumerate(np.asarray(landmarks_W)):
        meshcat.SetObject(f"{path}/{i}", Sphere(radius), LANDMARK_COLOR)
        meshcat.SetTransform(f"{path}/{i}", RigidTransform(p_W))


DETECTED_COLOR = Rgba(0.1, 0.9, 0.2, 0.5)


def add_detections(meshcat, landmarks_W, radius=0.06, path="detected"):
    """A translucent marker on each landmark, shown while the camera's
    frame holds it (``animate_detections``)."""
    for i, p_W in enumerate(np.asarray(landmarks_W)):
        meshcat.SetObject(f"{path}/{i}", Sphere(radius), DETECTED_COLOR)
        meshcat.SetTransform(f"{path}/{i}", RigidTransform(p_W))


def animate_detections(meshcat, times, seen, path="detected"):
    """Records each landmark's marker as visible where ``seen`` (frames ×
    n of 0/1: the ids each frame saw) says, at the frames' ``times``;
    only the changes are recorded."""
    seen = np.asarray(seen) > 0.5
    for i in range(seen.shape[1]):
        last = None
        for t, flag in zip(times, seen[:, i], strict=True):
            if flag != last:
                meshcat.SetProperty(f"{path}/{i}", "visible", bool(flag),
                                    time_in_recording=float(t))
                last = flag


def frustum_segments(stereo_config, depth):
    """The left camera's view pyramid to ``depth`` as 3×N start/end
    points in the camera frame (Drake convention, +z forward)."""
    f = stereo_config.focal_px
    cx, cy = stereo_config.principal_point_px
    w, h = stereo_config.width_px, stereo_config.height_px
    corners = np.array([[(u - cx) * depth / f, (v - cy) * depth / f, depth]
                        for u, v in ((0, 0), (w, 0), (w, h), (0, h))]).T
    apex = np.zeros((3, 4))
    rim_start = corners
    rim_end = corners[:, [1, 2, 3, 0]]
    return (np.hstack([apex, rim_start]), np.hstack([corners, rim_end]))


def add_frustum(meshcat, stereo_config, depth=1.5, path="camera"):
    """Draws the camera frustum at ``path`` (move it with SetTransform)."""
    start, end = frustum_segments(stereo_config, depth)
    meshcat.SetLineSegments(f"{path}/frustum", start, end, 2.0,
                            FRUSTUM_COLOR)


def add_triad(meshcat, path, length=0.25, radius=0.01, opacity=1.0):
    """Draws an x/y/z (red/green/blue) triad at ``path``."""
    axes = (("x", RotationMatrix.MakeYRotation(np.pi / 2), [1, 0, 0]),
            ("y", RotationMatrix.MakeXRotation(-np.pi / 2), [0, 1, 0]),
            ("z", RotationMatrix(), [0, 0, 1]))
    for name, R, direction in axes:
        color = Rgba(*direction, opacity)
        meshcat.SetObject(f"{path}/{name}", Cylinder(radius, length), color)
        meshcat.SetTransform(f"{path}/{name}", RigidTransform(
            R, 0.5 * length * np.asarray(direction, dtype=float)))


def add_polyline(meshcat, path, points_W, rgba, width=2.0):
    """Draws a path through the 3×N points."""
    points_W = np.asarray(points_W, dtype=float)
    meshcat.SetLineSegments(path, points_W[:, :-1], points_W[:, 1:], width,
                            rgba)


CYLINDER_COLOR = Rgba(0.55, 0.55, 0.6, 1.0)
ROD_COLOR = Rgba(0.85, 0.85, 0.9, 1.0)


def add_hydraulic_cylinder(meshcat, path, bore_m, rod_m, length_m):
    """A barrel (bore ``bore_m``) and a rod (``rod_m``), each ``length_m``
    long along its own z-axis, at ``path``/barrel and ``path``/rod; pose
    them with ``hydraulic_cylinder_poses``."""
    meshcat.SetObject(f"{path}/barrel", Cylinder(0.5 * bore_m + 0.01,
                                                 length_m), CYLINDER_COLOR)
    meshcat.SetObject(f"{path}/rod", Cylinder(0.5 * rod_m, length_m),
                      ROD_COLOR)


def hydraulic_cylinder_poses(p_W_barrel_end, p_W_rod_end, length_m):
    """(barrel poses, rod poses): the barrel from its mount toward the
    rod's, the rod from its mount toward the barrel's, each ``length_m``
    long, so that the rod slides out of the barrel as the mounts part."""
    barrels, rods = [], []
    for a, b in zip(p_W_barrel_end, p_W_rod_end, strict=True):
        axis = np.asarray(b, float) - np.asarray(a, float)
        axis = axis / max(np.linalg.norm(axis), 1e-9)
        R = RotationMatrix.MakeFromOneVector(axis, 2)
        barrels.append(RigidTransform(R, a + 0.5 * length_m * axis))
        rods.append(RigidTransform(R, b - 0.5 * length_m * axis))
    return barrels, rods


def animate(meshcat, path, times, poses):
    """Records ``path`` at each (t, X) into the current recording."""
    for t, X in zip(times, poses, strict=True):
        meshcat.SetTransform(path, X, time_in_recording=float(t))


def frame_workspace(meshcat, points_W, view_direction=(0.3, -1.0, 0.5),
                    fov_deg=75.0, margin=1.3):
    """Points Meshcat's camera at the bounding box of ``points_W`` (n×3:
    the arm's base, the path, the landmarks, the camera), from
    ``view_direction`` and far enough that the box fits Meshcat's default
    field of view with ``margin``."""
    points = np.asarray(points_W, dtype=float)
    low, high = points.min(axis=0), points.max(axis=0)
    target = 0.5 * (low + high)
    radius = 0.5 * float(np.linalg.norm(high - low))
    direction = np.asarray(view_direction, dtype=float)
    direction /= np.linalg.norm(direction)
    distance = margin * radius / np.tan(0.5 * np.radians(fov_deg))
    meshcat.SetCameraPose(target + distance * direction, target)


def write_replay(meshcat, filename):
    """Publishes the recording and writes the self-contained replay."""
    meshcat.PublishRecording()
    with open(filename, "w", encoding="utf-8") as f:
        f.write(meshcat.StaticHtml())
