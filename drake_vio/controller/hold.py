"""The joint-space hold: the torque the task-space controller applies
before it engages and after a fallback (docs/controller.md, "Start-up"
and "The joint hold"),

    τ = −τ_g(q) + K_p (q_hold − q) − K_d q̇ + F̂(q̇),

τ_g the generalized gravity force of the controller's own model at its
reading of q (the encoders plus its joint-offset errors, docs/controller.md
"Model errors and feedback"), K_p, K_d per-joint gains, F̂ the friction
compensation the law uses too (``friction.FrictionCompensation``;
docs/controller.md "Friction compensation"). Before the first encoder
sample there is no q_hold and the stiffness term is left out.

Why Drake's ``JointStiffnessController`` is not used (docs/controller.md,
"The joint hold"): it computes τ = ID(q, q̇, 0) − C(q, q̇)q̇ +
(K_p(q_d − q) + K_d(v_d − q̇)), which equals the hold without F̂ only to
round-off (the Coriolis term computed and subtracted, the two gain terms
summed before they are added), reads q once where the controller's model
reads q plus its joint offsets for τ_g but the stiffness acts on the
encoder q, and has no friction compensation.

Why a class the controller calls, not a block of its own: the sampled
controller computes the held torque inside its update, with the q_hold
the same update has just set (at t = 0 and at each fallback); a block fed
by the controller's state would see the q_hold before the update, and the
controller's torque output would need a switch between the law and the
hold. So the hold is this unit, with its own tests
(tests/test_joint_hold.py), and the controller keeps one torque output.
"""

import numpy as np

# Joint-space hold gains [N·m/rad, N·m·s/rad], slew … tool_roll: ω_n ≈ 5-9
# rad/s, ζ ≈ 0.6-0.9 with the arm's mass matrix near the square.
HOLD_KP = (4.0e4, 4.0e4, 2.0e4, 500.0, 500.0, 50.0)
HOLD_KD = (1.0e4, 1.0e4, 5.0e3, 100.0, 100.0, 10.0)


class JointHold:
    """τ = −τ_g(q) + K_p (q_hold − q) − K_d q̇ + F̂(q̇) (module docstring).

    Args:
        plant: the controller's finalized plant (its gravity is τ_g).
        kp, kd: per-joint gains K_p [N·m/rad], K_d [N·m·s/rad].
        friction: F̂, a callable of q̇ (``friction.FrictionCompensation``).
    """

    def __init__(self, plant, kp, kd, friction):
        self._plant = plant
        self._kp = np.array(kp, dtype=float)
        self._kd = np.array(kd, dtype=float)
        self._friction = friction

    def torque(self, plant_context, q, v, q_hold):
        """The hold's τ (nv).

        Args:
            plant_context: the plant's context at the model's reading of
                the joints (τ_g is evaluated there).
            q, v: the encoder positions and velocities (arrays).
            q_hold: the hold configuration (a sequence), or None before
                the first encoder sample (no stiffness term).
        """
        return self.torque_from(
            self._plant.CalcGravityGeneralizedForces(plant_context), q, v,
            q_hold)

    def torque_from(self, tau_g, q, v, q_hold):
        """The hold's τ (nv) for the gravity force ``tau_g`` of the model
        at its reading of the joints (the rest as ``torque``'s)."""
        tau = -tau_g
        if q_hold is not None:
            tau += self._kp * (np.asarray(q_hold) - q)
        return tau - self._kd * v + self._friction(v)
