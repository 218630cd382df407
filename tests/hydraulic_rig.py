"""A test rig for the valve-cylinder blocks: the arm in a continuous
MultibodyPlant with its (hydraulic) joint friction, the lift and tilt
cylinders on constant spool commands, slew and wrist joints locked; every
signal logged at ``log_period``."""

from dataclasses import replace

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    LogVectorOutput,
    Multiplexer,
)

from drake_vio.actuation.config import ActuationConfig, CylinderFriction
from drake_vio.actuation.cylinder import HydraulicCylinder
from drake_vio.arm import add_hydraulic_arm
from drake_vio.diagram import joint_friction
from drake_vio.friction import Friction, FrictionParams

Q_SQUARE = np.array([0.0, 0.95, -1.35, 0.0, 1.18, 0.0])


def hydraulic_config(coulomb=4000.0, viscous=3000.0,
                     friction_model="zhu_piedboeuf", **fields):
    config = ActuationConfig(kind="hydraulic", **fields)
    config.friction = replace(CylinderFriction(), model=friction_model,
                              coulomb_n=coulomb, viscous_n_s_per_m=viscous)
    return config.validate()


def build_rig(config, commands=(0.0, 0.0), log_period=1e-3,
              spool_source=None, joint_friction_on=True,
              cylinder_type=HydraulicCylinder, extra=None):
    """(diagram, plant, arm, cylinders, logs). ``spool_source``: None
    (constant ``commands``) or a system with one output of size 2;
    ``cylinder_type``: the cylinder block's class; ``extra``: None or
    ``extra(builder, plant, state, cylinders)``, which adds and wires more
    blocks (its return value lands in ``logs["extra"]``)."""
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(0.0))
    arm = add_hydraulic_arm(plant)
    plant.Finalize()
    state = plant.get_state_output_port(arm.model_instance)
    friction = builder.AddSystem(Friction(
        plant, arm.model_instance, joint_friction(config) if
        joint_friction_on else _no_friction()))
    builder.Connect(state, friction.GetInputPort("state"))
    builder.Connect(friction.GetOutputPort("generalized_force"),
                    plant.get_applied_generalized_force_input_port())
    if spool_source is None:
        spool_source = ConstantVectorSource(np.asarray(commands, float))
    source = builder.AddSystem(spool_source)
    split = builder.AddSystem(Demultiplexer(2, 1))
    builder.Connect(source.get_output_port(0), split.get_input_port())
    mux = builder.AddSystem(Multiplexer(6))
    zero = builder.AddSystem(ConstantVectorSource([0.0]))
    cylinders = []
    for k, (name, index) in enumerate((("lift", 1), ("tilt", 2))):
        cylinder = builder.AddNamedSystem(
            f"{name}_cylinder", cylinder_type(config, name, index, 6))
        builder.Connect(state, cylinder.GetInputPort("state"))
        builder.Connect(split.get_output_port(k),
                        cylinder.GetInputPort("spool_command"))
        builder.Connect(cylinder.GetOutputPort("joint_torque"),
                        mux.get_input_port(index))
        cylinders.append(cylinder)
    for i in (0, 3, 4, 5):
        builder.Connect(zero.get_output_port(), mux.get_input_port(i))
    builder.Connect(mux.get_output_port(), plant.get_actuation_input_port())
    logs = {"state": LogVectorOutput(state, builder, log_period)}
    for cylinder in cylinders:
        name = cylinder.model.joint
        for port in ("pressures", "spool", "stroke", "force"):
            logs[f"{name}_{port}"] = LogVectorOutput(
                cylinder.GetOutputPort(port), builder, log_period)
    if extra is not None:
        logs["extra"] = extra(builder, plant, state, cylinders)
    return builder.Build(), plant, arm, cylinders, logs


def _no_friction():
    return FrictionParams(coulomb=[0.0] * 6, viscous=[0.0] * 6)


def start(diagram, plant, arm, cylinders, q=Q_SQUARE, v=None,
          pressures=None, lock=(0, 3, 4, 5), accuracy=1e-8,
          max_step=1e-4, spool=0.0):
    """A simulator at rest at ``q`` (velocities ``v``), each cylinder at
    ``pressures[k]`` (default: the hold pressures of the gravity torque at
    ``q``), the joints ``lock`` locked; error-controlled RK3."""
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, q)
    if v is not None:
        plant.SetVelocities(plant_context, v)
    hold = -plant.CalcGravityGeneralizedForces(plant_context)
    for k, cylinder in enumerate(cylinders):
        index = (1, 2)[k]
        p = (cylinder.model.hold_pressures(
            hold[index] / cylinder.model.lever(q[index]))
            if pressures is None else pressures[k])
        cylinder.set_state(cylinder.GetMyMutableContextFromRoot(context),
                           spool, p)
    for i in lock:
        arm.joints[i].Lock(plant_context)
    ApplySimulatorConfig(SimulatorConfig(
        integration_scheme="runge_kutta3", max_step_size=max_step,
        accuracy=accuracy, use_error_control=True), simulator)
    simulator.Initialize()
    return simulator


def logged(logs, simulator):
    """name → (times, values N×k) of every log."""
    context = simulator.get_context()
    out = {}
    for name, log in logs.items():
        if name == "extra":
            continue
        entry = log.FindLog(context)
        out[name] = (entry.sample_times().copy(), entry.data().T.copy())
    return out
