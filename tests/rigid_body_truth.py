"""A prescribed rigid-body motion with exact IMU and landmark signals.

The test double for the observer: the motion of docs/math.md §6.1's kind in
closed form, p(t) = [cos 0.5t, sin 0.5t, 1 + 0.3 sin 0.7t] and
R(t) = Rz(α) Ry(β) Rx(γ) with smooth angles, so that ω (body frame), the
specific force a = Rᵀ(p̈ − g) and y_i = Rᵀ(p_i − p) are exact.
"""

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_vio.lie import rotation_angle

GRAVITY = np.array([0.0, 0.0, -9.81])
# docs/math.md §6.1's landmarks (k_i = 1/4 ⇒ λ(M3) = 0.2667, 1.4856, 1.9396 m²).
LANDMARKS_6_1 = np.array([(2, 0, 0.2), (0, 2, 0.5), (-1.5, -1, 0),
                          (0.5, -1.5, 1.5)], dtype=float)


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def angles(t):
    """(α, β, γ) and their rates."""
    return (np.array([0.8 * t, 0.3 * np.sin(0.4 * t),
                      0.5 * np.sin(0.3 * np.pi * t)]),
            np.array([0.8, 0.12 * np.cos(0.4 * t),
                      0.15 * np.pi * np.cos(0.3 * np.pi * t)]))


def pose(t):
    """(R_WB, p_WB, v_WB, a_WB) at t."""
    (alpha, beta, gamma), _ = angles(t)
    R = _rz(alpha) @ _ry(beta) @ _rx(gamma)
    p = np.array([np.cos(0.5 * t), np.sin(0.5 * t),
                  1 + 0.3 * np.sin(0.7 * t)])
    v = np.array([-0.5 * np.sin(0.5 * t), 0.5 * np.cos(0.5 * t),
                  0.21 * np.cos(0.7 * t)])
    a = np.array([-0.25 * np.cos(0.5 * t), -0.25 * np.sin(0.5 * t),
                  -0.147 * np.sin(0.7 * t)])
    return R, p, v, a


def body_rate(t):
    """ω_WB expressed in B for R = Rz(α)Ry(β)Rx(γ)."""
    (_, beta, gamma), (da, db, dg) = angles(t)
    Rx, Ry = _rx(gamma), _ry(beta)
    return (Rx.T @ Ry.T @ np.array([0, 0, da]) + Rx.T @ np.array([0, db, 0])
            + np.array([dg, 0, 0]))


def imu(t, gravity=GRAVITY):
    R, _, _, a = pose(t)
    return body_rate(t), R.T @ (a - gravity)


def measurements(t, landmarks):
    R, p, _, _ = pose(t)
    return (np.asarray(landmarks) - p) @ R


class RigidBodyTruth(LeafSystem):
    """Outputs ``gyro``, ``accel``, ``landmarks``, ``landmark_valid`` and
    ``capture_time`` of the prescribed motion: continuous, or with frames
    held at ``frame_rate_hz``."""

    def __init__(self, landmarks, frame_rate_hz=None):
        super().__init__()
        self._p = np.asarray(landmarks, dtype=float)
        n = len(self._p)
        self._period = None if frame_rate_hz is None else 1.0 / frame_rate_hz
        self.DeclareVectorOutputPort(
            "gyro", 3, lambda c, o: o.SetFromVector(imu(c.get_time())[0]))
        self.DeclareVectorOutputPort(
            "accel", 3, lambda c, o: o.SetFromVector(imu(c.get_time())[1]))
        self.DeclareVectorOutputPort(
            "landmarks", 3 * n, lambda c, o: o.SetFromVector(
                measurements(self._capture(c), self._p).ravel()))
        self.DeclareVectorOutputPort(
            "landmark_valid", n, lambda c, o: o.SetFromVector(np.ones(n)))
        self.DeclareVectorOutputPort(
            "capture_time", 1,
            lambda c, o: o.SetFromVector([self._capture(c)]))

    def _capture(self, context):
        t = context.get_time()
        if self._period is None:
            return t
        return np.floor(t / self._period + 1e-9) * self._period


def connect(builder, truth, observer):
    for name in ("gyro", "accel", "landmarks", "landmark_valid",
                 "capture_time"):
        builder.Connect(truth.GetOutputPort(name),
                        observer.GetInputPort(name))


def build(observer, landmarks, frame_rate_hz=None):
    """Diagram of truth → observer; returns (diagram, truth, observer)."""
    builder = DiagramBuilder()
    truth = builder.AddNamedSystem(
        "truth", RigidBodyTruth(landmarks, frame_rate_hz))
    builder.AddNamedSystem("observer", observer)
    connect(builder, truth, observer)
    return builder.Build(), truth, observer


def error_log(simulator, observer, times):
    """Advances ``simulator`` (a diagram of ``build``) to each of ``times``
    and logs (t, the estimate's attitude error [°], its position error
    [m]) against ``pose(t)``; returns them as an array."""
    context = simulator.get_context()
    log = []
    for t in times:
        simulator.AdvanceTo(t)
        R_hat, _, p_hat = observer.get_estimate(
            observer.GetMyContextFromRoot(context))
        R, p, _, _ = pose(t)
        log.append((t, np.degrees(rotation_angle(R @ R_hat.T)),
                    np.linalg.norm(p - p_hat)))
    return np.array(log)
