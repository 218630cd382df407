"""The Pinocchio model of the controller (``controller.dynamics``) against
the controller's Drake plant: J_E, J̇q̇, M and τ on random states, for
every kind of calibration error (docs/controller.md, "Model errors")."""

import numpy as np
import pytest

from drake_vio.arm import PayloadConfig
from drake_vio.controller.dynamics import DrakeModel, PinocchioModel
from drake_vio.controller.model import make_controller_plant

_STATES = 1000
_TOLERANCE = 1e-10

# Each kind of error of ``model.ModelErrors`` (and an inertia scale apart
# from the mass's, which make_controller_plant also takes).
ERRORS = {
    "exact": {},
    "mass": dict(mass_scale=1.05),
    "mass_and_inertia": dict(mass_scale=0.9, inertia_scale=1.2),
    "link_lengths": dict(link_scales=[1.03] * 6),
    "link_length_each": dict(
        link_scales=[0.97, 1.02, 1.04, 0.95, 1.01, 1.05]),
    "joint_offsets": dict(joint_offsets=np.radians(
        [0.5, -1.0, 0.8, 2.0, -1.5, 3.0])),
    "all": dict(mass_scale=1.05, link_scales=[1.01] * 6,
                joint_offsets=np.radians([1.0] * 6)),
    # A known payload (loop.calibration.payload_known), off the tool
    # point and with its own inertia.
    "payload": dict(payload=PayloadConfig(
        mass_kg=500.0, com_m=[0.05, -0.1, 0.2], inertia=[8.0, 5.0, 3.0])),
}


def _relative(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("kind", sorted(ERRORS))
def test_pinocchio_model_is_the_drake_plant(kind):
    errors = dict(ERRORS[kind])
    offsets = errors.pop("joint_offsets", None)
    plant, arm = make_controller_plant(**errors)
    drake = DrakeModel(plant, arm, offsets)
    model = PinocchioModel.with_errors(**errors, joint_offsets=offsets)
    rng = np.random.default_rng(31)
    worst = dict(J=0.0, Jdot_v=0.0, M=0.0, tau=0.0, tau_g=0.0)
    for _ in range(_STATES):
        q = rng.uniform(-np.pi, np.pi, 6)
        v = rng.uniform(-1.5, 1.5, 6)
        vdot = rng.uniform(-3.0, 3.0, 6)
        J, bias = model.tool_kinematics(q, v)
        J_ref, bias_ref = drake.tool_kinematics(q, v)
        for name, value in (
                ("J", _relative(J, J_ref)),
                ("Jdot_v", _relative(bias, bias_ref)),
                ("M", _relative(model.mass_matrix(q), drake.mass_matrix(q))),
                ("tau", _relative(model.inverse_dynamics(q, v, vdot),
                                  drake.inverse_dynamics(q, v, vdot))),
                ("tau_g", _relative(model.gravity_forces(q),
                                    drake.gravity_forces(q)))):
            worst[name] = max(worst[name], value)
    assert max(worst.values()) <= _TOLERANCE, worst


def test_the_errors_change_the_model():
    """Each error moves the model (so the test above compares models that
    carry it, not the nominal one twice)."""
    rng = np.random.default_rng(3)
    q, v = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    nominal = PinocchioModel()
    J0, _ = nominal.tool_kinematics(q, v)
    tau0 = nominal.inverse_dynamics(q, v, np.zeros(6))
    for kind, errors in ERRORS.items():
        if kind == "exact":
            continue
        errors = dict(errors)
        offsets = errors.pop("joint_offsets", None)
        model = PinocchioModel.with_errors(**errors, joint_offsets=offsets)
        J, _ = model.tool_kinematics(q, v)
        tau = model.inverse_dynamics(q, v, np.zeros(6))
        assert _relative(tau, tau0) > 1e-3 or _relative(J, J0) > 1e-3, kind


def test_a_urdf_of_another_arm_is_refused():
    text = ("<robot name='r'><link name='a'/><link name='b'/>"
            "<joint name='j' type='revolute'><parent link='a'/>"
            "<child link='b'/><axis xyz='0 0 1'/>"
            "<limit lower='-1' upper='1' effort='1' velocity='1'/>"
            "</joint></robot>")
    with pytest.raises(ValueError, match="joints"):
        PinocchioModel(text)
