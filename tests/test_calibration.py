"""The paper's argument, on the arm: a proprioceptive task-space controller
inherits its kinematic model's calibration errors, the visual-inertial one
does not (docs/controller.md, "Model errors and feedback")."""

import numpy as np
import pytest

from drake_vio.calibration import perturbed_landmarks
from drake_vio.diagram import build_closed_loop
from drake_vio.scenario import load_scenario
from drake_vio.simulate import metrics, series, simulate


def _tracking(text):
    scenario = load_scenario(name="paper", text=text)
    scenario.duration = 8.0  # 3 s start-up, then 5 s of the first side
    handles, data, wall, status = simulate(scenario, progress=False)
    assert status.status == "ok", status.reason
    m = metrics(scenario, handles, data, wall,
                series(scenario, handles, data), status)
    return m["tracking"]["rms_position_error_m"]


@pytest.mark.slow
def test_exact_model_both_feedbacks_track():
    for feedback in ("visual_inertial", "proprioceptive"):
        assert _tracking(f"loop: {{feedback: {feedback}}}") < 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("errors", [
    "link_length_fraction: [0.01]",
    "joint_offset_deg: [0.5, -0.5, 0.5, -0.5, 0.5, -0.5]"])
def test_calibration_errors_reach_only_the_proprioceptive_scheme(errors):
    vi = _tracking(f"loop: {{calibration: {{model_errors: {{{errors}}}}}}}")
    proprioceptive = _tracking(
        f"loop: {{feedback: proprioceptive, "
        f"calibration: {{model_errors: {{{errors}}}}}}}")
    assert proprioceptive > 0.01  # > 1 cm RMS
    assert vi < 1e-3 and vi < proprioceptive / 20


def test_the_landmark_map_error_is_seeded_with_the_given_rms():
    landmarks = np.zeros((2000, 3))
    moved = perturbed_landmarks(landmarks, 0.002, seed=3)
    rms = np.sqrt(np.mean(np.sum(moved**2, axis=1)))
    assert rms == pytest.approx(0.002, rel=0.05)
    np.testing.assert_array_equal(moved,
                                  perturbed_landmarks(landmarks, 0.002, 3))
    assert not np.array_equal(moved, perturbed_landmarks(landmarks, 0.002, 4))
    assert perturbed_landmarks(landmarks, 0.0, 3) is not None
    np.testing.assert_array_equal(perturbed_landmarks(landmarks, 0.0, 3),
                                  landmarks)


def test_an_extrinsic_error_moves_the_measurements():
    """On the built diagram, the stereo sensor's y_i become
    X_SC X_err X_SC⁻¹ y_i, X_SC from Drake's plant (the controller's
    X_ST X_err shows in the closed-loop test below)."""
    error = "{position_m: [0.001, -0.002, 0.0005], rpy_deg: [0.1, -0.2, 0.3]}"
    exact = load_scenario(name="paper")
    wrong = load_scenario(name="paper",
                          text=f"loop: {{calibration: {{extrinsic_error: "
                               f"{error}}}}}")
    X_err = wrong.loop.calibration.extrinsic_error.transform()
    frames = {}
    for key, scenario in (("exact", exact), ("wrong", wrong)):
        handles = build_closed_loop(scenario, log=False)
        context = handles.diagram.CreateDefaultContext()
        plant, arm = handles.plant, handles.arm
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context),
                           handles.q0)
        stereo = handles.stereo
        y = stereo.GetOutputPort("landmarks").Eval(
            stereo.GetMyContextFromRoot(context)).reshape(-1, 3)
        plant_context = plant.GetMyContextFromRoot(context)
        X_SC = plant.CalcRelativeTransform(plant_context, arm.imu_frame,
                                           arm.camera_frame)
        frames[key] = (y, X_SC)
    y, X_SC = frames["exact"]
    y_wrong = frames["wrong"][0]
    moved = X_SC.multiply(X_err).multiply(X_SC.inverse()).multiply(y.T).T
    np.testing.assert_allclose(y_wrong, moved, atol=1e-12)
    assert np.abs(y_wrong - y).max() > 1e-3


@pytest.mark.slow
def test_the_vi_schemes_own_calibration_costs_about_its_size():
    """1 mm / 0.1° of extrinsic error moves the VI tracking by about that
    much (not by a centimetre, not by nothing)."""
    tracking = _tracking("loop: {calibration: {extrinsic_error: {position_m: "
                         "[0.001, 0.0, 0.0], rpy_deg: [0.1, 0.0, 0.0]}}}")
    assert 5e-4 < tracking < 5e-3


@pytest.mark.slow
def test_the_joint_space_baseline_tracks_and_inherits_the_model_errors():
    exact = _tracking("loop: {controller_law: joint_space_ik}")
    wrong = _tracking("loop: {controller_law: joint_space_ik, calibration: "
                      "{model_errors: {link_length_fraction: [0.01]}}}")
    assert exact < 1e-4 and wrong > 0.01


@pytest.mark.parametrize("method", ["feedback: proprioceptive",
                                    "controller_law: joint_space_ik"])
def test_an_observer_out_of_the_loop_does_not_end_the_run(method):
    """With no landmark in view the VI scheme cannot start (status
    lost_landmarks at t = 0, tests/test_run_status.py); a scheme that does
    not use the estimate runs on."""
    scenario = load_scenario(name="paper", text=(
        "duration: 1.0\nlandmarks: [[30, 0, 0], [31, 0, 0], [30, 1, 0]]\n"
        f"loop: {{{method}}}"))
    _, data, _, status = simulate(scenario, progress=False)
    assert status.status == "ok", status.reason
    assert data["landmark_count"][1][:, 0].max() == 0
