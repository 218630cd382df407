"""The EncoderPose block: the IMU frame's pose from the encoders through
the controller's model (docs/controller.md, "Model errors and feedback").

The reference is the model plant's own pose of its IMU frame, reached
through Drake's kinematics of that frame (the block goes through the tool
frame and X_ST)."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from drake_vio.controller.encoder_pose import EncoderPose
from drake_vio.controller.model import make_controller_plant

Q0 = np.array([0.1, 0.8, -1.0, 0.2, 1.2, 0.3])
OFFSETS = np.radians([0.5, -0.3, 0.2, 0.0, 0.4, -0.1])


def _model():
    plant, arm = make_controller_plant(link_scales=[1.01] * 6)
    context = plant.CreateDefaultContext()
    X_ST = plant.CalcRelativeTransform(context, arm.imu_frame,
                                       arm.tool_frame)
    return plant, arm, X_ST


def _pose(block, x):
    context = block.CreateDefaultContext()
    block.GetInputPort("joint_state").FixValue(context, x)
    return block.GetOutputPort("pose").Eval(context)


def _imu_pose(plant, arm, q):
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return plant.CalcRelativeTransform(context, plant.world_frame(),
                                       arm.imu_frame)


@pytest.mark.parametrize("offsets", [None, OFFSETS])
def test_the_pose_is_the_models_imu_frame_at_the_read_angles(offsets):
    plant, arm, X_ST = _model()
    block = EncoderPose(plant, arm, X_ST, joint_offsets=offsets)
    velocities = np.linspace(-0.5, 0.5, 6)  # not read
    X_WS = _pose(block, np.r_[Q0, velocities])
    expected = _imu_pose(plant, arm,
                         Q0 + (0.0 if offsets is None else offsets))
    np.testing.assert_allclose(X_WS.GetAsMatrix34(),
                               expected.GetAsMatrix34(), atol=1e-12)
    if offsets is not None:  # the offsets move it by millimetres
        assert np.linalg.norm(X_WS.translation()
                              - _imu_pose(plant, arm, Q0).translation()) \
            > 1e-3


def test_with_a_wrong_extrinsic_the_tool_is_still_the_models():
    """X_WS·X_ST = X_WT(q) whatever X_ST the controller believes: the
    extrinsic error cancels in proprioceptive feedback."""
    plant, arm, X_ST = _model()
    X_err = RigidTransform(RollPitchYaw(0.01, -0.02, 0.03), [0.002, 0, 0])
    wrong = X_ST.multiply(X_err)
    X_WS = _pose(EncoderPose(plant, arm, wrong), np.r_[Q0, np.zeros(6)])
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, Q0)
    X_WT = plant.CalcRelativeTransform(context, plant.world_frame(),
                                       arm.tool_frame)
    np.testing.assert_allclose(X_WS.multiply(wrong).GetAsMatrix34(),
                               X_WT.GetAsMatrix34(), atol=1e-12)
    assert np.linalg.norm(X_WS.translation()
                          - _imu_pose(plant, arm, Q0).translation()) > 1e-3


def test_a_sample_that_is_not_finite_raises():
    plant, arm, X_ST = _model()
    block = EncoderPose(plant, arm, X_ST)
    with pytest.raises(RuntimeError, match="not finite"):
        _pose(block, np.full(12, np.nan))


def test_bad_offsets_raise():
    plant, arm, X_ST = _model()
    with pytest.raises(ValueError, match="joint_offsets"):
        EncoderPose(plant, arm, X_ST, joint_offsets=[0.1, 0.2])
