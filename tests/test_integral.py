"""The integral action's reference offset (controller/integral.py;
docs/controller.md, "Integral action"), against its closed form: a
constant error e gives r = −n h k_I e after n updates, clamped to
``limit_m``, only inside ``window_m`` and only while engaged."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator

from drake_vio.controller.integral import IntegralConfig, TaskSpaceIntegral
from drake_vio.lie import so3_exp

H = 1e-3
K_I = 2.0
R_WTd = RotationMatrix.MakeYRotation(np.pi / 2)
X_ST = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.01, 0.0, 0.2])


def _run(error_W, engaged=1.0, steps=100, window=0.1, limit=0.1,
         rho_T=(0.0, 0.0, 0.0), k_i_attitude=0.0):
    """(r, the output pose, the output twist, the path's pose, ρ) after
    ``steps`` updates with the tool at the path's pose moved by
    ``error_W`` and turned by exp(``rho_T``) (in T_d)."""
    block = TaskSpaceIntegral(X_ST, IntegralConfig(
        k_i=K_I, window_m=window, limit_m=limit,
        k_i_attitude=k_i_attitude), H)
    context = block.CreateDefaultContext()
    X_WTd = RigidTransform(R_WTd, [3.0, 0.1, 1.0])
    X_WT = RigidTransform(
        R_WTd.multiply(RotationMatrix(so3_exp(np.array(rho_T)))),
        X_WTd.translation() + error_W)
    block.GetInputPort("desired_pose").FixValue(context, X_WTd)
    block.GetInputPort("desired_twist").FixValue(
        context, [0.0, 0.0, 0.0, 0.1, 0.2, 0.3])
    block.GetInputPort("desired_twist_rate").FixValue(
        context, [0.0, 0.0, 0.0, 0.5, -0.5, 0.25])
    block.GetInputPort("pose").FixValue(context, X_WT.multiply(X_ST.inverse()))
    block.GetInputPort("controller_mode").FixValue(
        context, [0.0, 1.0, 0.0, engaged, 0.0])
    simulator = Simulator(block, context)
    # Updates at 0, h, ..., (steps − 1) h.
    simulator.AdvanceTo((steps - 0.5) * H)
    offset = block.GetOutputPort("offset").Eval(context)
    return (offset[:3], block.GetOutputPort("desired_pose").Eval(context),
            block.GetOutputPort("desired_twist").Eval(context), X_WTd,
            offset[3:])


def test_a_constant_error_integrates_to_its_closed_form():
    e = np.array([0.004, -0.002, 0.01])
    r, X, z, X_WTd, rho = _run(e, steps=100)
    np.testing.assert_allclose(r, -100 * H * K_I * e, rtol=1e-12)
    np.testing.assert_allclose(X.translation(), X_WTd.translation() + r,
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(X.rotation().matrix(), R_WTd.matrix())
    # z_d' = z_d + [0; R_dᵀ ṙ], ṙ = −k_I e.
    np.testing.assert_allclose(
        z, np.r_[0.0, 0.0, 0.0, np.array([0.1, 0.2, 0.3])
                 + R_WTd.matrix().T @ (-K_I * e)], rtol=1e-12)


def test_the_offset_is_clamped():
    e = np.array([0.0, 0.0, 0.05])
    r, _, _, _, _ = _run(e, steps=2000, limit=0.03)
    np.testing.assert_allclose(np.linalg.norm(r), 0.03, rtol=1e-12)
    np.testing.assert_allclose(r / np.linalg.norm(r), [0.0, 0.0, -1.0],
                               atol=1e-12)


def test_no_integration_outside_the_window_or_while_not_engaged():
    r, _, z, _, _ = _run(np.array([0.2, 0.0, 0.0]), window=0.1)
    np.testing.assert_array_equal(r, np.zeros(3))
    np.testing.assert_allclose(z[3:], [0.1, 0.2, 0.3], rtol=1e-15)
    r, _, _, _, _ = _run(np.array([0.01, 0.0, 0.0]), engaged=0.0)
    np.testing.assert_array_equal(r, np.zeros(3))


def test_an_attitude_error_integrates_and_turns_the_reference():
    """A constant attitude error exp(ρ_e) in T_d: ρ = −n h k_I,R ρ_e, the
    output's rotation R_d exp(ρ), and its twist [E ω_d + ρ̇; E(v_d +
    R_dᵀṙ)] with E = exp(ρ)ᵀ, ρ̇ = −k_I,R ρ_e; the position part is
    untouched (no position error)."""
    rho_e = np.array([0.02, -0.01, 0.03])
    r, X, z, X_WTd, rho = _run(np.zeros(3), rho_T=rho_e, k_i_attitude=1.5)
    np.testing.assert_allclose(rho, -100 * H * 1.5 * rho_e, rtol=1e-9)
    np.testing.assert_array_equal(r, np.zeros(3))
    np.testing.assert_allclose(
        X.rotation().matrix(), R_WTd.matrix() @ so3_exp(rho), atol=1e-15)
    E = so3_exp(rho).T
    np.testing.assert_allclose(z[:3], -1.5 * rho_e, rtol=1e-9)
    np.testing.assert_allclose(z[3:], E @ [0.1, 0.2, 0.3], rtol=1e-12)


@pytest.mark.parametrize("fields, name", [
    ({"k_i": -1.0}, "controller.integral.k_i"),
    ({"window_m": 0.0}, "controller.integral.window_m"),
    ({"limit_m": -0.1}, "controller.integral.limit_m"),
    ({"k_i_attitude": -1.0}, "controller.integral.k_i_attitude"),
    ({"limit_rad": 0.0}, "controller.integral.limit_rad"),
])
def test_bad_fields_are_named(fields, name):
    with pytest.raises(ValueError, match=name):
        IntegralConfig(**fields).validate()


JIB = ("{duration: 8.0, arm: {flexibility: {mode_hz: 4.0, damping_ratio: "
       "0.02}}, controller: {k_c: [48.0, 48.0, 48.0, 100.0], k_d: 10.0, "
       "gamma: 6.0, integral: {k_i: 2.0, k_i_attitude: 2.0}}%s}")


@pytest.mark.slow
def test_on_the_flexible_jib_the_estimate_sees_what_the_encoders_cannot():
    """The hydraulic arm with a 4 Hz jib and the jib's gains
    (models/experiments/hydraulic.yaml; docs/evidence.md): with visual-
    inertial feedback the integral action puts the real tool on the path
    (tracking RMS within 6 mm, no ringing); with the encoders' forward
    kinematics it puts the rigid model's tool there, and the real one
    stays off by the jib's deflection (over 3x worse). Independent of the
    code's own bookkeeping: the sag is ≈ 16 mm (tests/test_jib.py)."""
    from scenario_runs import run_metrics
    vi = run_metrics(JIB % "", name="hydraulic")
    proprio = run_metrics(JIB % ", loop: {feedback: proprioceptive}",
                          name="hydraulic")
    for m in (vi, proprio):
        assert m["status"] == "ok", m["reason"]
        assert m["arm"]["vibration_rms_mm"] < 1.0
    vi_mm = 1e3 * vi["tracking"]["rms_position_error_m"]
    proprio_mm = 1e3 * proprio["tracking"]["rms_position_error_m"]
    assert vi_mm < 6.0
    assert proprio_mm > 3.0 * vi_mm
