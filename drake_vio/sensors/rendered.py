"""The rendered stereo camera: tags rendered, detected and triangulated.

``stereo.model: rendered`` (docs/camera.md). Two of Drake's ``RgbdSensor``
cameras (built from a ``CameraConfig``: the stereo config's intrinsics, the
right camera at +b·x_C of the left one) render the scene through
``RenderEngineVtk`` (EGL, no display): the landmarks' AprilTags
(drake_vio/sensors/tags.py) and the arm's own geometry, so that the
gripper really hides what it covers. Each frame the ``TagStereoDetector``
converts both images to grey, adds the optional image noise
(``stereo.image_noise``), detects tag36h11 tags with AprilTag 3
(``pupil_apriltags``), matches left and right by id, and triangulates each
tag's centre (the homography's centre: the image of the square's centre)
with the projected model's formulas (drake_vio/sensors/stereo.py:
``triangulate``, ``landmark_covariance``, with ``pixel_noise_px`` and
``disparity_noise_px`` as the assumed tag-centre and disparity noise). A
landmark is measured only when its tag is decoded in both images.

Pixel convention (docs/camera.md, "Pixel centres"): Drake's renderers put
pixel i's centre at K-coordinate i + 0.5, and AprilTag 3 reports corners
in that same convention, so detections and the pinhole projection
u = f x/z + c_x compare with no offset (tests/test_rendered.py pins it).

A tag is used only if its id is a landmark's and its four detected
corners lie ``BORDER_PX`` inside the image. The detector also measures
itself against the exact projection the simulation knows, without acting
on it: its corner error and its false detections (a used tag whose
centre is more than ``FALSE_DETECTION_PX`` from where that tag is),
output as ``frame_stats``.
"""

import ctypes
import glob
from functools import cache

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    MakeRenderEngineVtk,
    RenderEngineVtkParams,
    Rgba,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import RandomSource
from pydrake.systems.sensors import CameraConfig, ImageRgba8U, RgbdSensor

from drake_vio.landmarks import validate_landmarks
from drake_vio.sensors import tags
from drake_vio.sensors.stereo import (
    StereoConfig,
    landmark_covariance,
    triangulate,
)

RENDERER = "drake_vio_vtk"
BACKGROUND = (0.45, 0.45, 0.45)
"""The colour behind the tags (the ground's grey) [A]."""
QUAD_DECIMATE = 2.0
"""AprilTag 3's quad decimation: quads found on a half-resolution image,
then refined on the full one: corners as accurate as undecimated to 2 m
(docs/camera.md, "Pixel centres"), detection faster, most on noisy
images [D]."""
FALSE_DETECTION_PX = 3.0
"""A decoded tag whose centre is farther than this from its exact
projection counts as a false detection [A]."""
BORDER_PX = 5.0
"""Detected corners closer than this to the image's edge (or beyond it)
discard the tag [D]: AprilTag reports a corner that the edge cuts off
either extrapolated beyond the edge or a few pixels inside it (a true
corner at row 485.3 of 480 came out at 477, the tag centre 3.3 px off;
docs/camera.md, "Detection and measurement")."""
EPIPOLAR_PX = 2.0
"""Left and right centres of one tag more than this apart in v (rows of a
rectified pair) are not matched [A]."""
MIN_TAG_PX = 24.0
"""The smallest black square, in pixels, the scene's farthest landmark
may span (3 px a cell; docs/camera.md, "Tag size and range") [D]."""
STATS = ("frames", "corner_sq_px2", "corners", "false_detections",
         "seen_sum", "seen_min")
"""The entries of the ``frame_stats`` output, cumulative over the run."""

# The EGL stack pydrake's VTK loads at run time, by the Debian package
# that ships it (docs/camera.md, "Rendering headless").
EGL_LIBRARIES = (("libEGL.so.1", "libegl1"),
                 ("libEGL_mesa.so.0", "libegl-mesa0"),
                 ("libgbm.so.1", "libgbm1"))
