"""The jib's lumped elasticity: a passive compliant joint the encoders do
not see (docs/arm.md §5).

With ``arm.flexibility`` on, the jib link of ``models/hydraulic_arm.urdf``
is split at ``JIB_FLEX_POSITION_M`` from the tilt pivot into ``jib`` and
``jib_outer``, joined by the revolute joint ``jib_flex`` about the jib's
bending axis in the vertical plane (−y, as tilt: positive lifts the tip).
Drake's own force elements make it compliant: a ``RevoluteSpring`` (zero
nominal angle) and the joint's damping. The joint has no actuator; the
encoders measure only the six actuated joints and the controller's model
(``controller.model``) stays the rigid arm.

The split keeps the jib's mass, centre of mass and rotational inertia: with
``jib_flex`` at 0 the flexible plant has the rigid plant's M(q), C and
τ_g (tests/test_jib.py). Stiffness and damping follow from a first bending
mode of ``mode_hz`` and ``damping_ratio`` under the wrist and gripper: with
the other joints held, the mode is a single rotation about ``jib_flex``,
so k = ω²·I and d = 2ζωI with I = M_ff, the effective inertia of
everything outboard about the joint, Drake's mass-matrix entry at the start
pose (docs/arm.md §5).
"""

import shutil
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ForceElementIndex, RevoluteSpring

from drake_vio.arm import (
    MODELS_DIR,
    PACKAGE_NAME,
    Arm,
    add_hydraulic_arm,
    add_payload,
    solve_tool_pose_ik,
)
from drake_vio.validation import require_finite

FLEX_JOINT = "jib_flex"
OUTER_LINK = "jib_outer"
JIB_LENGTH_M = 2.0  # tilt pivot -> wrist_roll (docs/arm.md §2) [S]
JIB_FLEX_POSITION_M = JIB_LENGTH_M / 3.0
"""Where the compliant joint sits, from the tilt pivot: a tip-loaded
cantilever's tip deflects FL³/3EI and turns FL²/2EI, so a rigid link
hinged 2L/3 from the tip matches both (docs/arm.md §5) [D]."""
FLEX_RANGE_RAD = 0.5  # the joint's URDF range (not enforced) [A]
# Bounds (docs/reliability.md): the range of frequencies the lumped model
# and a 1 ms step resolve, and a sag the small-angle model still holds.
# The lowest mode is derived from the sag bound: the sag goes as 1/f², and
# at 4 Hz it is 0.0086 rad (default position) to 0.018 rad (1.9 m, the
# farthest) at the shipped start pose, so f >= 4·sqrt(0.018/0.1) = 1.7 Hz
# keeps every position inside MAX_SAG_RAD there [D].
MODE_HZ_RANGE = (2.0, 50.0)
MAX_STIFFNESS_NM_PER_RAD = 1e9
MAX_DAMPING_RATIO = 2.0
MAX_DAMPING_NMS_PER_RAD = 1e8
MAX_SAG_RAD = 0.1
POSITION_RANGE_M = (0.1, JIB_LENGTH_M - 0.1)
# What the scenario's step resolves (``require_resolved``, checked when the
# loop is built, where the effective inertia I is known): ω·h of the mode
# and (d/I)·h of its damping. Explicit steps lose stability near ω·h = 2
# (semi-explicit Euler) and (d/I)·h = 2 (both shipped schemes); half and a
# quarter of that keep a margin [D].
MAX_MODE_STEP = 0.5
MAX_DAMPING_STEP = 0.5


