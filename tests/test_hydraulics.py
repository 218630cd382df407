"""The valve-cylinder pairs against independent references: the orifice
law's nominal point, the spool's closed-form step response, finite
differences of the loop closure, Drake's gravity (static hold), Drake's
mechanical energy (energy balance) and the oil column's natural frequency
(docs/hydraulics.md)."""

import math
from dataclasses import replace

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from drake_vio.actuation.config import BAR, CYLINDER_JOINTS, ActuationConfig
from drake_vio.actuation.cylinder import (
    CylinderModel,
    HydraulicCylinder,
    orifice,
)
from drake_vio.actuation.force_control import (
    ActuatorController,
    valve_command,
)
from drake_vio.actuation.geometry import (
    joint_angle_at_stroke,
    mounts,
    theta_of_joints,
)
from drake_vio.arm import JOINT_NAMES, add_hydraulic_arm
from drake_vio.scenario import load_scenario
from drake_vio.validation import ScenarioError
from tests.hydraulic_rig import (
    Q_SQUARE,
    build_rig,
    hydraulic_config,
    logged,
    start,
)

CONFIG = ActuationConfig(kind="hydraulic")


@pytest.mark.parametrize("joint", CYLINDER_JOINTS)
def test_the_valve_passes_its_nominal_flow_at_its_nominal_drop(joint):
    model = CylinderModel(CONFIG, joint)
    q_n = CONFIG.valve.nominal_flow_l_min / 60e3
    drop = CONFIG.valve.nominal_pressure_drop_bar * BAR
    # u = +1: supply -> A with Δp_N across that edge, B -> return likewise.
    q_a, q_b, supply, ret, _ = model.flows(1.0, model.p_s - drop,
                                           model.p_r + drop)
    assert q_a == pytest.approx(q_n, rel=1e-4)
    assert -q_b == pytest.approx(q_n, rel=1e-4)
    assert supply == q_a and ret == -q_b
    # u = -1: supply -> B, A -> return.
    q_a, q_b, _, _, _ = model.flows(-1.0, model.p_r + drop, model.p_s - drop)
    assert q_b == pytest.approx(q_n, rel=1e-4)
    assert -q_a == pytest.approx(q_n, rel=1e-4)
    # Half open: half the flow; a quarter of the drop: half the flow.
    assert model.flows(0.5, model.p_s - drop, 0.0)[0] == pytest.approx(
        q_n / 2, rel=1e-4)
    assert model.flows(1.0, model.p_s - drop / 4, 0.0)[0] == pytest.approx(
        q_n / 2, rel=1e-3)


def test_the_orifice_law_is_laminar_near_zero_drop():
    laminar = CONFIG.valve.laminar_pressure_drop_bar * BAR
    slope = (orifice(1.0, laminar) - orifice(-1.0, laminar)) / 2.0
    assert slope == pytest.approx(1.0 / math.sqrt(laminar), rel=1e-6)
    for dp in (10 * laminar, 100 * laminar):
        assert orifice(dp, laminar) == pytest.approx(math.sqrt(dp),
                                                     rel=3e-3)
        assert orifice(-dp, laminar) == -orifice(dp, laminar)


def _spool_step(command, duration=0.15, spool=0.0):
    """The spool's response to a constant ``command`` from ``spool`` at
    rest, the cylinder block alone (its state input held), RK3 with
    error control."""
    builder = DiagramBuilder()
    cylinder = builder.AddSystem(HydraulicCylinder(CONFIG, "lift", 1, 6))
    state = builder.AddSystem(ConstantVectorSource(
        np.concatenate([Q_SQUARE, np.zeros(6)])))
    source = builder.AddSystem(ConstantVectorSource([command]))
    builder.Connect(state.get_output_port(), cylinder.GetInputPort("state"))
    builder.Connect(source.get_output_port(),
                    cylinder.GetInputPort("spool_command"))
    log = LogVectorOutput(cylinder.GetOutputPort("spool"), builder, 1e-4)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(
        integration_scheme="runge_kutta3", max_step_size=1e-4,
        accuracy=1e-9, use_error_control=True), simulator)
    context = simulator.get_mutable_context()
    cylinder.set_state(cylinder.GetMyMutableContextFromRoot(context), spool,
                       cylinder.model.hold_pressures(0.0))
    simulator.AdvanceTo(duration)
    entry = log.FindLog(context)
    return entry.sample_times(), entry.data()[0]