EGL_PACKAGES = ("libegl1", "libegl-mesa0", "libgl1-mesa-dri", "libgbm1")
_DRI_GLOBS = ("/usr/lib/*/dri/*swrast*", "/usr/lib64/dri/*swrast*",
              "/usr/lib/dri/*swrast*", "/usr/lib/*/libgallium*",
              "/usr/lib64/libgallium*")


def missing_egl_packages():
    """The Debian packages of the EGL stack whose libraries do not load
    here (empty when headless rendering can work)."""
    missing = []
    for soname, package in EGL_LIBRARIES:
        try:
            ctypes.CDLL(soname)
        except OSError:
            missing.append(package)
    if not any(glob.glob(pattern) for pattern in _DRI_GLOBS):
        missing.append("libgl1-mesa-dri")
    return missing


@cache
def _egl_probe():
    return tuple(missing_egl_packages())


def require_rendering(prefix="stereo"):
    """Raises ValueError (one line naming ``stereo.model``) when this
    machine cannot render headless or lacks the detector."""
    missing = _egl_probe()
    if missing:
        raise ValueError(
            f"{prefix}.model: rendered needs headless EGL rendering: "
            f"install the Debian packages {' '.join(EGL_PACKAGES)} "
            f"(missing here: {', '.join(missing)})")
    try:
        import pupil_apriltags  # noqa: F401
    except ImportError:
        raise ValueError(f"{prefix}.model: rendered needs the detector: "
                         f"pip install pupil-apriltags") from None


CAMERA_REACH_M = 0.2
"""A bound on the camera's distance from the tool centre point (0.16 m
on the shipped gripper, docs/arm.md) [D]."""


def scene_range_m(landmarks_W, path_points_W):
    """A bound on how far any landmark is from the camera along the path:
    the farthest landmark from the path's points (the corners of the
    square, which is convex) plus ``CAMERA_REACH_M``."""
    p = np.asarray(landmarks_W, float)
    q = np.asarray(path_points_W, float)
    return float(np.max(np.linalg.norm(p[:, None] - q[None], axis=2))
                 + CAMERA_REACH_M)


def require_tag_ids(landmarks_W, prefix="landmarks"):
    """Raises ValueError when there are more landmarks than tag36h11 has
    ids (one tag per landmark)."""
    if len(landmarks_W) > tags.FAMILY_IDS:
        raise ValueError(
            f"{prefix}: {len(landmarks_W)} landmarks, but stereo.model: "
            f"rendered gives each a tag36h11 id and the family has "
            f"{tags.FAMILY_IDS}")


def require_detectable(config: StereoConfig, range_m, prefix="stereo"):
    """Raises ValueError naming ``stereo.tag_size_m`` when the tag's black
    square spans fewer than ``MIN_TAG_PX`` pixels at ``range_m``."""
    span = config.focal_px * config.tag_size_m / range_m
    if span < MIN_TAG_PX:
        need = MIN_TAG_PX * range_m / config.focal_px
        raise ValueError(
            f"{prefix}.tag_size_m = {config.tag_size_m:g} m spans "
            f"{span:.1f} px at the scene's farthest landmark "
            f"({range_m:.2f} m); the detector needs >= {MIN_TAG_PX:g} px: "
            f"use tags of at least {need:.3f} m")


def camera_config(config: StereoConfig, name):
    """Drake's CameraConfig of one camera of the pair: the stereo
    intrinsics, the renderer, the ground's grey behind."""
    camera = CameraConfig()
    camera.name = name
    camera.width = int(config.width_px)
    camera.height = int(config.height_px)
    camera.focal = CameraConfig.FocalLength(x=config.focal_px,
                                            y=config.focal_px)
    camera.center_x, camera.center_y = map(float, config.principal_point_px)
    camera.renderer_name = RENDERER
    camera.background = Rgba(*BACKGROUND, 1.0)
    camera.fps = config.rate_hz
    return camera


