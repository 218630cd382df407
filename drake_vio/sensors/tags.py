"""AprilTag markers for the landmarks: their images, meshes and geometry.

Each landmark p_i is the centre of an AprilTag of the tag36h11 family
with id i, lying face up (normal +z_W, turned ``TAG_YAW_RAD`` about it)
on a thin white plate (docs/camera.md, "Tags in the scene"). The marker
image is drawn at build time from the detector library's own code table
(AprilTag 3's ``tag36h11_create``, reached through the
``pupil_apriltags`` package's shared library; nothing is downloaded),
written as an RGB PNG texture with an OBJ quad whose MTL maps it
(``map_Kd``), and registered with SceneGraph for illustration (the
Meshcat replay) and perception (the rendered camera).

Sizes: ``tag_size_m`` is the black square's side, 8 of the family's 10
cells; the image adds the one-cell white border, so the textured quad is
10/8 of it.
"""

import ctypes
import os
import tempfile
from functools import cache
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Box,
    GeometryInstance,
    IllustrationProperties,
    MakePhongIllustrationProperties,
    Mesh,
    PerceptionProperties,
    RenderLabel,
    Rgba,
)
from pydrake.math import RigidTransform, RotationMatrix

FAMILY = "tag36h11"
FAMILY_IDS = 587
"""tag36h11's ids (``family_size()`` reads it from the library)."""
BLACK_CELLS = 8
"""Cells across the black square (tag36h11: 6 data cells + the black
border)."""
TOTAL_CELLS = 10
"""Cells across the image ``apriltag_to_image`` draws (+ the white
border)."""
TEXELS_PER_CELL = 16
"""Texture pixels per cell: nearest-neighbour upsampling, so that the
renderer's texture filter blurs a cell edge over 1/16 of a cell only."""
PLATE_THICKNESS_M = 0.005
"""The plate under the tag [A]: thin, white, as wide as the tag image plus
1 cm all round."""
PLATE_MARGIN_M = 0.01
PLATE_COLOR = Rgba(0.92, 0.92, 0.92, 1.0)
LABEL_BASE = 100
"""The render label of tag i is LABEL_BASE + i (label renders tell the
tags apart from the arm, whose labels the plant assigns)."""


def make_detector(**params):
    """A ``pupil_apriltags.Detector`` of ``params`` that frees itself in a
    safe order. The package's own ``__del__`` destroys the tag families
    first and then the detector, whose destructor reads each family's
    decode table (AprilTag 3's ``apriltag_detector_clear_families``): a
    use-after-free that crashed a test process now and then. This one
    destroys the detector first, then the families."""
    from pupil_apriltags import Detector

    class _Detector(Detector):
        def __del__(self):
            pointer = getattr(self, "tag_detector_ptr", None)
            if pointer is None:
                return
            self.tag_detector_ptr = None
            self.libc.apriltag_detector_destroy.restype = None
            self.libc.apriltag_detector_destroy(pointer)
            for family, tf in self.tag_families.items():
                destroy = getattr(self.libc, f"{family}_destroy")
                destroy.restype = None
                destroy(tf)
            self.tag_families = {}

    return _Detector(**params)


@cache
def _library():
    """The AprilTag 3 library the detector loads (its ``libc``), with the
    generator's signatures declared."""
    from pupil_apriltags.bindings import _ApriltagFamily

    lib = make_detector(families=FAMILY).libc
    lib.tag36h11_create.restype = ctypes.POINTER(_ApriltagFamily)
    lib.tag36h11_destroy.argtypes = [ctypes.POINTER(_ApriltagFamily)]
    return lib


def family_size():
    """How many ids tag36h11 has (587)."""
    lib = _library()
    family = lib.tag36h11_create()
    try:
        return int(family.contents.ncodes)
    finally:
        lib.tag36h11_destroy(family)


def tag_image(tag_id):
    """The 10×10 grey image (uint8, 0 black / 255 white, row 0 at the top)
    of tag36h11 id ``tag_id``, white border included, drawn from the code
    table of the detector's own family (AprilTag 3's ``tag36h11_create``:
    the code, and each bit's cell ``bit_x``, ``bit_y`` inside the black
    border), the layout AprilTag 3's ``apriltag_to_image`` draws: a set
    bit is a white cell. (That function of the shipped library returns a
    misplaced border, so the cells are placed here; the detector decoding
    each id back, tests/test_rendered.py, is the check.)"""
    lib = _library()
    family = lib.tag36h11_create()
    try:
        f = family.contents
        if not 0 <= tag_id < f.ncodes:
            raise ValueError(f"tag36h11 has ids 0..{f.ncodes - 1} (got "
                             f"{tag_id})")
        code = int(f.codes[tag_id])
        total, border = int(f.total_width), int(f.width_at_border)
        start = (total - border) // 2
        image = np.full((total, total), 255, np.uint8)
        image[start:start + border, start:start + border] = 0
        for i in range(f.nbits):
            if code >> (f.nbits - i - 1) & 1:
                image[f.bit_y[i] + start, f.bit_x[i] + start] = 255
    finally:
        lib.tag36h11_destroy(family)
    return image


