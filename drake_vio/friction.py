"""Joint friction of the arm: its parameters, its formula and its block.

F(q̇) = F_C·tanh(q̇/ε) + b·q̇ per joint, applied to the plant as −F(q̇)
(``Friction``) and compensated by the controller (docs/controller.md;
``FrictionCompensation``). ``friction_torque`` is the numpy reference,
``friction_torque_floats`` the float kernel both run.
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import LeafSystem

from drake_vio.arm import JOINT_NAMES
from drake_vio.validation import (
    require_nonnegative,
    require_positive,
    require_shape,
)

# Joint-level friction (see the URDF comment and docs/arm.md §2).
_DEFAULT_COULOMB = (500.0, 1300.0, 1300.0, 50.0, 50.0, 20.0)  # N·m
_DEFAULT_VISCOUS = (200.0, 330.0, 330.0, 20.0, 20.0, 10.0)  # N·m·s/rad


@dataclass
class FrictionParams:
    """Joint friction F(q̇) = F_C·tanh(q̇/ε) + b·q̇, per joint.

    The defaults are the design table's values: lift/tilt [D] from the
    crane's cylinder friction, the others [A].

    Attributes:
        coulomb: Coulomb friction F_C per joint [N·m], >= 0.
        viscous: Viscous friction b per joint [N·m·s/rad], >= 0.
        epsilon: Velocity scale ε of the tanh smoothing [rad/s], > 0.
    """

    coulomb: list[float] = field(
        default_factory=lambda: list(_DEFAULT_COULOMB))
    viscous: list[float] = field(
        default_factory=lambda: list(_DEFAULT_VISCOUS))
    epsilon: float = 0.02

    def __post_init__(self):
        self.validate()

    def validate(self, num_joints: int = len(JOINT_NAMES),
                 prefix: str = "FrictionParams") -> None:
        """Checks shapes, finiteness and signs.

        Args:
            num_joints: The expected number of per-joint values.
            prefix: The name of these parameters in error messages.

        Raises:
            ValueError: Naming the first offending field.
        """
        for name in ("coulomb", "viscous"):
            require_nonnegative(f"{prefix}.{name}", require_shape(
                f"{prefix}.{name}", getattr(self, name), (num_joints,)))
        require_positive(f"{prefix}.epsilon", self.epsilon)


def default_friction() -> FrictionParams:
    """Returns the design table's joint friction values."""
    return FrictionParams()


def friction_torque(v: np.ndarray, params: FrictionParams) -> np.ndarray:
    """The reference: the friction magnitude F(v) = F_C·tanh(v/ε) + b·v.

    It has the sign of v; the generalized force friction applies to the
    joints is its negative. Does not validate ``params``.

    Args:
        v: Joint velocities [rad/s], shape (..., num_joints).
        params: Friction coefficients.

    Returns:
        Friction torques [N·m], the shape of ``v``.
    """
    v = np.asarray(v, dtype=float)
    return (np.asarray(params.coulomb, dtype=float)
            * np.tanh(v / float(params.epsilon))
            + np.asarray(params.viscous, dtype=float) * v)


def friction_torque_floats(v, coulomb, viscous, epsilon):
    """The kernel: ``friction_torque`` of one velocity vector on plain
    floats (the integrator's hot path; tests/test_arm.py checks it against
    the reference): v, coulomb, viscous sequences of floats."""
    return [c * math.tanh(x / epsilon) + b * x
            for x, c, b in zip(v, coulomb, viscous, strict=True)]


class FrictionCompensation:
    """F̂(q̇) = F_C tanh(q̇/ε_c) + b q̇ on floats
    (``friction_torque_floats``), what the task-space controller adds to
    the law's torque and to the joint hold's (docs/controller.md,
    "Friction compensation").

    Args:
        params: a ``friction.FrictionParams`` (the controller's
            ``compensated_friction()``), or None for no compensation.
    """

    def __init__(self, params):
        self._floats = None
        if params is not None:
            self._floats = ([float(c) for c in params.coulomb],
                            [float(b) for b in params.viscous],
                            float(params.epsilon))

    def __call__(self, v):
        """F̂ at the joint velocities v (an array), or 0.0 without
        compensation."""
        if self._floats is None:
            return 0.0
        return np.array(friction_torque_floats(v.tolist(), *self._floats))


class Friction(LeafSystem):
    """Joint friction of the arm as an applied generalized force.

    Input ``state``: the arm's state [q; v] (connect
    ``plant.get_state_output_port(arm.model_instance)``).

    Output ``generalized_force``: −F(v) in the arm's velocity slots and zero
    elsewhere, sized ``plant.num_velocities()`` (connect to
    ``plant.get_applied_generalized_force_input_port()``). The output
    depends only on the input (no state), so it adds no algebraic loop:
    the plant's state output has no direct feedthrough.
    """

    def __init__(self, plant: MultibodyPlant,
                 model_instance: ModelInstanceIndex,
                 params: FrictionParams | None = None, joints=None):
        """Constructs the friction system.

        Args:
            plant: The finalized plant holding the arm (read here only;
                no reference is kept).
            model_instance: The arm's model instance.
            params: Friction coefficients; ``default_friction()`` if None.
            joints: None (every joint of ``model_instance``), or the
                single-DOF joints the friction acts on; the ``state`` input
                is then their [q; v] (on a flexible arm, the six actuated
                joints: the compliant joint has its own damping,
                docs/arm.md §5).

        Raises:
            ValueError: If ``params`` is malformed.
        """
        super().__init__()
        if params is None:
            params = default_friction()
        if joints is None:
            nq = plant.num_positions(model_instance)
            nv = plant.num_velocities(model_instance)
        else:
            nq = nv = len(joints)
        params.validate(num_joints=nv)
        self._nq = nq
        self._coulomb = [float(c) for c in params.coulomb]
        self._viscous = [float(b) for b in params.viscous]
        self._epsilon = float(params.epsilon)
        self._num_velocities = plant.num_velocities()
        if joints is None:
            self._v_index = plant.GetVelocitiesFromArray(
                model_instance,
                np.arange(self._num_velocities, dtype=float)).astype(int)
        else:
            self._v_index = np.array([j.velocity_start() for j in joints])
        self._whole_plant = np.array_equal(self._v_index,
                                           np.arange(self._num_velocities))
        self._state = self.DeclareVectorInputPort("state", nq + nv)
        self.DeclareVectorOutputPort(
            "generalized_force", self._num_velocities,
            self._calc_generalized_force,
            prerequisites_of_calc={self._state.ticket()})

    def _calc_generalized_force(self, context, output):
        v = self._state.Eval(context)[self._nq:].tolist()
        force = friction_torque_floats(v, self._coulomb, self._viscous,
                                       self._epsilon)
        if self._whole_plant:
            output.SetFromVector([-f for f in force])
            return
        tau = np.zeros(self._num_velocities)
        tau[self._v_index] = np.negative(force)
        output.SetFromVector(tau)
