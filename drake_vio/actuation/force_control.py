"""The actuator-level force loop under the task-space law (docs/math.md §8,
docs/hydraulics.md §5).

At the control rate, for each cylinder:

1. the force demand F_d = τ_d/(∂x/∂q) of the law's joint torque τ_d, plus
   the cylinder friction model at the measured piston speed (with the
   Zhu–Piedboeuf model, at the controller's own bristle state and
   filtered speed, stepped at the tick from the measured speed, as
   Petrović & Mattila's controller runs its own regressor's states);
2. the pressure force F_p = p_A A_A − p_B A_B from the chamber pressure
   sensors;
3. the valve opening that makes the pressure force's rate, by the chamber
   equations, Ḟ_p = λ·(F_d − F_p), turned into a command by adding the
   valve's overlap, then limited to ±1 and, from the last tick's command,
   to the valve's slew rate (before the spool's filter, as Petrović &
   Mattila's saturation and rate limiter):

       u = (λ(F_d − F_p)/β + (A_A²/V_A + A_B²/V_B)·ẋ) / (c·G),
       G = A_A/V_A·f(p_S − p_A) + A_B/V_B·f(p_B − p_R)   (u ≥ 0),
       G = A_A/V_A·f(p_A − p_R) + A_B/V_B·f(p_S − p_B)   (u < 0),

   the flow feed-forward (A·ẋ, weighted by the chambers' stiffness) plus
   force feedback: the structure of the actuator equations of virtual
   decomposition control (Lampinen, Koivumäki & Mattila 2019, as in
   Petrović & Mattila's model), here derived from the chamber equations
   of ``cylinder``.

The block is sampled: it updates at the tick from the inputs' values then
(the held torque demand, the encoders' and pressure sensors' samples), so
the valves see the demand one tick later, as a digital controller's would.
"""

import math

from pydrake.systems.framework import LeafSystem

from drake_vio.actuation.config import CYLINDER_JOINTS, ActuationConfig
from drake_vio.actuation.cylinder import CylinderModel, orifice

# The smallest lever arm [m/rad] and valve gain [1/s·√Pa·m^-1] the law
# divides by (both are far from zero on the strokes the arm uses: a lever
# of 0.19-0.31 m, docs/hydraulics.md §1).
_MIN_LEVER = 1e-3
_MIN_GAIN = 1e-6


def valve_command(model: CylinderModel, force_demand, p_a, p_b, x, xdot,
                  bandwidth):
    """u of step 3 (module docstring) for one cylinder, unclipped."""
    v_a, v_b = model.volumes(x)
    ka, kb = model.area_a / v_a, model.area_b / v_b
    error = force_demand - model.pressure_force(p_a, p_b)
    need = (bandwidth * error / model.beta
            + (ka * model.area_a + kb * model.area_b) * xdot)
    lam = model.laminar
    if need >= 0.0:
        gain = (ka * model.meter_in(model.p_s - p_a)
                + kb * orifice(p_b - model.p_r, lam))
    else:
        gain = (ka * orifice(p_a - model.p_r, lam)
                + kb * model.meter_in(model.p_s - p_b))
    return need / (model.c * max(gain, _MIN_GAIN))


def with_deadband(model: CylinderModel, u):
    """The command whose opening (``CylinderModel.opening``) is ``u``:
    the overlap added (0 stays 0)."""
    if model.deadband == 0.0 or u == 0.0:
        return u
    return math.copysign(model.deadband + (1.0 - model.deadband) * abs(u),
                         u)


