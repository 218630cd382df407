"""The rendered stereo camera (drake_vio/sensors/rendered.py, tags.py;
docs/camera.md): the tag images against the detector that decodes them,
the pixel-centre conventions of Drake's renderer and of AprilTag 3 against
the exact pinhole projection, the visible set against the geometric rule,
a short closed loop, and the one-line errors of bad input."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from pydrake.geometry import (
    Box,
    GeometryInstance,
    MakePhongIllustrationProperties,
    PerceptionProperties,
    RenderLabel,
    Rgba,
    SceneGraph,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import RgbdSensor

from drake_vio.arm import solve_tool_pose_ik
from drake_vio.diagram import build_closed_loop
from drake_vio.scenario import load_scenario
from drake_vio.sensors import rendered, tags
from drake_vio.sensors.stereo import StereoConfig, arm_occluders, tag_visible
from drake_vio.simulate import metrics, series, simulate
from drake_vio.validation import ScenarioError

RENDERED = "realistic_rendered"


def _camera_config(width=640, height=480, focal=350.0):
    return StereoConfig(ideal=False, model="rendered", rate_hz=15.0,
                        width_px=width, height_px=height, focal_px=focal,
                        principal_point_px=[width / 2, height / 2])


# ---------------------------------------------------------------- fast


@pytest.mark.parametrize("tag_id", [0, 1, 11, 300, 586])
def test_the_tag_images_decode_to_their_ids(tag_id):
    """Each generated image, upscaled and put on white, is decoded by
    AprilTag 3 as its own id with no corrected bits; the outer ring is
    white, the next one black (the family's layout)."""
    image = tags.tag_image(tag_id)
    assert image.shape == (10, 10)
    assert (image[0] == 255).all() and (image[:, -1] == 255).all()
    assert (image[1, 1:-1] == 0).all() and (image[1:-1, 1] == 0).all()
    big = np.kron(image, np.ones((12, 12), np.uint8))
    canvas = np.full((200, 200), 255, np.uint8)
    canvas[40:160, 40:160] = big
    (found,) = tags.make_detector(families="tag36h11",
                        quad_decimate=1.0).detect(canvas)
    assert found.tag_id == tag_id and found.hamming == 0


def test_the_detector_reports_pixel_edges_at_integers():
    """AprilTag 3's convention on a synthetic image: pixel i covers
    [i, i + 1) (its centre at i + 0.5, as Drake's renderers): a black
    square filling pixels 52..147 has its corners at 52 and 148, not at
    51.5 and 147.5 (the integer-centre convention). Measured: 51.875 and
    147.875 on this hard-edged image (docs/camera.md)."""
    big = np.kron(tags.tag_image(3), np.ones((12, 12), np.uint8))
    canvas = np.full((200, 200), 255, np.uint8)
    canvas[40:160, 40:160] = big  # the black square: pixels 52..147
    for decimate in (1.0, rendered.QUAD_DECIMATE):
        (found,) = tags.make_detector(families="tag36h11",
                            quad_decimate=decimate).detect(canvas)
        edges = np.sort(np.unique(np.round(found.corners, 3)))
        assert edges == pytest.approx([52.0, 148.0], abs=0.15), edges


def test_the_family_has_its_published_size():
    assert tags.family_size() == tags.FAMILY_IDS == 587  # tag36h11


def test_more_landmarks_than_ids_is_one_line():
    with pytest.raises(ScenarioError, match=r"^landmarks: 600 landmarks"):
        load_scenario(name=RENDERED, text="landmarks: " + str(
            [[3.0 + 0.01 * i, 0.001 * i * i, 0.0] for i in range(600)]))


def test_the_blur_is_a_unit_gaussian_of_its_sigma():
    """A point blurred keeps its mass and spreads with variance σ² on
    each axis (closed form)."""
    image = np.zeros((41, 41), np.float32)
    image[20, 20] = 1.0
    blurred = rendered.gaussian_blur(image, 1.5)
    assert blurred.sum() == pytest.approx(1.0, abs=1e-5)
    x = np.arange(41) - 20
    assert (blurred.sum(axis=0) * x**2).sum() == pytest.approx(2.25, rel=2e-2)
    assert (blurred.sum(axis=1) * x**2).sum() == pytest.approx(2.25, rel=2e-2)


def test_noise_free_grey_is_the_luma():
    rgba = np.zeros((2, 2, 4), np.uint8)
    rgba[0, 0, :3] = [255, 0, 0]
    rgba[1, 1, :3] = [10, 200, 40]
    grey = rendered.noisy_grey(rgba, StereoConfig().image_noise, None)
    assert grey[0, 0] == 76 and grey[1, 1] == round(
        0.299 * 10 + 0.587 * 200 + 0.114 * 40)


def test_tags_inside_the_images_by_their_outer_corners():
    """A tag straight below the camera is inside; one whose white border
    crosses the right image's left edge is not."""
    config = _camera_config()
    X_WL = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0, 0, 1.0])
    X_WR = X_WL.multiply(RigidTransform([config.baseline_m, 0, 0]))
    # The right camera's left edge: x_R = −c_x z / f, i.e. x_W = b − 320/350.
    edge = config.baseline_m - 320.0 / 350.0
    half = 0.1 * np.cos(tags.TAG_YAW_RAD) + 0.1 * np.sin(tags.TAG_YAW_RAD)
    landmarks = [[0.0, 0.0, 0.0], [edge + half - 0.01, 0.0, 0.0],
                 [edge + half + 0.01, 0.0, 0.0]]
    assert rendered.tag_inside_images(X_WL, X_WR, landmarks, config).tolist() \
        == [True, False, True]


