"""The 6R hydraulic arm: loading it into a plant, its frames, its IK.

The arm (``models/hydraulic_arm.urdf``) is a HIAB XS 031 loader crane (slew,
lift, tilt; telescope locked retracted) plus a roll-pitch-roll wrist and a
welded gripper that carries a stereo camera and an IMU. See the comments in
the URDF for the provenance of every number.

Frames (monogram notation): W world, G gripper body, T tool centre point,
S IMU sensor, C left camera optical frame (Drake camera convention: +z
forward, +x right, +y down).

Typical use::

    plant = MultibodyPlant(time_step=0.0)
    arm = add_hydraulic_arm(plant)
    plant.Finalize()

Its joint friction is the ``friction`` module's ``Friction`` block. A
payload at the tool (``PayloadConfig``, the scenario's ``arm.payload``) is
a rigid body welded to T (``add_payload``; docs/arm.md §6).
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    Body,
    Frame,
    JacobianWrtVariable,
    ModelInstanceIndex,
    RevoluteJoint,
    RotationalInertia,
    SpatialInertia,
)
from pydrake.solvers import Solve

from drake_vio.validation import require_nonnegative, require_shape

_PACKAGE_DIR = Path(__file__).resolve().parent
MODELS_DIR = (_PACKAGE_DIR / "models" if (_PACKAGE_DIR / "models").is_dir()
              else _PACKAGE_DIR.parent / "models")
"""The models folder (holds ``package.xml``): ``drake_vio/models`` in an
installed package (package data), the repository's ``models/`` in a
checkout or an editable install."""

PACKAGE_NAME = "drake_vio"
MODEL_URL = f"package://{PACKAGE_NAME}/hydraulic_arm.urdf"

JOINT_NAMES = (
    "slew",
    "lift",
    "tilt",
    "wrist_roll",
    "wrist_pitch",
    "tool_roll",
)
"""The arm's revolute joints, base to tip (also the actuator order)."""

BASE_LINK = "base"
GRIPPER_LINK = "gripper"
TOOL_FRAME = "tool"
IMU_FRAME = "imu"
CAMERA_FRAME = "camera"


def configure_parser(parser: Parser) -> Parser:
    """Registers ``models/package.xml`` with ``parser``'s package map.

    Afterwards ``package://drake_vio/...`` URLs resolve. Calling this twice
    on the same parser is harmless.

    Args:
        parser: The parser to configure.

    Returns:
        The same parser, for chaining.
    """
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(MODELS_DIR / "package.xml"))
    return parser


@dataclass(frozen=True)
class Arm:
    """Handles to the arm inside a MultibodyPlant.

    Attributes:
        model_instance: The arm's model instance.
        tool_frame: T, the tool centre point (x-axis along the tool).
        imu_frame: S, the IMU sensor frame.
        camera_frame: C, the left camera's optical frame.
        gripper_body: G, the rigid body that carries T, S and C.
        joints: The six revolute joints, in ``JOINT_NAMES`` order.
        flex_joint: The jib's passive compliant joint (``jib``,
            docs/arm.md §5), or None for the rigid arm.
    """

    model_instance: ModelInstanceIndex
    tool_frame: Frame
    imu_frame: Frame
    camera_frame: Frame
    gripper_body: Body
    joints: tuple[RevoluteJoint, ...]
    flex_joint: RevoluteJoint | None = None

    def pose_in_gripper(self, plant: MultibodyPlant,
                        frame: Frame) -> RigidTransform:
        """Returns X_GF, the fixed pose of ``frame`` in the gripper body.

        Use it to place sensors on the gripper body, e.g.
        ``Gyroscope(arm.gripper_body, arm.pose_in_gripper(plant,
        arm.imu_frame))``. The plant must be finalized.

        Args:
            plant: The finalized plant holding the arm.
            frame: A frame welded to the gripper (tool, imu or camera).
        """
        context = plant.CreateDefaultContext()
        return plant.CalcRelativeTransform(
            context, self.gripper_body.body_frame(), frame)