def test_the_spool_step_has_the_overshoot_and_frequency_of_its_model():
    zeta = CONFIG.valve.damping_ratio
    omega = 2 * math.pi * CONFIG.valve.natural_frequency_hz
    t, u = _spool_step(0.05)
    peak = int(np.argmax(u))
    overshoot = 100 * (u[peak] / 0.05 - 1)
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))
    assert expected == pytest.approx(4.33, abs=0.01)
    assert overshoot == pytest.approx(expected, abs=0.5)
    # The peak comes at π/ω_d.
    omega_measured = math.pi / (t[peak] * math.sqrt(1 - zeta ** 2))
    assert omega_measured == pytest.approx(omega, rel=0.02)


def test_a_large_spool_step_stays_within_its_stops():
    # From −1 to a command of 5 (clipped to 1): the filter overshoots, the
    # spool (its opening) stops at 1.
    t, u = _spool_step(5.0, duration=0.08, spool=-1.0)
    assert u.max() == 1.0
    assert u[-1] == pytest.approx(1.0, abs=1e-3)


def test_the_command_is_limited_in_range_and_rate_before_the_filter():
    """The force loop's command to a demand far beyond the valve: ±1, and
    at most slew·period from the last tick's (Petrović & Mattila's
    saturation and rate limiter before the spool's filter)."""
    period = 1e-3
    control = ActuatorController(CONFIG, [1, 2], 6, period)
    state = np.concatenate([Q_SQUARE, np.zeros(6)])
    pressures = np.array([80e5, 60e5, 70e5, 60e5])
    step = CONFIG.valve.slew_rate_per_s * period
    for tau, last, expected in (
            (1e6, [-1.0, -1.0], [-1.0 + step, -1.0 + step]),
            (-1e6, [0.3, 0.95], [0.3 - step, 0.95 - step]),
            (1e6, [0.95, 0.999], [1.0, 1.0])):
        spools, _ = control.command(np.full(6, tau), state, pressures,
                                    None, last)
        assert spools == pytest.approx(expected, abs=1e-12)
    # No last command: the range alone.
    spools, _ = control.command(np.full(6, 1e6), state, pressures)
    assert spools == [1.0, 1.0]


@pytest.mark.parametrize("joint", CYLINDER_JOINTS)
def test_the_lever_arm_is_the_derivative_of_the_stroke(joint):
    model = CylinderModel(CONFIG, joint)
    low = joint_angle_at_stroke(0.01, model.a, model.b, model.x0,
                                model.offset)
    high = joint_angle_at_stroke(min(model.s, (model.a + model.b - model.x0)
                                     ) - 0.01, model.a, model.b, model.x0,
                                 model.offset)
    h = 1e-6
    for q in np.linspace(low, high, 25):
        fd = (model.stroke(q + h) - model.stroke(q - h)) / (2 * h)
        assert model.lever(q) == pytest.approx(fd, rel=1e-7, abs=1e-10)
        assert model.lever(q) > 0.0


def test_the_joint_angles_map_to_petrovic_and_mattila_s():
    # Their start, Θ1 = 45°, Θ2 = −90°, in this project's joint angles:
    # both strokes inside [0, 0.59] m (the notes' printed sign of Θ1 in
    # q1 would make the lift stroke negative there, docs/hydraulics.md §1).
    zero = theta_of_joints(0.0, 0.0)
    q_lift = math.radians(45) - zero[0]
    q_tilt = math.radians(-90) - zero[1]
    assert theta_of_joints(q_lift, q_tilt) == pytest.approx(
        (math.radians(45), math.radians(-90)))
    # The boom's pivot-to-pivot line: 0.1 m off their boom frame's x-axis.
    assert q_lift - math.radians(45) == pytest.approx(
        math.atan2(0.1, 1.59687))
    x1 = CylinderModel(CONFIG, "lift").stroke(q_lift)
    x2 = CylinderModel(CONFIG, "tilt").stroke(q_tilt)
    # Law of cosines on their loops, their q1 = Θ1 − π/2 − β1 − β2 and
    # q2 = Θ2 − β3 − β4 (the Simulink model's q1Angle, q2Angle).
    q1 = (math.radians(45) - math.pi / 2 - math.atan2(374.261, 935)
          - math.atan2(45.757, 373.313))
    q2 = (math.radians(-90) - math.atan2(139.50, 1132.19)
          - math.atan2(88.061, 296.198))
    assert x1 == pytest.approx(math.sqrt(
        1.0071227324212 ** 2 + 0.37610632101293 ** 2 + 2 * 1.0071227324212
        * 0.37610632101293 * math.cos(q1)) - 0.83, abs=1e-12)
    assert x2 == pytest.approx(math.sqrt(
        1.132185817991 ** 2 + 0.30901132665325 ** 2 + 2 * 1.132185817991
        * 0.30901132665325 * math.cos(q2)) - 0.83, abs=1e-12)
    assert 0.3 < x1 < 0.4 and 0.15 < x2 < 0.3


