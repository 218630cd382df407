"""The controller's own model of the arm (docs/math.md §4), with model errors.

The task-space controller computes τ = M v̇_des + C(q, q̇) q̇ − τ_g(q) on a
MultibodyPlant of its own: a continuous plant that holds only the arm. The
plant stays the truth; the controller's model may be wrong
(``ModelErrors``, docs/controller.md "Model errors"): every link's mass and
rotational inertia scaled, each joint-to-joint offset of the chain
lengthened or shortened, its joints' zero positions off, its friction
wrong. The realistic scenario gives it 5 % inertial and friction errors.

How the errors are applied. pydrake 1.51.1 has no setter for a body's
*default* spatial inertia (``RigidBody`` offers only the context-parameter
setters ``SetMass``/``SetSpatialInertiaInBodyFrame``), so a scaled model
set on a context would be lost by every ``CreateDefaultContext()``.
Instead the URDF is rewritten with the scaled ``<mass>``, ``<inertia>``
and joint ``<origin>`` values into a temporary copy of the ``drake_vio``
package, and loaded through the unchanged ``add_hydraulic_arm`` (which
keeps a package that is already in the parser's package map). Every
context of the returned plant therefore carries the erroneous model; the
tests check it against the nominal plant with
``SetSpatialInertiaInBodyFrame`` applied on a context, and against the
nominal kinematics. The joint offsets are the controller's to apply: it
adds them to the encoder angles it reads.
"""

import shutil
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path

from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from drake_vio.arm import (
    MODELS_DIR,
    PACKAGE_NAME,
    Arm,
    PayloadConfig,
    add_hydraulic_arm,
    add_payload,
)
from drake_vio.jib import FLEX_JOINT, flexible_urdf
from drake_vio.validation import require_finite, require_positive, require_shape

_URDF_NAME = "hydraulic_arm.urdf"
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
# The joints whose origins are the chain's joint-to-joint offsets:
# slew→lift, lift→tilt, tilt→wrist_roll, wrist_roll→wrist_pitch,
# wrist_pitch→tool_roll, tool_roll→tool (the tool frame's weld).
LINK_OFFSET_JOINTS = ("lift", "tilt", "wrist_roll", "wrist_pitch",
                      "tool_roll", "tool_weld")


@dataclass
class ModelErrors:
    """Calibration errors of the controller's model of the arm (the
    scenario's ``loop.calibration.model_errors``; zeros = an exact model).

    Attributes:
        link_length_fraction: one number for every offset, or one per
            offset of ``LINK_OFFSET_JOINTS``: each offset is scaled by
            1 + value, > -1.
        joint_offset_deg: 6 numbers added to the encoder angles as the
            model reads them (its zero positions are wrong) [deg].
        mass_error: every link's mass and rotational inertia × (1 +
            value), > -1.
        friction_error: the compensated friction × (1 + value), > -1.
    """

    link_length_fraction: list[float] = field(default_factory=lambda: [0.0])
    joint_offset_deg: list[float] = field(default_factory=lambda: [0.0] * 6)
    mass_error: float = 0.0
    friction_error: float = 0.0

    def link_scales(self):
        """1 + the fraction of each offset of ``LINK_OFFSET_JOINTS``."""
        fractions = list(self.link_length_fraction)
        if len(fractions) == 1:
            fractions *= len(LINK_OFFSET_JOINTS)
        return [1.0 + float(f) for f in fractions]

    def validate(self, prefix="loop.calibration.model_errors"):
        """Raises ValueError naming the first bad field; returns ``self``."""
        fractions = require_finite(f"{prefix}.link_length_fraction",
                                   self.link_length_fraction)
        if fractions.shape not in ((1,), (len(LINK_OFFSET_JOINTS),)):
            raise ValueError(
                f"{prefix}.link_length_fraction must be one number or "
                f"{len(LINK_OFFSET_JOINTS)} (one per offset "
                f"{', '.join(LINK_OFFSET_JOINTS)}), got "
                f"{self.link_length_fraction!r}")
        require_shape(f"{prefix}.joint_offset_deg", self.joint_offset_deg,
                      (6,))
        for name, value in (("link_length_fraction", min(fractions)),
                            ("mass_error", self.mass_error),
                            ("friction_error", self.friction_error)):
            if not float(require_shape(f"{prefix}.{name}", value, ())) > -1:
                raise ValueError(f"{prefix}.{name} must be > -1 (got "
                                 f"{getattr(self, name)!r})")
        return self