def make_render_engine():
    """The one VTK render engine (EGL on Linux), clearing to the ground's
    grey (``BACKGROUND``: the engine's clear colour is what shows behind
    the geometry; the cameras' own ``background`` is read only by
    Drake's ApplyCameraConfig)."""
    params = RenderEngineVtkParams()
    params.default_clear_color = list(BACKGROUND)
    return MakeRenderEngineVtk(params)


def grey_image(rgba):
    """ITU-R 601 luma of an h×w×4 uint8 image, as float32 grey levels."""
    rgba = np.asarray(rgba)
    grey = np.float32(0.299) * rgba[:, :, 0]
    grey += np.float32(0.587) * rgba[:, :, 1]
    grey += np.float32(0.114) * rgba[:, :, 2]
    return grey


def gaussian_blur(image, sigma):
    """``image`` blurred by a separable Gaussian of ``sigma`` pixels
    (edges replicated); unchanged for sigma 0."""
    if sigma <= 0:
        return image
    r = int(np.ceil(3.0 * sigma))
    x = np.arange(-r, r + 1)
    kernel = np.exp(-0.5 * (x / sigma) ** 2)
    kernel = (kernel / kernel.sum()).astype(image.dtype)
    out = image
    for axis in (0, 1):
        padded = np.pad(out, [(r, r) if a == axis else (0, 0)
                              for a in (0, 1)], mode="edge")
        n = out.shape[axis]
        acc = np.zeros_like(out)
        for k, w in enumerate(kernel):
            acc += w * (padded[k:k + n] if axis == 0
                        else padded[:, k:k + n])
        out = acc
    return out


def noisy_grey(rgba, noise, rng):
    """The detector's input: grey, blurred by ``noise.blur_px``, plus
    white noise of ``noise.grey_sigma``, as uint8."""
    grey = gaussian_blur(grey_image(rgba), noise.blur_px)
    if noise.grey_sigma > 0:
        grey += np.float32(noise.grey_sigma) * rng.standard_normal(
            grey.shape, dtype=np.float32)
    return np.clip(np.rint(grey), 0, 255).astype(np.uint8)


def project_points(p_C, config: StereoConfig):
    """Pinhole pixels (n×2, Drake's and AprilTag's convention: pixel i
    covers [i, i + 1)) of points p_C (n×3) in a camera frame."""
    p_C = np.asarray(p_C, float)
    cx, cy = config.principal_point_px
    return (config.focal_px * p_C[:, :2] / p_C[:, 2:3]) + [cx, cy]


def tag_inside_images(X_WL, X_WR, landmarks_W, config: StereoConfig,
                      white_border=True):
    """Whether each tag lies whole (with its white border, or its black
    square alone) in front of and inside both images: the geometric part
    of the rule ``visibility: tag`` (n bools)."""
    size = config.tag_size_m
    if white_border:
        size *= tags.TOTAL_CELLS / tags.BLACK_CELLS
    corners = tags.black_square_corners_W(landmarks_W, size)
    out = np.ones(len(corners), bool)
    for X_WC in (X_WL, X_WR):
        p_C = X_WC.inverse().multiply(corners.reshape(-1, 3).T).T
        ok = p_C[:, 2] >= config.min_depth_m
        uv = project_points(np.where(ok[:, None], p_C, 1.0), config)
        ok &= ((uv[:, 0] >= 0) & (uv[:, 0] < config.width_px)
               & (uv[:, 1] >= 0) & (uv[:, 1] < config.height_px))
        out &= ok.reshape(-1, 4).all(axis=1)
    return out


