"""The cylinders set the force limits (docs/hydraulics.md §10).

With hydraulic actuation the torque on lift and tilt is what the cylinder
delivers, F·∂x/∂q: the plant must not clip it at the URDF's effort limits
(Drake's MultibodyPlant clamps its actuation input at each actuator's
effort limit). ``release_cylinder_joints`` lifts those limits on the
simulated plant; the URDF's limits stay the bound of the law's torque
demand (``torque.peak_demand_fraction``, the run monitor), and the
cylinders' force demand is reported against their capacity at supply
pressure (``force_capacity``, ``force_demand_metrics``).
"""

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from drake_vio.actuation.config import CYLINDER_JOINTS


def actuator_effort_limits(plant: MultibodyPlant, model_instance):
    """The effort limits [N·m] of the plant's actuators of
    ``model_instance``, in actuator order (finalized or not)."""
    actuators = [plant.get_joint_actuator(i)
                 for i in plant.GetJointActuatorIndices()]
    return np.array([a.effort_limit() for a in actuators
                     if a.model_instance() == model_instance])


def release_cylinder_joints(plant: MultibodyPlant, model_instance):
    """Sets the effort limits of the cylinder joints' actuators (lift,
    tilt) of ``model_instance`` to ∞, so that the plant passes on every
    torque a cylinder produces (call before ``Finalize``). Returns the
    limits as they were, for every actuator of the model instance: the
    URDF's, the law's bounds."""
    limits = actuator_effort_limits(plant, model_instance)
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        if (actuator.model_instance() == model_instance
                and actuator.joint().name() in CYLINDER_JOINTS):
            actuator.set_effort_limit(math.inf)
    return limits


def force_capacity(model):
    """(extending, retracting) [N]: the largest pressure force a
    ``CylinderModel``'s valve can make, one chamber at supply pressure and
    the other at return, p_S·A_A − p_R·A_B and p_S·A_B − p_R·A_A (both
    positive; the retracting force acts toward shorter strokes)."""
    return (model.p_s * model.area_a - model.p_r * model.area_b,
            model.p_s * model.area_b - model.p_r * model.area_a)


def demand_fractions(models, demand):
    """|F_d| over the capacity in the demand's direction, per sample and
    cylinder (``demand``: samples × cylinders [N], in the models' order)."""
    demand = np.atleast_2d(np.asarray(demand, dtype=float))
    out = np.zeros_like(demand)
    for k, model in enumerate(models):
        extend, retract = force_capacity(model)
        column = demand[:, k]
        out[:, k] = np.where(column >= 0.0, column / extend,
                             -column / retract)
    return out


def force_demand_metrics(models, demand):
    """metrics.json's ``hydraulics`` keys on the force demand, per cylinder
    in ``CYLINDER_JOINTS`` order over the whole run: the peak fraction of
    capacity, the share of samples beyond it, and the capacities."""
    fractions = demand_fractions(models, demand)
    any_rows = fractions.shape[0] > 0
    return {
        "peak_force_demand_fraction": (fractions.max(axis=0).tolist()
                                       if any_rows else None),
        "force_demand_beyond_capacity_fraction": (
            (fractions > 1.0).mean(axis=0).tolist() if any_rows else None),
        "force_capacity_extend_n": [force_capacity(m)[0] for m in models],
        "force_capacity_retract_n": [force_capacity(m)[1] for m in models],
    }
