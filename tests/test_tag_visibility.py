"""``stereo.visibility: tag``: a landmark counts only when its whole tag
is inside both images, faces the camera and no arm geometry hides it;
checked against the pinhole by hand, a brute-force segment test, the
arm's own geometry, and the per-frame log and metrics of a short run."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex

from drake_vio.arm import add_hydraulic_arm
from drake_vio.diagram import build_closed_loop
from drake_vio.scenario import load_scenario
from drake_vio.sensors.stereo import (
    StereoConfig,
    arm_occluders,
    project,
    segments_blocked,
    tag_visible,
)

# A camera 1 m above the ground looking straight down (Drake's camera
# convention: z_C = −z_W; x_C = +y_W, y_C = +x_W).
X_WC = RigidTransform(RotationMatrix(np.array(
    [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])), [0.0, 0.0, 1.0])


def test_a_tag_cut_by_the_image_edge_is_not_seen_though_its_centre_is():
    """Centre 20 px inside the bottom edge (v = 700 of 720): the point
    rule sees it; the tag's near corners are 0.08 m · 700 px/m = 56 px
    further, outside, so the tag rule does not. 80 px inside, it does."""
    config = StereoConfig(visibility="tag", tag_size_m=0.16)
    f, (_, cy) = config.focal_px, config.principal_point_px
    for rows_inside, seen in ((20.0, False), (80.0, True)):
        x = (config.height_px - rows_inside - cy) / f  # at 1 m depth
        p_W = np.array([[x, 0.0, 0.0]])
        p_C = (p_W - X_WC.translation()) @ X_WC.rotation().matrix()
        assert project(p_C, config)[1][0]
        assert tag_visible(p_W, X_WC, config)[0] == seen


def test_the_border_rule_needs_the_white_border_inside_too():
    """``tag_border``: the tag with its one-cell white border, 10/8 of the
    black square (0.2 m for 0.16 m): its near corners are 0.1 m · 700 px/m
    = 70 px from the centre, the black square's 56 px. With the centre
    63 px inside the bottom edge, only the black square is inside."""
    f, cy = 700.0, 360.0
    x = (720.0 - 63.0 - cy) / f
    p_W = np.array([[x, 0.0, 0.0]])
    assert tag_visible(p_W, X_WC, StereoConfig(visibility="tag"))[0]
    assert not tag_visible(p_W, X_WC, StereoConfig(
        visibility="tag_border"))[0]
    x = (720.0 - 75.0 - cy) / f
    assert tag_visible(np.array([[x, 0.0, 0.0]]), X_WC, StereoConfig(
        visibility="tag_border"))[0]


def test_a_tag_above_the_camera_faces_away():
    config = StereoConfig(visibility="tag")
    X_up = RigidTransform(RotationMatrix.MakeXRotation(np.pi).multiply(
        X_WC.rotation()), [0.0, 0.0, 1.0])
    assert not tag_visible(np.array([[0.0, 0.0, 2.0]]), X_up, config)[0]


def test_the_segment_test_agrees_with_sampling_the_segment():
    rng = np.random.default_rng(7)
    boxes = [(RigidTransform(RotationMatrix.MakeZRotation(a), c), h)
             for a, c, h in ((0.3, [0.2, 0.0, 0.5], [0.1, 0.2, 0.05]),
                             (-1.0, [-0.3, 0.4, 0.3], [0.05, 0.05, 0.2]))]
    starts = rng.uniform(-1, 1, (200, 3))
    ends = rng.uniform(-1, 1, (200, 3))
    got = segments_blocked(starts, ends, boxes)
    s = np.linspace(0.0, 1.0, 2001)
    expected = np.zeros(200, bool)
    for X_WB, half in boxes:
        for i in range(200):
            points = starts[i] + np.outer(s, ends[i] - starts[i])
            local = X_WB.inverse().multiply(points.T).T
            expected[i] |= np.any(np.all(np.abs(local) <= half, axis=1))
    # (sampling can miss a corner graze of < 1/2000 of the segment)
    assert np.mean(got == expected) > 0.995 and got.sum() > 8
    assert not np.any(expected & ~got)


def test_the_gripper_hides_the_tags_on_its_side_at_the_start_pose():
    """The realistic start pose: the camera housing is no occluder (the
    camera looks out of it); a tag under the gripper's body is hidden,
    the same tag on the camera's other side is not."""
    scenario = load_scenario(name="realistic")
    plant = MultibodyPlant(0.0)
    arm = add_hydraulic_arm(plant)
    plant.Finalize()
    boxes = arm_occluders(plant, arm.model_instance, arm.camera_frame,
                          [[0, 0, 0], [scenario.stereo.baseline_m, 0, 0]])
    context = plant.CreateDefaultContext()
    q0 = build_closed_loop(scenario, log=False).q0
    plant.SetPositions(context, arm.model_instance, q0)
    X_WC0 = arm.camera_frame.CalcPoseInWorld(context)
    posed = [(plant.EvalBodyPoseInWorld(context, plant.get_body(
        BodyIndex(b))).multiply(X), h) for b, X, h in boxes]
    centre = X_WC0.translation()
    for X_WG, half in posed:  # no box holds the camera
        assert np.any(np.abs(X_WG.inverse().multiply(centre)) > half)
    gripper = plant.GetBodyByName("gripper", arm.model_instance)
    p_grip = gripper.EvalPoseInWorld(context).translation()
    offset = p_grip[:2] - centre[:2]
    offset = 0.25 * offset / np.linalg.norm(offset)
    under = np.array([[centre[0] + offset[0], centre[1] + offset[1], 0.0]])
    across = np.array([[centre[0] - offset[0], centre[1] - offset[1], 0.0]])
    config = scenario.stereo
    assert tag_visible(under, X_WC0, config)[0]  # (in view, unhidden)
    assert not tag_visible(under, X_WC0, config, posed)[0]
    assert tag_visible(across, X_WC0, config, posed)[0]


