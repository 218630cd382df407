"""The noise-aware start-up rule (controller/engagement.py
``consistency``, observer ``reference.normalized_residual``;
docs/controller.md, "Start-up"): the normalized residual is χ²-like with
the true pose (a Monte Carlo check), the rule refuses an estimate offset
by several σ of the measurement noise and accepts one within it, and with
noise-free sensors it is the absolute rule."""

import math

import numpy as np
import pytest
from scenario_runs import run_metrics

from drake_vio.controller.engagement import consistency
from drake_vio.controller.system import ControllerConfig
from drake_vio.landmarks import DEFAULT_LANDMARKS_W
from drake_vio.observer.reference import normalized_residual

CONFIG = ControllerConfig(engage_residual_m=0.005)
R = np.eye(3)
P = np.array([3.3, 0.0, 1.0])
# Measurements of the default landmarks from (R, P), y_i = Rᵀ(p_i − P), with
# a stereo-like covariance in S: 1 mm across, 10 mm along the line of sight
# (here S's z-axis).
Y = (DEFAULT_LANDMARKS_W - P) @ R
SIGMA = np.tile(np.diag([1e-3, 1e-3, 1e-2]) ** 2, (len(Y), 1, 1))
FLOOR = 1e-4


def _noisy(rng):
    """Y plus a draw of N(0, Σ_i) (Σ_i is diagonal)."""
    return Y + rng.standard_normal(Y.shape) * np.sqrt(
        np.diagonal(SIGMA, axis1=1, axis2=2))


def test_with_the_true_pose_the_normalized_residual_averages_one():
    rng = np.random.default_rng(0)
    values = [normalized_residual(R, P, DEFAULT_LANDMARKS_W, _noisy(rng),
                                  SIGMA, FLOOR) for _ in range(2000)]
    n = 3 * len(Y)
    assert np.mean(values) == pytest.approx(1.0, abs=0.03)
    # χ²(3m)/3m has variance 2/3m.
    assert np.var(values) == pytest.approx(2.0 / n, rel=0.15)


@pytest.mark.parametrize("sigmas, accepted", [(1.0, True), (2.0, True),
                                              (6.0, False), (10.0, False)])
def test_the_rule_refuses_an_estimate_offset_by_several_sigma(sigmas,
                                                               accepted):
    """p̂ off by k σ across the line of sight (k·1 mm along x): r² grows
    by k²/3 over the noise's 1, so the bound 9 refuses k ≳ 4.9."""
    rng = np.random.default_rng(1)
    offset = np.array([sigmas * 1e-3, 0.0, 0.0])
    r2 = np.median([normalized_residual(
        R, P + offset, DEFAULT_LANDMARKS_W, _noisy(rng), SIGMA, FLOOR)
        for _ in range(200)])
    assert r2 == pytest.approx(1.0 + sigmas ** 2 / 3.0, rel=0.2)
    # With a residual above the absolute threshold, r² decides.
    consistent, _ = consistency(0.05, r2, CONFIG)
    assert consistent is accepted


def test_with_noise_free_sensors_the_rule_is_the_absolute_one():
    zero = np.zeros_like(SIGMA)
    for error in (1e-5, 4e-4, 1e-3, 4e-3, 6e-3, 0.04, 0.06):
        offset = np.array([error, 0.0, 0.0])
        r2 = normalized_residual(R, P + offset, DEFAULT_LANDMARKS_W, Y,
                                 zero, FLOOR)
        assert r2 == pytest.approx(error ** 2 / (3 * FLOOR ** 2))
        residual = error  # a pure offset: every residual is ‖offset‖
        assert consistency(residual, r2, CONFIG) == consistency(
            residual, None, CONFIG)


def test_a_residual_the_noise_explains_does_not_fall_back():
    # 8 cm of residual with noise that explains it (r² 2): consistent
    # enough to stay engaged; the same residual unexplained (r² 500) is not.
    assert consistency(0.08, 2.0, CONFIG) == (True, False)
    assert consistency(0.08, 500.0, CONFIG) == (False, True)
    assert consistency(0.08, None, CONFIG) == (False, True)
    assert consistency(0.001, None, CONFIG) == (True, False)
    off = ControllerConfig(engage_residual_m=0.005,
                           engage_normalized_residual=None)
    assert consistency(0.01, 1.0, off) == (False, False)