def _urdf_limits():
    plant = MultibodyPlant(0.0)
    arm = add_hydraulic_arm(plant, Parser(plant))
    plant.Finalize()
    return {j.name(): (j.position_lower_limits()[0],
                       j.position_upper_limits()[0]) for j in arm.joints}


@pytest.mark.parametrize("joint", CYLINDER_JOINTS)
def test_the_urdf_joint_range_stays_within_the_stroke(joint):
    model = CylinderModel(CONFIG, joint)
    low, high = _urdf_limits()[joint]
    strokes = [model.stroke(q) for q in np.linspace(low, high, 200)]
    assert min(strokes) >= 0.0
    assert max(strokes) <= model.s
    assert all(model.lever(q) > 0.05 for q in np.linspace(low, high, 200))


def test_hold_pressures_give_the_force_asked_for():
    model = CylinderModel(CONFIG, "lift")
    for force in (-30e3, 0.0, 20e3, 60e3):
        p_a, p_b = model.hold_pressures(force)
        assert model.pressure_force(p_a, p_b) == pytest.approx(force,
                                                               abs=1e-6)
        assert (model.p_s - p_a) / (p_b - model.p_r) == pytest.approx(
            (model.area_a / model.area_b) ** 2)


def test_the_valve_command_makes_the_force_rate_asked_for():
    """valve_command inverts the chamber equations: the pressure rates at
    that spool give Ḟ_p = λ(F_d − F_p), both signs."""
    model = CylinderModel(CONFIG, "tilt")
    x, xdot, lam = 0.28, 0.03, 150.0
    p_a, p_b = model.hold_pressures(10e3)
    for demand in (5e3, 10.5e3, 18e3):
        u = valve_command(model, demand, p_a, p_b, x, xdot, lam)
        dp_a, dp_b = model.pressure_rates(u, p_a, p_b, x, xdot)
        rate = dp_a * model.area_a - dp_b * model.area_b
        assert rate == pytest.approx(
            lam * (demand - model.pressure_force(p_a, p_b)), rel=1e-9,
            abs=1e-6)


@pytest.mark.slow
def test_static_hold_the_settled_pressures_give_the_gravity_torque():
    """Spools closed, started off balance (both chambers at 80 bar): the
    arm moves, rings on its oil columns and settles where the cylinder
    forces carry gravity through the lever arms (Drake's gravity)."""
    # tanh's viscous term damps down to rest (Zhu–Piedboeuf's fades out
    # below ~30 µm/s).
    config = hydraulic_config(coulomb=0.0, viscous=3e5,
                              friction_model="tanh")
    diagram, plant, arm, cylinders, logs = build_rig(config)
    simulator = start(diagram, plant, arm, cylinders,
                      pressures=[(80e5, 80e5), (80e5, 80e5)],
                      max_step=1e-3, accuracy=1e-7)
    simulator.AdvanceTo(6.0)
    context = simulator.get_context()
    plant_context = plant.GetMyContextFromRoot(context)
    q = plant.GetPositions(plant_context)
    assert np.abs(plant.GetVelocities(plant_context)).max() < 1e-6
    assert abs(q[1] - Q_SQUARE[1]) > 1e-4  # it did move
    gravity = plant.CalcGravityGeneralizedForces(plant_context)
    for k, cylinder in enumerate(cylinders):
        i = (1, 2)[k]
        p_a, p_b = cylinder.GetOutputPort("pressures").Eval(
            cylinder.GetMyContextFromRoot(context))
        torque = cylinder.model.pressure_force(p_a, p_b) * \
            cylinder.model.lever(q[i])
        assert torque == pytest.approx(-gravity[i], rel=1e-4)