@pytest.mark.slow
def test_a_run_logs_the_ids_each_frame_saw_and_counts_them():
    """0.3 s of ``realistic`` at 30 Hz: 10 frames (t = 0 … 0.3), each
    logged once with the ids seen, counted in metrics.stereo."""
    from drake_vio.simulate import metrics, series, simulate
    scenario = load_scenario(name="realistic",
                             text="{duration: 0.3, stereo: {latency_s: 0.05}}")
    handles, data, wall, status = simulate(scenario, progress=False)
    t, seen = data["landmarks_seen"]
    assert len(t) == 10 and np.allclose(np.diff(t), 1 / 30)
    assert seen.shape == (10, len(scenario.landmarks))
    result = metrics(scenario, handles, data, wall,
                     series(scenario, handles, data), status)["stereo"]
    assert result["frames"] == 10 and result["latency_s"] == 0.05
    assert result["landmarks_seen_min"] == int(seen.sum(axis=1).min()) >= 4
    assert result["landmarks_seen_mean"] == pytest.approx(
        seen.sum(axis=1).mean())


def test_the_replay_marks_what_each_frame_detected_at_its_changes():
    """``animate_detections`` records a landmark's marker visible where
    the frame saw it, once per change (not once per frame)."""
    from drake_vio.report.replay import animate_detections

    class Recorder:
        def __init__(self):
            self.calls = []

        def SetProperty(self, path, name, value, time_in_recording):
            self.calls.append((path, name, value, time_in_recording))

    meshcat = Recorder()
    seen = np.array([[1, 0], [1, 0], [0, 0], [1, 1]])
    animate_detections(meshcat, [0.0, 0.1, 0.2, 0.3], seen)
    assert meshcat.calls == [
        ("detected/0", "visible", True, 0.0),
        ("detected/0", "visible", False, 0.2),
        ("detected/0", "visible", True, 0.3),
        ("detected/1", "visible", False, 0.0),
        ("detected/1", "visible", True, 0.3)]