def test_bad_thresholds_name_the_field():
    with pytest.raises(ValueError, match="engage_normalized_residual"):
        ControllerConfig(engage_normalized_residual=-1.0).validate()
    with pytest.raises(ValueError, match="fallback_normalized_residual"):
        ControllerConfig(engage_normalized_residual=50.0,
                         fallback_normalized_residual=20.0).validate()


@pytest.mark.slow
@pytest.mark.parametrize("pixels", [1.0, 2.0])
def test_the_rule_engages_with_a_noisier_camera(pixels):
    """realistic with 1 px and 2 px of pixel and disparity noise: the
    absolute 5 mm rule never engaged there (single frames carry more depth
    noise than that); the noise-aware rule does, on a converged estimate,
    and the start-up stays within the joint limits.

    The stereo noise at the landmarks' range grows linearly with the pixel
    noise (σ_xy = zσ/f, σ_z = z²σ_d/(fb), docs/arm.md §4), and so does the
    rule's bound of 4.9 σ (docs/controller.md, "Noise-aware consistency":
    98 mm along the line of sight at 1 px). The thresholds here scale the
    same way and are far inside it (15 mm and 0.75° per pixel): an
    estimate that has not converged is off by tens of degrees."""
    m = run_metrics(f"{{duration: 4.0, stereo: {{pixel_noise_px: {pixels}, "
                    f"disparity_noise_px: {pixels}}}}}", name="realistic")
    assert m["status"] == "ok", m["reason"]
    assert m["tracking"]["engaged_at_s"] < 2.5
    assert m["tracking"]["engaged_estimation_error_deg"] < 0.75 * pixels
    assert m["tracking"]["engaged_estimation_error_m"] < 0.015 * pixels
    assert m["joints"]["peak_speed_fraction"] < 1.0
    assert m["torque"]["peak_demand_fraction"] < 1.0


# ------------------------------------- the gain schedule for any camera
# docs/observer.md, "A schedule for any camera"; observer.housekeeping.
# scheduled_mode is a pure function of plain values.


def _schedule(**fields):
    from drake_vio.observer.gains import AttitudeGainSchedule
    return AttitudeGainSchedule(k_R=6.0, **fields)


def _walk(schedule, checks, noise_floor):
    """The ObserverMode after the checks (t, residual, jumped)."""
    from drake_vio.observer.housekeeping import scheduled_mode
    from drake_vio.observer.system import ObserverMode
    mode = ObserverMode()
    for t, residual, jumped in checks:
        mode = scheduled_mode(schedule, mode, t, residual, jumped,
                              noise_floor)
    return mode


SIGMA_2PX = 0.0185  # σ_n of 2 px at the start pose (docs/observer.md)


def test_a_noisy_camera_settles_on_its_own_noise_floor():
    """A 30 mm residual (2 px of stereo noise) never meets the fixed 5 mm;
    with σ_n = 18.5 mm the threshold is κσ_n = 46 mm, and it settles once
    the dwell has passed, not before."""
    schedule = _schedule()
    steps = [(k / 30.0, 0.03, False) for k in range(16)]
    assert not _walk(schedule, steps[:15], SIGMA_2PX).settled  # < 0.5 s
    assert _walk(schedule, steps, SIGMA_2PX).settled
    # Without σ_n, or with the scaling off, the fixed threshold decides.
    assert not _walk(schedule, steps, None).settled
    assert not _walk(_schedule(noise_multiple=None), steps,
                     SIGMA_2PX).settled
    # One check above κσ_n restarts the dwell.
    steps[8] = (8 / 30.0, 0.05, False)
    assert not _walk(schedule, steps, SIGMA_2PX).settled