@dataclass
class FlexibilityConfig:
    """The scenario's ``arm.flexibility`` (off when neither ``mode_hz`` nor
    ``stiffness_nm_per_rad`` is given).

    Attributes:
        mode_hz: the first bending mode's frequency with the other joints
            held, at the start pose [Hz]; or
        stiffness_nm_per_rad: the spring's stiffness [N·m/rad].
        damping_ratio: the mode's damping ratio ζ; or
        damping_nms_per_rad: the joint's damping [N·m·s/rad].
        position_m: where the joint sits on the jib, from the tilt pivot
            [m]; None = ``JIB_FLEX_POSITION_M`` (2L/3 from the tip).
    """

    mode_hz: float | None = None
    stiffness_nm_per_rad: float | None = None
    damping_ratio: float | None = None
    damping_nms_per_rad: float | None = None
    position_m: float | None = None

    @property
    def position(self):
        return (JIB_FLEX_POSITION_M if self.position_m is None
                else float(self.position_m))

    @property
    def enabled(self):
        return (self.mode_hz is not None
                or self.stiffness_nm_per_rad is not None)

    def validate(self, prefix="arm.flexibility"):
        """Raises ValueError naming the first bad field."""
        if not self.enabled:
            for name in ("damping_ratio", "damping_nms_per_rad",
                         "position_m"):
                if getattr(self, name) is not None:
                    raise ValueError(
                        f"{prefix}.{name} needs {prefix}.mode_hz or "
                        f"{prefix}.stiffness_nm_per_rad (without either "
                        f"the jib is rigid)")
            return self
        _one_of(prefix, self, "mode_hz", "stiffness_nm_per_rad")
        _one_of(prefix, self, "damping_ratio", "damping_nms_per_rad")
        for name, low, high in (
                ("mode_hz", *MODE_HZ_RANGE),
                ("stiffness_nm_per_rad", 0.0, MAX_STIFFNESS_NM_PER_RAD),
                ("damping_ratio", 0.0, MAX_DAMPING_RATIO),
                ("damping_nms_per_rad", 0.0, MAX_DAMPING_NMS_PER_RAD),
                ("position_m", *POSITION_RANGE_M)):
            value = getattr(self, name)
            if value is None:
                continue
            number = float(require_finite(f"{prefix}.{name}", value))
            open_low = name == "stiffness_nm_per_rad"
            if (number <= low if open_low else number < low) or number > high:
                bracket = "(" if open_low else "["
                raise ValueError(f"{prefix}.{name} must be in {bracket}{low:g},"
                                 f" {high:g}] (got {value!r})")
        return self


def _one_of(prefix, config, a, b):
    if (getattr(config, a) is None) == (getattr(config, b) is None):
        raise ValueError(f"{prefix}: give exactly one of {a} and {b}")


@dataclass(frozen=True)
class JibCompliance:
    """The compliant joint's numbers, as built (metrics.json's ``arm``).

    Attributes:
        inertia_kgm2: I = M_ff at the start pose, the other joints held.
        stiffness_nm_per_rad, damping_nms_per_rad: k and d.
        position_m: the joint's place on the jib, from the tilt pivot.
        mode_hz, damping_ratio: √(k/I)/2π and d/(2√(kI)).
    """

    inertia_kgm2: float
    stiffness_nm_per_rad: float
    damping_nms_per_rad: float
    position_m: float = JIB_FLEX_POSITION_M

    @property
    def mode_hz(self):
        return float(np.sqrt(self.stiffness_nm_per_rad / self.inertia_kgm2)
                     / (2.0 * np.pi))

    @property
    def damping_ratio(self):
        return float(self.damping_nms_per_rad / (2.0 * np.sqrt(
            self.stiffness_nm_per_rad * self.inertia_kgm2)))

    @staticmethod
    def of(config: FlexibilityConfig, inertia):
        """k and d of ``config`` for the effective inertia ``inertia``."""
        inertia = float(inertia)
        if config.mode_hz is not None:
            stiffness = (2.0 * np.pi * float(config.mode_hz)) ** 2 * inertia
        else:
            stiffness = float(config.stiffness_nm_per_rad)
        if config.damping_ratio is not None:
            damping = (2.0 * float(config.damping_ratio)
                       * np.sqrt(stiffness * inertia))
        else:
            damping = float(config.damping_nms_per_rad)
        return JibCompliance(inertia, float(stiffness), float(damping),
                             config.position)


# --------------------------------------------------------------------------
# the model