class ActuatorController(LeafSystem):
    """The force loop of the lift and tilt cylinders (module docstring).

    Input ports:
        torque_demand (6): the task-space law's joint torque (held).
        joint_state (nq + nv): the encoders' [q; v].
        pressures (4): measured [lift p_A, lift p_B, tilt p_A, tilt p_B]
            [Pa].
    Output ports:
        spool_command (2): lift, tilt valve commands in [−1, 1].
        force_demand (2): the force F_d = τ_d/(∂x/∂q) each cylinder is
            asked to apply [N] (the valves are asked for F_d plus the
            friction model's share).

    Its discrete state is [u_lift, u_tilt, F_d lift, F_d tilt] and, with
    the Zhu–Piedboeuf friction, [z/z_ss lift, tilt, v̄ lift, tilt [m/s]],
    updated every ``period_s`` (from t = 0).
    """

    def __init__(self, config: ActuationConfig, joint_indices, nq,
                 period_s):
        super().__init__()
        self._models = [CylinderModel(config, joint)
                        for joint in CYLINDER_JOINTS]
        self._joints = [int(i) for i in joint_indices]
        self._nq = int(nq)
        loop = config.force_loop
        self._bandwidth = float(loop.bandwidth_rad_s)
        self._compensate = bool(loop.compensate_friction)
        self._period = float(period_s)
        self._friction_state = self._models[0].stateful_friction
        self._torque = self.DeclareVectorInputPort("torque_demand", nq)
        self._joint_state = self.DeclareVectorInputPort("joint_state",
                                                        2 * nq)
        self._pressures = self.DeclareVectorInputPort("pressures", 4)
        self._xd = self.DeclareDiscreteState(
            8 if self._friction_state else 4)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        state_only = {self.xd_ticket()}
        self.DeclareVectorOutputPort(
            "spool_command", 2, self._calc_spool_command,
            prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort(
            "force_demand", 2, self._calc_force_demand,
            prerequisites_of_calc=state_only)

    def set_state(self, context, force_demand):
        """Sets the spools' command to 0, the held force demand and the
        friction state (if any) at rest."""
        context.SetDiscreteState(
            self._xd, [0.0, 0.0, force_demand[0], force_demand[1]]
            + ([0.0] * 4 if self._friction_state else []))

    def command(self, tau, joint_state, pressures, friction_state=None,
                last=None):
        """([u_lift, u_tilt] limited, [F_d lift, F_d tilt]) of the inputs'
        values (numpy arrays); with the Zhu–Piedboeuf friction, the list
        ``friction_state`` [z/z_ss lift, tilt, v̄ lift, tilt] is stepped
        over one period in place and compensated at; ``last``: the last
        tick's commands, for the slew limit (None: no limit)."""
        spools, forces = [], []
        joint_state = joint_state.tolist()
        pressures = pressures.tolist()
        for k, (model, j) in enumerate(zip(self._models, self._joints,
                                           strict=True)):
            x, lever = model.loop(joint_state[j])
            lever = max(lever, _MIN_LEVER)
            xdot = lever * joint_state[self._nq + j]
            force = float(tau[j]) / lever
            bristle = speed = None
            if friction_state is not None:
                bristle, speed = model.friction_step(
                    xdot, friction_state[k], friction_state[2 + k],
                    self._period)
                friction_state[k], friction_state[2 + k] = bristle, speed
            pressure_force = force + (model.friction(xdot, bristle, speed)
                                      if self._compensate else 0.0)
            u = valve_command(model, pressure_force, pressures[2 * k],
                              pressures[2 * k + 1], x, xdot,
                              self._bandwidth)
            u = min(max(with_deadband(model, u), -1.0), 1.0)
            if last is not None:
                step = model.slew * self._period
                u = min(max(u, last[k] - step), last[k] + step)
            spools.append(u)
            forces.append(force)
        return spools, forces

    def _update(self, context, discrete_state):
        held = context.get_discrete_state(self._xd).get_value()
        friction = held[4:].tolist() if self._friction_state else None
        spools, forces = self.command(
            self._torque.Eval(context), self._joint_state.Eval(context),
            self._pressures.Eval(context), friction, held[:2].tolist())
        discrete_state.get_mutable_vector(self._xd).SetFromVector(
            spools + forces + (friction or []))

    def _calc_spool_command(self, context, output):
        output.SetFromVector(
            context.get_discrete_state(self._xd).get_value()[:2])

    def _calc_force_demand(self, context, output):
        output.SetFromVector(
            context.get_discrete_state(self._xd).get_value()[2:4])