def add_hydraulic_arm(plant: MultibodyPlant,
                      parser: Parser | None = None) -> Arm:
    """Adds the hydraulic arm to ``plant``, its base welded to the world.

    Parses ``package://drake_vio/hydraulic_arm.urdf``. The URDF's root link
    ``base`` is welded to the world frame at the origin (the URDF has no
    world link, so that other tools read it as a fixed-base tree). Does not
    finalize the plant.

    Args:
        plant: An unfinalized plant.
        parser: A parser for ``plant``; a new one if None. It is configured
            with ``configure_parser``.

    Returns:
        Handles to the arm's model instance, frames, gripper and joints.

    Raises:
        ValueError: If the plant is finalized or the parser is for another
            plant.
    """
    if plant.is_finalized():
        raise ValueError("add_hydraulic_arm needs an unfinalized plant")
    if parser is None:
        parser = Parser(plant)
    elif parser.plant() is not plant:
        raise ValueError("add_hydraulic_arm: parser is for another plant")
    configure_parser(parser)
    (model,) = parser.AddModelsFromUrl(MODEL_URL)
    base = plant.GetBodyByName(BASE_LINK, model)
    welded = any(
        plant.get_joint(j).child_body().index() == base.index()
        for j in plant.GetJointIndices(model))
    if not welded:
        plant.WeldFrames(plant.world_frame(), base.body_frame(),
                         RigidTransform())
    joints = tuple(plant.GetJointByName(name, model) for name in JOINT_NAMES)
    return Arm(
        model_instance=model,
        tool_frame=plant.GetFrameByName(TOOL_FRAME, model),
        imu_frame=plant.GetFrameByName(IMU_FRAME, model),
        camera_frame=plant.GetFrameByName(CAMERA_FRAME, model),
        gripper_body=plant.GetBodyByName(GRIPPER_LINK, model),
        joints=joints,
    )


PAYLOAD_BODY = "payload"
MAX_PAYLOAD_KG = 1.0e4
"""The schema's cap on ``arm.payload.mass_kg``, which keeps the plant's
numbers in range [A]. The bound that matters is what the actuators can
hold at the start pose (the cylinders at supply pressure, the other joints
at their effort limits), which the diagram checks when it builds the loop
(``diagram.check_payload``; docs/arm.md §6) [D]."""
MAX_PAYLOAD_COM_M = 2.0
"""The largest |com_m|: a load hanging at most 2 m from the tool [A]."""
MAX_PAYLOAD_INERTIA_KGM2 = 1.0e4
"""The largest principal moment: 10 t at 1 m [A]."""


@dataclass
class PayloadConfig:
    """A load carried at the tool (the scenario's ``arm.payload``;
    docs/arm.md §6): a rigid body welded to T, in the plant; the
    controller's model and the encoders' schemes know of it only with
    ``loop.calibration.payload_known``.

    Attributes:
        mass_kg: its mass; 0 = no payload (the default).
        com_m: p_TPcm, its centre of mass in the tool frame T [m].
        inertia: its principal moments of inertia about the centre of
            mass, along T's axes [kg·m²] (zeros: a point mass).
    """

    mass_kg: float = 0.0
    com_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    inertia: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    @property
    def enabled(self):
        return float(self.mass_kg) > 0.0

    def validate(self, prefix="arm.payload"):
        """Raises ValueError naming the first bad field; returns ``self``."""
        mass = float(require_nonnegative(f"{prefix}.mass_kg", require_shape(
            f"{prefix}.mass_kg", self.mass_kg, ())))
        if mass > MAX_PAYLOAD_KG:
            raise ValueError(f"{prefix}.mass_kg must be <= "
                             f"{MAX_PAYLOAD_KG:g} kg (got {self.mass_kg!r})")
        com = require_shape(f"{prefix}.com_m", self.com_m, (3,))
        if np.linalg.norm(com) > MAX_PAYLOAD_COM_M:
            raise ValueError(f"{prefix}.com_m must be within "
                             f"{MAX_PAYLOAD_COM_M:g} m of the tool (got "
                             f"{self.com_m!r})")
        moments = require_nonnegative(f"{prefix}.inertia", require_shape(
            f"{prefix}.inertia", self.inertia, (3,)))
        if moments.max() > MAX_PAYLOAD_INERTIA_KGM2:
            raise ValueError(f"{prefix}.inertia must be <= "
                             f"{MAX_PAYLOAD_INERTIA_KGM2:g} kg·m² (got "
                             f"{self.inertia!r})")
        if 2.0 * moments.max() > moments.sum() * (1.0 + 1e-12):
            raise ValueError(f"{prefix}.inertia: no rigid body has these "
                             f"moments (each must be at most the sum of the "
                             f"other two; got {self.inertia!r})")
        if mass == 0.0 and moments.any():
            raise ValueError(f"{prefix}.inertia needs {prefix}.mass_kg > 0")
        return self


def add_payload(plant: MultibodyPlant, arm: Arm,
                payload: PayloadConfig | None):
    """Welds ``payload`` (if it has a mass) to the tool frame T of ``arm``
    as the body ``payload`` of the arm's model instance. Does not finalize
    the plant. Returns the body, or None."""
    if payload is None or not payload.enabled:
        return None
    inertia = SpatialInertia.MakeFromCentralInertia(
        float(payload.mass_kg), np.asarray(payload.com_m, dtype=float),
        RotationalInertia(*(float(i) for i in payload.inertia)))
    body = plant.AddRigidBody(PAYLOAD_BODY, arm.model_instance, inertia)
    plant.WeldFrames(arm.tool_frame, body.body_frame(), RigidTransform())
    return body


class UnreachablePoseError(RuntimeError):
    """No joint configuration puts the tool at the pose asked for."""


