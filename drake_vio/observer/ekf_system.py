"""The InvariantEkfObserver block: the right-invariant EKF of
``invariant_ekf`` (docs/invariant_ekf.md) as a Drake LeafSystem with the
HybridObserver's ports, so that either drops into the diagram.

It is a discrete-time filter driven by the IMU's samples: each reading
propagates the estimate and its covariance over the interval that ends
at it, which is what a sampled IMU's reading describes (the mean of that
interval, ``imu.sampling: mean``; docs/invariant_ekf.md, "Timing"). The
block therefore ticks 1 µs after each IMU sample (``imu_period``), when
Drake shows the new reading, and moves the estimate to the sample time;
for a continuous IMU (``imu_period`` None) it ticks at ``ekf.rate_hz`` on
the instant's reading. When the stereo sensor has taken a new frame
within the interval (its ``capture_time`` moved on), the tick propagates
to the capture time, applies the frame's landmark update there, and
propagates on to the sample time, so that a frame is used at the instant
it was taken.

Between ticks, ``pose`` and ``estimate`` are the last estimate carried to
the present on the latest reading (the mean alone, no covariance), as an
estimator serving a controller faster than its IMU must.

State: discrete [R̂ row-major (9), v̂, p̂, (b̂_g, b̂_a), P row-major] and an
abstract ``EkfMode`` (frame bookkeeping, residual, update count).
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    EventStatus,
    LeafSystem,
)

from drake_vio.landmarks import validate_landmarks
from drake_vio.lie import project_to_so3
from drake_vio.observer import invariant_ekf as ekf
from drake_vio.observer import reference
from drake_vio.observer.gains import landmark_geometry
from drake_vio.observer.ports import declare_carried_estimate, declare_inputs
from drake_vio.observer.system import ObserverConfig
from drake_vio.validation import (
    require_nonnegative,
    require_positive,
    require_shape,
)

# A sampled IMU's new reading is picked up this long after its sample.
_PICKUP_S = 1e-6


@dataclass(frozen=True)
class EkfMode:
    """The filter's bookkeeping.

    Attributes:
        last_time: time the estimate refers to (the last tick).
        frame_time: capture time of the last frame applied.
        initialized: the initial estimate is set (False, with
            ``initialization: kabsch``, until the first frame with ≥ 3
            valid, non-collinear landmarks).
        residual: RMS landmark residual of the last frame after its update
            [m] (∞ before the first).
        normalized_residual: the same residual in units of the frame's
            measurement noise (``reference.normalized_residual``; ∞ before
            the first frame).
        reading: the IMU reading (gyro, accel; bias removed) of the last
            tick, which carries the estimate to the present between ticks
            (None before the first tick).
        history: with a delayed camera and ``replay_imu``, the recent
            intervals (start, end, (R̂, v̂, p̂, b̂, P) at the start, gyro,
            accel) a late frame rolls back through (docs/math.md §2.7).
    """

    last_time: float = 0.0
    frame_time: float = float("nan")
    initialized: bool = True
    residual: float = float("inf")
    reading: tuple | None = None
    normalized_residual: float = float("inf")
    history: tuple = ()

    def __deepcopy__(self, memo):
        return self  # immutable; Drake clones abstract state often


class InvariantEkfObserver(LeafSystem):
    """Right-invariant EKF of the IMU frame S (docs/invariant_ekf.md).

    Input ports: ``gyro`` (3), ``accel`` (3), ``landmarks`` (3n, y_i in S),
    ``landmark_valid`` (n), ``capture_time`` (1, optional: unconnected =
    every tick sees a current frame), ``landmark_covariance`` (9n: each
    y_i's covariance in S, row-major; optional: unconnected = zero, the
    ``ekf.landmark_sigma_floor_m`` floor alone).

    Output ports, as the HybridObserver's: ``pose`` (X̂_WS), ``estimate``
    (15: [R̂ row-major, v̂, p̂]), ``mode`` (2: jumps, last q, always 0: the
    filter does not jump), ``residual`` (1: RMS landmark residual of the
    last frame after its update, ∞ before one), ``normalized_residual``
    (1: that residual in units of the frame's measurement noise,
    ``reference.normalized_residual``), ``degraded`` (1: fewer
    than 3 non-collinear valid landmarks; the filter still uses one or
    two), ``landmark_count`` (1: the held frame's valid landmarks, all of
    which the update uses); and
    ``covariance`` (81: P of the 9 navigation errors ξ, row-major).

    Args:
        landmarks_W: n×3 known landmark positions p_i.
        gravity: g in world.
        config: ObserverConfig (``loop.estimator: invariant_ekf``); the
            filter's settings are ``config.ekf``, the initial estimate and
            ``initialization`` are the config's own.
        imu_noise: ``invariant_ekf.AssumedImuNoise`` the filter assumes
            (default: from ``config.ekf``, an ideal IMU's floor where it
            says None).
        imu_period: the IMU's sample period [s]; None = a continuous IMU.
        frame_latency_s: L, how long after its capture a frame arrives:
            with ``replay_imu`` the filter keeps L and a margin of its
            past (``_rolled_back``) and applies a late frame at its
            capture time, replaying the IMU since (docs/math.md §2.7).
    """

    def __init__(self, landmarks_W, gravity, config: ObserverConfig,
                 imu_noise=None, imu_period=None, frame_latency_s=0.0):
        super().__init__()
        config.validate()
        self._p_W = validate_landmarks(landmarks_W)
        n = self._p_W.shape[0]
        self._n = n
        self._g = require_shape("gravity", gravity, (3,))
        self._g_floats = tuple(self._g.tolist())
        self._config = config
        self._settings = config.ekf
        self._bias = config.ekf.bias_states
        self._dim = config.ekf.dimension
        noise = imu_noise or ekf.AssumedImuNoise.assumed(config.ekf)
        self._Q_c = noise.continuous_covariance(self._bias)
        self._floor = config.ekf.landmark_sigma_floor_m ** 2 * np.eye(3)
        self._residual_floor = float(config.residual_floor_m)
        self._geometries = {}
        latency = float(require_nonnegative("frame_latency_s",
                                            frame_latency_s))
        self._replay = config.replay_imu and latency > 0
        # How far back the history reaches: the latency and a margin of
        # 0.2 s for the frame period and the ticks [A].
        self._history_s = latency + 0.2

        R0 = config.initial_rotation().matrix()
        v0 = np.asarray(config.initial_velocity, dtype=float)
        p0 = np.asarray(config.initial_position, dtype=float)
        P0 = ekf.initial_covariance(config.ekf, v0, p0)
        x0 = np.concatenate([R0.ravel(), v0, p0,
                             np.zeros(ekf.BIAS if self._bias else 0),
                             P0.ravel()])
        self._x = self.DeclareDiscreteState(BasicVector(x0))
        self._mode = self.DeclareAbstractState(AbstractValue.Make(EkfMode(
            initialized=config.initialization == "given")))

        (self._gyro, self._accel, self._landmarks, self._valid,
         self._capture_time) = declare_inputs(self, n)
        self._covariance = self.DeclareVectorInputPort(
            "landmark_covariance", 9 * n)

        state = {self.discrete_state_ticket(self._x)}
        mode = {self.abstract_state_ticket(self._mode)}
        # The estimate carried to the present (module docstring).
        self._now_cache = declare_carried_estimate(
            self, self._estimate_now, state | mode | {self.time_ticket()})
        self.DeclareVectorOutputPort(
            "mode", 3, lambda c, out: out.SetFromVector([0.0, 0.0, 0.0]),
            prerequisites_of_calc={self.nothing_ticket()})
        self.DeclareVectorOutputPort(
            "residual", 1, lambda c, out: out.SetAtIndex(
                0, c.get_abstract_state(self._mode).get_value().residual),
            prerequisites_of_calc=mode)
        self.DeclareVectorOutputPort(
            "normalized_residual", 1, lambda c, out: out.SetAtIndex(
                0, c.get_abstract_state(self._mode).get_value()
                .normalized_residual),
            prerequisites_of_calc=mode)
        self.DeclareVectorOutputPort(
            "degraded", 1, lambda c, out: out.SetAtIndex(
                0, float(self._frame(c)[0] is None)),
            prerequisites_of_calc={self._valid.ticket(),
                                   self._landmarks.ticket()})
        self.DeclareVectorOutputPort(
            "landmark_count", 1, lambda c, out: out.SetAtIndex(
                0, float(len(self._frame(c)[1]))),
            prerequisites_of_calc={self._valid.ticket(),
                                   self._landmarks.ticket()})
        self.DeclareVectorOutputPort(
            "covariance", ekf.NAV * ekf.NAV, self._calc_covariance,
            prerequisites_of_calc=state)

        self.DeclareInitializationUnrestrictedUpdateEvent(self._tick)
        if imu_period is None:
            self._lag = 0.0
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                1.0 / config.ekf.rate_hz, 0.0, self._tick)
        else:
            self._lag = _PICKUP_S
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                require_positive("imu_period", imu_period), _PICKUP_S,
                self._tick)

    # ----------------------------------------------------------------- API

    @property
    def num_landmarks(self):
        return self._n

    def set_estimate(self, context, R_WS, v_WS, p_WS, P=None):
        """Sets X̂ (R_WS projected onto SO(3)) and P (default: P(0) of
        ``ekf`` at this estimate) in ``context`` (its own)."""
        R = project_to_so3(np.asarray(R_WS, dtype=float))
        if P is None:
            P = ekf.initial_covariance(self._settings, v_WS, p_WS)
        context.get_mutable_discrete_state(self._x).SetFromVector(
            self._pack(R, np.asarray(v_WS, float), np.asarray(p_WS, float),
                       np.zeros(ekf.BIAS) if self._bias else None, P))

    def get_estimate(self, context):
        """(R̂, v̂, p̂) at the context's time (the last tick's estimate
        carried to it on the latest IMU reading)."""
        return self._now_cache.Eval(context)

    def get_filter_state(self, context):
        """(R̂, v̂, p̂, b̂ or None, P) from ``context``."""
        return self._unpack(context.get_discrete_state(self._x).value())

    # ------------------------------------------------------------- helpers

    def _pack(self, R, v, p, bias, P):
        parts = [R.ravel(), v, p]
        if bias is not None:
            parts.append(bias)
        parts.append(P.ravel())
        return np.concatenate(parts)

    def _unpack(self, x):
        R = np.reshape(x[0:9], (3, 3))
        k = 15 + (ekf.BIAS if self._bias else 0)
        bias = x[15:k].copy() if self._bias else None
        P = np.reshape(x[k:], (self._dim, self._dim))
        return R, x[9:12].copy(), x[12:15].copy(), bias, P

    def _frame(self, context):
        """(geometry or None, the valid indices, y (m×3), Σ (m×3×3)) of
        the held frame; non-finite rows count as invalid."""
        y = np.reshape(self._landmarks.Eval(context), (self._n, 3))
        valid = (self._valid.Eval(context) > 0.5) & np.all(
            np.isfinite(y), axis=1)
        key = valid.tobytes()
        if key not in self._geometries:
            self._geometries[key] = landmark_geometry(
                self._p_W, valid, self._config)
        index = np.flatnonzero(valid)
        if self._covariance.HasValue(context):
            Sigma = np.reshape(self._covariance.Eval(context),
                               (self._n, 3, 3))[index]
        else:
            Sigma = np.zeros((index.size, 3, 3))
        return self._geometries[key], index, y[index], Sigma + self._floor

    def _imu(self, context):
        gyro = self._gyro.Eval(context)
        accel = self._accel.Eval(context)
        if not np.isfinite(gyro.sum() + accel.sum()):
            raise RuntimeError(
                f"InvariantEkfObserver: the IMU input is not finite at t = "
                f"{context.get_time():.6g} s (gyro {gyro}, accel {accel})")
        return gyro, accel

    def _new_frame_time(self, context, mode, now):
        """Capture time of a frame the filter has not applied, or None
        (``now``, the time the tick moves the estimate to, when
        ``capture_time`` is unconnected: every frame is current)."""
        if not self._capture_time.HasValue(context):
            return now
        t_c = float(self._capture_time.Eval(context)[0])
        if not math.isfinite(t_c) or t_c == mode.frame_time:
            return None
        return t_c

    def _residual(self, R, p, points, y):
        return float(np.sqrt(np.mean(np.sum(
            (ekf.innovation(R, p, points, y).reshape(-1, 3)) ** 2, axis=1))))

    def _estimate_now(self, context):
        """(R̂, v̂, p̂) as numpy arrays, carried from the last tick to the
        context's time on that tick's reading (``ekf.carry_floats``). It
        reads no input, so the outputs have no direct feedthrough: with a
        continuous IMU, whose accelerometer sees the torque, and a
        continuous controller there would be an algebraic loop."""
        x = context.get_discrete_state(self._x).value()
        R, v, p = np.reshape(x[0:9], (3, 3)), x[9:12], x[12:15]
        mode = context.get_abstract_state(self._mode).get_value()
        tau = context.get_time() - mode.last_time
        if tau <= 0.0 or mode.reading is None:
            return R.copy(), v.copy(), p.copy()
        R, v, p = ekf.carry_floats(
            tuple(x[0:9].tolist()), tuple(v.tolist()), tuple(p.tolist()),
            mode.reading[0], mode.reading[1], self._g_floats, tau)
        return np.reshape(R, (3, 3)), np.array(v), np.array(p)

    # ----------------------------------------------------------- the tick

    def _tick(self, context, state):
        """Propagate to the new frame's capture time, update, propagate to
        the sample time (module docstring)."""
        mode = context.get_abstract_state(self._mode).get_value()
        now = max(context.get_time() - self._lag, mode.last_time)
        R, v, p, bias, P = self._unpack(
            context.get_discrete_state(self._x).value())
        gyro, accel = self._imu(context)
        t = mode.last_time
        frame_time, initialized = mode.frame_time, mode.initialized
        residual, normalized = mode.residual, mode.normalized_residual
        t_c = self._new_frame_time(context, mode, now)
        history = mode.history
        if self._replay and t_c is not None and t_c < t:
            # A late frame: back to its capture, update, replay to t.
            rolled = self._rolled_back(context, history, t_c, t)
            if rolled is not None:
                (R, v, p, bias, P), history, initialized, residual, \
                    normalized = rolled
                frame_time = t_c
                t_c = None
        if t_c is not None and t_c <= now:
            if t_c > t:  # (else the frame is from this tick's start)
                R, v, p, P = ekf.propagate(R, v, p, bias, P, gyro, accel,
                                           self._g, t_c - t, self._Q_c)
                t = t_c
            R, v, p, bias, P, initialized, new_residual, new_normalized = \
                self._apply_frame(context, R, v, p, bias, P, initialized)
            if new_residual is not None:
                residual = new_residual
            if new_normalized is not None:
                normalized = new_normalized
            frame_time = t_c
        if now > t:
            if self._replay:  # (copies: R and P may view the state)
                history = self._kept(history + ((t, now, (
                    R.copy(), v.copy(), p.copy(),
                    None if bias is None else bias.copy(), P.copy()),
                    np.array(gyro), np.array(accel)),), now)
            R, v, p, P = ekf.propagate(R, v, p, bias, P, gyro, accel,
                                       self._g, now - t, self._Q_c)
        if not np.isfinite(P).all() or not np.isfinite(p).all():
            raise RuntimeError(
                f"InvariantEkfObserver: the estimate or its covariance "
                f"became non-finite at t = {now:.6g} s")
        state.get_mutable_discrete_state(self._x).SetFromVector(
            self._pack(R, v, p, bias, P))
        if bias is not None:
            gyro, accel = gyro - bias[:3], accel - bias[3:]
        state.get_mutable_abstract_state(self._mode).set_value(EkfMode(
            now, frame_time, initialized, residual,
            (tuple(gyro.tolist()), tuple(accel.tolist())), normalized,
            history))
        return EventStatus.Succeeded()

    def _kept(self, history, now):
        """``history`` without the intervals that ended more than
        ``_history_s`` before ``now``."""
        keep = 0
        while keep < len(history) and \
                history[keep][1] < now - self._history_s:
            keep += 1
        return history[keep:]

    def _apply_frame(self, context, R, v, p, bias, P, initialized):
        """The held frame's update (or Kabsch start) at the estimate;
        returns (R, v, p, bias, P, initialized, residual, normalized),
        residual and normalized None when the frame changed nothing."""
        geometry, index, y, Sigma = self._frame(context)
        points = self._p_W[index]
        residual = normalized = None
        if not initialized and geometry is not None:
            R, p = reference.kabsch(points, y, geometry.weights)
            P = ekf.initial_covariance(self._settings, v, p)
            initialized = True
            residual = self._residual(R, p, points, y)
        elif initialized and index.size:
            R, v, p, bias, P, _ = ekf.update(R, v, p, bias, P, points, y,
                                             Sigma)
            R = project_to_so3(R)
            residual = self._residual(R, p, points, y)
        if initialized and index.size:
            normalized = reference.normalized_residual(
                R, p, points, y, Sigma, self._residual_floor)
        return R, v, p, bias, P, initialized, residual, normalized

    def _rolled_back(self, context, history, t_c, t):
        """A frame captured at t_c < t (the estimate's time) applied at
        t_c: the filter's state at the start of the kept interval that
        holds t_c, propagated to t_c on that interval's reading, updated,
        and propagated on through the kept readings to t; the history
        re-written from t_c with the corrected states. Returns
        ((R, v, p, bias, P) at t, the history, initialized, residual,
        normalized), or None when the history does not reach back to t_c
        (the frame is then applied at t, as without latency)."""
        k = next((i for i in range(len(history) - 1, -1, -1)
                  if history[i][0] <= t_c), None)
        if k is None or history[k][1] < t_c:
            return None
        start, end, X, gyro, accel = history[k]
        mode = context.get_abstract_state(self._mode).get_value()
        R, v, p, bias, P = X
        if t_c > start:
            R, v, p, P = ekf.propagate(R, v, p, bias, P, gyro, accel,
                                       self._g, t_c - start, self._Q_c)
        R, v, p, bias, P, initialized, residual, normalized = \
            self._apply_frame(context, R, v, p, bias, P, mode.initialized)
        residual = mode.residual if residual is None else residual
        normalized = (mode.normalized_residual if normalized is None
                      else normalized)
        kept = history[:k] + (((start, t_c, X, gyro, accel),)
                              if t_c > start else ())
        pieces = ((t_c, end, gyro, accel),) + tuple(
            (s, e, g, a) for s, e, _, g, a in history[k + 1:])
        for s, e, g, a in pieces:
            kept += ((s, e, (R, v, p, bias, P), g, a),)
            if e > s:
                R, v, p, P = ekf.propagate(R, v, p, bias, P, g, a,
                                           self._g, e - s, self._Q_c)
        return (R, v, p, bias, P), kept, initialized, residual, normalized

    # ------------------------------------------------------------ outputs

    def _calc_covariance(self, context, output):
        P = self.get_filter_state(context)[4]
        output.SetFromVector(P[:ekf.NAV, :ekf.NAV].ravel())
