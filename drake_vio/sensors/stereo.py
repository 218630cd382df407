"""The stereo landmark sensor block.

A rectified stereo pair looks along +z of the left camera frame C (Drake's
camera convention: +x right, +y down); the right camera sits at +b·x_C. Each
frame the sensor projects every known landmark p_i into both pinhole cameras,
keeps those in front of the camera and inside both images, adds pixel noise,
triangulates, and outputs the paper's measurement (eq. 12; docs/math.md §2.1)

    y_i = R_WSᵀ (p_i − p_WS)          (expressed in the IMU frame S).

Pixel model (docs/arm.md §4): left pixel (u, v) with noise σ_uv,
disparity d = u_L − u_R = f·b/z with noise σ_d; triangulation
z = f·b/d, x = (u − c_x)·z/f, y = (v − c_y)·z/f. To first order the depth
error is σ_z ≈ z²·σ_d/(f·b) and the lateral error ≈ z·σ_uv/f.
"""

import functools
from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Cylinder, Role, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import (
    Diagram,
    DiagramBuilder,
    LeafSystem,
    ValueProducer,
)
from pydrake.systems.primitives import RandomSource

from drake_vio.arm import add_hydraulic_arm
from drake_vio.landmarks import validate_landmarks
from drake_vio.sensors.tags import BLACK_CELLS, TOTAL_CELLS
from drake_vio.validation import (
    require_nonnegative,
    require_positive,
    require_shape,
)

# The visibility rules of StereoConfig.visibility.
VISIBILITIES = ("point", "tag", "tag_border")
# The rules that see tags (``tag_visible``).
TAG_VISIBILITIES = ("tag", "tag_border")
# Bounds a run survives [A]: a latency beyond 1 s leaves the estimator a
# second of IMU alone; a tag beyond 1 m is no fiducial of this scene.
MAX_LATENCY_S = 1.0
MAX_TAG_SIZE_M = 1.0
STEREO_MODELS = ("projected", "rendered")
"""``StereoConfig.model``: ``projected`` projects the landmark points
(this module); ``rendered`` renders the tags and detects them
(drake_vio/sensors/rendered.py, docs/camera.md)."""
MAX_RENDERED_PX = 2048
"""Largest rendered image side (a bound a run survives: 2048² colour
renders take about 1 s each here) [A]."""
MAX_RENDERED_RATE_HZ = 60.0
"""Largest rendered frame rate (about 0.1 s of work a frame) [A]."""
MAX_GREY_SIGMA = 50.0
MAX_BLUR_PX = 5.0


@dataclass
class ImageNoiseConfig:
    """Noise on the rendered images (``stereo.model: rendered``,
    docs/camera.md, "Image noise"): a Gaussian blur of ``blur_px``
    standard deviation, then white noise of ``grey_sigma`` grey levels
    (of 255) on each pixel. Zeros: clean images."""

    grey_sigma: float = 0.0
    blur_px: float = 0.0

    def validate(self, prefix="stereo.image_noise"):
        """Raises ValueError naming the first bad field."""
        for name, bound in (("grey_sigma", MAX_GREY_SIGMA),
                            ("blur_px", MAX_BLUR_PX)):
            value = float(require_nonnegative(f"{prefix}.{name}",
                                              getattr(self, name)))
            if value > bound:
                raise ValueError(f"{prefix}.{name} must be <= {bound:g} "
                                 f"(got {value:g})")


