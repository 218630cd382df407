"""The desired square: corners, timing, and z_d / ż_d by differentiation."""

import numpy as np
import pytest
from pydrake.math import RollPitchYaw

from drake_vio.lie import se3_log
from drake_vio.trajectory import (
    SquareConfig,
    SquareTrajectory,
    square_corners,
    square_path,
    square_position,
)


def _corners(config):
    return square_corners(config.center, config.side, config.plane)


def test_corners_are_the_papers():
    np.testing.assert_allclose(_corners(SquareConfig()), [
        [3.0, 0, 0.75], [3.5, 0, 0.75], [3.5, 0, 1.25], [3.0, 0, 1.25]])
    np.testing.assert_allclose(square_corners((0, 0, 0), 2.0, "xy")[2],
                               [1, 1, 0])


def test_timing_rest_lap_rest():
    traj = SquareTrajectory(SquareConfig(seconds_per_side=5.0, start_s=2.0))
    corners = _corners(SquareConfig())
    for t, k in ((0.0, 0), (2.0, 0), (7.0, 1), (12.0, 2), (17.0, 3),
                 (22.0, 0), (30.0, 0)):
        X, z, _ = traj.motion(t)
        np.testing.assert_allclose(X.translation(), corners[k], atol=1e-12)
        np.testing.assert_allclose(z, 0, atol=1e-12)  # rest at corners
    X, _, _ = traj.motion(4.5)  # half-way along the first side
    np.testing.assert_allclose(X.translation(), [3.25, 0, 0.75])
    # Tool x-axis down.
    np.testing.assert_allclose(X.rotation().matrix()[:, 0], [0, 0, -1],
                               atol=1e-12)


@pytest.mark.parametrize("t", [2.7, 6.1, 9.9, 13.3, 19.2])
def test_twist_and_rate_match_finite_differences(t):
    traj = SquareTrajectory(SquareConfig(seconds_per_side=5.0, start_s=2.0))
    h = 1e-5
    X_minus, z_minus, _ = traj.motion(t - h)
    X_plus, z_plus, _ = traj.motion(t + h)
    _, z, zdot = traj.motion(t)
    # Body twist: X_d(t+h) = X_d(t−h) exp(2h ẑ).
    twist = se3_log(X_minus.inverse().multiply(X_plus).GetAsMatrix4()) / (
        2 * h)
    np.testing.assert_allclose(twist, z, atol=1e-7)
    np.testing.assert_allclose((z_plus - z_minus) / (2 * h), zdot,
                               atol=1e-6)


@pytest.mark.parametrize("t", [0.0, 1.3, 4.0, 6.5, 12.2, 19.0, 25.0])
def test_motion_matches_square_position_in_another_plane(t):
    traj = SquareTrajectory(SquareConfig(
        center=[1.0, 2.0, 0.5], side=0.3, plane="xy", seconds_per_side=2.0,
        start_s=1.0, rpy_deg=[10.0, -20.0, 30.0]))
    p, v, a = square_position(t - 1.0, (1.0, 2.0, 0.5), 0.3, 2.0, "xy")
    R = RollPitchYaw(np.radians([10.0, -20.0, 30.0])).ToRotationMatrix()
    X, z, zdot = traj.motion(t)
    np.testing.assert_allclose(X.translation(), p, atol=1e-12)
    np.testing.assert_allclose(X.rotation().matrix(), R.matrix())
    np.testing.assert_allclose(z, np.r_[0, 0, 0, R.matrix().T @ v],
                               atol=1e-12)
    np.testing.assert_allclose(zdot, np.r_[0, 0, 0, R.matrix().T @ a],
                               atol=1e-12)


def test_output_ports_follow_time():
    traj = SquareTrajectory(SquareConfig(start_s=1.0))
    context = traj.CreateDefaultContext()
    context.SetTime(3.5)
    X = traj.GetOutputPort("desired_pose").Eval(context)
    np.testing.assert_allclose(X.translation(),
                               traj.motion(3.5)[0].translation())
    np.testing.assert_allclose(
        traj.GetOutputPort("desired_twist").Eval(context),
        traj.motion(3.5)[1])


@pytest.mark.parametrize("config", [
    SquareConfig(),
    SquareConfig(center=[1.0, 2.0, 0.5], side=0.3, plane="xy",
                 seconds_per_side=2.0, start_s=0.0,
                 rpy_deg=[10.0, -20.0, 30.0])])
def test_the_drake_blocks_are_the_closed_form(config):
    """The TrajectorySource's outputs (``square_path`` and its
    derivatives through the MatrixGain) equal ``motion`` at every time:
    the rests, each side, the corners (the breaks) and after the lap."""
    traj = SquareTrajectory(config)
    context = traj.CreateDefaultContext()
    T, start = config.seconds_per_side, config.start_s
    times = np.concatenate((np.linspace(0.0, start + 4 * T + 10.0, 397),
                            start + T * np.arange(5)))
    for t in times:
        context.SetTime(t)
        X, z, zdot = traj.motion(t)
        y = traj.GetOutputPort("desired_pose_vector").Eval(context)
        np.testing.assert_allclose(y[:9], X.rotation().matrix().ravel(),
                                   atol=1e-15)
        np.testing.assert_allclose(y[9:], X.translation(), rtol=0,
                                   atol=1e-14)
        np.testing.assert_allclose(
            traj.GetOutputPort("desired_pose").Eval(context)
            .GetAsMatrix34(), X.GetAsMatrix34(), atol=1e-14)
        np.testing.assert_allclose(
            traj.GetOutputPort("desired_twist").Eval(context), z,
            atol=1e-14)
        np.testing.assert_allclose(
            traj.GetOutputPort("desired_twist_rate").Eval(context), zdot,
            atol=1e-14)


def test_the_path_is_quintic_on_each_side():
    """Degree 5 on the sides, 0 on the rests (the rest-to-rest scaling is
    exactly a quintic)."""
    path = square_path(SquareConfig())
    assert path.get_number_of_segments() == 6
    degrees = [path.getPolynomial(k, 9, 0).GetDegree()
               for k in range(6)]
    assert degrees == [0, 5, 5, 5, 5, 0]


@pytest.mark.parametrize("kwargs, match", [
    ({"side": 0.0}, "trajectory.side"),
    ({"seconds_per_side": -1.0}, "trajectory.seconds_per_side"),
    ({"plane": "xw"}, "trajectory.plane"),
    ({"center": [1, 2]}, "trajectory.center"),
    ({"start_s": -1.0}, "trajectory.start_s"),
    ({"rpy_deg": [0.0, 90.0]}, "trajectory.rpy_deg")])
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SquareTrajectory(SquareConfig(**kwargs))


def test_the_default_square_is_the_papers_scenario():
    """The block's default config is the paper scenario's trajectory
    (docs/arm.md §3), read from the shipped scenario file."""
    from drake_vio.scenario import load_scenario
    assert load_scenario(name="paper").trajectory == SquareConfig()
