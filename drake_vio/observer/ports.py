"""The input ports every estimator of the IMU frame declares, so that the
HybridObserver and the InvariantEkfObserver drop into the same diagram
(docs/invariant_ekf.md): ``gyro`` (3), ``accel`` (3), ``landmarks`` (3n,
y_i in S), ``landmark_valid`` (n), ``capture_time`` (1); and the ``pose``
and ``estimate`` outputs of the estimators that tick at the IMU's rate and
carry their last estimate to the present between ticks."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import ValueProducer

INPUTS = ("gyro", "accel", "landmarks", "landmark_valid", "capture_time")


def declare_inputs(system, n):
    """Declares ``INPUTS`` on ``system`` for n landmarks; returns the
    ports in that order."""
    sizes = (3, 3, 3 * n, n, 1)
    return tuple(system.DeclareVectorInputPort(name, size)
                 for name, size in zip(INPUTS, sizes, strict=True))


def declare_carried_estimate(system, estimate_now, prerequisites):
    """Declares on ``system`` the cache entry "estimate now", (R̂, v̂, p̂) =
    ``estimate_now(context)`` (R̂ row-major or 3×3; the last tick's
    estimate carried to the context's time) on the tickets
    ``prerequisites``, and the ``pose`` (X̂_WS) and ``estimate`` (15: [R̂
    row-major, v̂, p̂]) outputs read from it, so that both share one carry
    per context. Returns the cache entry."""
    now = system.DeclareCacheEntry(
        "estimate now", ValueProducer(
            allocate=lambda: AbstractValue.Make((None,) * 3),
            calc=lambda c, value: value.set_value(estimate_now(c))),
        prerequisites_of_calc=prerequisites)

    def calc_pose(context, output):
        R, _, p = now.Eval(context)
        output.set_value(RigidTransform(
            RotationMatrix(np.reshape(R, (3, 3))), np.asarray(p)))

    def calc_estimate(context, output):
        R, v, p = now.Eval(context)
        output.SetFromVector(np.concatenate([np.ravel(R), v, p]))

    tickets = {now.ticket()}
    system.DeclareAbstractOutputPort(
        "pose", lambda: AbstractValue.Make(RigidTransform()), calc_pose,
        prerequisites_of_calc=tickets)
    system.DeclareVectorOutputPort("estimate", 15, calc_estimate,
                                   prerequisites_of_calc=tickets)
    return now