class _LiftAndSwing(LeafSystem):
    """Spool commands: lift 0.04 (rising), tilt 0.08·sin(2π·1.5 t)."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("u", 2, self._calc)

    def _calc(self, context, output):
        t = context.get_time()
        output.SetFromVector([0.04, 0.08 * math.sin(3 * math.pi * t)])


def _trapezoid(t, y):
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


# The energies the meter integrates, in kJ (so that they weigh like the
# arm's state in the integrator's error norm).
_METERED = ("supply", "throttle", "checks", "friction", "work", "relief",
            "makeup")


class _PowerMeter(LeafSystem):
    """Integrates, from the cylinders' ports and the plant's state, the
    power the supply delivers (p_S·Q_P − p_R·Q_T at the valve's ports),
    the throttling and check-valve losses (each path's flow times its
    pressure drop), the friction (p_A A_A − p_B A_B minus the applied
    force, times ẋ) and the pressure force's work, with the relief and
    make-up volumes [L]. Areas and pressures are the config's numbers,
    not the cylinder model's."""

    def __init__(self, config, levers):
        super().__init__()
        self._p_s = config.supply_pressure_bar * 1e5
        self._p_r = config.return_pressure_bar * 1e5
        self._areas = []
        for joint in CYLINDER_JOINTS:
            c = config.cylinder(joint)
            self._areas.append((math.pi * c.bore_m ** 2 / 4,
                                math.pi * (c.bore_m ** 2 - c.rod_m ** 2)
                                / 4))
        self._levers = levers
        self._ports = [(self.DeclareVectorInputPort(f"{j}_flows", 8),
                        self.DeclareVectorInputPort(f"{j}_pressures", 2),
                        self.DeclareVectorInputPort(f"{j}_force", 1))
                       for j in CYLINDER_JOINTS]
        self._state = self.DeclareVectorInputPort("state", 12)
        self.DeclareContinuousState(len(_METERED))

    def DoCalcTimeDerivatives(self, context, derivatives):
        state = self._state.Eval(context)
        rates = np.zeros(len(_METERED))
        p_s, p_r = self._p_s, self._p_r
        for k, (flows, pressures, force) in enumerate(self._ports):
            q = flows.Eval(context)
            p_a, p_b = pressures.Eval(context)
            i = (1, 2)[k]
            xdot = self._levers[k](state[i]) * state[6 + i]
            area_a, area_b = self._areas[k]
            pressure_force = p_a * area_a - p_b * area_b
            rates += [
                p_s * (q[0] + q[1]) - p_r * (q[2] + q[3] + q[4] + q[5]
                                             - q[6] - q[7]),
                (p_s - p_a) * q[0] + (p_s - p_b) * q[1]
                + (p_a - p_r) * q[2] + (p_b - p_r) * q[3],
                (p_a - p_r) * q[4] + (p_b - p_r) * q[5]
                + (p_r - p_a) * q[6] + (p_r - p_b) * q[7],
                (pressure_force - force.Eval(context)[0]) * xdot,
                pressure_force * xdot,
                (q[4] + q[5]) * 1e6, (q[6] + q[7]) * 1e6]
        rates[:5] *= 1e-3
        derivatives.get_mutable_vector().SetFromVector(rates)


def _add_meter(config):
    def add(builder, plant, state, cylinders):
        meter = builder.AddSystem(_PowerMeter(
            config, [c.model.lever for c in cylinders]))
        builder.Connect(state, meter.GetInputPort("state"))
        for cylinder in cylinders:
            j = cylinder.model.joint
            for port in ("flows", "pressures", "force"):
                builder.Connect(cylinder.GetOutputPort(port),
                                meter.GetInputPort(f"{j}_{port}"))
        return meter
    return add


class _MisscaledCylinder(HydraulicCylinder):
    """A cylinder whose force map is 1 % off: the joint receives 1.01·F·∂x/∂q
    while its force port says F."""

    def _calc_torque(self, context, output):
        force, lever = self._force(context)
        output.SetAtIndex(0, 1.01 * force * lever)


def _energy_balance(cylinder_type=HydraulicCylinder, duration=1.0,
                    accuracy=1e-6, valve=None):
    """The run and its balance: (energies by name [J], the arm's
    mechanical energy change [J] from Drake's plant). Lift rising, tilt to
    and fro; the lift starts with both chambers above the relief
    pressure, the tilt's rod side below the make-up valve's opening."""
    config = hydraulic_config()
    if valve is not None:
        config.valve = replace(config.valve, **valve)
    diagram, plant, arm, cylinders, logs = build_rig(
        config, spool_source=_LiftAndSwing(), log_period=5e-4,
        cylinder_type=cylinder_type, extra=_add_meter(config))
    lift, tilt = cylinders
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, Q_SQUARE)
    hold = -plant.CalcGravityGeneralizedForces(context)
    tilt_force = hold[2] / tilt.model.lever(Q_SQUARE[2])
    p_b = 3e5
    pressures = [(225e5, 250e5), ((tilt_force + p_b * tilt.model.area_b)
                                  / tilt.model.area_a, p_b)]
    simulator = start(diagram, plant, arm, cylinders, pressures=pressures,
                      max_step=1e-3, accuracy=accuracy)
    root = simulator.get_context()
    plant_context = plant.GetMyContextFromRoot(root)

    def mechanical():
        return (plant.CalcKineticEnergy(plant_context)
                + plant.CalcPotentialEnergy(plant_context))

    e0 = mechanical()
    simulator.AdvanceTo(duration)
    e_mech = mechanical() - e0
    meter = logs["extra"]
    energies = dict(zip(_METERED, meter.GetMyContextFromRoot(
        root).get_continuous_state_vector().CopyToVector(), strict=True))
    for name in _METERED[:5]:
        energies[name] *= 1e3
    data = logged(logs, simulator)
    oil = 0.0
    for cylinder in cylinders:
        m, c = cylinder.model, config.cylinder(cylinder.model.joint)
        p = data[f"{m.joint}_pressures"][1]
        x = data[f"{m.joint}_stroke"][1][:, 0]
        assert 0.0 < x.min() and x.max() < c.stroke_m  # no end stop
        volumes = np.stack([c.dead_volume_a_m3 + math.pi / 4 * c.bore_m ** 2
                            * x, c.dead_volume_b_m3 + math.pi / 4 * (
                                c.bore_m ** 2 - c.rod_m ** 2)
                            * (c.stroke_m - x)], axis=1)
        for j in range(2):
            # ∫ p V dp / β, the oil's stored energy, midpoint rule.
            oil += float(np.sum(0.5 * (p[1:, j] + p[:-1, j])
                                * 0.5 * (volumes[1:, j] + volumes[:-1, j])
                                * np.diff(p[:, j]))) / config.bulk_modulus_pa
    energies["oil"] = oil
    return energies, e_mech