def _segment(alpha, beta, lo, hi):
    """(mass, COM x, ∫(x − COM)² ρ dx) of ρ = α + βx on [lo, hi]."""
    def moment(n):
        return (alpha * (hi ** (n + 1) - lo ** (n + 1)) / (n + 1)
                + beta * (hi ** (n + 2) - lo ** (n + 2)) / (n + 2))
    mass = moment(0)
    com = moment(1) / mass
    return mass, com, moment(2) - mass * com ** 2


def split_jib_inertia(mass, com_x, inertia_diag, length, at):
    """The inner ([0, at]) and outer ([at, length]) parts of the jib, each
    (mass, COM x in the part's frame, (Ixx, Iyy, Izz) about its COM),
    whose composite is the whole jib exactly.

    The mass is spread along the jib with the linear density that has the
    jib's mass and centre of mass; what the jib's inertia has beyond that
    line's (its section's share) is shared in proportion to mass."""
    # ∫ρ = m, ∫xρ = m·c for ρ = α + βx on [0, L].
    L = float(length)
    A = np.array([[L, L ** 2 / 2.0], [L ** 2 / 2.0, L ** 3 / 3.0]])
    alpha, beta = np.linalg.solve(A, [mass, mass * com_x])
    if min(alpha, alpha + beta * L) < 0.0:
        raise ValueError("split_jib_inertia: no positive linear density")
    line = _segment(alpha, beta, 0.0, L)[2]
    ixx, iyy, izz = (float(i) for i in inertia_diag)
    section = (iyy - line, izz - line)
    if min(section) < 0.0:
        raise ValueError("split_jib_inertia: the jib's inertia is less than "
                         "its mass line's")
    parts = []
    for lo, hi, origin in ((0.0, at, 0.0), (at, L, at)):
        m, c, spread = _segment(alpha, beta, lo, hi)
        share = m / mass
        parts.append((m, c - origin, (ixx * share, spread + section[0] * share,
                                      spread + section[1] * share)))
    return parts


def _set_inertial(link, mass, com_x, diag):
    inertial = link.find("inertial")
    inertial.find("origin").set("xyz", f"{float(com_x)!r} 0 0")
    inertial.find("mass").set("value", repr(float(mass)))
    inertia = inertial.find("inertia")
    for key, value in zip(("ixx", "iyy", "izz"), diag, strict=True):
        inertia.set(key, repr(float(value)))