@pytest.mark.parametrize("text, field", [
    ("stereo: {model: bogus}", "stereo.model"),
    ("stereo: {model: rendered}", "stereo.model"),  # paper: ideal
    ("stereo: {tag_size_m: 0.02}", "stereo.tag_size_m"),
    ("stereo: {tag_size_m: -1}", "stereo.tag_size_m"),
    ("stereo: {width_px: 640.5}", "stereo.width_px"),
    ("stereo: {rate_hz: 200}", "stereo.rate_hz"),
    ("stereo: {image_noise: {grey_sigma: -1}}",
     "stereo.image_noise.grey_sigma"),
    ("stereo: {image_noise: {blur_px: 99}}", "stereo.image_noise.blur_px"),
])
def test_bad_rendered_input_is_one_line_naming_the_field(text, field):
    name = None if text.startswith("stereo: {model: rendered}") else RENDERED
    with pytest.raises(ScenarioError) as e:
        load_scenario(name=name, text=text)
    message = str(e.value)
    assert "\n" not in message and field in message, message


def test_a_tag_too_small_for_the_range_says_what_size_would_do():
    with pytest.raises(ScenarioError, match=r"stereo\.tag_size_m = 0\.02 "
                       r"m spans .* use tags of at least 0\.\d+ m"):
        load_scenario(name=RENDERED, text="stereo: {tag_size_m: 0.02}")


def test_rendered_with_point_visibility_is_refused():
    """``stereo.visibility`` comes with the projected model's tag rule
    (another branch); the rendered model refuses ``point`` as soon as the
    field exists."""
    config = _camera_config()
    config.visibility = "point"
    with pytest.raises(ValueError, match=r"^stereo\.visibility: point"):
        config.validate()


