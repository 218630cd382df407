"""Integral action for the task-space law, as a reference offset
(docs/controller.md, "Integral action"; not the paper's).

The hybrid law (docs/math.md §3) is a PD law on SE(3) with feedforward:
it has no integral action, so a constant disturbance it does not model —
the controller model's mass error, the cylinders' friction, or the sag of
a flexible jib the model does not have — leaves a constant tracking
error, k4-stiff: Δp ≈ F/k4 in acceleration units. With the bandwidth the
law may have on a flexible jib (docs/evidence.md, "The flexible jib"),
that offset is the tracking error.

This block adds the integral outside the law, by moving its reference:
the law is given the desired pose X_WTd' = (R_d, p_d + r) with

    ṙ = −k_I (p_WT − p_WTd),

the tool's position error against the *path* (p_WT from the pose the law
acts on, the estimate or the encoders' forward kinematics), so that at
rest r = −(the law's offset) and the tool sits on the path. The law, its
jumps and its global convergence (docs/math.md §3.5) are untouched: it
tracks a reference that moves slowly (|ṙ| ≤ k_I · ``window_m``), whose
body twist the block also corrects, z_d' = z_d + [0; R_dᵀ ṙ]. What the
offset converges to depends on the pose the law acts on: the estimate
sees the real tool, the encoders see the rigid model's, which is why the
same block helps visual-inertial feedback and cannot help proprioceptive
feedback with a jib the model lacks.

Anti-windup: r integrates only while the controller is engaged (its
``mode`` output's fourth entry) and the error is below ``window_m``
(conditional integration: the transition from the engagement pose and a
fallback do not wind it up); |r| is clamped to ``limit_m``; r restarts at
0 whenever the controller is not engaged.

One discrete update at the control period h, forward Euler: r⁺ = clamp(r
+ h ṙ). The state is [r (3); ṙ (3)] (ṙ held for the twist correction).
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import (
    EventStatus,
    LeafSystem,
    ValueProducer,
)

from drake_vio.lie import so3_exp, so3_log
from drake_vio.validation import (
    require_nonnegative,
    require_positive,
    require_shape,
)

# The controller's ``mode`` output: [θ, j, jump count, engaged, fallbacks].
_ENGAGED = 3


class TaskSpaceIntegral(LeafSystem):
    """The reference offset of the module docstring.

    Input ports:
        ``desired_pose``: RigidTransform X_WTd (the path).
        ``desired_twist``: z_d (6) of the path.
        ``desired_twist_rate``: ż_d (6) of the path.
        ``pose``: RigidTransform X_WS, the pose the law acts on.
        ``controller_mode``: the controller's ``mode`` output (5).

    Output ports:
        ``desired_pose``: X_WTd' = (R_d exp(ρ), p_d + r).
        ``desired_twist``: z_d' = [E ω_d + ρ̇; E (v_d + R_dᵀ ṙ)], E =
            exp(ρ)ᵀ (first order in ρ̇: ρ changes slowly).
        ``desired_twist_rate``: ż_d' = [E ω̇_d; E v̇_d].
        ``offset``: [r (3) [m]; ρ (3) [rad]].

    Args:
        X_ST: the tool frame T in the IMU frame S (the controller's).
        config: IntegralConfig (k_i, k_i_attitude, windows, limits).
        period_s: the control period h.
    """

    def __init__(self, X_ST: RigidTransform, config, period_s):
        super().__init__()
        self._X_ST = X_ST
        self._k = (float(config.k_i), float(config.k_i_attitude))
        self._window = (float(config.window_m), float(config.window_rad))
        self._limit = (float(config.limit_m), float(config.limit_rad))
        self._h = float(period_s)
        self._desired_pose = self.DeclareAbstractInputPort(
            "desired_pose", AbstractValue.Make(RigidTransform()))
        self._desired_twist = self.DeclareVectorInputPort(
            "desired_twist", 6)
        self._desired_twist_rate = self.DeclareVectorInputPort(
            "desired_twist_rate", 6)
        self._pose = self.DeclareAbstractInputPort(
            "pose", AbstractValue.Make(RigidTransform()))
        self._mode = self.DeclareVectorInputPort("controller_mode", 5)
        # [r; ρ; ṙ; ρ̇]
        self._state = self.DeclareDiscreteState(12)
        self.DeclarePeriodicDiscreteUpdateEvent(
            self._h, 0.0, self._update)
        state = {self.discrete_state_ticket(self._state)}
        # exp(ρ), once per state for the three outputs that turn by it.
        self._turn = self.DeclareCacheEntry(
            "turn", ValueProducer(
                allocate=lambda: AbstractValue.Make(np.eye(3)),
                calc=lambda c, value: value.set_value(so3_exp(
                    c.get_discrete_state(self._state).value()[3:6]))),
            prerequisites_of_calc=state)
        self.DeclareAbstractOutputPort(
            "desired_pose", lambda: AbstractValue.Make(RigidTransform()),
            self._calc_pose,
            prerequisites_of_calc=state | {self._desired_pose.ticket()})
        self.DeclareVectorOutputPort(
            "desired_twist", 6, self._calc_twist,
            prerequisites_of_calc=state | {
                self._desired_pose.ticket(), self._desired_twist.ticket()})
        self.DeclareVectorOutputPort(
            "desired_twist_rate", 6, self._calc_twist_rate,
            prerequisites_of_calc=state | {
                self._desired_twist_rate.ticket()})
        self.DeclareVectorOutputPort(
            "offset", 6,
            lambda c, out: out.SetFromVector(
                c.get_discrete_state(self._state).value()[:6]),
            prerequisites_of_calc=state)

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).value()
        offsets, rates = [x[0:3], x[3:6]], [np.zeros(3), np.zeros(3)]
        if self._mode.Eval(context)[_ENGAGED] < 0.5:
            offsets = [np.zeros(3), np.zeros(3)]
        else:
            X_WTd = self._desired_pose.Eval(context)
            X_WT = self._pose.Eval(context).multiply(self._X_ST)
            errors = (X_WT.translation() - X_WTd.translation(),
                      so3_log(X_WTd.rotation().matrix().T
                              @ X_WT.rotation().matrix()))
            if not math.isfinite(errors[0].sum() + errors[1].sum()):
                raise RuntimeError(
                    "TaskSpaceIntegral: the tool's pose is not finite")
            for i, error in enumerate(errors):
                if self._k[i] > 0.0 and error @ error < self._window[i] ** 2:
                    rates[i] = -self._k[i] * error
                    offset = offsets[i] + self._h * rates[i]
                    norm = math.sqrt(offset @ offset)
                    if norm > self._limit[i]:
                        offset = offset * (self._limit[i] / norm)
                    offsets[i] = offset
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate(offsets + rates))
        return EventStatus.Succeeded()

    def _E(self, context):
        """exp(ρ)ᵀ."""
        return self._turn.Eval(context).T

    def _calc_pose(self, context, output):
        X_WTd = self._desired_pose.Eval(context)
        x = context.get_discrete_state(self._state).value()
        output.set_value(RigidTransform(
            RotationMatrix(X_WTd.rotation().matrix()
                           @ self._turn.Eval(context)),
            X_WTd.translation() + x[0:3]))

    def _calc_twist(self, context, output):
        z_d = np.array(self._desired_twist.Eval(context))
        x = context.get_discrete_state(self._state).value()
        R_WTd = self._desired_pose.Eval(context).rotation().matrix()
        E = self._E(context)
        output.SetFromVector(np.concatenate([
            E @ z_d[:3] + x[9:12], E @ (z_d[3:] + R_WTd.T @ x[6:9])]))

    def _calc_twist_rate(self, context, output):
        zdot_d = np.array(self._desired_twist_rate.Eval(context))
        E = self._E(context)
        output.SetFromVector(np.concatenate([E @ zdot_d[:3],
                                             E @ zdot_d[3:]]))


@dataclass
class IntegralConfig:
    """The scenario's ``controller.integral`` (module docstring): off
    (``k_i: 0``, the paper's law) by default.

    Attributes:
        k_i: k_I of the position [1/s]; 0 = none.
        window_m: conditional integration: only while the tool's position
            error is below this [m].
        limit_m: the largest offset |r| [m].
        k_i_attitude, window_rad, limit_rad: the same for the attitude
            (ρ̇ = −k_I,R log(R_dᵀR), |ρ| ≤ ``limit_rad``). The block is in
            the loop when either gain is > 0.
    """

    k_i: float = 0.0
    window_m: float = 0.1
    limit_m: float = 0.1
    k_i_attitude: float = 0.0
    window_rad: float = 0.2
    limit_rad: float = 0.2

    @property
    def enabled(self):
        return self.k_i > 0.0 or self.k_i_attitude > 0.0

    def validate(self, prefix="controller.integral"):
        """Raises ValueError naming the first bad field; returns ``self``."""
        require_nonnegative(f"{prefix}.k_i", require_shape(
            f"{prefix}.k_i", self.k_i, ()))
        require_nonnegative(f"{prefix}.k_i_attitude", require_shape(
            f"{prefix}.k_i_attitude", self.k_i_attitude, ()))
        for name in ("window_m", "limit_m", "window_rad", "limit_rad"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        return self
