"""The joint hold (``controller.hold.JointHold``, docs/controller.md, "The
joint hold") and the friction compensation it shares with the law
(``friction.FrictionCompensation``), against closed forms: Drake's
gravity compensation at rest, the gradient of the potential energy, and
finite-difference stiffness and damping."""

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import MultibodyForces

from drake_vio.arm import add_hydraulic_arm
from drake_vio.controller.hold import HOLD_KD, HOLD_KP, JointHold
from drake_vio.friction import FrictionCompensation, FrictionParams

# Near the paper's square, inside the joint limits.
Q0 = np.array([0.1, 0.8, -1.0, 0.2, 1.2, 0.3])
V0 = np.array([0.1, -0.1, 0.05, 0.2, -0.2, 0.3])
FRICTION = FrictionParams(coulomb=[500.0, 1300.0, 1300.0, 50.0, 50.0, 20.0],
                          viscous=[200.0, 330.0, 330.0, 20.0, 20.0, 10.0],
                          epsilon=0.05)


@pytest.fixture(scope="module")
def plant():
    plant = MultibodyPlant(time_step=0.0)
    add_hydraulic_arm(plant)
    plant.Finalize()
    return plant


def _context(plant, q):
    """The plant at rest at q (the hold reads only τ_g(q) of it)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return context


def _hold(plant, friction=None):
    return JointHold(plant, HOLD_KP, HOLD_KD, FrictionCompensation(friction))


def test_at_the_hold_configuration_at_rest_it_is_the_gravity_compensation(
        plant):
    context = _context(plant, Q0)
    tau = _hold(plant, FRICTION).torque(context, Q0, np.zeros(6), tuple(Q0))
    # Inverse dynamics with no motion: τ = −(the force elements' τ) = −τ_g.
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(context, forces)
    expected = plant.CalcInverseDynamics(context, np.zeros(6), forces)
    assert np.abs(expected).max() > 1e3  # the arm is heavy: a real check
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-9)
    # The same from the potential energy: −τ_g = ∂U/∂q.
    h = 1e-6
    gradient = [
        (plant.CalcPotentialEnergy(_context(plant, Q0 + h * e))
         - plant.CalcPotentialEnergy(_context(plant, Q0 - h * e))) / (2 * h)
        for e in np.eye(6)]
    np.testing.assert_allclose(tau, gradient, rtol=1e-6, atol=1e-3)


def test_its_stiffness_and_damping_are_the_gains(plant):
    hold = _hold(plant)
    context = _context(plant, Q0)
    q = Q0 + 0.01
    h = 1e-4
    stiffness = np.column_stack([
        (hold.torque(context, q, V0, tuple(Q0 + h * e))
         - hold.torque(context, q, V0, tuple(Q0 - h * e))) / (2 * h)
        for e in np.eye(6)])
    np.testing.assert_allclose(stiffness, np.diag(HOLD_KP), rtol=1e-8,
                               atol=1e-6)
    damping = np.column_stack([
        (hold.torque(context, q, V0 + h * e, tuple(Q0))
         - hold.torque(context, q, V0 - h * e, tuple(Q0))) / (2 * h)
        for e in np.eye(6)])
    np.testing.assert_allclose(damping, -np.diag(HOLD_KD), rtol=1e-8,
                               atol=1e-6)
    # With the compensation: −K_d + F_C/ε sech²(q̇/ε) + b.
    hold = _hold(plant, FRICTION)
    h = 1e-6
    damping = [
        (hold.torque(context, q, V0 + h * e, tuple(Q0))
         - hold.torque(context, q, V0 - h * e, tuple(Q0))) / (2 * h) @ e
        for e in np.eye(6)]
    slope = (np.array(FRICTION.coulomb) / FRICTION.epsilon
             / np.cosh(V0 / FRICTION.epsilon) ** 2
             + np.array(FRICTION.viscous))
    np.testing.assert_allclose(damping, -np.array(HOLD_KD) + slope,
                               rtol=1e-6)


def test_the_torque_away_from_the_hold_and_before_a_sample(plant):
    q = Q0 + np.array([0.02, -0.01, 0.03, 0.0, -0.05, 0.1])
    context = _context(plant, q)
    gravity = plant.CalcGravityGeneralizedForces(context)
    coulomb = (np.array(FRICTION.coulomb)
               * np.tanh(V0 / FRICTION.epsilon))
    compensation = coulomb + np.array(FRICTION.viscous) * V0
    hold = _hold(plant, FRICTION)
    np.testing.assert_allclose(
        hold.torque(context, q, V0, tuple(Q0)),
        -gravity + np.array(HOLD_KP) * (Q0 - q) - np.array(HOLD_KD) * V0
        + compensation, rtol=1e-12)
    # No q_hold yet (before the encoders' first sample): no stiffness.
    np.testing.assert_allclose(
        hold.torque(context, q, V0, None),
        -gravity - np.array(HOLD_KD) * V0 + compensation, rtol=1e-12)


def test_no_compensation_is_zero():
    assert FrictionCompensation(None)(V0) == 0.0
    np.testing.assert_allclose(
        FrictionCompensation(FRICTION)(V0),
        np.array(FRICTION.coulomb) * np.tanh(V0 / 0.05)
        + np.array(FRICTION.viscous) * V0, rtol=1e-15)