def test_no_egl_is_one_line_naming_the_packages(monkeypatch, capsys,
                                               tmp_path):
    """A machine without the EGL libraries gets one line naming the Debian
    packages, from the build and from the command line, not a crash."""
    monkeypatch.setattr(rendered, "_egl_probe", lambda: ("libegl1",))
    scenario = load_scenario(name=RENDERED, text="duration: 0.1")
    with pytest.raises(ScenarioError) as e:
        build_closed_loop(scenario, log=False)
    message = str(e.value)
    assert "\n" not in message and message.startswith("stereo.model")
    for package in ("libegl1", "libegl-mesa0", "libgl1-mesa-dri",
                    "libgbm1"):
        assert package in message
    from drake_vio import cli

    status = cli.main(["simulate", "--scenario-name", RENDERED,
                       "--scenario-text", "duration: 0.1", "--no-replay",
                       "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip().splitlines()
    assert status != 0 and len(err) == 1 and "stereo.model" in err[0], err
    assert not (tmp_path / "run").exists()


def test_the_probe_names_what_does_not_load(monkeypatch):
    def no_egl(name):
        if "EGL" in name:
            raise OSError(name)
    monkeypatch.setattr(rendered.ctypes, "CDLL", no_egl)
    missing = rendered.missing_egl_packages()
    assert "libegl1" in missing and "libegl-mesa0" in missing
    assert "libgbm1" not in missing


def test_the_replay_scene_has_a_textured_tag_per_landmark():
    """With geometry (the replay's), each landmark's tag and plate are in
    SceneGraph with illustration and perception roles, the tag a mesh
    whose material maps its PNG; the projected loop is otherwise the
    same."""
    scenario = load_scenario(text="duration: 0.1")
    loop = build_closed_loop(scenario, log=False, geometry=True)
    inspector = loop.scene_graph.model_inspector()
    names = {inspector.GetName(g): g for g in inspector.GetAllGeometryIds()}
    for i in range(len(scenario.landmarks)):
        for name in (f"tag_{i}", f"tag_plate_{i}"):
            geometry = names[name]
            assert inspector.GetIllustrationProperties(geometry) is not None
            assert inspector.GetPerceptionProperties(geometry) is not None
        mesh = inspector.GetShape(names[f"tag_{i}"])
        obj = Path(mesh.source().path())
        mtl = obj.with_suffix(".mtl").read_text()
        png = obj.parent / mtl.split("map_Kd ")[1].split()[0]
        assert png.is_file()
        assert Image.open(png).mode == "RGB"


def test_this_machine_renders():
    """CI installs the EGL packages (.ci/run): the probe must pass here."""
    assert rendered.missing_egl_packages() == []


# ---------------------------------------------------------------- slow


def _scene(config, landmarks=(), boxes=()):
    """A SceneGraph with the VTK renderer, ``landmarks``' tags and black
    ``boxes`` ((size, X_WB)), and one camera of ``config``; returns
    render(X_WC) → its h×w×4 colour image from camera pose X_WC."""
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    scene_graph.AddRenderer(rendered.RENDERER, rendered.make_render_engine())
    if len(landmarks):
        tags.register_tags(scene_graph, landmarks, config.tag_size_m)
    source = scene_graph.RegisterSource("boxes")
    for k, (size, X_WB) in enumerate(boxes):
        box = scene_graph.RegisterAnchoredGeometry(source, GeometryInstance(
            X_WB, Box(*size), f"box_{k}"))
        properties = PerceptionProperties()
        properties.AddProperty("phong", "diffuse", Rgba(0, 0, 0, 1))
        properties.AddProperty("label", "id", RenderLabel(1))
        scene_graph.AssignRole(source, box, properties)
        scene_graph.AssignRole(source, box,
                               MakePhongIllustrationProperties([0, 0, 0, 1]))
    color, depth = rendered.camera_config(config, "test").MakeCameras()
    camera = builder.AddSystem(RgbdSensor(scene_graph.world_frame_id(),
                                          RigidTransform(), color, depth))
    builder.Connect(scene_graph.get_query_output_port(),
                    camera.query_object_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    camera_context = camera.GetMyMutableContextFromRoot(context)

    def render(X_WC):
        camera.SetX_PB(camera_context, X_WC)
        return np.array(camera.color_image_output_port().Eval(
            camera_context).data)
    return render


@pytest.mark.slow
def test_drakes_renderer_puts_pixel_centres_at_i_plus_half():
    """A black half-plane whose edge projects to K-coordinate u_e darkens
    pixel column i iff u_e < i + 0.5 (its centre): with u_e = i + 0.45 it
    is dark, with i + 0.55 it is not. Under the documented convention
    (centre at i) both would leave it light."""
    config = _camera_config()
    f, (cx, cy), h = config.focal_px, config.principal_point_px, 1.0
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0, 0, h])
    i = 400
    for fraction, dark in ((0.45, True), (0.55, False)):
        # camera x_C = x_W, depth h: u = f x/h + c_x; the box covers x >= x_e.
        x_e = (i + fraction - cx) * h / f
        # (A sheet: a thick box's side face would show 0.8 px beside it.)
        render = _scene(config, boxes=[((4.0, 4.0, 1e-5), RigidTransform(
            [x_e + 2.0, 0.0, -5e-6]))])
        rgba = render(X_WC)
        row = rgba[int(cy), :, 0]
        assert row[i + 1] < 50 and row[i - 1] > 50  # the edge is there
        assert (row[i] < 50) == dark, (fraction, row[i - 1:i + 2])


@pytest.mark.slow
def test_apriltag_corners_match_the_exact_projection_at_1_to_3_m():
    """AprilTag 3's corners of rendered tags against the pinhole projection
    u = f x/z + c_x (no half-pixel shift): the mean error (bias) is at most
    0.05 px on each axis at 1, 2 and 3 m, over random camera poses
    (sub-pixel placements, yaw, 11° tilt); the spread (RMS) stays under
    0.4 px (0.08, 0.13 and 0.33 px measured at quad_decimate 2,
    docs/camera.md)."""
    config = _camera_config(focal=525.0)
    landmarks = np.array([[0.0, 0.0, 0.0], [0.3, 0.1, 0.0],
                          [-0.3, -0.2, 0.0]])
    render = _scene(config, landmarks)
    detector = tags.make_detector(families="tag36h11",
                        quad_decimate=rendered.QUAD_DECIMATE)
    corners_W = tags.black_square_corners_W(landmarks, config.tag_size_m)
    rng = np.random.default_rng(7)
    for distance in (1.0, 2.0, 3.0):
        errors = []
        for _ in range(6):
            X_WC = RigidTransform(RollPitchYaw(
                np.pi + rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2),
                rng.uniform(-np.pi, np.pi)),
                [*rng.uniform(-0.05, 0.05, 2), distance])
            grey = rendered.noisy_grey(render(X_WC), config.image_noise,
                                       None)
            for d in detector.detect(grey):
                p_C = X_WC.inverse().multiply(corners_W[d.tag_id].T).T
                exact = rendered.project_points(p_C, config)
                for corner in d.corners:
                    k = np.argmin(np.linalg.norm(exact - corner, axis=1))
                    errors.append(corner - exact[k])
        errors = np.array(errors)
        assert len(errors) >= 40, distance
        bias = errors.mean(axis=0)
        rms = np.sqrt((errors**2).sum(axis=1).mean())
        assert np.all(np.abs(bias) <= 0.05), (distance, bias)
        assert rms <= 0.4, (distance, rms)


