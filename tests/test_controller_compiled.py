"""The controller's compiled kernels (``controller.compiled``) against the
float kernel (``controller.kernel``, itself checked against the numpy
reference in tests/test_controller_kernel.py) and numpy, over random
errors, twists and hybrid states, the jump sets included. Run also with
NUMBA_DISABLE_JIT=1 (the kernels as plain Python)."""

import numpy as np
import pytest
from test_controller_kernel import GAIN_SETS, random_inputs

from drake_vio.controller import compiled
from drake_vio.controller.compiled import CompiledLaw
from drake_vio.controller.kernel import CorrectedLaw
from drake_vio.friction import FrictionParams, friction_torque

_CLOSE = dict(rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("gains", GAIN_SETS)
@pytest.mark.parametrize("feedforward", [True, False])
@pytest.mark.parametrize("hybrid", [True, False])
def test_flow_is_the_float_law(gains, feedforward, hybrid):
    rng = np.random.default_rng(7)
    floats = CorrectedLaw(gains, hybrid=hybrid, feedforward=feedforward)
    law = CompiledLaw(gains, hybrid=hybrid, feedforward=feedforward)
    for _ in range(200):
        _, R_e, p_e, z, z_d, zdot_d, theta, j = random_inputs(rng, gains)
        zdot_ref, thetadot_ref, _ = floats.flow(R_e, p_e, z, theta, j, z_d,
                                                zdot_d)
        zdot, thetadot, _ = law.flow(np.array(R_e), np.array(p_e), z,
                                     theta, j, z_d, zdot_d)
        np.testing.assert_allclose(zdot, zdot_ref, rtol=1e-12,
                                   atol=1e-12 * np.max(np.abs(zdot_ref)))
        assert thetadot == pytest.approx(thetadot_ref, rel=1e-12,
                                         abs=1e-12)
        if hybrid:
            assert law.theta_rate(np.array(R_e), theta, j) == \
                pytest.approx(thetadot_ref, rel=1e-12, abs=1e-12)
    # ż_d None means 0.
    zdot_none = law.flow(np.array(R_e), np.array(p_e), z, theta, j, z_d)[0]
    zdot_zero = law.flow(np.array(R_e), np.array(p_e), z, theta, j, z_d,
                         np.zeros(6))[0]
    np.testing.assert_array_equal(zdot_none, zdot_zero)


@pytest.mark.parametrize("gains", GAIN_SETS)
@pytest.mark.parametrize("near_pi", [False, True])
def test_jump_test_is_the_float_law(gains, near_pi):
    """Same margin and the same (θ⁺, j⁺) (near 180° too, where the jump
    set is entered; both sides of the threshold occur)."""
    rng = np.random.default_rng(11)
    floats = CorrectedLaw(gains)
    law = CompiledLaw(gains)
    in_jump_set = 0
    for _ in range(300):
        _, R_e, p_e, *_, theta, j = random_inputs(rng, gains, near_pi)
        margin_ref, best_ref = floats.jump_test(R_e, p_e, theta, j)
        margin, best = law.jump_test(np.array(R_e), np.array(p_e), theta, j)
        assert margin == pytest.approx(margin_ref, rel=1e-12, abs=1e-12)
        assert best == best_ref
        assert isinstance(best[1], int)
        in_jump_set += margin_ref >= gains.delta_value
    assert 0 < in_jump_set < 300


def test_inverse_and_task_acceleration_are_numpy():
    rng = np.random.default_rng(5)
    for _ in range(300):
        J = rng.normal(size=(6, 6))
        J_inv, regular = compiled.inverse_6x6(J)
        assert regular
        np.testing.assert_allclose(J_inv @ J, np.eye(6), atol=1e-9)
        np.testing.assert_allclose(J_inv, np.linalg.inv(J), rtol=1e-9,
                                   atol=1e-9 * np.abs(J_inv).max())
        assert compiled.frobenius_sq(J_inv) == pytest.approx(
            np.sum(J_inv**2), rel=1e-13)
        zdot, bias = rng.normal(size=6), rng.normal(size=6)
        np.testing.assert_allclose(
            compiled.task_acceleration(J_inv, zdot, bias),
            J_inv @ (zdot - bias), **_CLOSE)
    singular = rng.normal(size=(6, 6))
    singular[3] = 0.0
    assert not compiled.inverse_6x6(singular)[1]


def test_friction_is_the_reference():
    rng = np.random.default_rng(2)
    params = FrictionParams(coulomb=list(rng.uniform(0, 900, 6)),
                            viscous=list(rng.uniform(0, 500, 6)),
                            epsilon=0.05)
    for _ in range(100):
        v = rng.normal(scale=0.2, size=6)
        np.testing.assert_allclose(
            compiled.friction(v, np.array(params.coulomb),
                              np.array(params.viscous), params.epsilon),
            friction_torque(v, params), **_CLOSE)


def test_split_pose():
    X = np.arange(12.0).reshape(3, 4)
    R, p = compiled.split_pose(X)
    np.testing.assert_array_equal(R, X[:, :3].ravel())
    np.testing.assert_array_equal(p, X[:, 3])


def test_tool_error_is_drakes_composition():
    """X_e = X_WTd⁻¹ X_WS X_ST from X_WTd as a 12-vector, against Drake's
    RigidTransform products (to round-off: Drake fuses multiply-adds)."""
    from pydrake.math import RigidTransform, RotationMatrix

    from drake_vio import lie

    rng = np.random.default_rng(4)
    for _ in range(200):
        X_WTd, X_WS, X_ST = (RigidTransform(RotationMatrix(
            lie.rodrigues(rng.uniform(0, np.pi), rng.normal(size=3))),
            rng.normal(size=3)) for _ in range(3))
        expected = X_WTd.InvertAndCompose(X_WS.multiply(X_ST)) \
            .GetAsMatrix34()
        y = np.concatenate((X_WTd.rotation().matrix().ravel(),
                            X_WTd.translation()))
        R_e, p_e = compiled.tool_error(y, X_WS.GetAsMatrix34(),
                                       X_ST.GetAsMatrix34())
        np.testing.assert_allclose(R_e, expected[:, :3].ravel(), atol=1e-14)
        np.testing.assert_allclose(p_e, expected[:, 3], atol=1e-13)
