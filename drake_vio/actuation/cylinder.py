"""A valve-cylinder pair: the spool, the orifices, the chambers, the piston
(docs/hydraulics.md §2-§4 and docs/math.md §8).

``HydraulicCylinder`` is the block. Its continuous state is [u, u̇, p_A,
p_B]: the normalised spool position and speed, and the two chamber
pressures in bar (bar, so that the state's entries have the size of the
arm's and an error-controlled integrator weighs them alike), and with the
Zhu–Piedboeuf friction [z/z_ss, v̄ in mm/s], its bristle state and
filtered speed. Its ports speak SI units (Pa, m, N).

The equations (``CylinderModel``, on plain floats; the block's hot path):

* spool: ü = ω²(u_c − u) − 2ζω·u̇ with u_c = clip(u_cmd, ±1), a linear
  filter of the command, which the force loop limits in range and rate
  before it (as Petrović & Mattila's saturation and rate limiter before
  the spool's transfer function); the spool's opening is u clipped at its
  stops, ±1, less the overlap (``valve.deadband``);
* orifices, per edge: Q = c·u·f(Δp), f(Δp) = Δp/(Δp² + Δp_L²)^¼ (√Δp
  turbulent flow, linear below Δp_L); for u ≥ 0 supply → A and B → return,
  for u < 0 supply → B and A → return; options (docs/hydraulics.md §3a):
  the meter-in drop held at a compensator's margin, a counterbalance valve
  gating the flow out of A, a pump flow limit on the meter-in flow;
* relief (chamber → return) above p_relief and make-up (return →
  chamber): a check valve from the return line that opens below p_R −
  Δp_crack (``makeup: return_line``, the default) or the old floor at
  p_cav (``makeup: cavitation_floor``), each k·(overpressure);
* chambers: ṗ_A = β/V_A·(Q_A − A_A ẋ), ṗ_B = β/V_B·(Q_B + A_B ẋ), V_A =
  V0_A + A_A x, V_B = V0_B + A_B (s − x);
* piston: F = p_A A_A − p_B A_B − F_f + F_stop, with the stroke x(q) and
  ẋ = ∂x/∂q·q̇ from the loop (``geometry``); the joint receives τ =
  F·∂x/∂q;
* friction F_f (``config.CylinderFriction``): Zhu–Piedboeuf, (1 − L)·(F_C
  clip(z/z_ss, ±1) + φ_v b ẋ) with ż = ẋ − |ẋ| z/z_ss, L = 1/(1 +
  (δ₁v̄)³), dv̄/dt = ω_f(|ẋ| − v̄); or F_C tanh(ẋ/ε) + b ẋ.
"""

import math

from pydrake.systems.framework import BasicVector, LeafSystem

from drake_vio.actuation.config import BAR, ActuationConfig
from drake_vio.actuation.geometry import (
    lever_arm,
    stroke,
    stroke_and_lever,
)


def orifice(dp, laminar):
    """f(Δp) = Δp/(Δp² + Δp_L²)^¼ [√Pa]: sign(Δp)·√|Δp| for |Δp| ≫ Δp_L,
    with the finite slope 1/√Δp_L at Δp = 0 (the laminar region)."""
    return dp / math.sqrt(math.sqrt(dp * dp + laminar * laminar))


