"""The CompensatedEncoderPose block: the encoders plus the jib's
load-dependent deflection, from the tilt cylinder's chamber pressures
(docs/arm.md §7).

A loader crane's own control system corrects its tip position for the
booms' bending under load from its cylinders' pressure sensors: the load
moment the pressures reveal, times a compliance from a one-time
calibration. This is that scheme for the lumped jib of docs/arm.md §5
(the scenario's ``loop.feedback: proprioceptive_compensated``). Quasi-
statically, with an unknown load Δm at the tool (the payload the model
does not carry, ``loop.calibration.payload_known`` false):

    τ_tilt = −G_tilt(q, θ) − Δm·J_tilt·g          (the tilt cylinder holds),
    θ = c·(G_flex(q, θ) + Δm·J_flex·g)           (the jib's spring holds),

with G the model's gravity generalized forces, J the translational
Jacobian of the tool point T in W (its tilt and jib columns), g the
gravity vector, τ_tilt the tilt torque the pressures give, (p_A A_A −
p_B A_B − F_friction(ẋ))·∂x/∂q, and c the calibrated compliance. The first
gives Δm, the second θ (a fixed point, solved in ``ITERATIONS`` rounds
from θ = 0; the sag is small). The pose is then the model's forward
kinematics with the jib bent by θ,

    X_WS = X_WT(q + offsets, θ) · X_ST⁻¹,

as ``EncoderPose`` computes it for the rigid model. The model is the
controller's (its mass and link errors, and the payload if known), split
at the calibrated hinge (``model.make_controller_plant(flex_at=…)``). The
pressures reach it through a low-pass filter (the diagram's
``deflection_pressure_filter``, ``PRESSURE_FILTER_S``), which keeps the
jib's ringing and the arm's accelerations out of the load estimate.
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from drake_vio.actuation.cylinder import CylinderModel
from drake_vio.arm import Arm
from drake_vio.scratch import declare_scratch
from drake_vio.validation import require_positive, require_shape

ITERATIONS = 3
"""Rounds of the θ fixed point: the contraction factor is about the sag
(≤ 0.04 rad with 500 kg), so 3 rounds leave ≤ 1e-4 of it [D]."""
PRESSURE_FILTER_S = 0.25
"""The pressure filter's time constant: its gain at the jib's 4 Hz mode is
0.16, and its lag along the square (5 s a side) costs the load estimate a
few kilograms [A]."""


class CompensatedEncoderPose(LeafSystem):
    """X_WS of the encoder angles and the pressures through the
    controller's flexible model (module docstring).

    Input ports:
        ``joint_state``: encoder [q; q̇] of the six actuated joints (12).
        ``pressures``: the tilt cylinder's filtered [p_A, p_B] [Pa] (2).

    Output ports:
        ``pose``: RigidTransform X_WS.
        ``deflection``: [θ, Δm]: the jib's estimated deflection [rad] and
            the load the pressures reveal beyond the model's [kg].

    Args:
        model_plant: the controller's model split at the jib's hinge (its
            ``arm.flex_joint`` set), finalized, without a spring.
        arm: the arm's handles in ``model_plant``.
        X_ST: the controller's pose of T in the IMU frame S.
        tilt: the tilt cylinder's ``CylinderModel`` (areas, loop,
            friction).
        compliance_rad_per_nm: c, the jib's calibrated compliance.
        joint_offsets: the model's zero-position errors [rad] (6); None =
            none.
    """

    def __init__(self, model_plant: MultibodyPlant, arm: Arm,
                 X_ST: RigidTransform, tilt: CylinderModel,
                 compliance_rad_per_nm, joint_offsets=None):
        super().__init__()
        plant = model_plant
        if not plant.is_finalized() or arm.flex_joint is None:
            raise ValueError("CompensatedEncoderPose needs a finalized "
                             "model with the jib's compliant joint")
        self._plant = plant
        self._W = plant.world_frame()
        self._T = arm.tool_frame
        self._X_TS = RigidTransform(X_ST).inverse()
        self._tilt = tilt
        self._c = require_positive("CompensatedEncoderPose compliance",
                                   compliance_rad_per_nm)
        n = len(arm.joints)
        self._n = n
        self._q_index = np.array([j.position_start() for j in arm.joints])
        self._flex_q = arm.flex_joint.position_start()
        self._flex_v = arm.flex_joint.velocity_start()
        tilt_joint = plant.GetJointByName("tilt", arm.model_instance)
        self._tilt_v = tilt_joint.velocity_start()
        self._tilt_k = [j.name() for j in arm.joints].index("tilt")
        self._offsets = (np.zeros(n) if joint_offsets is None else
                         require_shape("CompensatedEncoderPose "
                                       "joint_offsets", joint_offsets, (n,)))
        self._g = plant.gravity_field().gravity_vector()
        self._plant_context = declare_scratch(
            self, "model context", plant.CreateDefaultContext)
        self._joint_state = self.DeclareVectorInputPort("joint_state", 2 * n)
        self._pressures = self.DeclareVectorInputPort("pressures", 2)
        inputs = {self._joint_state.ticket(), self._pressures.ticket()}
        self.DeclareAbstractOutputPort(
            "pose", lambda: AbstractValue.Make(RigidTransform()),
            self._calc_pose, prerequisites_of_calc=inputs)
        self.DeclareVectorOutputPort(
            "deflection", 2, self._calc_deflection,
            prerequisites_of_calc=inputs)

    def tilt_torque(self, q_tilt, qdot_tilt, p_a, p_b):
        """The tilt torque the pressures give [N·m]: the pressure force less
        the cylinder's friction model at the piston's speed, times the
        lever."""
        m = self._tilt
        lever = m.lever(q_tilt)
        force = m.pressure_force(p_a, p_b) - m.friction(lever * qdot_tilt)
        return force * lever

    def solve(self, context, q, tau_tilt):
        """(θ, Δm, the model's plant positions) for the six model angles
        ``q`` and the tilt torque ``tau_tilt`` (module docstring)."""
        plant = self._plant
        positions = np.zeros(plant.num_positions())
        positions[self._q_index] = q
        theta = load = 0.0
        for _ in range(ITERATIONS):
            positions[self._flex_q] = theta
            plant.SetPositions(context, positions)
            G = plant.CalcGravityGeneralizedForces(context)
            J = plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, self._T, np.zeros(3),
                self._W, self._W)
            Jg = self._g @ J
            load = -(tau_tilt + G[self._tilt_v]) / Jg[self._tilt_v]
            theta = self._c * (G[self._flex_v] + load * Jg[self._flex_v])
        positions[self._flex_q] = theta
        return theta, load, positions

    def _evaluate(self, context):
        x = self._joint_state.Eval(context)
        pressures = self._pressures.Eval(context)
        if not math.isfinite(x.sum() + pressures.sum()):
            raise RuntimeError(
                "CompensatedEncoderPose: the joint_state or pressures input "
                "is not finite (a sampled encoder before its first sample, "
                "or a diverged simulation)")
        q = x[:self._n] + self._offsets
        k = self._tilt_k
        tau = self.tilt_torque(float(q[k]), float(x[self._n + k]),
                               float(pressures[0]), float(pressures[1]))
        plant_context = self._plant_context.Eval(context)
        theta, load, positions = self.solve(plant_context, q, tau)
        self._plant.SetPositions(plant_context, positions)
        return theta, load, plant_context

    def _calc_pose(self, context, output):
        _, _, plant_context = self._evaluate(context)
        output.set_value(self._plant.CalcRelativeTransform(
            plant_context, self._W, self._T).multiply(self._X_TS))

    def _calc_deflection(self, context, output):
        theta, load, _ = self._evaluate(context)
        output.SetFromVector([theta, load])