def _checked_scales(mass_scale, inertia_scale, link_scales):
    """(mass_scale, inertia_scale, link_scales or None), checked."""
    mass_scale = require_positive("mass_scale", mass_scale)
    inertia_scale = (mass_scale if inertia_scale is None
                     else require_positive("inertia_scale", inertia_scale))
    if link_scales is not None:
        link_scales = [require_positive("link_scales", f)
                       for f in link_scales]
        if len(link_scales) != len(LINK_OFFSET_JOINTS):
            raise ValueError(f"link_scales must be "
                             f"{len(LINK_OFFSET_JOINTS)} factors (got "
                             f"{len(link_scales)})")
        if all(f == 1.0 for f in link_scales):
            link_scales = None
    return mass_scale, inertia_scale, link_scales


def controller_urdf(mass_scale: float = 1.0,
                    inertia_scale: float | None = None,
                    link_scales=None) -> str | None:
    """The URDF text of the controller's model with its errors
    (``make_controller_plant``'s arguments), or None for the nominal
    model (the package's own ``hydraulic_arm.urdf``)."""
    mass_scale, inertia_scale, link_scales = _checked_scales(
        mass_scale, inertia_scale, link_scales)
    if mass_scale == 1.0 and inertia_scale == 1.0 and link_scales is None:
        return None
    return _scaled_urdf((MODELS_DIR / _URDF_NAME).read_text(), mass_scale,
                        inertia_scale, link_scales)


def make_controller_plant(mass_scale: float = 1.0,
                          inertia_scale: float | None = None,
                          link_scales=None,
                          payload: PayloadConfig | None = None,
                          flex_at: float | None = None,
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
        link_scales: None, or a factor (> 0) on each joint-to-joint
            offset of ``LINK_OFFSET_JOINTS`` (``ModelErrors.link_scales``).
        payload: None, or the payload the model carries at its tool
            (``loop.calibration.payload_known``; docs/arm.md §6).
        flex_at: None (the rigid arm), or where the model's jib is split
            by a free compliant joint (``jib.flexible_urdf``; no spring:
            the compensated encoder scheme's model, docs/arm.md §7).

    Returns:
        ``(plant, arm)``: the finalized plant (time_step = 0) and the arm's
        handles in it (tool frame T, IMU frame S, camera frame C).

    Raises:
        ValueError: If a scale is not a finite positive number.
    """
    text = controller_urdf(mass_scale, inertia_scale, link_scales)
    if flex_at is not None:
        text = flexible_urdf(text or (MODELS_DIR / _URDF_NAME).read_text(),
                             flex_at)
    plant = MultibodyPlant(time_step=0.0)
    if text is None:
        arm = add_hydraulic_arm(plant)
    else:
        with tempfile.TemporaryDirectory(prefix="drake_vio_model_") as tmp:
            package = Path(tmp)
            shutil.copy(MODELS_DIR / "package.xml", package / "package.xml")
            (package / _URDF_NAME).write_text(text)
            parser = Parser(plant)
            parser.package_map().Add(PACKAGE_NAME, str(package))
            arm = add_hydraulic_arm(plant, parser)
        if flex_at is not None:
            arm = replace(arm, flex_joint=plant.GetJointByName(
                FLEX_JOINT, arm.model_instance))
    add_payload(plant, arm, payload)
    plant.Finalize()
    return plant, arm


def _scaled_urdf(text, mass_scale, inertia_scale, link_scales=None):
    """The URDF text with every ``<inertial>`` scaled, and the origins of
    ``LINK_OFFSET_JOINTS`` by ``link_scales``."""
    root = ET.fromstring(text)
    if link_scales is not None:
        joints = {j.get("name"): j for j in root.findall("joint")}
        for name, factor in zip(LINK_OFFSET_JOINTS, link_scales,
                                strict=True):
            origin = joints[name].find("origin")
            xyz = [float(x) * factor for x in origin.get("xyz").split()]
            origin.set("xyz", " ".join(repr(x) for x in xyz))
    for inertial in root.iter("inertial"):
        mass = inertial.find("mass")
        mass.set("value", repr(float(mass.get("value")) * mass_scale))
        inertia = inertial.find("inertia")
        for key in _INERTIA_KEYS:
            inertia.set(key, repr(float(inertia.get(key)) * inertia_scale))
    return ET.tostring(root, encoding="unicode")


__all__ = ["LINK_OFFSET_JOINTS", "ModelErrors", "make_controller_plant"]