class CylinderModel:
    """The equations of one valve-cylinder pair on plain floats (module
    docstring), built from the ``actuation`` section and ``joint`` (lift
    or tilt). Pressures here are in Pa."""

    def __init__(self, config: ActuationConfig, joint):
        config.validate()
        cylinder = config.cylinder(joint)
        valve = config.valve
        self.joint = joint
        self.a, self.b = (float(s) for s in cylinder.loop_sides_m)
        self.x0 = float(cylinder.retracted_length_m)
        self.offset = float(cylinder.loop_offset_rad)
        self.s = float(cylinder.stroke_m)
        self.area_a = cylinder.area_a
        self.area_b = cylinder.area_b
        self.v0_a = float(cylinder.dead_volume_a_m3)
        self.v0_b = float(cylinder.dead_volume_b_m3)
        self.k_stop = float(cylinder.stop_stiffness_n_per_m)
        self.d_stop = float(cylinder.stop_damping_n_s_per_m)
        self.beta = float(config.bulk_modulus_pa)
        self.p_s = config.supply_pressure_bar * BAR
        self.p_r = config.return_pressure_bar * BAR
        self.p_relief = config.relief_pressure_bar * BAR
        self.p_cav = config.cavitation_pressure_bar * BAR
        self.p_makeup = (
            self.p_r - config.makeup_cracking_bar * BAR
            if config.makeup == "return_line" else self.p_cav)
        self.k_check = config.relief_flow_l_min_per_bar / 60e3 / BAR
        self.c = valve.orifice_coefficient()
        self.laminar = valve.laminar_pressure_drop_bar * BAR
        self.omega = 2.0 * math.pi * valve.natural_frequency_hz
        self.zeta = float(valve.damping_ratio)
        self.slew = float(valve.slew_rate_per_s)
        self.deadband = float(valve.deadband)
        self.margin = (valve.compensator_margin_bar * BAR
                       if valve.pressure_compensated else None)
        self.counterbalance = bool(valve.counterbalance)
        self.cb_setting = valve.counterbalance_setting_bar * BAR
        self.cb_ratio = float(valve.counterbalance_pilot_ratio)
        self.cb_span = valve.counterbalance_span_bar * BAR
        self.q_pump = (None if valve.pump_flow_l_min is None
                       else valve.pump_flow_l_min / 60e3)
        friction = config.friction
        self.f_c = float(friction.coulomb_n)
        self.f_v = float(friction.viscous_n_s_per_m)
        self.eps = float(friction.velocity_scale_m_s)
        self.stateful_friction = friction.stateful
        self.z_ss = float(friction.bristle_m)
        self.delta1 = float(friction.fade_s_per_m)
        self.phi_v = float(friction.viscous_gain)
        self.omega_f = float(friction.fade_filter_rad_s)

    # The loop.
    def stroke(self, q):
        return stroke(q, self.a, self.b, self.x0, self.offset)

    def lever(self, q):
        return lever_arm(q, self.a, self.b, self.x0, self.offset)

    def loop(self, q):
        """(x, ∂x/∂q) at ``q`` in one pass (``stroke`` and ``lever``)."""
        return stroke_and_lever(q, self.a, self.b, self.x0, self.offset)

    def volumes(self, x):
        """(V_A, V_B) [m³] at stroke x (clipped to the stroke)."""
        x = min(max(x, 0.0), self.s)
        return (self.v0_a + self.area_a * x,
                self.v0_b + self.area_b * (self.s - x))

    # The valve.
    def spool_rates(self, u, w, command):
        """(u̇, ẅ): the spool's second-order response to ``command``
        (clipped to ±1)."""
        command = min(max(command, -1.0), 1.0)
        dw = self.omega * (self.omega * (command - u) - 2.0 * self.zeta * w)
        return w, dw

    def opening(self, u):
        """The spool's opening in [−1, 1]: u at its stops, less the
        overlap."""
        u = min(max(u, -1.0), 1.0)
        if self.deadband == 0.0:
            return u
        open_ = max(abs(u) - self.deadband, 0.0) / (1.0 - self.deadband)
        return math.copysign(open_, u)

    def meter_in(self, dp):
        """f of the meter-in edge: the orifice's, at the compensator's
        margin when there is one and the supply gives more."""
        if self.margin is not None and dp > self.margin:
            dp = self.margin
        return orifice(dp, self.laminar)

    def counterbalance_opening(self, p_a, p_b):
        """The counterbalance valve's opening in [0, 1] (1 without one)."""
        if not self.counterbalance:
            return 1.0
        return min(max((p_a + self.cb_ratio * p_b - self.cb_setting)
                       / self.cb_span, 0.0), 1.0)

    def _pump(self, q):
        """The meter-in flow, saturated at the pump's share."""
        if self.q_pump is None:
            return q
        return self.q_pump * math.tanh(q / self.q_pump)

    def flows(self, u, p_a, p_b):
        """The valve's flows [m³/s]: (into A, into B, from supply, to
        return, throttling loss [W]), spool at ``u``."""
        c, lam = self.c, self.laminar
        u = self.opening(u)
        if u >= 0.0:
            dp_in, dp_out = self.p_s - p_a, p_b - self.p_r
            q_in = self._pump(c * u * self.meter_in(dp_in))
            if q_in < 0.0:  # out of A, back to the supply
                q_in *= self.counterbalance_opening(p_a, p_b)
            q_out = c * u * orifice(dp_out, lam)
            return (q_in, -q_out, q_in, q_out,
                    dp_in * q_in + dp_out * q_out)
        dp_in, dp_out = self.p_s - p_b, p_a - self.p_r
        q_in = self._pump(-c * u * self.meter_in(dp_in))
        q_out = -c * u * orifice(dp_out, lam)
        if q_out > 0.0:  # out of A
            q_out *= self.counterbalance_opening(p_a, p_b)
        return (-q_out, q_in, q_in, q_out, dp_in * q_in + dp_out * q_out)

    def check_valves(self, p):
        """(relief flow out, make-up flow in) [m³/s] of a chamber at p."""
        return (self.k_check * max(p - self.p_relief, 0.0),
                self.k_check * max(self.p_makeup - p, 0.0))

    def port_flows(self, u, p_a, p_b):
        """The flows through each path [m³/s], as the valve and check
        valves pass them: [P→A, P→B, A→T, B→T, relief A, relief B, make-up
        A, make-up B] (the chamber equations' flows, for metering)."""
        q_a, q_b, q_in, q_out, _ = self.flows(u, p_a, p_b)
        relief_a, makeup_a = self.check_valves(p_a)
        relief_b, makeup_b = self.check_valves(p_b)
        if u >= 0.0:
            edges = [q_in, 0.0, 0.0, q_out]
        else:
            edges = [0.0, q_in, q_out, 0.0]
        return edges + [relief_a, relief_b, makeup_a, makeup_b]

    def pressure_rates(self, u, p_a, p_b, x, xdot):
        """(ṗ_A, ṗ_B) [Pa/s]."""
        q_a, q_b = self.flows(u, p_a, p_b)[:2]
        relief_a, makeup_a = self.check_valves(p_a)
        relief_b, makeup_b = self.check_valves(p_b)
        v_a, v_b = self.volumes(x)
        return (self.beta / v_a * (q_a - relief_a + makeup_a
                                   - self.area_a * xdot),
                self.beta / v_b * (q_b - relief_b + makeup_b
                                   + self.area_b * xdot))

    # The piston.
    def friction(self, xdot, bristle=None, speed=None):
        """F_f [N], the sign of ẋ. ``tanh``: F_C·tanh(ẋ/ε) + b·ẋ.
        ``zhu_piedboeuf``: at the bristle state ``bristle`` = z/z_ss and
        the filtered speed ``speed`` = v̄ [m/s]; without them, at their
        steady state for a constant ẋ (z/z_ss = sign ẋ, v̄ = |ẋ|)."""
        if not self.stateful_friction:
            return self.f_c * math.tanh(xdot / self.eps) + self.f_v * xdot
        if bristle is None:
            bristle = math.copysign(1.0, xdot) if xdot != 0.0 else 0.0
        if speed is None:
            speed = abs(xdot)
        fade = self.delta1 * speed
        sliding = 1.0 - 1.0 / (1.0 + fade * fade * fade)
        return sliding * (self.f_c * min(max(bristle, -1.0), 1.0)
                          + self.phi_v * self.f_v * xdot)

    def friction_rates(self, xdot, bristle, speed):
        """(d(z/z_ss)/dt, dv̄/dt [m/s²]) of the Zhu–Piedboeuf state."""
        return ((xdot - abs(xdot) * bristle) / self.z_ss,
                self.omega_f * (abs(xdot) - speed))

    def friction_step(self, xdot, bristle, speed, dt):
        """The Zhu–Piedboeuf state (z/z_ss, v̄) after ``dt`` at a constant
        ẋ: the exact solution of ``friction_rates``."""
        target = math.copysign(1.0, xdot) if xdot != 0.0 else 0.0
        bristle = target + (bristle - target) * math.exp(
            -abs(xdot) * dt / self.z_ss)
        speed = abs(xdot) + (speed - abs(xdot)) * math.exp(
            -self.omega_f * dt)
        return bristle, speed

    def stop_force(self, x, xdot):
        """The end stops' force on the piston [N] (0 inside the stroke)."""
        if x < 0.0:
            return -self.k_stop * x - self.d_stop * min(xdot, 0.0)
        if x > self.s:
            return -self.k_stop * (x - self.s) - self.d_stop * max(xdot, 0.0)
        return 0.0

    def pressure_force(self, p_a, p_b):
        return p_a * self.area_a - p_b * self.area_b

    def force(self, p_a, p_b, x, xdot, bristle=None, speed=None):
        """F [N], the force the cylinder applies along its axis (the
        friction state as in ``friction``)."""
        return (self.pressure_force(p_a, p_b)
                - self.friction(xdot, bristle, speed)
                + self.stop_force(x, xdot))

    def hold_pressures(self, force):
        """(p_A, p_B) [Pa] that hold ``force`` at rest as a slowly moving
        valve leaves them: both edges' flows in the ratio of the areas,
        (p_S − p_A)/(p_B − p_R) = (A_A/A_B)² (docs/hydraulics.md §3)."""
        ratio = (self.area_a / self.area_b) ** 2
        y = ((self.p_s * self.area_a - self.p_r * self.area_b - force)
             / (ratio * self.area_a + self.area_b))
        return self.p_s - ratio * y, self.p_r + y


