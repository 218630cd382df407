"""The paper's argument, on the arm: a proprioceptive task-space controller
inherits its kinematic model's calibration errors, the visual-inertial one
does not (docs/controller.md, "Model errors and feedback")."""

import pytest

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
        assert _tracking(f"controller: {{feedback: {feedback}}}") < 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("errors", [
    "link_length_fraction: [0.01]",
    "joint_offset_deg: [0.5, -0.5, 0.5, -0.5, 0.5, -0.5]"])
def test_calibration_errors_reach_only_the_proprioceptive_scheme(errors):
    vi = _tracking(f"controller: {{model_errors: {{{errors}}}}}")
    proprioceptive = _tracking(
        f"controller: {{feedback: proprioceptive, "
        f"model_errors: {{{errors}}}}}")
    assert proprioceptive > 0.01  # > 1 cm RMS
    assert vi < 1e-3 and vi < proprioceptive / 20