def _geometric_visible(loop, context, config, landmarks, white_border):
    """The geometric rule: the whole tag (white border included) inside
    both images and, by a label render, unhidden at 25 points spread over
    it in both."""
    plant, arm = loop.plant, loop.arm
    plant_context = plant.GetMyContextFromRoot(context)
    X_WL = plant.CalcRelativeTransform(plant_context, plant.world_frame(),
                                       arm.camera_frame)
    X_WR = X_WL.multiply(RigidTransform([config.baseline_m, 0, 0]))
    inside = rendered.tag_inside_images(X_WL, X_WR, landmarks, config,
                                        white_border)
    half = 0.5 * config.tag_size_m * (
        tags.TOTAL_CELLS / tags.BLACK_CELLS if white_border else 1.0)
    grid = np.linspace(-0.95 * half, 0.95 * half, 5)
    visible = inside.copy()
    for camera, X_WC in zip(loop.stereo.cameras, (X_WL, X_WR), strict=True):
        label = np.asarray(camera.label_image_output_port().Eval(
            camera.GetMyContextFromRoot(context)).data)[:, :, 0]
        for i, X_WT in enumerate(tags.tag_poses(landmarks)):
            if not visible[i]:
                continue
            points = np.array([X_WT.multiply([x, y, 0.0]) for x in grid
                               for y in grid])
            uv = rendered.project_points(
                X_WC.inverse().multiply(points.T).T, config)
            cols, rows = np.floor(uv).astype(int).T
            visible[i] = np.all(label[rows, cols]
                                == tags.LABEL_BASE + i)
    return visible