class TagStereoDetector(LeafSystem):
    """The detection block of the module docstring, at ``rate_hz``.

    Input ports: ``left_image``, ``right_image`` (ImageRgba8U),
    ``body_poses`` (the plant's: the exact projection it measures itself
    against), and ``noise_seed`` (1 uniform number a frame) with image
    noise. Output ports: ``landmarks``, ``landmark_valid``,
    ``capture_time``, ``landmark_covariance`` as the projected sensor's
    (drake_vio/sensors/stereo.py), and ``frame_stats`` (``STATS``).
    """

    def __init__(self, camera_body_index, X_BC, imu_body_index, X_BS,
                 landmarks_W, config: StereoConfig, miscalibration=None):
        super().__init__()

        self._p_W = validate_landmarks(landmarks_W)
        n = self._n = self._p_W.shape[0]
        self._config = config
        self._camera_body = int(camera_body_index)
        self._imu_body = int(imu_body_index)
        self._X_BC = RigidTransform(X_BC)
        self._X_CR = RigidTransform([config.baseline_m, 0.0, 0.0])
        self._X_BS = RigidTransform(X_BS)
        self._miscalibration = (None if miscalibration is None
                                else RigidTransform(miscalibration))
        self._corners_W = tags.black_square_corners_W(self._p_W,
                                                      config.tag_size_m)
        self._detector = tags.make_detector(
            families=tags.FAMILY, nthreads=1, quad_decimate=QUAD_DECIMATE)
        image = AbstractValue.Make(ImageRgba8U())
        self._left = self.DeclareAbstractInputPort("left_image", image)
        self._right = self.DeclareAbstractInputPort("right_image",
                                                    image.Clone())
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        noise = config.image_noise
        self._seed = None
        if noise.grey_sigma > 0:
            self._seed = self.DeclareVectorInputPort("noise_seed", 1)
        self._state = self.DeclareDiscreteState(
            np.concatenate([np.zeros(4 * n), [-np.inf], np.zeros(9 * n)]))
        self._stats = self.DeclareDiscreteState(
            np.array([0, 0, 0, 0, 0, np.inf], float))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=1.0 / config.rate_hz, offset_sec=0.0,
            update=self._capture)
        self.DeclareInitializationDiscreteUpdateEvent(update=self._capture)
        tickets = {self.discrete_state_ticket(self._state)}
        for name, lo, hi in (("landmarks", 0, 3 * n),
                             ("landmark_valid", 3 * n, 4 * n),
                             ("capture_time", 4 * n, 4 * n + 1),
                             ("landmark_covariance", 4 * n + 1, 13 * n + 1)):
            self.DeclareVectorOutputPort(
                name, hi - lo,
                lambda c, out, lo=lo, hi=hi: out.SetFromVector(
                    c.get_discrete_state(self._state).value()[lo:hi]),
                prerequisites_of_calc=tickets)
        self.DeclareVectorOutputPort(
            "frame_stats", len(STATS),
            lambda c, out: out.SetFromVector(
                c.get_discrete_state(self._stats).value()),
            prerequisites_of_calc={self.discrete_state_ticket(self._stats)})

    @property
    def num_landmarks(self):
        return self._n

    def detect(self, grey):
        """{tag id: (centre [u, v], corners 4×2)} of the landmarks' tags
        decoded in a grey uint8 image with all four corners at least
        ``BORDER_PX`` inside it (a tag the image edge cuts is not used).
        Ids that are no landmark's are left out; so is the second of an
        id seen twice. Nothing here knows the truth."""
        found = {}
        width, height = self._config.width_px, self._config.height_px
        for d in self._detector.detect(grey):
            corners = np.asarray(d.corners, float)
            if not (0 <= d.tag_id < self._n
                    and np.all(corners >= BORDER_PX)
                    and np.all(corners[:, 0] <= width - BORDER_PX)
                    and np.all(corners[:, 1] <= height - BORDER_PX)):
                continue
            found.setdefault(int(d.tag_id), (np.asarray(d.center, float),
                                             corners))
        return found

    def _score(self, found, X_WC):
        """(corner errors² summed, corners, false detections) of one
        image's ``found`` against the exact projection from the true
        camera pose X_WC: a false detection is a tag whose centre is
        more than ``FALSE_DETECTION_PX`` from where that tag is (it is
        still measured: the sensor cannot tell)."""
        X_CW = X_WC.inverse()
        sq, count, false = 0.0, 0, 0
        for tag_id, (centre, corners) in found.items():
            p_C = X_CW.multiply(np.vstack([self._corners_W[tag_id],
                                           self._p_W[tag_id]]).T).T
            exact = (project_points(p_C, self._config)
                     if np.all(p_C[:, 2] > 0) else np.full((5, 2), np.inf))
            if not np.linalg.norm(centre - exact[4]) <= FALSE_DETECTION_PX:
                false += 1
                continue
            d2 = ((corners[:, None] - exact[None, :4]) ** 2).sum(axis=2)
            sq += float(d2.min(axis=1).sum())
            count += 4
        return sq, count, false

    def measure(self, left_rgba, right_rgba, X_WC, X_WS, rng=None):
        """One frame: (y_S n×3, valid bool n, Σ_S n×3×3, [corner errors²
        summed, corners, false detections])."""
        noise = self._config.image_noise
        if rng is None:
            rng = np.random.default_rng(0)
        X_WR = X_WC.multiply(self._X_CR)
        left = self.detect(noisy_grey(left_rgba, noise, rng))
        right = self.detect(noisy_grey(right_rgba, noise, rng))
        sq_l, n_l, false_l = self._score(left, X_WC)
        sq_r, n_r, false_r = self._score(right, X_WR)
        n = self._n
        pixels = np.tile([0.0, 0.0, 1.0], (n, 1))
        valid = np.zeros(n, bool)
        for i in set(left) & set(right):
            (u_l, v_l), (u_r, v_r) = left[i][0], right[i][0]
            if u_l - u_r > 0 and abs(v_l - v_r) <= EPIPOLAR_PX:
                pixels[i] = [u_l, 0.5 * (v_l + v_r), u_l - u_r]
                valid[i] = True
        p_C = triangulate(pixels, self._config)
        X_SC = X_WS.InvertAndCompose(X_WC)
        y_S = X_SC.multiply(p_C.T).T
        R_SC = X_SC.rotation().matrix()
        Sigma_S = R_SC @ landmark_covariance(p_C, self._config) @ R_SC.T
        if self._miscalibration is not None:
            y_S = self._miscalibration.multiply(y_S.T).T
            R = self._miscalibration.rotation().matrix()
            Sigma_S = R @ Sigma_S @ R.T
        y_S[~valid] = 0.0
        Sigma_S[~valid] = 0.0
        return y_S, valid, Sigma_S, [sq_l + sq_r, n_l + n_r,
                                     false_l + false_r]

    def _capture(self, context, discrete_state):
        poses = self._poses.Eval(context)
        X_WC = poses[self._camera_body].multiply(self._X_BC)
        X_WS = poses[self._imu_body].multiply(self._X_BS)
        rng = None
        if self._seed is not None:
            seed = int(self._seed.Eval(context)[0] * 2.0**53)
            rng = np.random.default_rng(seed)
        y_S, valid, Sigma_S, (sq, count, false) = self.measure(
            self._left.Eval(context).data, self._right.Eval(context).data,
            X_WC, X_WS, rng)
        discrete_state.set_value(self._state, np.concatenate([
            y_S.ravel(), valid.astype(float), [context.get_time()],
            Sigma_S.ravel()]))
        stats = context.get_discrete_state(self._stats).value().copy()
        seen = float(valid.sum())
        stats += [1.0, sq, count, false, seen, 0.0]
        stats[5] = min(stats[5], seen)
        discrete_state.set_value(self._stats, stats)