@dataclass
class StereoConfig:
    """Stereo camera parameters (defaults: docs/arm.md §4, a
    ZED-class 1280×720 rig).

    Attributes:
        ideal: no pixel noise (the paper's assumption).
        rate_hz: frame rate; 0 = continuous measurements (ideal only: the
            paper's continuous-time setting, or "at the control rate" of a
            continuous controller).
        focal_px: focal length f in pixels (both cameras).
        principal_point_px: [c_x, c_y] in pixels.
        width_px, height_px: image size.
        baseline_m: stereo baseline b.
        pixel_noise_px: σ_uv of the left-image feature position.
        disparity_noise_px: σ_d of the disparity.
        min_depth_m: landmarks closer than this (or behind) are not seen.
        latency_s: how long after its capture a frame reaches the
            estimator, stamped with its capture time (``frame_delay``;
            docs/math.md §2.7); 0 = at once.
        visibility: one of ``VISIBILITIES``: "point" = a landmark is seen
            when its point is inside both images; "tag" = when the whole
            black square of side ``tag_size_m`` centred on it is, and no
            arm geometry hides it (``tag_visible``; docs/arm.md §4);
            "tag_border" = the same for the tag with its white border,
            which the detector needs (docs/camera.md, "The projected
            model's rule").
        tag_size_m: side of the black square of each landmark's tag
            [A] (a 0.16 m tag36h11 is decoded to 4 m at f = 525 px).
        model: ``projected`` (the points projected, the default) or
            ``rendered`` (tags rendered and detected; ``pixel_noise_px``
            and ``disparity_noise_px`` are then the detector's assumed
            tag-centre and disparity noise, used for the covariance
            only; docs/camera.md).
        image_noise: ``ImageNoiseConfig`` of the rendered images.
    """

    ideal: bool = False
    rate_hz: float = 30.0
    focal_px: float = 700.0
    principal_point_px: list[float] = field(
        default_factory=lambda: [640.0, 360.0])
    width_px: float = 1280.0
    height_px: float = 720.0
    baseline_m: float = 0.12
    pixel_noise_px: float = 0.3
    disparity_noise_px: float = 0.3
    min_depth_m: float = 0.1
    latency_s: float = 0.0
    visibility: str = "point"
    tag_size_m: float = 0.16
    model: str = "projected"
    image_noise: ImageNoiseConfig = field(default_factory=ImageNoiseConfig)

    def validate(self, prefix="stereo"):
        """Raises ValueError naming the first bad field."""
        if self.model not in STEREO_MODELS:
            raise ValueError(f"{prefix}.model must be one of "
                             f"{', '.join(STEREO_MODELS)} (got "
                             f"{self.model!r})")
        self.image_noise.validate(f"{prefix}.image_noise")
        if self.model == "rendered":
            self._validate_rendered(prefix)
        if self.rate_hz == 0 and self.ideal:
            pass  # continuous measurements, the paper's assumption
        elif self.rate_hz == 0:
            raise ValueError(
                f"{prefix}.rate_hz = 0 (continuous) needs {prefix}.ideal: "
                f"true; noisy frames need a positive frame rate")
        else:
            require_positive(f"{prefix}.rate_hz", self.rate_hz)
        for name in ("focal_px", "width_px", "height_px",
                     "baseline_m", "min_depth_m"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        require_shape(f"{prefix}.principal_point_px",
                      self.principal_point_px, (2,))
        for name in ("pixel_noise_px", "disparity_noise_px"):
            require_nonnegative(f"{prefix}.{name}", getattr(self, name))
        require_nonnegative(f"{prefix}.latency_s", self.latency_s)
        if not self.latency_s <= MAX_LATENCY_S:
            raise ValueError(f"{prefix}.latency_s must be at most "
                             f"{MAX_LATENCY_S:g} s (got {self.latency_s!r})")
        if self.latency_s > 0 and self.rate_hz == 0:
            raise ValueError(f"{prefix}.latency_s > 0 needs frames: set "
                             f"{prefix}.rate_hz > 0 (a continuous camera "
                             f"has no frame to delay)")
        if self.visibility not in VISIBILITIES:
            raise ValueError(f"{prefix}.visibility must be one of "
                             f"{', '.join(VISIBILITIES)} (got "
                             f"{self.visibility!r})")
        require_positive(f"{prefix}.tag_size_m", self.tag_size_m)
        if not self.tag_size_m <= MAX_TAG_SIZE_M:
            raise ValueError(f"{prefix}.tag_size_m must be at most "
                             f"{MAX_TAG_SIZE_M:g} m (got "
                             f"{self.tag_size_m!r})")

    def _validate_rendered(self, prefix):
        """The rendered model's own rules (docs/camera.md)."""
        if self.ideal or not self.rate_hz > 0:
            raise ValueError(
                f"{prefix}.model: rendered takes frames: it needs "
                f"{prefix}.ideal: false and {prefix}.rate_hz > 0")
        # ``visibility`` (point | tag) belongs to the projected model;
        # a rendered camera sees tags, never points.
        if self.visibility == "point":
            raise ValueError(
                f"{prefix}.visibility: point is the projected model's "
                f"rule; {prefix}.model: rendered sees whole tags "
                f"(visibility: tag)")
        rate = require_positive(f"{prefix}.rate_hz", self.rate_hz)
        if rate > MAX_RENDERED_RATE_HZ:
            raise ValueError(f"{prefix}.rate_hz must be <= "
                             f"{MAX_RENDERED_RATE_HZ:g} Hz with "
                             f"{prefix}.model: rendered (got {rate:g})")
        for name in ("width_px", "height_px"):
            value = float(require_positive(f"{prefix}.{name}",
                                           getattr(self, name)))
            if value != round(value) or value > MAX_RENDERED_PX:
                raise ValueError(
                    f"{prefix}.{name} must be a whole number of pixels "
                    f"<= {MAX_RENDERED_PX} with {prefix}.model: rendered "
                    f"(got {value:g})")


def project(p_C, config: StereoConfig):
    """Projects points p_C (n×3, left camera frame) into the stereo pair.

    Returns:
        (pixels, visible): pixels is n×3 [u_L, v_L, disparity]; visible is a
        bool n-vector, true where the point is at least ``min_depth_m`` in
        front of the camera and inside both images.
    """
    p_C = np.asarray(p_C, dtype=float)
    f, b = config.focal_px, config.baseline_m
    cx, cy = config.principal_point_px
    z = p_C[:, 2]
    in_front = z >= config.min_depth_m
    inverse_depth = f / np.where(in_front, z, 1.0)
    pixels = np.empty_like(p_C)
    pixels[:, 0] = p_C[:, 0] * inverse_depth + cx
    pixels[:, 1] = p_C[:, 1] * inverse_depth + cy
    pixels[:, 2] = b * inverse_depth
    u, v = pixels[:, 0], pixels[:, 1]
    # u_R = u_L − d ≤ u_L in front of the camera, so "inside both images"
    # is u_L < width and u_R ≥ 0.
    visible = (in_front & (u < config.width_px) & (u >= pixels[:, 2])
               & (v >= 0) & (v < config.height_px))
    return pixels, visible


def visible(p_C, config: StereoConfig):
    """``project``'s visibility alone, point by point on floats (the ideal
    continuous sensor asks for it at every derivative evaluation, where
    numpy's per-call cost dominates for a handful of landmarks).

    Args:
        p_C: sequence of [x, y, z] in the left camera frame.

    Returns:
        list of bool, as ``project(p_C, config)[1]``.
    """
    f, b = config.focal_px, config.baseline_m
    cx, cy = config.principal_point_px
    width, height = config.width_px, config.height_px
    out = []
    for x, y, z in p_C:
        if not z >= config.min_depth_m:
            out.append(False)
            continue
        k = f / z
        u, v = x * k + cx, y * k + cy
        out.append(b * k <= u < width and 0.0 <= v < height)
    return out


def tag_corners(p_W, size):
    """The four corners (n×4×3, world) of the tags centred on p_W: squares
    of side ``size`` in the horizontal plane, edges along world x and y,
    facing up (+z) [A] (docs/arm.md §4, "Tags")."""
    half = 0.5 * size
    offsets = np.array([[-half, -half, 0.0], [half, -half, 0.0],
                        [half, half, 0.0], [-half, half, 0.0]])
    return np.asarray(p_W, dtype=float)[:, None, :] + offsets


def segments_blocked(starts, ends, boxes):
    """Whether each segment start → end passes through one of the boxes.

    Args:
        starts, ends: m×3 segment ends in world.
        boxes: list of (X_WB RigidTransform, half extents (3,)).

    Returns:
        bool m-vector (the slab test, per box, in the box's frame).
    """
    blocked = np.zeros(len(starts), dtype=bool)
    for X_WB, half in boxes:
        X_BW = X_WB.inverse()
        a = X_BW.multiply(starts.T).T
        d = X_BW.multiply(ends.T).T - a
        t_in = np.zeros(len(a))
        t_out = np.ones(len(a))
        for k in range(3):
            parallel = np.abs(d[:, k]) < 1e-12
            outside = parallel & (np.abs(a[:, k]) > half[k])
            t_out[outside] = -1.0
            with np.errstate(divide="ignore", invalid="ignore"):
                t1 = (-half[k] - a[:, k]) / d[:, k]
                t2 = (half[k] - a[:, k]) / d[:, k]
            lo = np.where(parallel, -np.inf, np.minimum(t1, t2))
            hi = np.where(parallel, np.inf, np.maximum(t1, t2))
            t_in = np.maximum(t_in, lo)
            t_out = np.minimum(t_out, hi)
        blocked |= t_in <= t_out
    return blocked


def tag_visible(p_W, X_WC, config: StereoConfig, boxes=()):
    """The ``visibility: tag`` and ``tag_border`` rules: a landmark is
    seen when its tag (``tag_corners``: the black square of
    ``tag_size_m``, or with ``tag_border`` the tag with the one-cell white
    border the detector needs, ``tags.TOTAL_CELLS / tags.BLACK_CELLS`` of
    it across) faces the camera, its four corners are inside both images
    (``project``) and no box of ``boxes`` (the arm's geometry,
    ``arm_occluders``) cuts a line of sight from either camera's centre to
    one of them (docs/camera.md, "The projected model's rule").

    Returns:
        bool n-vector.
    """
    size = config.tag_size_m
    if config.visibility == "tag_border":
        size *= TOTAL_CELLS / BLACK_CELLS
    corners = tag_corners(p_W, size)
    n = corners.shape[0]
    flat = corners.reshape(-1, 3)
    p_C = (flat - X_WC.translation()) @ X_WC.rotation().matrix()
    inside = project(p_C, config)[1].reshape(n, 4).all(axis=1)
    p_WC = X_WC.translation()
    facing = p_WC[2] > np.asarray(p_W, dtype=float)[:, 2]
    seen = inside & facing
    if boxes and seen.any():
        right = X_WC.multiply([config.baseline_m, 0.0, 0.0])
        for centre in (p_WC, right):
            starts = np.tile(centre, (len(flat), 1))
            hidden = segments_blocked(starts, flat, boxes).reshape(n, 4)
            seen &= ~hidden.any(axis=1)
    return seen


@functools.cache
def _arm_boxes():
    """The rigid arm's illustration geometry as boxes, by body name:
    [(body name, X_BG, half extents)], a box for a box and the bounding
    box of a cylinder or sphere (read once, from a plant of its own with
    a SceneGraph: the loop's plant may have none)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    arm = add_hydraulic_arm(plant)
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    out = []
    for body_index in plant.GetBodyIndices(arm.model_instance):
        frame_id = plant.GetBodyFrameIdIfExists(body_index)
        if frame_id is None:
            continue
        for geometry in inspector.GetGeometries(frame_id,
                                                Role.kIllustration):
            shape = inspector.GetShape(geometry)
            if isinstance(shape, Box):
                half = 0.5 * np.array([shape.width(), shape.depth(),
                                       shape.height()])
            elif isinstance(shape, Cylinder):
                half = np.array([shape.radius(), shape.radius(),
                                 0.5 * shape.length()])
            elif isinstance(shape, Sphere):
                half = np.full(3, shape.radius())
            else:
                continue
            out.append((plant.get_body(body_index).name(),
                        inspector.GetPoseInFrame(geometry), half))
    return tuple(out)


def arm_occluders(plant, model_instance, frame, points_F=()):
    """The arm's illustration geometry as boxes for ``tag_visible``:
    [(body index in ``plant``, X_BG, half extents)] (``_arm_boxes``; a
    body ``plant`` lacks is left out). A box that holds one of
    ``points_F`` (in ``frame``: the cameras' centres, in the camera's
    frame), in the plant's default configuration, is left out too: the
    camera looks out of its own housing (welded to it)."""
    context = plant.CreateDefaultContext()
    X_WF = frame.CalcPoseInWorld(context)
    points_W = [X_WF.multiply(np.asarray(p, dtype=float)) for p in points_F]
    out = []
    for name, X_BG, half in _arm_boxes():
        if not plant.HasBodyNamed(name, model_instance):
            continue
        body = plant.GetBodyByName(name, model_instance)
        X_GW = body.EvalPoseInWorld(context).multiply(X_BG).inverse()
        holds = any(np.all(np.abs(X_GW.multiply(p)) <= half + 1e-9)
                    for p in points_W)
        if not holds:
            out.append((int(body.index()), X_BG, half))
    return out


def triangulate(pixels, config: StereoConfig):
    """Inverts ``project``: pixels n×3 [u_L, v_L, d] (d > 0) → p_C n×3."""
    pixels = np.asarray(pixels, dtype=float)
    f, b = config.focal_px, config.baseline_m
    cx, cy = config.principal_point_px
    z = f * b / pixels[:, 2]
    return np.column_stack([(pixels[:, 0] - cx) * z / f,
                            (pixels[:, 1] - cy) * z / f, z])


def landmark_covariance(p_C, config: StereoConfig):
    """The first-order covariance of each triangulated point (n×3×3, in the
    left camera frame C) from the pixel noise: Σ = J diag(σ_uv², σ_uv², σ_d²)
    Jᵀ with J = ∂(x, y, z)/∂(u, v, d) of ``triangulate``,

        J = [[z/f, 0, −x z/(f b)], [0, z/f, −y z/(f b)], [0, 0, −z²/(f b)]]

    (depth σ_z = z² σ_d/(f b), lateral ≈ z σ_uv/f; module docstring). The
    sensor evaluates it at the measured points, which is all it knows."""
    p_C = np.asarray(p_C, dtype=float)
    f, b = config.focal_px, config.baseline_m
    x, y, z = p_C[:, 0], p_C[:, 1], p_C[:, 2]
    J = np.zeros((len(p_C), 3, 3))
    J[:, 0, 0] = J[:, 1, 1] = z / f
    J[:, 0, 2] = -x * z / (f * b)
    J[:, 1, 2] = -y * z / (f * b)
    J[:, 2, 2] = -z * z / (f * b)
    noise = np.array([config.pixel_noise_px, config.pixel_noise_px,
                      config.disparity_noise_px]) ** 2
    return (J * noise) @ J.transpose(0, 2, 1)


class StereoLandmarkCamera(LeafSystem):
    """The sensor model of the module docstring, sampled at ``rate_hz``.

    Input ports: ``body_poses`` (the plant's), and ``noise`` (3n standard
    normals, one [u, v, d] triple per landmark) unless ideal.
    Output ports: ``landmarks`` (3n: y_i in the IMU frame, stacked; zeros
    where invalid), ``landmark_valid`` (n of 0/1), ``capture_time`` (1: the
    time the held frame was taken), ``landmark_covariance`` (9n: each y_i's
    3×3 covariance in the IMU frame, row-major, from ``landmark_covariance``;
    zeros where invalid and for an ideal sensor).

    ``occluders``: with ``visibility: tag``, the arm's geometry as boxes
    (``arm_occluders``) that hide a tag they cut the line of sight to.

    ``miscalibration``: None, or the transform X_SC_assumed X_SC⁻¹ applied
    to every y_i: the sensor expresses its camera-frame points in the IMU
    frame with a wrong camera-to-IMU transform X_SC_assumed (an extrinsic
    calibration error, ``observer.extrinsic_error``).

    The first frame is captured by an initialization event, so the outputs
    hold a real frame from the start of the simulation and depend on the
    discrete state only (downstream caches stay valid between frames).
    Drake runs all initialization events on the same pre-event context, so
    a downstream initialization event still sees the empty frame (all
    invalid); its first look at frame 0 is an event at t = 0 of the first
    step (the HybridObserver performs its t = 0 jump test there too).
    """

    def __init__(self, camera_body_index, X_BC, imu_body_index, X_BS,
                 landmarks_W, config: StereoConfig, miscalibration=None,
                 occluders=()):
        super().__init__()
        config.validate()
        self._p_W = validate_landmarks(landmarks_W)
        n = self._p_W.shape[0]
        self._n = n
        self._config = config
        self._camera_body = int(camera_body_index)
        self._imu_body = int(imu_body_index)
        self._X_BC = RigidTransform(X_BC)
        self._X_BS = RigidTransform(X_BS)
        self._miscalibration = (None if miscalibration is None
                                else RigidTransform(miscalibration))
        # With ``visibility: tag``: the arm's boxes that hide tags
        # (``arm_occluders``), [(body index, X_BG, half extents)].
        self._occluders = list(occluders)
        self._sigma = np.array([config.pixel_noise_px,
                                config.pixel_noise_px,
                                config.disparity_noise_px])
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self._noise = None
        if not config.ideal:
            self._noise = self.DeclareVectorInputPort("noise", 3 * n)
        if config.rate_hz == 0:  # continuous: measured when evaluated
            self._state = None
            # One measurement per context change, shared by the outputs.
            self._live = self.DeclareCacheEntry(
                "live frame", ValueProducer(
                    allocate=lambda: AbstractValue.Make(
                        np.zeros(13 * n + 1)),
                    calc=lambda c, value: value.set_value(
                        self._measure_now(c))),
                prerequisites_of_calc={self._poses.ticket(),
                                       self.time_ticket()})
            prerequisites = {self._live.ticket()}
        else:
            # [y (3n), valid (n), capture time, Σ (9n)]; default: no
            # frame yet.
            self._state = self.DeclareDiscreteState(
                np.concatenate([np.zeros(4 * n), [-np.inf], np.zeros(9 * n)]))
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=1.0 / config.rate_hz, offset_sec=0.0,
                update=self._capture)
            self.DeclareInitializationDiscreteUpdateEvent(
                update=self._capture)
            prerequisites = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "landmarks", 3 * n,
            lambda c, out: out.SetFromVector(self._frame(c)[:3 * n]),
            prerequisites_of_calc=prerequisites)
        self.DeclareVectorOutputPort(
            "landmark_valid", n,
            lambda c, out: out.SetFromVector(
                self._frame(c)[3 * n:4 * n]),
            prerequisites_of_calc=prerequisites)
        self.DeclareVectorOutputPort(
            "capture_time", 1,
            lambda c, out: out.SetFromVector(self._frame(c)[4 * n:4 * n + 1]),
            prerequisites_of_calc=prerequisites)
        self.DeclareVectorOutputPort(
            "landmark_covariance", 9 * n,
            lambda c, out: out.SetFromVector(self._frame(c)[4 * n + 1:]),
            prerequisites_of_calc=prerequisites)

    @property
    def num_landmarks(self):
        return self._n

    def measure(self, X_WC, X_WS, noise=None, poses=None):
        """One frame from camera pose X_WC and IMU pose X_WS.

        Args:
            noise: n×3 standard normals (ignored when ideal).
            poses: the plant's body poses, for the occluders of
                ``visibility: tag`` (None: no occlusion).

        Returns:
            (y_S n×3, valid bool n, Σ_S n×3×3): y_S[i] = R_WSᵀ(p_i − p_WS)
            measured, and its covariance in S (zero when ideal or invalid).
        """
        p_C = (self._p_W - X_WC.translation()) @ X_WC.rotation().matrix()
        seen = None
        if self._config.visibility in TAG_VISIBILITIES:
            seen = tag_visible(self._p_W, X_WC, self._config,
                               self.occluder_boxes(poses))
        if self._config.ideal:  # exact: skip the triangulation round trip
            valid = np.array(visible(p_C.tolist(), self._config))
            if seen is not None:
                valid &= seen
            y_S = (self._p_W - X_WS.translation()) @ X_WS.rotation().matrix()
            if not valid.all():
                y_S[~valid] = 0.0
            return y_S, valid, np.zeros((len(y_S), 3, 3))
        pixels, valid = project(p_C, self._config)
        if seen is not None:
            valid &= seen
        if noise is not None:
            pixels = pixels + self._sigma * np.reshape(noise, (-1, 3))
            valid &= pixels[:, 2] > 0.0
        pixels[~valid, 2] = 1.0
        p_C_measured = triangulate(pixels, self._config)
        X_SC = X_WS.InvertAndCompose(X_WC)
        y_S = X_SC.multiply(p_C_measured.T).T
        y_S[~valid] = 0.0
        R_SC = X_SC.rotation().matrix()
        Sigma_S = R_SC @ landmark_covariance(p_C_measured, self._config) \
            @ R_SC.T
        Sigma_S[~valid] = 0.0
        return y_S, valid, Sigma_S

    def occluder_boxes(self, poses):
        """The occluders posed in world, [(X_WG, half extents)], from the
        plant's body poses (none without them)."""
        if poses is None:
            return []
        return [(poses[body].multiply(X_BG), half)
                for body, X_BG, half in self._occluders]

    def _measure_now(self, context):
        poses = self._poses.Eval(context)
        X_WC = poses[self._camera_body].multiply(self._X_BC)
        X_WS = poses[self._imu_body].multiply(self._X_BS)
        noise = None if self._noise is None else self._noise.Eval(context)
        y_S, valid, Sigma_S = self.measure(X_WC, X_WS, noise, poses)
        if self._miscalibration is not None:
            y_S = self._miscalibration.multiply(y_S.T).T
            y_S[~valid] = 0.0
            R = self._miscalibration.rotation().matrix()
            Sigma_S = R @ Sigma_S @ R.T
        return np.concatenate([y_S.ravel(), valid.astype(float),
                               [context.get_time()], Sigma_S.ravel()])

    def _capture(self, context, discrete_state):
        discrete_state.set_value(self._state, self._measure_now(context))

    def _frame(self, context):
        if self._state is None:
            return self._live.Eval(context)
        return context.get_discrete_state(self._state).value()


class StereoLandmarkSensor(Diagram):
    """The stereo landmark sensor block: the camera model plus its noise
    source (Drake's ``RandomSource``, seeded through the random context).

    Input port ``body_poses``; output ports ``landmarks``, ``landmark_valid``,
    ``capture_time``, ``landmark_covariance`` (see StereoLandmarkCamera).

    Args:
        camera_frame: the left camera frame C (Drake camera convention).
        imu_frame: the frame S the measurements are expressed in.
        landmarks_W: n×3 known landmark positions in world.
        config: StereoConfig.
    """

    def __init__(self, camera_frame, imu_frame, landmarks_W,
                 config: StereoConfig, miscalibration=None, occluders=()):
        super().__init__()
        builder = DiagramBuilder()
        camera = builder.AddNamedSystem("stereo_camera", StereoLandmarkCamera(
            camera_frame.body().index(), camera_frame.GetFixedPoseInBodyFrame(),
            imu_frame.body().index(), imu_frame.GetFixedPoseInBodyFrame(),
            landmarks_W, config, miscalibration, occluders))
        builder.ExportInput(camera.GetInputPort("body_poses"), "body_poses")
        if not config.ideal:  # (then rate_hz > 0, see validate)
            source = builder.AddNamedSystem("stereo_noise_source", RandomSource(
                RandomDistribution.kGaussian, 3 * camera.num_landmarks,
                1.0 / config.rate_hz))
            builder.Connect(source.get_output_port(),
                            camera.GetInputPort("noise"))
        for name in ("landmarks", "landmark_valid", "capture_time",
                     "landmark_covariance"):
            builder.ExportOutput(camera.GetOutputPort(name), name)
        builder.BuildInto(self)
        self._camera = camera

    @property
    def camera(self):
        """The StereoLandmarkCamera inside this diagram."""
        return self._camera


def add_stereo_landmark_sensor(builder, plant, camera_frame, imu_frame,
                               landmarks_W, config: StereoConfig,
                               name="stereo", miscalibration=None):
    """Adds a StereoLandmarkSensor to ``builder``, wired to ``plant``
    (``miscalibration``: see StereoLandmarkCamera); with ``visibility:
    tag``, the arm's geometry hides tags (``arm_occluders``)."""
    occluders = ()
    if config.visibility in TAG_VISIBILITIES:
        occluders = arm_occluders(
            plant, camera_frame.body().model_instance(), camera_frame,
            [[0.0, 0.0, 0.0], [config.baseline_m, 0.0, 0.0]])
    sensor = builder.AddNamedSystem(name, StereoLandmarkSensor(
        camera_frame, imu_frame, landmarks_W, config, miscalibration,
        occluders))
    builder.Connect(plant.get_body_poses_output_port(),
                    sensor.GetInputPort("body_poses"))
    return sensor