def flexible_urdf(text, at=JIB_FLEX_POSITION_M):
    """The arm's URDF ``text`` with the jib split at ``at`` into ``jib``
    and ``jib_outer`` joined by the revolute ``jib_flex`` (no
    transmission, so no actuator); the wrist hangs from ``jib_outer``."""
    root = ET.fromstring(text)
    links = {link.get("name"): link for link in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    jib = links["jib"]
    inertial = jib.find("inertial")
    mass = float(inertial.find("mass").get("value"))
    com_x = float(inertial.find("origin").get("xyz").split()[0])
    inertia = inertial.find("inertia")
    diag = [float(inertia.get(k)) for k in ("ixx", "iyy", "izz")]
    length = float(joints["wrist_roll"].find("origin").get("xyz").split()[0])
    inner, outer = split_jib_inertia(mass, com_x, diag, length, at)
    outer_link = ET.fromstring(ET.tostring(jib))
    outer_link.set("name", OUTER_LINK)
    _set_inertial(jib, *inner)
    _set_inertial(outer_link, *outer)
    for link, lo, hi in ((jib, 0.0, at), (outer_link, 0.0, length - at)):
        for element in list(link.findall("visual")) + list(
                link.findall("collision")):
            element.set("name", element.get("name").replace(
                "jib", link.get("name")))
            element.find("origin").set("xyz", f"{float(lo + hi) / 2.0!r} 0 0")
            box = element.find("geometry").find("box")
            size = box.get("size").split()
            box.set("size", " ".join([repr(float(hi - lo))] + size[1:]))
    children = list(root)
    root.insert(children.index(jib) + 1, outer_link)
    flex = ET.Element("joint", name=FLEX_JOINT, type="revolute")
    ET.SubElement(flex, "parent", link="jib")
    ET.SubElement(flex, "child", link=OUTER_LINK)
    ET.SubElement(flex, "origin", xyz=f"{float(at)!r} 0 0", rpy="0 0 0")
    ET.SubElement(flex, "axis", xyz="0 -1 0")
    ET.SubElement(flex, "limit", lower=repr(-FLEX_RANGE_RAD),
                  upper=repr(FLEX_RANGE_RAD), effort="0", velocity="10")
    wrist = joints["wrist_roll"]
    root.insert(list(root).index(wrist), flex)
    wrist.find("parent").set("link", OUTER_LINK)
    wrist.find("origin").set("xyz", f"{float(length - at)!r} 0 0")
    return ET.tostring(root, encoding="unicode")


def add_flexible_hydraulic_arm(plant: MultibodyPlant,
                               compliance: JibCompliance | None = None,
                               parser: Parser | None = None,
                               position_m=JIB_FLEX_POSITION_M) -> Arm:
    """``add_hydraulic_arm`` with the jib split by ``flexible_urdf`` at
    ``position_m`` (``compliance.position_m`` when given); with
    ``compliance``, its RevoluteSpring and the joint damping. Returns the
    Arm with ``flex_joint`` set. Does not finalize the plant."""
    if compliance is not None:
        position_m = compliance.position_m
    if parser is None:
        parser = Parser(plant)
    name = "hydraulic_arm.urdf"
    with tempfile.TemporaryDirectory(prefix="drake_vio_jib_") as tmp:
        package = Path(tmp)
        shutil.copy(MODELS_DIR / "package.xml", package / "package.xml")
        (package / name).write_text(flexible_urdf(
            (MODELS_DIR / name).read_text(), position_m))
        parser.package_map().Add(PACKAGE_NAME, str(package))
        arm = add_hydraulic_arm(plant, parser)
    joint = plant.GetJointByName(FLEX_JOINT, arm.model_instance)
    if compliance is not None:
        joint.set_default_damping(compliance.damping_nms_per_rad)
        plant.AddForceElement(RevoluteSpring(
            joint, 0.0, compliance.stiffness_nm_per_rad))
    return replace(arm, flex_joint=joint)


def jib_spring(plant, arm):
    """The RevoluteSpring on ``arm.flex_joint`` (None if there is none)."""
    for i in range(plant.num_force_elements()):
        element = plant.get_force_element(ForceElementIndex(i))
        if (isinstance(element, RevoluteSpring)
                and element.joint().index() == arm.flex_joint.index()):
            return element
    return None


def effective_inertia(plant, arm, q):
    """M_ff at the plant positions ``q``: the inertia about ``jib_flex``
    of everything outboard, with the other joints held [kg·m²]."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    v = arm.flex_joint.velocity_start()
    return float(plant.CalcMassMatrix(context)[v, v])


def compliance_for(config: FlexibilityConfig, X_WT, q_guess, payload=None):
    """The JibCompliance of ``config`` at the start pose: the rigid arm's
    IK of ``X_WT`` (``jib_flex`` = 0), its effective inertia there, with
    ``payload`` (an ``arm.PayloadConfig``, or None) at the tool: a
    ``mode_hz`` is the loaded arm's (docs/arm.md §6)."""
    plant = MultibodyPlant(0.0)
    arm = add_flexible_hydraulic_arm(plant, position_m=config.position)
    add_payload(plant, arm, payload)
    plant.Finalize()
    q = solve_tool_pose_ik(plant, arm, X_WT, with_flex(plant, arm, q_guess,
                                                        0.0),
                           fixed={arm.flex_joint.position_start(): 0.0})
    return JibCompliance.of(config, effective_inertia(plant, arm, q))


def with_flex(plant, arm, q_arm, theta):
    """The plant positions of the six joints ``q_arm`` and ``jib_flex`` =
    ``theta``."""
    q = np.zeros(plant.num_positions())
    for joint, value in zip(arm.joints, q_arm, strict=True):
        q[joint.position_start()] = value
    q[arm.flex_joint.position_start()] = theta
    return q


def static_sag(plant, arm, q, stiffness, iterations=50):
    """θ with k·θ = τ_g,flex(q with jib_flex = θ): the compliant joint's
    static equilibrium under gravity, the other joints held at ``q``
    (fixed point; the contraction factor is |∂τ_g/∂θ|/k, about the sag
    itself)."""
    context = plant.CreateDefaultContext()
    q = np.array(q, dtype=float)
    index = arm.flex_joint.position_start()
    v = arm.flex_joint.velocity_start()
    theta = float(q[index])
    for _ in range(iterations):
        q[index] = theta
        plant.SetPositions(context, q)
        new = float(plant.CalcGravityGeneralizedForces(context)[v]
                    / stiffness)
        if not abs(new) <= 1.0:  # far outside the small-angle model (or
            return new           # not finite): the caller refuses it
        if abs(new - theta) < 1e-15:
            return new
        theta = new
    return theta


def deflection_positions(plant, arm, frame, states):
    """|p_WF(q) − p_WF(q with jib_flex = 0)| [m] for each plant state."""
    context = plant.CreateDefaultContext()
    index = arm.flex_joint.position_start()
    out = []
    for x in states:
        q = np.array(x[:plant.num_positions()], dtype=float)
        plant.SetPositions(context, q)
        bent = plant.CalcRelativeTransform(context, plant.world_frame(),
                                           frame).translation()
        q[index] = 0.0
        plant.SetPositions(context, q)
        rigid = plant.CalcRelativeTransform(context, plant.world_frame(),
                                            frame).translation()
        out.append(float(np.linalg.norm(bent - rigid)))
    return np.array(out)


def require_resolved(jib: JibCompliance, step_s, prefix="arm.flexibility"):
    """Raises ValueError when the scenario's step ``step_s``
    (``simulator.max_step_size``) cannot resolve the jib's mode or its
    damping (``MAX_MODE_STEP``, ``MAX_DAMPING_STEP``)."""
    omega = np.sqrt(jib.stiffness_nm_per_rad / jib.inertia_kgm2)
    rate = jib.damping_nms_per_rad / jib.inertia_kgm2
    if not omega * step_s <= MAX_MODE_STEP:
        raise ValueError(
            f"{prefix}: the jib's mode ({jib.mode_hz:.4g} Hz) is too fast "
            f"for simulator.max_step_size = {step_s:g} s (ω·h = "
            f"{omega * step_s:.3g} > {MAX_MODE_STEP:g}): lower mode_hz or "
            f"stiffness_nm_per_rad to at most "
            f"{MAX_MODE_STEP / step_s / (2 * np.pi):.3g} Hz, or the step")
    if not rate * step_s <= MAX_DAMPING_STEP:
        raise ValueError(
            f"{prefix}: the jib's damping ({jib.damping_nms_per_rad:.4g} "
            f"N·m·s/rad, d/I = {rate:.3g} /s) is too stiff for "
            f"simulator.max_step_size = {step_s:g} s ((d/I)·h = "
            f"{rate * step_s:.3g} > {MAX_DAMPING_STEP:g}): lower it to at "
            f"most {MAX_DAMPING_STEP * jib.inertia_kgm2 / step_s:.3g} "
            f"N·m·s/rad, or the step")


def require_small_sag(theta):
    """Raises ValueError when the start sag leaves the small-angle model."""
    if not abs(theta) <= MAX_SAG_RAD:
        raise ValueError(
            f"arm.flexibility: the jib sags {np.degrees(theta):.3g}° at the "
            f"start pose (more than {np.degrees(MAX_SAG_RAD):.3g}°): raise "
            f"mode_hz or stiffness_nm_per_rad")