class RenderedStereoSensor(Diagram):
    """The rendered stereo sensor block: the two cameras, the image noise's
    seed source (Drake's ``RandomSource``, seeded through the random
    context) and the ``TagStereoDetector``.

    Input ports ``geometry_query`` (SceneGraph's) and ``body_poses``;
    output ports those of TagStereoDetector.
    """

    def __init__(self, plant, camera_frame, imu_frame, landmarks_W,
                 config: StereoConfig, miscalibration=None):
        super().__init__()
        builder = DiagramBuilder()
        body = camera_frame.body()
        X_BC = camera_frame.GetFixedPoseInBodyFrame()
        detector = builder.AddNamedSystem("tag_detector", TagStereoDetector(
            body.index(), X_BC, imu_frame.body().index(),
            imu_frame.GetFixedPoseInBodyFrame(), landmarks_W, config,
            miscalibration))
        parent = plant.GetBodyFrameIdOrThrow(body.index())
        cameras = []
        for side, X_PB in (("left", X_BC), ("right", X_BC.multiply(
                RigidTransform([config.baseline_m, 0.0, 0.0])))):
            color, depth = camera_config(config, side).MakeCameras()
            camera = builder.AddNamedSystem(f"{side}_camera", RgbdSensor(
                parent, X_PB, color, depth))
            builder.Connect(camera.color_image_output_port(),
                            detector.GetInputPort(f"{side}_image"))
            cameras.append(camera)
        builder.ExportInput(cameras[0].query_object_input_port(),
                            "geometry_query")
        builder.ConnectInput("geometry_query",
                             cameras[1].query_object_input_port())
        builder.ExportInput(detector.GetInputPort("body_poses"),
                            "body_poses")
        if config.image_noise.grey_sigma > 0:
            seed = builder.AddNamedSystem("image_noise_seed", RandomSource(
                RandomDistribution.kUniform, 1, 1.0 / config.rate_hz))
            builder.Connect(seed.get_output_port(),
                            detector.GetInputPort("noise_seed"))
        for name in ("landmarks", "landmark_valid", "capture_time",
                     "landmark_covariance", "frame_stats"):
            builder.ExportOutput(detector.GetOutputPort(name), name)
        builder.BuildInto(self)
        self._detector = detector
        self._cameras = tuple(cameras)

    @property
    def detector(self):
        return self._detector

    @property
    def cameras(self):
        """(left, right) RgbdSensor."""
        return self._cameras


