"""The controller's runtime kernel (``controller.kernel``) against its
numpy reference (``controller.reference``, ``controller.paper_literal``)
over random errors, twists and hybrid states, the jump sets included, and
a closed loop of each (``rigid_body_closed_loop.simulate_rigid_body``)."""

import math

import numpy as np
import pytest
from rigid_body_closed_loop import simulate_rigid_body

from drake_vio import lie
from drake_vio.controller import reference
from drake_vio.controller.gains import ControllerGains
from drake_vio.controller.kernel import (
    CorrectedLaw,
    PaperLiteralLaw,
    make_law,
)
from drake_vio.controller.paper_literal import (
    paper_literal_jump_target,
    paper_literal_lyapunov,
    paper_literal_potential,
    paper_literal_twist_rate,
)

GAIN_SETS = (ControllerGains.paper(), ControllerGains.damped(),
             ControllerGains(k_c=[300.0, 500.0, 700.0, 200.0], gamma=50.0),
             ControllerGains(k_c=[400.0, 400.0, 150.0, 80.0], gamma=20.0,
                             k_theta=0.7),
             ControllerGains(k_c=[48.0, 48.0, 48.0, 100.0], k_d=10.0,
                             gamma=6.0,
                             k_d_twist=[25.0, 10.0, 3.0, 10.0, 14.0, 0.0]))


def random_rotation(rng, near_pi=False):
    axis = rng.normal(size=3)
    angle = (math.pi - abs(rng.normal(scale=0.3)) if near_pi
             else rng.uniform(0.0, math.pi))
    return lie.rodrigues(angle, axis)


def random_inputs(rng, gains, near_pi=False):
    """(X_e, R_e 9-tuple, p_e, z, z_d, ż_d, θ, j)."""
    R_e = random_rotation(rng, near_pi)
    p_e = rng.uniform(-1.0, 1.0, 3)
    theta = float(rng.choice([0.0, gains.theta_bar, -gains.theta_bar,
                              rng.uniform(-2.0, 2.0)]))
    return (lie.psi(R_e, p_e), tuple(R_e.ravel()), tuple(p_e),
            rng.normal(size=6), rng.normal(size=6), rng.normal(size=6),
            theta, int(rng.integers(1, 4)))