def _residual(energies, e_mech):
    """(supply − losses − oil − mechanical) / the pressure force's work."""
    e = energies
    return ((e["supply"] - e["throttle"] - e["checks"] - e["friction"]
             - e["oil"] - e_mech) / e["work"])


@pytest.mark.slow
def test_energy_balance_over_a_run():
    """The supply's power at the valve's ports = throttling + relief and
    make-up losses + cylinder friction + the oil's stored energy + the
    arm's mechanical energy (Drake's plant), to 0.1 % of the pistons'
    work, with the relief and make-up valves open in the run; the same
    balance misses by ~1 % when the force map is 1 % off."""
    energies, e_mech = _energy_balance()
    assert energies["relief"] > 1e-3 and energies["makeup"] > 1e-3  # [L]
    assert energies["checks"] > 0.0 and energies["friction"] > 0.0
    assert e_mech > 0.5 * energies["work"]  # the arm took most of it
    assert abs(_residual(energies, e_mech)) < 1e-3
    wrong, wrong_mech = _energy_balance(_MisscaledCylinder)
    assert abs(_residual(wrong, wrong_mech)) > 5e-3


@pytest.mark.slow
def test_energy_balance_with_the_mobile_valve_options():
    """The same balance with the overlap, the compensator, the
    counterbalance valves and the pump limit on (docs/hydraulics.md
    §3a): each passes its flows to the chambers it meters."""
    energies, e_mech = _energy_balance(valve={
        "deadband": 0.01, "pressure_compensated": True,
        "counterbalance": True, "pump_flow_l_min": 40.0})
    assert energies["relief"] > 1e-3 and energies["makeup"] > 1e-3
    assert abs(_residual(energies, e_mech)) < 1e-3


