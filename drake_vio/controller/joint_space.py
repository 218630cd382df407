"""The joint-space baseline a Drake user would write (docs/controller.md,
"Joint-space baseline"): inverse kinematics of the desired square on the
controller's own model, at build time, onto a joint spline, tracked by
Drake's ``InverseDynamicsController`` on the encoders, with the same
friction compensation. The scenario's ``loop.controller_law:
joint_space_ik`` (drake_vio/loop.py).

It has the task-space controller's ports that the closed loop uses
(``joint_state`` in; ``torque``, ``mode``, ``sigma_min`` out), so it drops
into the same diagram. Its model errors act as they would on hardware: the
spline is what the erroneous model believes follows the square, and the
model reads the encoders plus its joint offsets
(``loop.calibration.model_errors.joint_offset_deg``).

Gains. Near the path, the task-space law's translational error obeys
ë = −k4 e − K_d ė (docs/math.md §3.4, unit mass per coordinate after the
inverse dynamics), and the inverse-dynamics controller makes each joint's
error obey ë = −k_p e − k_d ė. With k_p = k_c4 and k_d = K_d the two loops
have the same poles, so the comparison is at the same closed-loop
bandwidth: ω_n = √k_c4 (17 rad/s for both shipped scenarios).
"""

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import (
    BasicVector,
    Diagram,
    DiagramBuilder,
    LeafSystem,
)
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Gain,
    TrajectorySource,
)

from drake_vio.friction import Friction
from drake_vio.scratch import declare_scratch
from drake_vio.trajectory import square_joint_path
from drake_vio.validation import require_shape

# The mode output of a law with no hybrid state, engaged from the start:
# [θ, j, jumps, engaged, fallbacks] as HybridTaskSpaceController's.
_MODE = (0.0, 1.0, 0.0, 1.0, 0.0)


class _SigmaMin(LeafSystem):
    """σ_min of the tool Jacobian J_E at the model's configuration (the
    task-space controller's ``sigma_min`` output)."""

    def __init__(self, plant, arm, offsets):
        super().__init__()
        self._plant, self._tool = plant, arm.tool_frame
        self._offsets = offsets
        self._plant_context = declare_scratch(
            self, "model context", plant.CreateDefaultContext)
        nq = plant.num_positions()
        self._nq = nq
        self._state = self.DeclareVectorInputPort(
            "joint_state", nq + plant.num_velocities())
        self.DeclareVectorOutputPort("sigma_min", BasicVector(1), self._calc,
                                     {self._state.ticket()})

    def _calc(self, context, output):
        q = self._state.Eval(context)[:self._nq] + self._offsets
        plant_context = self._plant_context.Eval(context)
        self._plant.SetPositions(plant_context, q)
        J = self._plant.CalcJacobianSpatialVelocity(
            plant_context, JacobianWrtVariable.kV, self._tool, np.zeros(3),
            self._plant.world_frame(), self._tool)
        output.SetAtIndex(0, np.linalg.svd(J, compute_uv=False)[-1])


class JointSpaceIkController(Diagram):
    """IK spline + InverseDynamicsController + friction compensation.

    Args:
        controller_plant, arm: the controller's model (``model.
            make_controller_plant``, possibly with errors) and its handles.
        trajectory: the desired square (``SquareConfig``).
        config: ControllerConfig: ``k_c[3]`` and ``k_d`` set the gains
            (module docstring), ``friction`` (already scaled by the model's
            friction error) and ``friction_compensation_epsilon`` the
            compensation.
        q_guess: the start of the IK search (the arm's start).
        joint_offsets: the model's zero-position errors [rad] (nq), added
            to the encoder angles as the model reads them; None = none.
    """

    def __init__(self, controller_plant, arm, trajectory, config, q_guess,
                 joint_offsets=None):
        super().__init__()
        plant = controller_plant
        nq, nv = plant.num_positions(), plant.num_velocities()
        offsets = (np.zeros(nq) if joint_offsets is None else require_shape(
            "JointSpaceIkController joint_offsets", joint_offsets, (nq,)))
        path = square_joint_path(plant, arm, trajectory, samples_per_side=20,
                                 q_guess=np.asarray(q_guess) + offsets)
        builder = DiagramBuilder()
        desired = builder.AddNamedSystem(
            "joint_path", TrajectorySource(path, output_derivative_order=1))
        acceleration = builder.AddNamedSystem(
            "joint_path_acceleration", TrajectorySource(path.derivative(2)))
        k_p, k_d = float(config.k_c[3]), float(config.k_d)
        # controller.integral's k_I as the PID's integral gain: ë = −k_p e −
        # k_d ė − k_p k_I ∫e, the loop the task-space law's reference
        # offset makes (docs/controller.md, "Integral action").
        k_i = k_p * float(config.integral.k_i)
        idc = builder.AddNamedSystem(
            "inverse_dynamics", InverseDynamicsController(
                plant, kp=np.full(nq, k_p), ki=np.full(nq, k_i),
                kd=np.full(nq, k_d), has_reference_acceleration=True))
        # The model reads the encoders plus its zero-position errors.
        reading = builder.AddNamedSystem("model_reading", Adder(2, nq + nv))
        builder.Connect(builder.AddNamedSystem(
            "joint_offsets", ConstantVectorSource(
                np.concatenate([offsets, np.zeros(nv)]))).get_output_port(),
            reading.get_input_port(1))
        builder.ExportInput(reading.get_input_port(0), "joint_state")
        builder.Connect(reading.get_output_port(),
                        idc.get_input_port_estimated_state())
        builder.Connect(desired.get_output_port(),
                        idc.get_input_port_desired_state())
        builder.Connect(acceleration.get_output_port(),
                        idc.get_input_port_desired_acceleration())
        torque = idc.get_output_port_control()
        compensation = config.compensated_friction()
        if compensation is not None:
            friction = builder.AddNamedSystem("friction_model", Friction(
                plant, arm.model_instance, compensation))
            builder.Connect(reading.get_output_port(),
                            friction.GetInputPort("state"))
            compensation = builder.AddNamedSystem(
                "friction_compensation", Gain(-1.0, nv))
            builder.Connect(friction.GetOutputPort("generalized_force"),
                            compensation.get_input_port())
            total = builder.AddNamedSystem("torque_sum", Adder(2, nv))
            builder.Connect(torque, total.get_input_port(0))
            builder.Connect(compensation.get_output_port(),
                            total.get_input_port(1))
            torque = total.get_output_port()
        builder.ExportOutput(torque, "torque")
        mode = builder.AddNamedSystem("mode", ConstantVectorSource(
            np.array(_MODE)))
        builder.ExportOutput(mode.get_output_port(), "mode")
        sigma = builder.AddNamedSystem("sigma", _SigmaMin(plant, arm,
                                                          offsets))
        builder.ConnectInput("joint_state", sigma.get_input_port())
        builder.ExportOutput(sigma.GetOutputPort("sigma_min"), "sigma_min")
        builder.BuildInto(self)
        self._path = path

    @property
    def joint_path(self):
        """The joint spline (model coordinates)."""
        return self._path
