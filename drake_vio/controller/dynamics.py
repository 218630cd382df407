"""The controller model's kinematics and inverse dynamics behind one
interface (docs/math.md §4; docs/performance.md, "Issue 31").

The task-space controller needs, at its reading of the encoders (q, q̇),

* J_E, the Jacobian of the tool frame T's body twist [ω; v] (expressed
  in T) with respect to q̇;
* J̇q̇, the bias of the body twist's own derivative: ż = J_E q̈ + J̇q̇
  (Drake's bias spatial acceleration minus [0; ω × v], erratum E15);
* τ = M(q) q̈ + C(q, q̇) q̇ − τ_g(q) for a given q̈ (inverse dynamics with
  gravity), and τ_g(q) alone (the joint hold);

all of the controller's *own* model of the arm (``model``: its mass,
link-length errors; its joint-offset errors added to the encoder angles
it reads). ``ControllerModel`` is that interface; which library computes
it is the backend's business:

* ``PinocchioModel``: Pinocchio, loaded from the same URDF text the
  controller plant is parsed from (``model.controller_urdf``). What the
  loop uses: one call costs a few µs against ~16 µs for the five pydrake
  calls it replaces.
* ``DrakeModel``: the controller plant itself (``MultibodyPlant``), the
  reference the tests cross-check the Pinocchio model against
  (tests/test_controller_dynamics.py: J, J̇q̇, M and τ to 1e-10 relative
  on random states, for every kind of calibration error).

Every method is a pure function of its arguments (a backend keeps only
scratch between calls), so one model serves any number of contexts.
"""

import numpy as np
import pinocchio as pin
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

from drake_vio.arm import JOINT_NAMES, MODELS_DIR, TOOL_FRAME
from drake_vio.controller.model import controller_urdf
from drake_vio.validation import require_shape

_URDF = MODELS_DIR / "hydraulic_arm.urdf"
# Pinocchio orders a spatial vector [linear; angular], Drake [angular;
# linear].
_SWAP = np.array([3, 4, 5, 0, 1, 2])


class ControllerModel:
    """The interface (module docstring). ``q`` are the encoder angles: a
    model with joint offsets reads q + offsets."""

    num_velocities = 6

    def tool_kinematics(self, q, v):
        """(J_E (6×6, rows [ω; v]), J̇q̇ (6)) at (q, q̇)."""
        raise NotImplementedError

    def inverse_dynamics(self, q, v, vdot):
        """τ = M q̈ + C q̇ − τ_g (6) for q̈ = ``vdot``."""
        raise NotImplementedError

    def gravity_forces(self, q):
        """τ_g(q) (6), Drake's sign: the generalized force of gravity."""
        raise NotImplementedError

    def mass_matrix(self, q):
        """M(q) (6×6)."""
        raise NotImplementedError


def _offsets(joint_offsets):
    """The joint offsets as an array, or None when they are all zero."""
    if joint_offsets is None:
        return None
    offsets = np.array(require_shape("controller joint_offsets",
                                     joint_offsets, (6,)), dtype=float)
    return offsets if np.any(offsets) else None


def _add_payload(model, tool, payload):
    """Adds ``payload`` (``arm.PayloadConfig``: mass, centre of mass and
    principal moments in the tool frame T) to the inertia of the joint
    that carries T, as ``arm.add_payload`` welds it in Drake's plant."""
    frame = model.frames[tool]
    I_T = pin.Inertia(float(payload.mass_kg),
                      np.asarray(payload.com_m, dtype=float),
                      np.diag(np.asarray(payload.inertia, dtype=float)))
    joint = frame.parentJoint
    model.inertias[joint] = model.inertias[joint] + frame.placement.act(I_T)


