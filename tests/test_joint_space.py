"""The joint-space baseline: its IK spline follows the square on the model
it was solved on, and it drops into the closed loop behind the same
ports."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from drake_vio.controller.joint_space import JointSpaceIkController
from drake_vio.controller.model import make_controller_plant
from drake_vio.controller.system import (
    ControllerConfig,
    HybridTaskSpaceController,
)
from drake_vio.diagram import build_closed_loop
from drake_vio.lie import rotation_angle
from drake_vio.loop import LoopConfig
from drake_vio.scenario import load_scenario
from drake_vio.trajectory import SquareConfig, SquareTrajectory

GUESS = np.array([0.0, 0.95, -1.35, 0.0, 1.18, 0.0])


def test_the_ik_spline_puts_the_models_tool_on_the_square():
    plant, arm = make_controller_plant()
    config = SquareConfig(start_s=1.0)
    controller = JointSpaceIkController(plant, arm, config,
                                        ControllerConfig(), GUESS)
    path = controller.joint_path
    square = SquareTrajectory(config)
    context = plant.CreateDefaultContext()
    worst_knot, worst_between = 0.0, 0.0
    for t in np.linspace(0.0, 1.0 + square.lap_s, 403):
        plant.SetPositions(context, path.value(t).ravel())
        X = plant.CalcRelativeTransform(context, plant.world_frame(),
                                        arm.tool_frame)
        X_d = square.motion(t)[0]
        error = np.linalg.norm(X.translation() - X_d.translation())
        angle = rotation_angle(X.rotation().matrix().T
                               @ X_d.rotation().matrix())
        knot = abs((t - 1.0) * 4 % 1.0) < 1e-9  # 20 knots per 5 s side
        if knot:
            worst_knot = max(worst_knot, error, angle)
        worst_between = max(worst_between, error)
    assert worst_knot < 1e-8
    assert worst_between < 1e-4  # the spline between the IK knots


def test_joint_offsets_shift_the_spline_the_model_reads():
    plant, arm = make_controller_plant()
    offsets = [0.5, -0.5, 0.25, 0.0, 0.1, -0.2]
    exact = JointSpaceIkController(plant, arm, SquareConfig(),
                                   ControllerConfig(), GUESS)
    shifted = JointSpaceIkController(
        plant, arm, SquareConfig(), ControllerConfig(), GUESS,
        joint_offsets=np.radians(offsets))
    # The same model solves the same IK: the same path, read at q + offset.
    np.testing.assert_allclose(shifted.joint_path.value(5.0),
                               exact.joint_path.value(5.0), atol=1e-8)
    builder = DiagramBuilder()
    block = builder.AddSystem(shifted)
    builder.ExportInput(block.GetInputPort("joint_state"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    q = exact.joint_path.value(0.0).ravel() - np.radians(offsets)
    diagram.get_input_port(0).FixValue(context, np.r_[q, np.zeros(6)])
    block_context = block.GetMyContextFromRoot(context)
    # At rest on the model's start: the torque is the model's gravity
    # holding torque, nothing from the PD terms, and M q̈_d of the spline's
    # start (about 0.01 N·m; a missed 0.5° offset would be ~50 N·m).
    model_context = plant.CreateDefaultContext()
    plant.SetPositions(model_context, q + np.radians(offsets))
    np.testing.assert_allclose(
        block.GetOutputPort("torque").Eval(block_context),
        -plant.CalcGravityGeneralizedForces(model_context), rtol=0,
        atol=0.1)
    np.testing.assert_array_equal(
        block.GetOutputPort("mode").Eval(block_context), [0, 1, 0, 1, 0])
    assert block.GetOutputPort("sigma_min").Eval(block_context)[0] > 0.1


@pytest.mark.parametrize("law", ["hybrid_task_space", "joint_space_ik"])
def test_the_law_is_checked_by_name(law):
    LoopConfig(controller_law=law).validate()
    with pytest.raises(ValueError, match="loop.controller_law"):
        LoopConfig(controller_law="ik").validate()


@pytest.mark.parametrize("text, block", [
    ("", HybridTaskSpaceController),
    ("loop: {controller_law: joint_space_ik}", JointSpaceIkController),
])
def test_the_diagram_builds_the_controller_of_the_loop_section(text, block):
    assert type(build_closed_loop(load_scenario(text=text),
                                  log=False).controller) is block