class HydraulicCylinder(LeafSystem):
    """One valve-cylinder pair on a joint of the arm (module docstring).

    Input ports:
        spool_command (1): the valve command u_cmd (clipped to ±1).
        state (nq + nv): the arm's state [q; v] (the plant's state output
            for the arm's model instance).
    Output ports:
        joint_torque (1): τ = F·∂x/∂q on the cylinder's joint.
        pressures (2): [p_A, p_B] [Pa].
        stroke (1): x [m].
        force (1): F [N].
        spool (1): u at its stops (clipped to ±1).
        flows (8): ``CylinderModel.port_flows`` [m³/s], the flows the
            chamber equations integrate, at the valve's and check valves'
            ports.
    """

    def __init__(self, config: ActuationConfig, joint, joint_index, nq):
        super().__init__()
        self.model = CylinderModel(config, joint)
        self._q = int(joint_index)
        self._v = int(nq) + int(joint_index)
        self._command = self.DeclareVectorInputPort("spool_command", 1)
        self._state = self.DeclareVectorInputPort("state", 2 * int(nq))
        hold = self.model.hold_pressures(0.0)
        self._friction_state = self.model.stateful_friction
        self.DeclareContinuousState(BasicVector(
            [0.0, 0.0, hold[0] / BAR, hold[1] / BAR]
            + ([0.0, 0.0] if self._friction_state else [])))
        state_only = {self.xc_ticket()}
        both = {self.xc_ticket(), self._state.ticket()}
        self.DeclareVectorOutputPort("joint_torque", 1, self._calc_torque,
                                     prerequisites_of_calc=both)
        self.DeclareVectorOutputPort("pressures", 2, self._calc_pressures,
                                     prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort(
            "stroke", 1, self._calc_stroke,
            prerequisites_of_calc={self._state.ticket()})
        self.DeclareVectorOutputPort("force", 1, self._calc_force,
                                     prerequisites_of_calc=both)
        self.DeclareVectorOutputPort("spool", 1, self._calc_spool,
                                     prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("flows", 8, self._calc_flows,
                                     prerequisites_of_calc=state_only)

    def set_state(self, context, spool, pressures_pa):
        """Sets the spool (at rest), the chamber pressures [Pa] and the
        friction state (if any) at rest."""
        context.SetContinuousState(
            [spool, 0.0, pressures_pa[0] / BAR, pressures_pa[1] / BAR]
            + ([0.0, 0.0] if self._friction_state else []))

    def _joint(self, context):
        x = self._state.Eval(context)
        return float(x[self._q]), float(x[self._v])

    def _piston(self, context, xc=None):
        """(x, ẋ, ∂x/∂q, p_A, p_B) in SI units (``xc``: the continuous
        state as a list, if the caller has it)."""
        q, qdot = self._joint(context)
        if xc is None:
            xc = context.get_continuous_state_vector().CopyToVector().tolist()
        x, lever = self.model.loop(q)
        return x, lever * qdot, lever, xc[2] * BAR, xc[3] * BAR

    def _friction_of(self, xc):
        """(z/z_ss, v̄ [m/s]) of the state, or (None, None) for tanh."""
        if not self._friction_state:
            return None, None
        return xc[4], xc[5] * 1e-3

    def DoCalcTimeDerivatives(self, context, derivatives):
        xc = context.get_continuous_state_vector().CopyToVector().tolist()
        m = self.model
        du, dw = m.spool_rates(xc[0], xc[1],
                               float(self._command.Eval(context)[0]))
        x, xdot, _, p_a, p_b = self._piston(context, xc)
        dp_a, dp_b = m.pressure_rates(xc[0], p_a, p_b, x, xdot)
        rates = [du, dw, dp_a / BAR, dp_b / BAR]
        if self._friction_state:
            dz, dv = m.friction_rates(xdot, xc[4], xc[5] * 1e-3)
            rates += [dz, dv * 1e3]
        derivatives.get_mutable_vector().SetFromVector(rates)

    def _force(self, context):
        xc = context.get_continuous_state_vector().CopyToVector().tolist()
        x, xdot, lever, p_a, p_b = self._piston(context, xc)
        return self.model.force(p_a, p_b, x, xdot,
                                *self._friction_of(xc)), lever

    def _calc_torque(self, context, output):
        force, lever = self._force(context)
        output.SetAtIndex(0, force * lever)

    def _calc_force(self, context, output):
        output.SetAtIndex(0, self._force(context)[0])

    def _calc_pressures(self, context, output):
        xc = context.get_continuous_state_vector()
        output.SetFromVector([xc.GetAtIndex(2) * BAR,
                              xc.GetAtIndex(3) * BAR])

    def _calc_stroke(self, context, output):
        output.SetAtIndex(0, self.model.stroke(self._joint(context)[0]))

    def _calc_spool(self, context, output):
        u = context.get_continuous_state_vector().GetAtIndex(0)
        output.SetAtIndex(0, min(max(u, -1.0), 1.0))

    def _calc_flows(self, context, output):
        xc = context.get_continuous_state_vector()
        output.SetFromVector(self.model.port_flows(
            xc.GetAtIndex(0), xc.GetAtIndex(2) * BAR,
            xc.GetAtIndex(3) * BAR))