def test_a_quiet_camera_keeps_the_fixed_thresholds():
    """κσ_n below residual_m (σ_n = 1 mm): the rule is the fixed one, to
    the bit: 4.9 mm settles, 5.1 mm does not, 2 cm + 1 µm leaves."""
    schedule = _schedule()
    assert _walk(schedule, [(k / 30.0, 0.0049, False) for k in range(16)],
                 0.001).settled
    assert not _walk(schedule, [(k / 30.0, 0.0051, False)
                                for k in range(16)], 0.001).settled
    settled = [(k / 30.0, 0.001, False) for k in range(16)]
    assert _walk(schedule, settled + [(0.6, 0.02, False)], 0.001).settled
    assert not _walk(schedule, settled + [(0.6, 0.020001, False)],
                     0.001).settled


def test_the_exit_scales_with_the_noise_too():
    """Settled at 2 px: the exit is 2 cm × κσ_n/residual_m = 18.5 cm, so a
    10 cm residual keeps the low gain and a 20 cm one, a jump or lost
    landmarks (∞) leave it."""
    schedule = _schedule()
    settled = [(k / 30.0, 0.02, False) for k in range(16)]
    assert _walk(schedule, settled, SIGMA_2PX).settled
    for last, expected in (((0.6, 0.10, False), True),
                           ((0.6, 0.20, False), False),
                           ((0.6, 0.02, True), False),
                           ((0.6, math.inf, False), False)):
        assert _walk(schedule, settled + [last],
                     SIGMA_2PX).settled is expected


def test_the_noise_floor_is_the_residual_of_the_noise_alone():
    """σ_n² = Σ k_i tr Σ_i / Σ k_i (+ 3σ₀²) is the mean of the squared
    residual √(Σ k_i‖e_i‖²/Σ k_i) with e_i ~ N(0, Σ_i) (Monte Carlo, 20000
    draws: within 2 %)."""
    from drake_vio.observer.reference import residual_noise_floor
    rng = np.random.default_rng(7)
    m = 6
    A = rng.normal(size=(m, 3, 3)) * [1e-3, 1e-3, 8e-3]
    Sigma = A @ np.transpose(A, (0, 2, 1))
    k = rng.uniform(0.5, 1.5, size=m)
    e = np.einsum("nij,snj->sni", np.linalg.cholesky(Sigma),
                  rng.normal(size=(20000, m, 3)))
    mean_sq = np.mean(np.einsum("n,sni,sni->s", k, e, e) / k.sum())
    sigma_n = residual_noise_floor(k, Sigma, 0.0)
    assert abs(mean_sq / sigma_n ** 2 - 1.0) < 0.02
    # The floor σ₀ adds 3σ₀² for noise-free sensors.
    assert math.isclose(residual_noise_floor(k, np.zeros((m, 3, 3)), 1e-4),
                        math.sqrt(3.0) * 1e-4, rel_tol=1e-12)


def test_a_bad_noise_multiple_names_the_field():
    with pytest.raises(ValueError, match="observer.schedule.noise_multiple"):
        _schedule(noise_multiple=0.0).validate()


@pytest.mark.slow
def test_a_two_pixel_camera_settles_and_stays_within_the_limits():
    """realistic with 2 px of stereo noise, 15 Hz frames and a 100 Hz IMU
    (the sensor envelope's worst cell, docs/evidence.md): with the fixed
    5 mm the schedule never settled, and the high attitude gain turned the
    noise into joint speeds up to 3.1× and torque demands up to 8.3× the
    limits. With the noise-scaled thresholds it settles soon after
    engagement and the loop stays within them."""
    m = run_metrics("{duration: 6.0, stereo: {rate_hz: 15.0, "
                    "pixel_noise_px: 2.0, disparity_noise_px: 2.0}, "
                    "imu: {rate_hz: 100.0}}", name="realistic")
    assert m["status"] == "ok", m["reason"]
    assert m["observer"]["settled_gain_at_s"] < 3.0
    assert m["joints"]["peak_speed_fraction"] <= 1.0
    assert m["torque"]["peak_demand_fraction"] <= 1.0