class PinocchioModel(ControllerModel):
    """The controller's model computed by Pinocchio.

    Args:
        urdf_text: the URDF the controller plant is parsed from
            (``model.controller_urdf``); None = the nominal arm's file.
        joint_offsets: the model's zero-position errors [rad] (6), added
            to the encoder angles it reads; None = none.
        payload: None, or the payload the model carries at its tool
            (``loop.calibration.payload_known``; docs/arm.md §6).

    Raises:
        ValueError: If the URDF's joints are not the arm's six revolute
            joints in ``arm.JOINT_NAMES`` order, or it has no tool frame.
    """

    def __init__(self, urdf_text=None, joint_offsets=None, payload=None):
        if urdf_text is None:
            urdf_text = _URDF.read_text()
        # Fixed base: the URDF's root link is the base, which the Drake
        # plant welds to the world at the origin (``arm.add_hydraulic_
        # arm``). Gravity is Pinocchio's default, Drake's: −9.81 m/s² z.
        model = pin.buildModelFromXML(urdf_text)
        if tuple(model.names)[1:] != JOINT_NAMES or model.nv != 6:
            raise ValueError(f"PinocchioModel: the URDF's joints are "
                             f"{tuple(model.names)[1:]}, not {JOINT_NAMES}")
        if not model.existFrame(TOOL_FRAME):
            raise ValueError(f"PinocchioModel: no frame {TOOL_FRAME!r}")
        if payload is not None and payload.enabled:
            _add_payload(model, model.getFrameId(TOOL_FRAME), payload)
        self._model = model
        self._data = model.createData()
        self._tool = model.getFrameId(TOOL_FRAME)
        self._zero = np.zeros(6)
        self._offsets = _offsets(joint_offsets)

    @classmethod
    def with_errors(cls, mass_scale=1.0, inertia_scale=None,
                    link_scales=None, joint_offsets=None, payload=None):
        """The model of ``model.make_controller_plant``'s arguments (the
        same URDF text and ``payload``), with ``joint_offsets``."""
        return cls(controller_urdf(mass_scale, inertia_scale, link_scales),
                   joint_offsets, payload)

    def _read(self, q):
        return q if self._offsets is None else q + self._offsets

    def tool_kinematics(self, q, v):
        model, data = self._model, self._data
        pin.forwardKinematics(model, data, self._read(q), v, self._zero)
        pin.computeJointJacobians(model, data)
        J = pin.getFrameJacobian(model, data, self._tool, pin.LOCAL)
        # LOCAL frame acceleration at q̈ = 0: the derivative of the body
        # twist's components, i.e. J̇q̇ as the controller needs it.
        bias = pin.getFrameAcceleration(model, data, self._tool, pin.LOCAL)
        return J[_SWAP], np.concatenate((bias.angular, bias.linear))

    def inverse_dynamics(self, q, v, vdot):
        return pin.rnea(self._model, self._data, self._read(q), v, vdot)

    def gravity_forces(self, q):
        return -pin.computeGeneralizedGravity(self._model, self._data,
                                              self._read(q))

    def mass_matrix(self, q):
        M = pin.crba(self._model, self._data, self._read(q))
        return np.triu(M) + np.triu(M, 1).T


class DrakeModel(ControllerModel):
    """The controller's model computed by its Drake plant (the reference).

    Args:
        plant: the controller's finalized plant (``model.
            make_controller_plant``).
        arm: the arm's handles in ``plant``.
        joint_offsets: as ``PinocchioModel``'s.
    """

    def __init__(self, plant, arm, joint_offsets=None):
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._forces = MultibodyForces(plant)
        self._W = plant.world_frame()
        self._T = arm.tool_frame
        self._origin = np.zeros(3)
        self._offsets = _offsets(joint_offsets)

    def _set(self, q, v=None):
        plant, context = self._plant, self._context
        q = q if self._offsets is None else q + self._offsets
        if v is None:
            plant.SetPositions(context, q)
        else:
            plant.SetPositionsAndVelocities(context, np.concatenate((q, v)))
        return context

    def tool_kinematics(self, q, v):
        context = self._set(q, v)
        J = self._plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, self._T, self._origin, self._W,
            self._T)
        w0, w1, w2, v0, v1, v2 = J @ v
        bias = self._plant.CalcBiasSpatialAcceleration(
            context, JacobianWrtVariable.kV, self._T, self._origin, self._W,
            self._T).get_coeffs()
        bias[3] -= w1 * v2 - w2 * v1
        bias[4] -= w2 * v0 - w0 * v2
        bias[5] -= w0 * v1 - w1 * v0
        return J, bias

    def inverse_dynamics(self, q, v, vdot):
        context = self._set(q, v)
        self._plant.CalcForceElementsContribution(context, self._forces)
        return self._plant.CalcInverseDynamics(context, vdot, self._forces)

    def gravity_forces(self, q):
        return self._plant.CalcGravityGeneralizedForces(self._set(q))

    def mass_matrix(self, q):
        return self._plant.CalcMassMatrix(self._set(q))


__all__ = ["ControllerModel", "DrakeModel", "PinocchioModel"]