@pytest.mark.parametrize("gains", GAIN_SETS)
@pytest.mark.parametrize("feedforward", [True, False])
def test_corrected_flow_matches_the_reference(gains, feedforward):
    rng = np.random.default_rng(1)
    law = CorrectedLaw(gains, hybrid=True, feedforward=feedforward)
    for _ in range(300):
        X_e, R_e, p_e, z, z_d, zdot_d, theta, j = random_inputs(rng, gains)
        zdot, thetadot, y = law.flow(R_e, p_e, tuple(z), theta, j,
                                     tuple(z_d), tuple(zdot_d))
        np.testing.assert_allclose(zdot, reference.commanded_twist_rate(
            X_e, z, z_d, zdot_d, theta, j, gains, feedforward),
            rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(
            y, reference.twist_error(X_e, z, z_d)[1], rtol=1e-12, atol=1e-12)
        expected = reference.theta_rate(X_e, theta, j, gains)
        assert thetadot == pytest.approx(expected, rel=1e-12, abs=1e-9)
        assert law.theta_rate(R_e, theta, j) == pytest.approx(
            expected, rel=1e-12, abs=1e-9)
        # ż_d None is ż_d = 0
        zdot0, _, _ = law.flow(R_e, p_e, tuple(z), theta, j, tuple(z_d))
        np.testing.assert_allclose(zdot0, reference.commanded_twist_rate(
            X_e, z, z_d, np.zeros(6), theta, j, gains, feedforward),
            rtol=1e-12, atol=1e-9)


def test_per_axis_damping_changes_only_the_damping_term():
    """K_d = diag(d) instead of k_d I: ż_cmd changes by −(d_i − k_d) y_i
    in each entry and nowhere else (docs/controller.md, "Per-axis
    damping")."""
    rng = np.random.default_rng(5)
    d = np.array([25.0, 10.0, 3.0, 10.0, 14.0, 0.0])
    scalar = ControllerGains(k_c=[48.0, 48.0, 48.0, 100.0], k_d=10.0,
                             gamma=6.0)
    diagonal = ControllerGains(k_c=[48.0, 48.0, 48.0, 100.0], k_d=10.0,
                               gamma=6.0, k_d_twist=list(d))
    for _ in range(50):
        _, R_e, p_e, z, z_d, zdot_d, theta, j = random_inputs(rng, scalar)
        args = (R_e, p_e, tuple(z), theta, j, tuple(z_d), tuple(zdot_d))
        zdot_s, thetadot_s, y = CorrectedLaw(scalar).flow(*args)
        zdot_d6, thetadot_d6, _ = CorrectedLaw(diagonal).flow(*args)
        np.testing.assert_allclose(
            np.array(zdot_d6) - np.array(zdot_s),
            -(d - 10.0) * np.array(y), rtol=1e-9, atol=1e-12)
        assert thetadot_d6 == thetadot_s


@pytest.mark.parametrize("fields, message", [
    ({"k_d_twist": [1.0] * 5}, "controller.k_d_twist"),
    ({"k_d_twist": [1.0, 1.0, 1.0, -1.0, 1.0, 1.0]}, "controller.k_d_twist"),
    ({"k_d_twist": [1.0] * 6, "variant": "paper_literal"},
     "controller.k_d_twist is for the corrected law only"),
])
def test_a_bad_k_d_twist_names_the_field(fields, message):
    from drake_vio.controller.system import ControllerConfig
    with pytest.raises(ValueError, match=message):
        ControllerConfig(**fields).validate()


def test_the_smooth_law_does_not_flow_theta():
    rng = np.random.default_rng(2)
    gains = GAIN_SETS[0]
    law = make_law(gains, "corrected", hybrid=False)
    _, R_e, p_e, z, z_d, _, theta, j = random_inputs(rng, gains)
    assert law.flow(R_e, p_e, tuple(z), theta, j, tuple(z_d))[1] == 0.0


@pytest.mark.parametrize("gains", GAIN_SETS)
def test_corrected_jump_test_matches_the_reference_in_and_out_of_the_jump_set(
        gains):
    """Margin, minimiser and membership of D' (margin ≥ δ) agree on random
    errors, half of them within 0.3 rad of a rotation by π, where the jump
    set is; both sides of it are visited."""
    rng = np.random.default_rng(3)
    law = CorrectedLaw(gains)
    inside = 0
    for k in range(400):
        X_e, R_e, p_e, z, z_d, _, theta, j = random_inputs(
            rng, gains, near_pi=k % 2 == 0)
        margin, best = law.jump_test(R_e, p_e, theta, j)
        expected_margin, expected_best = reference.jump_target(
            X_e, theta, j, gains)
        assert margin == pytest.approx(expected_margin, rel=1e-12, abs=1e-9)
        assert best == (pytest.approx(expected_best[0]), expected_best[1])
        in_set = margin >= gains.delta_value
        assert in_set == reference.in_jump_set(X_e, theta, j, gains)
        inside += in_set
        value, V = law.lyapunov(R_e, p_e, tuple(z), tuple(z_d), theta, j)
        assert value == pytest.approx(
            reference.potential(X_e, theta, j, gains), rel=1e-12, abs=1e-9)
        assert V == pytest.approx(reference.lyapunov(
            X_e, z, z_d, theta, j, gains), rel=1e-12, abs=1e-9)
        assert law.potential(R_e, p_e, *best) == pytest.approx(
            value - margin, rel=1e-12, abs=1e-9)
    assert 40 < inside < 360


def test_paper_literal_kernel_matches_eqs_26_29_37():
    rng = np.random.default_rng(4)
    inside = 0
    for gains in GAIN_SETS:
        law = make_law(gains, "paper_literal")
        assert isinstance(law, PaperLiteralLaw)
        for k in range(150):
            X_e, R_e, p_e, z, z_d, _, theta, j = random_inputs(
                rng, gains, near_pi=k % 2 == 0)
            theta = float(np.clip(theta, -gains.theta_bar, gains.theta_bar))
            zdot, thetadot, _ = law.flow(R_e, p_e, tuple(z), theta, j,
                                         tuple(z_d))
            np.testing.assert_allclose(zdot, paper_literal_twist_rate(
                X_e, z, z_d, theta, j, gains), rtol=1e-12, atol=1e-9)
            assert thetadot == 0.0 == law.theta_rate(R_e, theta, j)
            margin, best = law.jump_test(R_e, p_e, theta, j)
            expected_margin, expected_best = paper_literal_jump_target(
                X_e, theta, j, gains)
            assert margin == pytest.approx(expected_margin, abs=1e-9)
            assert best[1] == expected_best[1]
            assert best[0] == pytest.approx(expected_best[0], abs=1e-7)
            inside += margin >= gains.delta_value
            value, V = law.lyapunov(R_e, p_e, tuple(z), tuple(z_d), theta, j)
            assert value == pytest.approx(paper_literal_potential(
                X_e, theta, j, gains), rel=1e-12, abs=1e-9)
            assert V == pytest.approx(paper_literal_lyapunov(
                X_e, z, z_d, theta, j, gains), rel=1e-12, abs=1e-9)
    assert inside > 0


def test_unknown_variant_is_refused():
    with pytest.raises(ValueError, match="variant must be one of"):
        make_law(GAIN_SETS[0], "literal")


@pytest.mark.parametrize("variant", ["corrected", "paper_literal"])
def test_closed_loop_of_the_kernel_equals_that_of_the_reference(variant):
    """From 170° (the jump set) with a time-varying z_d: the same jumps at
    the same times and the same trajectories."""
    gains = ControllerGains.paper()
    X_e0 = lie.psi(lie.rodrigues(math.radians(170.0), [0.3, -1.0, 0.5]),
                   [0.4, -0.2, 0.3])

    def z_d(t):
        return np.array([0.0, 0.1, 0.4 * math.cos(t), 0.15, 0.0, 0.05])

    def zdot_d(t):
        return np.array([0.0, 0.0, -0.4 * math.sin(t), 0.0, 0.0, 0.0])

    runs = [simulate_rigid_body(X_e0, np.zeros(6), z_d, zdot_d, gains, 0.6,
                                variant=variant, implementation=which,
                                theta0=0.1 if variant == "paper_literal"
                                else 0.0)
            for which in ("kernel", "reference")]
    kernel, ref = runs
    assert len(kernel["jump_times"]) >= 1
    np.testing.assert_array_equal(kernel["jump_times"], ref["jump_times"])
    np.testing.assert_array_equal(kernel["j"], ref["j"])
    for key in ("R_e", "p_e", "z", "theta", "V"):
        np.testing.assert_allclose(kernel[key], ref[key], rtol=1e-9,
                                   atol=1e-9)


def test_unknown_implementation_is_refused():
    with pytest.raises(ValueError, match="implementation must be one of"):
        simulate_rigid_body(np.eye(4), np.zeros(6), None, None,
                            GAIN_SETS[0], 0.01, implementation="fast")
