"""The arm's coupled modes at its start pose (docs/hydraulics.md §10).

The plant alone, no controller: the arm (with the jib's compliant joint
when ``arm.flexibility`` is on) and, with hydraulic actuation, the lift
and tilt cylinders with their spools closed, their chambers at the hold
pressures that carry gravity at the start pose. The slew and wrist joints
are held (their actuators hold position against these modes), and so are
lift and tilt with torque actuation (an ideal torque source has no
stiffness of its own: the jib's mode is then the one with every joint
held).

The modes are the eigenvalues of the finite-difference Jacobian of the
diagram's state derivative over the free joints' [q; v] and the chamber
pressures. At rest the spool passes no flow, and neither cylinder friction
model adds stiffness (Zhu–Piedboeuf's fades out at rest; tanh's adds
damping F_C/ε), so the oil columns are springs β·A²/V on the pistons,
coupled through the arm's mass matrix, gravity and the jib's spring.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    MatrixGain,
    Multiplexer,
)

from drake_vio.actuation.config import CYLINDER_JOINTS
from drake_vio.actuation.cylinder import HydraulicCylinder
from drake_vio.arm import JOINT_NAMES, add_hydraulic_arm, add_payload
from drake_vio.diagram import _IK_GUESS, start_configuration
from drake_vio.jib import (
    add_flexible_hydraulic_arm,
    compliance_for,
    jib_spring,
)
from drake_vio.trajectory import SquareTrajectory
from drake_vio.validation import scenario_errors

# Central-difference steps: rad, rad/s, bar.
_STEP_Q, _STEP_V, _STEP_P = 1e-6, 1e-6, 1e-4
# Eigenvalues with |Im λ| below this [rad/s] are not oscillatory modes.
_MIN_OMEGA = 1e-2


@dataclass
class Mode:
    """One oscillatory mode: frequency [Hz] (damped), damping ratio, and
    its shape, joint name → amplitude (signed, the largest 1)."""

    frequency_hz: float
    damping_ratio: float
    shape: dict


@dataclass
class OpenLoop:
    """The plant without a controller (module docstring): ``diagram``,
    ``plant``, ``arm``, ``cylinders`` (lift, tilt; empty with torque
    actuation), ``free`` (the free joints), ``q0`` (the start)."""

    diagram: object
    plant: MultibodyPlant
    arm: object
    cylinders: tuple
    free: tuple
    q0: np.ndarray


def build_open_loop(scenario):
    """The OpenLoop of ``scenario`` (module docstring)."""
    scenario.validate()
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(0.0))
    trajectory = SquareTrajectory(scenario.trajectory)
    flexibility = scenario.arm.flexibility
    if flexibility.enabled:
        jib = compliance_for(flexibility, trajectory.motion(0.0)[0],
                             _IK_GUESS, scenario.arm.payload)
        arm = add_flexible_hydraulic_arm(plant, jib)
    else:
        arm = add_hydraulic_arm(plant)
    add_payload(plant, arm, scenario.arm.payload)
    plant.Finalize()
    q0 = start_configuration(scenario, plant, arm, trajectory)
    actuation = scenario.actuation
    free = []
    cylinders = []
    if actuation.hydraulic:
        state = plant.get_state_output_port(arm.model_instance)
        nq = len(JOINT_NAMES)
        # The cylinders read the six actuated joints' [q; v].
        select = np.zeros((2 * nq, state.size()))
        for k, joint in enumerate(arm.joints):
            select[k, joint.position_start()] = 1.0
            select[nq + k, plant.num_positions()
                   + joint.velocity_start()] = 1.0
        split = builder.AddNamedSystem("actuated_state", MatrixGain(select))
        builder.Connect(state, split.get_input_port())
        closed = builder.AddNamedSystem("closed_spool",
                                        ConstantVectorSource([0.0]))
        mux = builder.AddNamedSystem("actuation_mux",
                                     Multiplexer(plant.num_actuators()))
        held = builder.AddNamedSystem("held_torque",
                                      ConstantVectorSource([0.0]))
        for joint_name in CYLINDER_JOINTS:
            i = JOINT_NAMES.index(joint_name)
            cylinder = builder.AddNamedSystem(
                f"{joint_name}_cylinder",
                HydraulicCylinder(actuation, joint_name, i, nq))
            builder.Connect(split.get_output_port(),
                            cylinder.GetInputPort("state"))
            builder.Connect(closed.get_output_port(),
                            cylinder.GetInputPort("spool_command"))
            builder.Connect(cylinder.GetOutputPort("joint_torque"),
                            mux.get_input_port(i))
            cylinders.append(cylinder)
            free.append(arm.joints[i])
        for i in range(plant.num_actuators()):
            if JOINT_NAMES[i] not in CYLINDER_JOINTS:
                builder.Connect(held.get_output_port(),
                                mux.get_input_port(i))
        builder.Connect(mux.get_output_port(),
                        plant.get_actuation_input_port())
    else:
        builder.ExportInput(plant.get_actuation_input_port(), "actuation")
    if arm.flex_joint is not None:
        free.append(arm.flex_joint)
    return OpenLoop(builder.Build(), plant, arm, tuple(cylinders),
                    tuple(free), np.asarray(q0, float))


def rest_positions(loop: OpenLoop, plant_context):
    """The start pose with the jib's compliant joint (if any) at its
    static equilibrium under the plant's gravity in ``plant_context``
    (whose parameters may differ from the start's: k·θ = τ_g,flex, by
    fixed-point iteration, as ``jib.static_sag``)."""
    q = loop.q0.copy()
    flex = loop.arm.flex_joint
    if flex is None:
        return q
    plant = loop.plant
    stiffness = jib_spring(plant, loop.arm).default_stiffness()
    index, v = flex.position_start(), flex.velocity_start()
    for _ in range(100):
        plant.SetPositions(plant_context, q)
        new = float(plant.CalcGravityGeneralizedForces(plant_context)[v]
                    / stiffness)
        done = abs(new - q[index]) < 1e-15
        q[index] = new
        if done:
            break
    return q


def _rest_context(loop: OpenLoop, prepare=None):
    """A context at rest at ``rest_positions``: held joints locked, each
    cylinder at the hold pressures of the gravity torque there, spools
    closed. ``prepare(plant, plant_context)`` may change the plant's
    parameters first (e.g. a body's mass)."""
    diagram, plant = loop.diagram, loop.plant
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    if prepare is not None:
        prepare(plant, plant_context)
    q0 = rest_positions(loop, plant_context)
    plant.SetPositions(plant_context, q0)
    if not loop.cylinders:
        diagram.get_input_port(0).FixValue(
            context, np.zeros(plant.num_actuators()))
    gravity = -plant.CalcGravityGeneralizedForces(plant_context)
    for cylinder in loop.cylinders:
        i = JOINT_NAMES.index(cylinder.model.joint)
        joint = loop.arm.joints[i]
        force = (gravity[joint.velocity_start()]
                 / cylinder.model.lever(q0[joint.position_start()]))
        cylinder.set_state(cylinder.GetMyMutableContextFromRoot(context),
                           0.0, cylinder.model.hold_pressures(force))
    free = {j.index() for j in loop.free}
    for joint in loop.arm.joints:
        if joint.index() not in free:
            joint.Lock(plant_context)
    return context


def linearization(loop: OpenLoop, prepare=None):
    """(A, names): the central-difference Jacobian of the state derivative
    over x = [q_free, v_free, p_A, p_B per cylinder (bar)] at rest
    (``_rest_context``), and the names of x's entries."""
    plant = loop.plant
    context = _rest_context(loop, prepare)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    nq = plant.num_positions()
    qi = [j.position_start() for j in loop.free]
    vi = [j.velocity_start() for j in loop.free]
    cyl_contexts = [c.GetMyMutableContextFromRoot(context)
                    for c in loop.cylinders]
    base_q = plant.GetPositions(plant_context).copy()
    base_p = [c.get_continuous_state_vector().CopyToVector().copy()
              for c in cyl_contexts]
    x0 = np.concatenate([base_q[qi], np.zeros(len(vi))]
                        + [p[2:4] for p in base_p])
    names = ([f"q_{j.name()}" for j in loop.free]
             + [f"v_{j.name()}" for j in loop.free]
             + [f"{c.model.joint}_{side}" for c in loop.cylinders
                for side in ("p_A", "p_B")])
    n = len(loop.free)

    def rate(x):
        q = base_q.copy()
        q[qi] = x[:n]
        v = np.zeros(plant.num_velocities())
        v[vi] = x[n:2 * n]
        plant.SetPositions(plant_context, q)
        plant.SetVelocities(plant_context, v)
        for k, cc in enumerate(cyl_contexts):
            xc = base_p[k].copy()
            xc[2:4] = x[2 * n + 2 * k:2 * n + 2 * k + 2]
            cc.SetContinuousState(xc)
        xdot = plant.EvalTimeDerivatives(plant_context).CopyToVector()
        out = [xdot[qi], xdot[nq + np.asarray(vi, int)]]
        for c, cc in zip(loop.cylinders, cyl_contexts, strict=True):
            out.append(c.EvalTimeDerivatives(cc).CopyToVector()[2:4])
        return np.concatenate(out)

    steps = np.concatenate([np.full(n, _STEP_Q), np.full(n, _STEP_V),
                            np.full(2 * len(loop.cylinders), _STEP_P)])
    jacobian = np.zeros((len(x0), len(x0)))
    for i, h in enumerate(steps):
        up, down = x0.copy(), x0.copy()
        up[i] += h
        down[i] -= h
        jacobian[:, i] = (rate(up) - rate(down)) / (2.0 * h)
    return jacobian, names


def modes_of(loop: OpenLoop, prepare=None):
    """The oscillatory modes (``Mode``), lowest first."""
    jacobian, _ = linearization(loop, prepare)
    values, vectors = np.linalg.eig(jacobian)
    n = len(loop.free)
    names = [j.name() for j in loop.free]
    modes = []
    for k, lam in enumerate(values):
        if lam.imag <= _MIN_OMEGA:
            continue
        shape = vectors[:n, k]
        big = shape[np.argmax(np.abs(shape))]
        shape = (shape / big).real
        modes.append(Mode(float(lam.imag / (2.0 * np.pi)),
                          float(-lam.real / abs(lam)),
                          dict(zip(names, (float(s) for s in shape),
                                   strict=True))))
    return sorted(modes, key=lambda m: m.frequency_hz)


def coupled_modes(scenario, prepare=None):
    """``modes_of`` the scenario's OpenLoop; bad input raises
    ScenarioError naming the field."""
    with scenario_errors():
        loop = build_open_loop(scenario)
    return modes_of(loop, prepare)


def modes_hz(scenario):
    """metrics.json's ``arm.modes_hz``: the modes' frequencies [Hz]
    (empty for the rigid arm on torque actuation)."""
    if not (scenario.actuation.hydraulic
            or scenario.arm.flexibility.enabled):
        return []
    return [m.frequency_hz for m in coupled_modes(scenario)]


def format_modes(modes):
    """The ``drake-vio modes`` table, one line a mode."""
    if not modes:
        return ("no modes: every joint is a torque source with no "
                "stiffness (rigid arm, torque actuation)")
    lines = [f"{'mode':>4}  {'Hz':>7}  {'damping':>7}  shape by joint"]
    for k, mode in enumerate(modes, 1):
        shape = ", ".join(f"{name} {value:+.3f}"
                          for name, value in mode.shape.items())
        lines.append(f"{k:>4}  {mode.frequency_hz:7.3f}  "
                     f"{mode.damping_ratio:7.4f}  {shape}")
    return "\n".join(lines)
