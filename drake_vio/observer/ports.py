"""The input ports every estimator of the IMU frame declares, so that the
HybridObserver and the InvariantEkfObserver drop into the same diagram
(docs/invariant_ekf.md): ``gyro`` (3), ``accel`` (3), ``landmarks`` (3n,
y_i in S), ``landmark_valid`` (n), ``capture_time`` (1)."""

INPUTS = ("gyro", "accel", "landmarks", "landmark_valid", "capture_time")


def declare_inputs(system, n):
    """Declares ``INPUTS`` on ``system`` for n landmarks; returns the
    ports in that order."""
    sizes = (3, 3, 3 * n, n, 1)
    return tuple(system.DeclareVectorInputPort(name, size)
                 for name, size in zip(INPUTS, sizes, strict=True))