@pytest.mark.slow
def test_the_decoded_set_agrees_with_the_geometric_rule():
    """On poses sampled along realistic_rendered's lap (joints perturbed
    by up to 0.08 rad), the tags decoded in both images agree in >= 95 %
    of (pose, landmark) pairs with the tags whole in both images and
    unhidden by the arm in a label render, and with the projected model's
    ``visibility: tag_border`` rule (``stereo.tag_visible`` with the arm's
    boxes, what the projected sensor counts with that rule); the arm hides
    some tag in some pose (the occlusion is real)."""
    scenario = load_scenario(name=RENDERED)
    loop = build_closed_loop(scenario, log=False)
    config, landmarks = scenario.stereo, np.array(scenario.landmarks)
    context = loop.diagram.CreateDefaultContext()
    plant, arm = loop.plant, loop.arm
    plant_context = plant.GetMyMutableContextFromRoot(context)
    detector = loop.stereo.detector
    border = replace(config, visibility="tag_border")
    occluders = arm_occluders(
        plant, arm.model_instance, arm.camera_frame,
        [[0.0, 0.0, 0.0], [config.baseline_m, 0.0, 0.0]])
    rng = np.random.default_rng(3)
    agree = agree_projected = total = hidden = 0
    q = loop.q0
    for t in np.linspace(0.0, 23.0, 12):
        q = solve_tool_pose_ik(plant, arm, loop.trajectory.motion(t)[0], q)
        q_sample = q + rng.uniform(-0.08, 0.08, len(q))
        plant.SetPositions(plant_context, q_sample)
        geometric = _geometric_visible(loop, context, config, landmarks,
                                       white_border=False)
        X_WC = plant.CalcRelativeTransform(
            plant_context, plant.world_frame(), arm.camera_frame)
        X_WS = plant.CalcRelativeTransform(
            plant_context, plant.world_frame(), arm.imu_frame)
        left, right = (np.asarray(c.color_image_output_port().Eval(
            c.GetMyContextFromRoot(context)).data)
            for c in loop.stereo.cameras)
        _, decoded, _, _ = detector.measure(left, right, X_WC, X_WS)
        agree += int((decoded == geometric).sum())
        poses = plant.get_body_poses_output_port().Eval(plant_context)
        projected = tag_visible(landmarks, X_WC, border, [
            (poses[body].multiply(X_BG), half)
            for body, X_BG, half in occluders])
        agree_projected += int((decoded == projected).sum())
        total += len(landmarks)
        inside = rendered.tag_inside_images(
            X_WC, X_WC.multiply(RigidTransform([config.baseline_m, 0, 0])),
            landmarks, config)
        hidden += int((inside & ~geometric).sum())
    assert agree / total >= 0.95, (agree, total)
    assert agree_projected / total >= 0.95, (agree_projected, total)
    assert hidden > 0


@pytest.mark.slow
def test_a_short_rendered_loop_measures_its_detector():
    """1.2 s of realistic_rendered: the loop runs ok; metrics carry the
    detector's corner error (<= 0.3 px) and false detections (none), and
    it took one frame per 1/15 s."""
    scenario = load_scenario(name=RENDERED, text="duration: 1.2")
    handles, data, wall, status = simulate(scenario, progress=False)
    result = metrics(scenario, handles, data, wall,
                     series(scenario, handles, data), status)
    assert result["status"] == "ok"
    camera = result["stereo"]
    # The initialization frame, then one at t = 0, 1/15, ... < 1.2 s.
    assert camera["rendered_frames"] == 1 + 18
    assert 0.0 < camera["corner_error_px_rms"] <= 0.3
    assert camera["false_detections"] == 0
    assert camera["decoded_landmarks_min"] >= 4
