"""The PayloadWeighing block: the load at the tool weighed from the lift
and tilt cylinders' pressures at rest, and the torque that carries it
(docs/arm.md §6, "Weighed at rest").

A loader crane's load-moment system weighs what hangs at the tool from
the boom cylinders' pressures before the lift; the crane's valves hold
the load meanwhile. Here the run starts at rest with the load held by the
pressures (``diagram.set_actuation_state``), so at the first encoder
sample, with the arm still, the torque each cylinder holds,

    τ_i = (p_A A_A − p_B A_B)·∂x/∂q_i,   i = lift, tilt,

balances the model's gravity and an unknown point load Δm at the tool
point T:  τ_i + G_i(q) + Δm·(J_Tᵀ g)_i = 0,  G the model's gravity
generalized forces, J_T the translational Jacobian of T in W, g gravity.
The cylinders' friction is left out: at rest the sliding friction is
zero and the presliding (bristle) force, which the pressures need not
carry, is unknown (about 1 % of the tilt's load, docs/arm.md §6); a
friction model evaluated at the encoders' noisy speed would read full
Coulomb friction instead. The least-squares Δm of the two (lift and tilt)
is kept from then on, and
the block adds to the controller's torque demand what carries it,

    τ_Δ(q) = −Δm·J_T(q)ᵀ g,

at the encoders' angles through the same model: gravity compensation for
the load the model lacks, for the joint hold before engagement and for
the law after it. Δm also absorbs the model's own mass error (the weighing
is a calibration of the load moment at rest); the load's inertia stays
unknown to the law.
"""

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import EventStatus, LeafSystem

from drake_vio.actuation.cylinder import CylinderModel
from drake_vio.arm import Arm
from drake_vio.scratch import declare_scratch
from drake_vio.validation import require_positive, require_shape


class PayloadWeighing(LeafSystem):
    """Δm from the pressures at the first encoder sample, then
    τ_Δ(q) = −Δm·J_T(q)ᵀ g (module docstring).

    Input ports:
        ``joint_state``: encoder [q; q̇] of the six actuated joints (12).
        ``pressures``: the measured [p_A, p_B] of each cylinder, in
            ``cylinders`` order [Pa] (4).

    Output ports:
        ``torque``: τ_Δ (6), zeros until the load is weighed.
        ``payload_kg``: Δm [kg] (1), 0 until weighed.

    State: discrete [weighed (0 / 1), Δm], updated every ``period_s``
    until the first finite encoder sample.

    Args:
        model_plant: the controller's model, finalized (without the load).
        arm: the arm's handles in ``model_plant``.
        cylinders: ((joint name, ``CylinderModel``), …) of the cylinders
            that weigh.
        period_s: the update period (the control period) [s].
        joint_offsets: the model's zero-position errors [rad] (6); None =
            none.
    """

    def __init__(self, model_plant: MultibodyPlant, arm: Arm, cylinders,
                 period_s, joint_offsets=None):
        super().__init__()
        if not model_plant.is_finalized():
            raise ValueError("PayloadWeighing needs a finalized model")
        self._plant = model_plant
        self._W = model_plant.world_frame()
        self._T = arm.tool_frame
        n = len(arm.joints)
        self._n = n
        names = [j.name() for j in arm.joints]
        self._q_index = np.array([j.position_start() for j in arm.joints])
        self._v_index = np.array([j.velocity_start() for j in arm.joints])
        self._cylinders = [(names.index(name), model)
                           for name, model in cylinders]
        if not self._cylinders or not all(
                isinstance(m, CylinderModel) for _, m in self._cylinders):
            raise ValueError("PayloadWeighing needs at least one "
                             "(joint name, CylinderModel)")
        self._offsets = (np.zeros(n) if joint_offsets is None else
                         require_shape("PayloadWeighing joint_offsets",
                                       joint_offsets, (n,)))
        self._g = model_plant.gravity_field().gravity_vector()
        self._context = declare_scratch(
            self, "model context", model_plant.CreateDefaultContext)
        self._joint_state = self.DeclareVectorInputPort("joint_state", 2 * n)
        self._pressures = self.DeclareVectorInputPort(
            "pressures", 2 * len(self._cylinders))
        self._state = self.DeclareDiscreteState(2)
        self.DeclarePeriodicDiscreteUpdateEvent(
            require_positive("PayloadWeighing period_s", period_s), 0.0,
            self._update)
        self.DeclareVectorOutputPort(
            "torque", n, self._calc_torque,
            prerequisites_of_calc={self._joint_state.ticket(),
                                   self.all_state_ticket()})
        self.DeclareVectorOutputPort(
            "payload_kg", 1, lambda context, out: out.SetAtIndex(
                0, context.get_discrete_state(self._state).value()[1]),
            prerequisites_of_calc={self.all_state_ticket()})

    def _posed(self, context, q):
        """The model's context at the model's angles ``q`` (the encoders
        plus the offsets)."""
        plant = self._plant
        plant_context = self._context.Eval(context)
        positions = plant.GetPositions(plant_context)
        positions[self._q_index] = q
        plant.SetPositions(plant_context, positions)
        return plant_context

    def _load_gravity(self, plant_context):
        """J_T(q)ᵀ g in the model's velocity order at ``plant_context``."""
        J = self._plant.CalcJacobianTranslationalVelocity(
            plant_context, JacobianWrtVariable.kV, self._T, np.zeros(3),
            self._W, self._W)
        return self._g @ J

    def weigh(self, context, q, pressures):
        """Δm [kg] for the model angles ``q`` and the cylinders'
        ``pressures``, at rest (module docstring): the least-squares point
        load at T that the held torques carry beyond the model's
        gravity."""
        plant_context = self._posed(context, q)
        a = self._load_gravity(plant_context)
        G = self._plant.CalcGravityGeneralizedForces(plant_context)
        num = den = 0.0
        for c, (k, model) in enumerate(self._cylinders):
            lever = model.lever(float(q[k]))
            force = model.pressure_force(float(pressures[2 * c]),
                                         float(pressures[2 * c + 1]))
            i = self._v_index[k]
            num += a[i] * (force * lever + G[i])
            den += a[i] * a[i]
        return -num / den

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).value().copy()
        if not x[0]:
            joint_state = self._joint_state.Eval(context)
            pressures = self._pressures.Eval(context)
            # (Not finite: the encoders' first sample is still to come.)
            if math.isfinite(joint_state.sum() + pressures.sum()):
                q = joint_state[:self._n] + self._offsets
                x = [1.0, self.weigh(context, q, pressures)]
        discrete_state.set_value(self._state, x)
        return EventStatus.Succeeded()

    def _calc_torque(self, context, output):
        weighed, load = context.get_discrete_state(self._state).value()
        if not weighed:
            output.SetFromVector(np.zeros(self._n))
            return
        joint_state = self._joint_state.Eval(context)
        a = self._load_gravity(self._posed(
            context, joint_state[:self._n] + self._offsets))
        output.SetFromVector(-load * a[self._v_index])
