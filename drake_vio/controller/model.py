"""The controller's own model of the arm (docs/math.md §4), with model errors.

The task-space controller computes τ = M v̇_des + C(q, q̇) q̇ − τ_g(q) on a
MultibodyPlant of its own: a continuous plant that holds only the arm. The
realistic scenario gives that model 5 % inertial errors; here every link's
mass, and consistently its rotational inertia, can be scaled.

How the scaling is applied. pydrake 1.51.1 has no setter for a body's
*default* spatial inertia (``RigidBody`` offers only the context-parameter
setters ``SetMass``/``SetSpatialInertiaInBodyFrame``), so a scaled model
set on a context would be lost by every ``CreateDefaultContext()``. Instead
the URDF is rewritten with the scaled ``<mass>`` and ``<inertia>`` values
into a temporary copy of the ``drake_vio`` package, and loaded through the
unchanged ``add_hydraulic_arm`` (which keeps a package that is already in
the parser's package map). Every context of the returned plant therefore
carries the scaled model; the tests check the result against the nominal
plant with ``SetSpatialInertiaInBodyFrame`` applied on a context.
"""

import shutil
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from drake_vio.arm import MODELS_DIR, PACKAGE_NAME, Arm, add_hydraulic_arm
from drake_vio.validation import require_positive

_URDF_NAME = "hydraulic_arm.urdf"
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def make_controller_plant(mass_scale: float = 1.0,
                          inertia_scale: float | None = None
                          ) -> tuple[MultibodyPlant, Arm]:
    """Builds the controller's model: a finalized continuous plant of the
    arm alone (docs/math.md §4).

    Args:
        mass_scale: Factor on every link's mass (e.g. 1.05 for the
            realistic scenario's 5 % model error), > 0.
        inertia_scale: Factor on every link's rotational inertia about its
            centre of mass, > 0; None means ``mass_scale``, which scales
            each link's whole spatial inertia (the centre of mass is
            unchanged), so M(q), C(q, q̇) and τ_g(q) all scale by
            ``mass_scale``.

    Returns:
        ``(plant, arm)``: the finalized plant (time_step = 0) and the arm's
        handles in it (tool frame T, IMU frame S, camera frame C).

    Raises:
        ValueError: If a scale is not a finite positive number.
    """
    mass_scale = require_positive("mass_scale", mass_scale)
    inertia_scale = (mass_scale if inertia_scale is None
                     else require_positive("inertia_scale", inertia_scale))
    plant = MultibodyPlant(time_step=0.0)
    if mass_scale == 1.0 and inertia_scale == 1.0:
        arm = add_hydraulic_arm(plant)
    else:
        with tempfile.TemporaryDirectory(prefix="drake_vio_model_") as tmp:
            package = Path(tmp)
            shutil.copy(MODELS_DIR / "package.xml", package / "package.xml")
            (package / _URDF_NAME).write_text(_scaled_urdf(
                (MODELS_DIR / _URDF_NAME).read_text(), mass_scale,
                inertia_scale))
            parser = Parser(plant)
            parser.package_map().Add(PACKAGE_NAME, str(package))
            arm = add_hydraulic_arm(plant, parser)
    plant.Finalize()
    return plant, arm


def _scaled_urdf(text, mass_scale, inertia_scale):
    """The URDF text with every ``<inertial>`` scaled."""
    root = ET.fromstring(text)
    for inertial in root.iter("inertial"):
        mass = inertial.find("mass")
        mass.set("value", repr(float(mass.get("value")) * mass_scale))
        inertia = inertial.find("inertia")
        for key in _INERTIA_KEYS:
            inertia.set(key, repr(float(inertia.get(key)) * inertia_scale))
    return ET.tostring(root, encoding="unicode")


__all__ = ["make_controller_plant"]