def cache_dir():
    """Where the textures and meshes are written at build time (a folder of
    the system's temporary directory, shared by runs: files are written
    once, atomically)."""
    path = Path(tempfile.gettempdir()) / "drake_vio_tags"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _write_atomically(path, write):
    if path.exists():
        return
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def tag_mesh(tag_id, tag_size_m):
    """The OBJ file of tag ``tag_id``: a quad 10/8 ``tag_size_m`` wide in
    its frame's x–y plane, facing +z, textured (MTL ``map_Kd``) with the
    tag's RGB PNG (written to ``cache_dir()`` on first use). Image +x is
    the frame's +x and the image's top row is at +y."""
    from PIL import Image

    folder = cache_dir()
    png = folder / f"{FAMILY}_{tag_id:05d}_{TEXELS_PER_CELL}.png"
    grey = np.kron(tag_image(tag_id),
                   np.ones((TEXELS_PER_CELL, TEXELS_PER_CELL), np.uint8))
    rgb = np.repeat(grey[:, :, None], 3, axis=2)
    _write_atomically(png, lambda p: Image.fromarray(rgb, "RGB").save(
        p, format="PNG"))
    stem = (f"{FAMILY}_{tag_id:05d}_{TEXELS_PER_CELL}_"
            f"{round(tag_size_m * 1e6):d}um")
    mtl = folder / f"{stem}.mtl"
    obj = folder / f"{stem}.obj"
    _write_atomically(mtl, lambda p: Path(p).write_text(
        f"newmtl tag\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nmap_Kd {png.name}\n"))
    h = 0.5 * tag_size_m * TOTAL_CELLS / BLACK_CELLS
    _write_atomically(obj, lambda p: Path(p).write_text(
        f"mtllib {mtl.name}\n"
        f"v {-h!r} {-h!r} 0\nv {h!r} {-h!r} 0\nv {h!r} {h!r} 0\n"
        f"v {-h!r} {h!r} 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n"
        "usemtl tag\nf 1/1/1 2/2/1 3/3/1 4/4/1\n"))
    return obj


TAG_YAW_RAD = 0.3
"""Each tag is turned by this about its normal (z_W) [A]: with a camera
looking straight down, edges parallel to the pixel rows would snap to
the pixel grid (corner errors up to 0.5 px, 0.2 px RMS); turned, each
edge crosses many rows and the detector's line fit averages it out
(0.05 px RMS; docs/camera.md, "Pixel centres")."""


def tag_poses(landmarks_W):
    """X_WT of each tag: centred on the landmark, face up (z_T = z_W),
    turned ``TAG_YAW_RAD`` about z_W."""
    R = RotationMatrix.MakeZRotation(TAG_YAW_RAD)
    return [RigidTransform(R, np.asarray(p, float)) for p in landmarks_W]


def black_square_corners_W(landmarks_W, tag_size_m):
    """n×4×3: each tag's black-square corners in world, in the order
    (−,−), (+,−), (+,+), (−,+) of the tag frame's x, y."""
    h = 0.5 * tag_size_m
    square = np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0],
                       [-h, h, 0.0]])
    return np.array([[X.multiply(c) for c in square]
                     for X in tag_poses(landmarks_W)])


def register_tags(scene_graph, landmarks_W, tag_size_m, source=None,
                  perception=True):
    """Registers each landmark's tag and plate as anchored geometry of
    ``scene_graph`` (illustration; perception, with render label
    LABEL_BASE + i, when ``perception``), under the geometry source
    ``source`` (e.g. the plant's: a source of their own would give
    SceneGraph one more input port), or a new source "landmark_tags" if
    None. Returns the source id."""
    if source is None:
        source = scene_graph.RegisterSource("landmark_tags")
    plate_side = tag_size_m * TOTAL_CELLS / BLACK_CELLS + 2 * PLATE_MARGIN_M
    for i, X_WT in enumerate(tag_poses(landmarks_W)):
        tag = scene_graph.RegisterAnchoredGeometry(source, GeometryInstance(
            X_WT, Mesh(str(tag_mesh(i, tag_size_m))), f"tag_{i}"))
        plate = scene_graph.RegisterAnchoredGeometry(source, GeometryInstance(
            X_WT.multiply(RigidTransform(
                [0.0, 0.0, -0.5 * PLATE_THICKNESS_M - 1e-4])),
            Box(plate_side, plate_side, PLATE_THICKNESS_M), f"tag_plate_{i}"))
        scene_graph.AssignRole(source, tag, IllustrationProperties())
        scene_graph.AssignRole(source, plate,
                               MakePhongIllustrationProperties(
                                   PLATE_COLOR.rgba))
        if perception:
            for geometry, color in ((tag, None), (plate, PLATE_COLOR)):
                properties = PerceptionProperties()
                properties.AddProperty("label", "id",
                                       RenderLabel(LABEL_BASE + i))
                if color is not None:
                    properties.AddProperty("phong", "diffuse", color)
                scene_graph.AssignRole(source, geometry, properties)
    return source