def _oil_column_frequency(model, plant, q, joint_index):
    """ω_h = sqrt(β A_A² (1/V_A + (A_B/A_A)²/V_B) / m_eff), m_eff = I /
    (∂x/∂q)², I the joint's inertia with the other joints locked, plus
    the gravity torque's stiffness (Drake's plant, central differences)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    inertia = plant.CalcMassMatrix(context)[joint_index, joint_index]
    v_a, v_b = model.volumes(model.stroke(q[joint_index]))
    k_h = model.beta * model.area_a ** 2 * (
        1 / v_a + (model.area_b / model.area_a) ** 2 / v_b)
    lever = model.lever(q[joint_index])
    h = 1e-6
    gravity = []
    for sign in (1, -1):
        shifted = np.array(q, float)
        shifted[joint_index] += sign * h
        plant.SetPositions(context, shifted)
        gravity.append(plant.CalcGravityGeneralizedForces(context)[
            joint_index])
    stiffness = k_h * lever ** 2 - (gravity[0] - gravity[1]) / (2 * h)
    return (math.sqrt(k_h * lever ** 2 / inertia),
            math.sqrt(stiffness / inertia))


@pytest.mark.slow
@pytest.mark.parametrize("joint", CYLINDER_JOINTS)
def test_the_oil_column_rings_at_its_natural_frequency(joint):
    """Spools closed, no friction, only this cylinder's joint free: a push
    rings at ω_h."""
    config = hydraulic_config(coulomb=0.0, viscous=0.0)
    diagram, plant, arm, cylinders, logs = build_rig(
        config, joint_friction_on=False)
    index = JOINT_NAMES.index(joint)
    v = np.zeros(6)
    v[index] = 0.002
    simulator = start(diagram, plant, arm, cylinders, v=v,
                      lock=[i for i in range(6) if i != index],
                      max_step=1e-3, accuracy=1e-9)
    simulator.AdvanceTo(1.8)
    t, x = logged(logs, simulator)["state"]
    qdot = x[:, 6 + index]
    # Zero crossings of the velocity, interpolated: half periods.
    s = np.sign(qdot)
    crossings = np.flatnonzero(s[1:] * s[:-1] < 0)
    times = t[crossings] - qdot[crossings] * (
        t[crossings + 1] - t[crossings]) / (qdot[crossings + 1]
                                            - qdot[crossings])
    measured = math.pi / np.mean(np.diff(times))
    model = cylinders[CYLINDER_JOINTS.index(joint)].model
    omega_h, omega_with_gravity = _oil_column_frequency(model, plant,
                                                        Q_SQUARE, index)
    assert len(times) >= 6
    assert 10.0 < omega_h < 100.0  # tens of rad/s, hydraulics.md
    assert measured == pytest.approx(omega_h, rel=0.05)
    assert measured == pytest.approx(omega_with_gravity, rel=0.01)


def test_bad_actuation_fields_name_the_field():
    for text, field in (
            ("{actuation: {kind: pneumatic}}", "actuation.kind"),
            ("{actuation: {valve: {damping_ratio: -1}}}",
             "actuation.valve.damping_ratio"),
            ("{actuation: {lift: {rod_m: 0.09}}}", "actuation.lift.rod_m"),
            ("{actuation: {relief_pressure_bar: 150}}", "actuation"),
            ("{actuation: {rotary_bandwidth_hz: [1, 2]}}",
             "actuation.rotary_bandwidth_hz"),
            ("{actuation: {tilt: {loop_sides_m: [0.1, 0.2]}}}",
             "actuation.tilt.loop_sides_m"),
            ("{actuation: {kind: hydraulic}}", "actuation.kind")):
        with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
            load_scenario(text=text)


def test_hydraulic_defaults_are_the_sourced_numbers():
    config = ActuationConfig()
    assert config.kind == "torque"
    assert CylinderModel(replace(config, kind="hydraulic"),
                         "lift").area_a == pytest.approx(
        math.pi * 0.04 ** 2)
    assert config.lift.dead_volume_a_m3 == 3e-3
    assert config.tilt.dead_volume_a_m3 == 4e-3
    assert config.valve.orifice_coefficient() == pytest.approx(
        100 / 60e3 / math.sqrt(70e5))


@pytest.mark.parametrize("joint", CYLINDER_JOINTS)
def test_the_drawn_mounts_are_a_cylinder_length_apart(joint):
    model = CylinderModel(CONFIG, joint)
    low, high = _urdf_limits()[joint]
    for q in np.linspace(low, high, 30):
        (xa, za), (xb, zb) = mounts(joint, q, model.a, model.b,
                                    model.offset)
        assert math.hypot(xb - xa, zb - za) == pytest.approx(
            model.stroke(q) + model.x0, abs=1e-12)
