"""The EncoderPose block: the IMU frame's pose from the encoders alone.

Proprioceptive feedback (the scenario's ``loop.feedback: proprioceptive``;
docs/controller.md, "Model errors and feedback") drives the task-space
law with the pose its own model of the arm gives the encoder angles
instead of the observer's estimate. This block computes that pose,

    X_WS = X_WT(q + offsets) · X_ST⁻¹,

by the forward kinematics of the controller's plant (``model.
make_controller_plant``, with its link-length and mass errors) at the
encoder angles plus the model's zero-position errors (``joint_offsets``,
the same ones the controller adds), and X_ST the controller's IMU-to-tool
transform (with the loop's extrinsic error), so that the controller's
X̂_WT = X_WS·X_ST is the model's X_WT(q + offsets). The diagram connects
its ``pose`` to the controller's ``estimated_pose`` input in place of the
observer's.
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import LeafSystem

from drake_vio.arm import Arm
from drake_vio.scratch import declare_scratch
from drake_vio.validation import require_shape


class EncoderPose(LeafSystem):
    """X_WS of the encoder angles through the controller's model (module
    docstring).

    Input ports:
        ``joint_state``: encoder [q; q̇] (nq + nv of the controller plant;
            q̇ is not read).

    Output ports:
        ``pose``: RigidTransform X_WS.

    Args:
        controller_plant: the controller's finalized plant of the arm. Its
            context is owned by this system; keep the plant alive.
        arm: the arm's handles in ``controller_plant``.
        X_ST: the controller's pose of T in the IMU frame S.
        joint_offsets: the model's zero-position errors [rad] (nq), added
            to the encoder angles; None = none.
    """

    def __init__(self, controller_plant: MultibodyPlant, arm: Arm,
                 X_ST: RigidTransform, joint_offsets=None):
        super().__init__()
        plant = controller_plant
        if not plant.is_finalized():
            raise ValueError("EncoderPose needs a finalized controller "
                             "plant")
        nq = plant.num_positions()
        self._nq = nq
        self._plant = plant
        self._W = plant.world_frame()
        self._T = arm.tool_frame
        self._X_TS = RigidTransform(X_ST).inverse()
        offsets = (np.zeros(nq) if joint_offsets is None else require_shape(
            "EncoderPose joint_offsets", joint_offsets, (nq,)))
        self._offsets = offsets if np.any(offsets) else None
        self._plant_context = declare_scratch(
            self, "model context", plant.CreateDefaultContext)
        self._joint_state = self.DeclareVectorInputPort(
            "joint_state", nq + plant.num_velocities())
        self.DeclareAbstractOutputPort(
            "pose", lambda: AbstractValue.Make(RigidTransform()),
            self._calc_pose,
            prerequisites_of_calc={self._joint_state.ticket()})

    def _calc_pose(self, context, output):
        q = self._joint_state.Eval(context)[:self._nq]
        if not math.isfinite(q.sum()):  # any NaN or ±inf
            raise RuntimeError(
                "EncoderPose: the joint_state input is not finite (a "
                "sampled encoder before its first sample, or a diverged "
                "simulation)")
        if self._offsets is not None:
            q = q + self._offsets
        plant_context = self._plant_context.Eval(context)
        self._plant.SetPositions(plant_context, q)
        output.set_value(self._plant.CalcRelativeTransform(
            plant_context, self._W, self._T).multiply(self._X_TS))