def solve_tool_pose_ik(plant: MultibodyPlant, arm: Arm,
                       X_WT_desired: RigidTransform,
                       q_guess: np.ndarray,
                       tolerance: float = 1e-9,
                       fixed: dict | None = None) -> np.ndarray:
    """Finds joint positions that put the tool frame T at ``X_WT_desired``.

    Solves an InverseKinematics program (tool position and orientation
    equality constraints, joint limits) from ``q_guess``, then refines the
    result with Gauss-Newton steps on the arm's joints, because the solver's
    orientation constraint is only accurate to about the square root of its
    feasibility tolerance.

    Args:
        plant: The finalized plant holding the arm.
        arm: The arm's handles.
        X_WT_desired: The desired pose of T in the world.
        q_guess: Initial guess, all of the plant's generalized positions.
        tolerance: Largest accepted position error [m] and orientation
            error [rad].
        fixed: None, or {position index: value} of positions held at
            their value (a joint that is not one of ``arm.joints``, e.g.
            the jib's compliant joint at its sag).

    Returns:
        All of the plant's generalized positions (``plant.num_positions()``)
        with the tool at the desired pose and within the joint limits.

    Raises:
        ValueError: If ``q_guess`` has the wrong shape.
        UnreachablePoseError (a RuntimeError): If no such configuration was
            found from ``q_guess``.
    """
    q_guess = np.asarray(q_guess, dtype=float)
    if q_guess.shape != (plant.num_positions(),):
        raise ValueError(
            f"q_guess must have shape ({plant.num_positions()},), "
            f"got {q_guess.shape}")
    world = plant.world_frame()
    p_WT = X_WT_desired.translation()
    R_WT = X_WT_desired.rotation()
    ik = InverseKinematics(plant, with_joint_limits=True)
    ik.AddPositionConstraint(
        frameB=arm.tool_frame, p_BQ=np.zeros(3), frameA=world,
        p_AQ_lower=p_WT, p_AQ_upper=p_WT)
    ik.AddOrientationConstraint(
        frameAbar=world, R_AbarA=R_WT, frameBbar=arm.tool_frame,
        R_BbarB=RotationMatrix(), theta_bound=0.0)
    prog = ik.get_mutable_prog()
    if fixed:
        q_guess = q_guess.copy()
    for index, value in (fixed or {}).items():
        prog.AddBoundingBoxConstraint(value, value, ik.q()[index])
        q_guess[index] = value
    prog.SetInitialGuess(ik.q(), q_guess)
    result = Solve(prog)
    q = result.GetSolution(ik.q())

    # Gauss-Newton refinement on the arm's joints only.
    q_index = np.array([j.position_start() for j in arm.joints])
    v_index = np.array([j.velocity_start() for j in arm.joints])
    lower = np.array([j.position_lower_limits()[0] for j in arm.joints])
    upper = np.array([j.position_upper_limits()[0] for j in arm.joints])
    context = plant.CreateDefaultContext()
    for _ in range(20):
        plant.SetPositions(context, q)
        X_WT = plant.CalcRelativeTransform(context, world, arm.tool_frame)
        error = _pose_error(X_WT, X_WT_desired)
        if np.max(np.abs(error)) < 1e-3 * tolerance:
            break
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, arm.tool_frame, np.zeros(3),
            world, world)
        dq = np.linalg.lstsq(J[:, v_index], error, rcond=None)[0]
        q[q_index] = np.clip(q[q_index] + dq, lower, upper)

    plant.SetPositions(context, q)
    X_WT = plant.CalcRelativeTransform(context, world, arm.tool_frame)
    angle_error, position_error = _pose_error_norms(X_WT, X_WT_desired)
    if angle_error > tolerance or position_error > tolerance:
        raise UnreachablePoseError(
            f"solve_tool_pose_ik failed ({result.get_solver_id().name()}: "
            f"{result.get_solution_result()}): position error "
            f"{position_error:.3g} m, orientation error {angle_error:.3g} rad")
    return q


def _pose_error(X_WT: RigidTransform,
                X_WT_desired: RigidTransform) -> np.ndarray:
    """Returns [w; dp] with exp(w^) R_WT = R_WT_desired, both in W."""
    R_err = X_WT_desired.rotation().multiply(X_WT.rotation().inverse())
    angle_axis = R_err.ToAngleAxis()
    w = angle_axis.angle() * angle_axis.axis()
    dp = X_WT_desired.translation() - X_WT.translation()
    return np.concatenate([w, dp])


def _pose_error_norms(X_WT: RigidTransform,
                      X_WT_desired: RigidTransform) -> tuple[float, float]:
    """Returns (orientation error [rad], position error [m])."""
    error = _pose_error(X_WT, X_WT_desired)
    return float(np.linalg.norm(error[:3])), float(np.linalg.norm(error[3:]))