def add_rendered_stereo_sensor(builder, plant, scene_graph, camera_frame,
                               imu_frame, landmarks_W, config: StereoConfig,
                               name="stereo", miscalibration=None):
    """Adds a RenderedStereoSensor to ``builder``, wired to ``plant`` and
    ``scene_graph`` (which gets the one VTK renderer, if it has none:
    one render engine per process, docs/camera.md)."""
    require_rendering()
    if not scene_graph.HasRenderer(RENDERER):
        scene_graph.AddRenderer(RENDERER, make_render_engine())
    sensor = builder.AddNamedSystem(name, RenderedStereoSensor(
        plant, camera_frame, imu_frame, landmarks_W, config, miscalibration))
    builder.Connect(scene_graph.get_query_output_port(),
                    sensor.GetInputPort("geometry_query"))
    builder.Connect(plant.get_body_poses_output_port(),
                    sensor.GetInputPort("body_poses"))
    return sensor


def stereo_metrics(stats):
    """metrics.json's rendered-camera entries from the last
    ``frame_stats`` sample (``STATS``)."""
    s = dict(zip(STATS, np.asarray(stats, float), strict=True))
    return {
        "corner_error_px_rms": (float(np.sqrt(s["corner_sq_px2"]
                                              / s["corners"]))
                                if s["corners"] else None),
        "false_detections": int(s["false_detections"]),
        "rendered_frames": int(s["frames"]),
        "decoded_landmarks_mean": (float(s["seen_sum"] / s["frames"])
                                   if s["frames"] else None),
        "decoded_landmarks_min": (int(s["seen_min"]) if s["frames"]
                                  else None),
    }
