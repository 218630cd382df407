"""The observer on the arm with realistic sensors (30 Hz stereo with pixel
noise, datasheet IMU noise and bias walk), along the paper's square."""

import numpy as np
import pytest

from drake_vio.demos import observer_demo, rig


@pytest.fixture(scope="module")
def run():
    config = observer_demo.ObserverDemoConfig(contrast=False)
    handles = observer_demo.build(config)
    data, wall = rig.simulate(handles["diagram"], handles, handles["logs"],
                              config.duration, config.seed, progress=False)
    metrics = observer_demo.observer_metrics(config, handles, data, wall)
    return config, handles, data, metrics


@pytest.mark.slow
def test_realistic_rms_error_on_the_square(run):
    _, _, _, metrics = run
    observer = metrics["observer"]
    assert metrics["warnings"] == []
    assert observer["rms_position_error_m"] < 5e-3
    assert observer["rms_attitude_error_deg"] < 0.3
    # From the paper's start (0.65 m and 90° off): within 1°, 1 cm in 3 s.
    assert observer["first_within_1deg_1cm_s"] < 3.0
    assert observer["attitude_converged_s"] < 3.0


@pytest.mark.slow
def test_no_spurious_jump_with_noise(run):
    _, _, _, metrics = run
    assert metrics["observer"]["jumps_after_attitude_below_5_deg"] == 0


@pytest.mark.slow
def test_the_estimate_is_of_the_imu_frame(run):
    """Errors are measured against the plant's IMU frame pose, so a wrong
    frame would show as a constant offset; the start error is the paper's
    p̂(0) − p_WS(0)."""
    config, handles, data, _ = run
    t, att, pos, _, poses = observer_demo.estimation_errors(
        handles, data, "observer")
    expected = np.linalg.norm(np.array(config.observer.initial_position)
                              - poses[0].translation())
    assert pos[0] == pytest.approx(expected, rel=1e-6)
    assert att[0] == pytest.approx(90.0, abs=1e-6)  # R̂(0) = I, tool down
    assert np.median(pos[t > 10]) < 5e-3
