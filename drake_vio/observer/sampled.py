"""The SampledHybridObserver block: the hybrid observer of docs/math.md §2
as one discrete update at the IMU's rate, the exact step of §2.5.

The same observer as ``system.HybridObserver`` (its ports, its config,
its jump rule, held-frame prediction, gain schedule and ``kabsch``
initialization), without continuous states or a witness function: the
simulator evaluates nothing of it between ticks but its outputs.

Timing, as the ``ekf_system.InvariantEkfObserver``'s: a sampled IMU's
reading describes the interval that ends at its sample time, so the
block ticks ``pickup_s`` after each IMU sample (``imu_period``), once
Drake shows the new reading, and moves the estimate from the previous
sample time t_{k−1} to this one t_k. The pickup is 1 µs by default (the
EKF's); the diagram uses one control period, a step boundary the
simulator takes anyway, so that the tick adds no step of its own
(``diagram.sampled_observer_pickup``). Each tick (the housekeeping's
jobs, shared with the continuous form, around the step: docs/observer.md,
"Housekeeping"):

1. a frame whose ``capture_time`` moved on since the last tick is picked
   up: the IMU increments Γ = (ΔR, Δv, Δp) restart at its capture time
   t_c, extrapolated on this tick's reading from t_c to t_{k−1}
   (``reference.extrapolated_increments``; τ = t_{k−1} − t_c ≤ 0, the
   frame was taken within the interval this tick covers); with
   ``initialization: kabsch`` the first frame with ≥ 3 valid,
   non-collinear landmarks sets (R̂, p̂), carried from t_c to t_{k−1};
2. the held frame's statistics are moved to t_{k−1} with Γ
   (``kernel.predict_statistics``), and the observer jumps while X̂ is in
   the jump set (docs/math.md §2.4; each jump counted in ``mode``);
3. the step X̂ ← expm(dt (G + Δ)) X̂ expm(dt U) and Γ ← Γ expm(dt U)
   (``reference.exact_step``, ``reference.increment_step``) with Δ the
   innovation of the statistics of step 2 (``reference.innovation``) and
   the attitude gain the schedule's;
4. the landmark residual of the held frame moved to t_k is computed at
   the new estimate, and the gain schedule's rule applied to it.

Between ticks, ``pose`` and ``estimate`` are the last tick's estimate
carried to the present on that tick's reading (IMU only, no innovation;
``invariant_ekf.carry_floats``), as an estimator serving a 1 kHz
controller from a 200 Hz IMU must; ``residual`` and
``normalized_residual`` hold the values of step 4 until the next tick
(at most one IMU period old).

The step is stable near the estimate's convergence for
dt·(k_R/2)·λ_max(tr(M3) I − M3) < 2 (attitude), dt·k_p·k_c < 2 and
dt·k_v2 < 2 k_p (translation) (docs/math.md §2.5); the constructor
rejects gains beyond either bound at the full landmark set, which bounds
every subset (``stability_margins``).

State: discrete [R̂ row-major (9), v̂, p̂, ΔR row-major (9), Δv, Δp] and an
abstract ``SampledObserverMode``.
"""

import math
from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RotationMatrix
from pydrake.systems.framework import (
    BasicVector,
    EventStatus,
    LeafSystem,
)

from drake_vio.lie import project_to_so3
from drake_vio.lie_floats import ZERO3
from drake_vio.observer import kernel, reference, replay
from drake_vio.observer.housekeeping import (
    is_new_frame,
    jump_while_in_jump_set,
    kabsch_start,
    restarted_increments,
    scheduled_mode,
)
from drake_vio.observer.invariant_ekf import carry_floats
from drake_vio.observer.ports import declare_carried_estimate, declare_inputs
from drake_vio.observer.system import (
    HeldFrameMixin,
    ObserverConfig,
    ObserverMode,
)
from drake_vio.validation import require_positive

# A sampled IMU's new reading is picked up this long after its sample
# (as ``ekf_system``).
_PICKUP_S = 1e-6
_R, _V, _P = slice(0, 9), slice(9, 12), slice(12, 15)
_DR, _DV, _DP = slice(15, 24), slice(24, 27), slice(27, 30)
STATE_SIZE = 30


@dataclass(frozen=True)
class SampledObserverMode(ObserverMode):
    """``system.ObserverMode`` and what the sampled form keeps between
    ticks.

    Attributes:
        last_time: the sample time the state refers to (the last tick's).
        reading: the last tick's IMU reading (gyro, accel), which carries
            the estimate to the present between ticks (None before one).
        residual: the ``residual`` output at the last tick [m] (∞ before
            one, or with too few landmarks).
        held_map: what the ``normalized_residual`` output needs of the
            last tick, (A, b, geometry, rows y_i, their covariances Σ_i)
            with R̂y_i + p̂ = A y_i + b for the held frame moved to the
            tick's sample time (``kernel.held_frame_map``); None = ∞.
        steps: with a delayed camera and ``replay_imu``, the recent steps
            (start, dt, gyro, accel) whose readings a late frame's
            increments are replayed from (``replay``; docs/math.md §2.7).
    """

    last_time: float = 0.0
    reading: tuple | None = None
    residual: float = math.inf
    held_map: tuple | None = None
    steps: tuple = ()


def stability_margins(geometry, k_R, k_v2, k_p, dt):
    """The step's stability numbers near convergence (docs/math.md §2.5),
    each stable below 2: {field: value} for the attitude
    dt·(k_R/2)·λ_max(tr(M3) I − M3) = dt·(k_R/2)(λ2 + λ3) ("k_R"), and
    for the translational error of the held correction, whose one-step
    map [[1 − dt·k_p k_c − ½dt²·k_v2 k_c, dt], [−dt·k_v2 k_c, 1]] has
    its eigenvalues inside the unit circle iff dt·k_p·k_c < 2 ("k_p")
    and dt·k_v2/k_p < 2 ("k_v2")."""
    lam = np.sort(geometry.eigenvalues)
    return {"k_R": dt * 0.5 * k_R * float(lam[1] + lam[2]),
            "k_p": dt * k_p * geometry.total_weight,
            "k_v2": dt * k_v2 / k_p}


class SampledHybridObserver(HeldFrameMixin, LeafSystem):
    """Hybrid visual-inertial observer of the IMU frame S (docs/math.md §2)
    as a discrete update at the IMU's rate (§2.5; module docstring).

    Input ports, as ``system.HybridObserver``'s: ``gyro`` (3), ``accel``
    (3), ``landmarks`` (3n, y_i in S), ``landmark_valid`` (n),
    ``capture_time`` (1, optional: unconnected = frames are current),
    ``landmark_covariance`` (9n, optional).

    Output ports, as ``system.HybridObserver``'s: ``pose`` (X̂_WS),
    ``estimate`` (15: [R̂ row-major, v̂, p̂]) — both the last tick's
    estimate carried to the present on its IMU reading; ``mode`` (3: jump
    count, last q, 1 while the settled attitude gain is in use);
    ``residual`` (1: RMS landmark residual √(Σ k_i‖p_i − p̂ − R̂ y_i‖²/k_c)
    of the held frame moved to the last tick's sample time, at the
    estimate there; held until the next tick; ∞ when degraded),
    ``normalized_residual`` (1: the same residual in units of the
    measurement noise, ``reference.normalized_residual``; held likewise),
    ``degraded`` (1) and ``landmark_count`` (1) of the held frame.

    Args:
        landmarks_W: n×3 known landmark positions p_i.
        gravity: g in world.
        config: ObserverConfig.
        frame_rate_hz: the camera's frame rate, accepted for the
            HybridObserver's signature; unused (a new frame is picked up
            at the first tick after its capture, whatever the rate).
        imu_period: the IMU's sample period dt [s] (required): the step.
        pickup_s: how long after each sample the block ticks, in
            (0, imu_period); the estimate still refers to the sample time.
        jumps: False = the flow alone, no jumps (``loop.estimator:
            flow_only``).
        frame_latency_s: L, how long after its capture a frame arrives:
            with ``replay_imu`` the steps' readings are kept to replay
            the IMU from a late frame's capture (docs/math.md §2.7).

    Raises:
        ValueError: one line naming the field, for a bad config, a missing
            or bad ``imu_period``, or gains the step would make unstable
            at this period (``stability_margins`` ≥ 2).
    """

    def __init__(self, landmarks_W, gravity, config: ObserverConfig,
                 frame_rate_hz=None, imu_period=None, pickup_s=_PICKUP_S,
                 jumps=True, frame_latency_s=0.0):
        super().__init__()
        config.validate()
        if frame_rate_hz is not None:
            require_positive("frame_rate_hz", frame_rate_hz)
        if imu_period is None:
            raise ValueError("SampledHybridObserver: imu_period is required "
                             "(the step runs at the IMU's sample period)")
        self._dt = require_positive("imu_period", imu_period)
        self._lag = require_positive("pickup_s", pickup_s)
        if not self._lag < self._dt:
            raise ValueError(f"SampledHybridObserver: pickup_s ({pickup_s}) "
                             f"must be below imu_period ({imu_period})")
        self._set_constants(landmarks_W, gravity, config, jumps)
        self._set_latency(frame_latency_s, frame_rate_hz)
        n = self._n
        self._floor = float(config.residual_floor_m)
        self._check_stability(config)

        x0 = np.concatenate([
            config.initial_rotation().matrix().ravel(),
            config.initial_velocity, config.initial_position,
            np.eye(3).ravel(), np.zeros(6)])
        self._x = self.DeclareDiscreteState(BasicVector(x0))
        self._mode = self.DeclareAbstractState(AbstractValue.Make(
            SampledObserverMode(
                initialized=config.initialization == "given")))

        (self._gyro, self._accel, self._landmarks, self._valid,
         self._capture_time) = declare_inputs(self, n)
        self._covariance = self.DeclareVectorInputPort(
            "landmark_covariance", 9 * n)
        self._declare_frame_cache()

        # The estimate carried to the present (module docstring), once per
        # context for both outputs.
        mode = {self.abstract_state_ticket(self._mode)}
        self._now_cache = declare_carried_estimate(
            self, self._estimate_now,
            {self.discrete_state_ticket(self._x), self.time_ticket()} | mode)
        self.DeclareVectorOutputPort(
            "mode", 3, self._calc_mode, prerequisites_of_calc=mode)
        self.DeclareVectorOutputPort(
            "residual", 1, lambda c, out: out.SetAtIndex(
                0, c.get_abstract_state(self._mode).get_value().residual),
            prerequisites_of_calc=mode)
        # Computed when evaluated, from what the tick stored (an output
        # is cached on its prerequisites: at most once per tick).
        self.DeclareVectorOutputPort(
            "normalized_residual", 1, self._calc_normalized_residual,
            prerequisites_of_calc=mode)
        self._declare_frame_outputs()

        self.DeclareInitializationUnrestrictedUpdateEvent(self._tick)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            self._dt, self._lag, self._tick)

    def _check_stability(self, config):
        """Rejects gains the step makes unstable (``stability_margins``)
        at the full landmark set: a subset's M3 (about its own centroid)
        and k_c are no larger, so every subset is then stable too."""
        geometry = self.geometry(np.ones(self._n, dtype=bool))
        if geometry is None:
            return
        gains = [("observer.k_R", self._k_R)]
        if self._schedule is not None:
            gains.append(("observer.schedule.k_R", self._schedule.k_R))
        for name, k_R in gains:
            margins = stability_margins(geometry, k_R, config.k_v2,
                                        config.k_p, self._dt)
            checks = [(name, margins["k_R"], "dt·(k_R/2)·λ_max(tr(M3)I − M3)"),
                      ("observer.k_p", margins["k_p"], "dt·k_p·k_c"),
                      ("observer.k_v2", margins["k_v2"], "dt·k_v2/k_p")]
            for field, value, formula in checks:
                if not value < 2.0:
                    raise ValueError(
                        f"{field}: the sampled observer's step at the IMU "
                        f"period {self._dt:g} s is unstable with these "
                        f"gains: {formula} = {value:.3g} ≥ 2 (docs/math.md "
                        f"§2.5); lower the gain or raise imu.rate_hz")

    # ----------------------------------------------------------------- API

    def set_estimate(self, context, R_WS, v_WS, p_WS):
        """Sets X̂ in ``context`` (its own context), at the time the state
        refers to; R_WS is projected onto SO(3) first; the increments
        restart at the identity."""
        R = project_to_so3(np.asarray(
            RotationMatrix(R_WS).matrix() if not isinstance(
                R_WS, np.ndarray) else R_WS, dtype=float))
        context.get_mutable_discrete_state(self._x).SetFromVector(
            np.concatenate([R.ravel(), v_WS, p_WS, np.eye(3).ravel(),
                            np.zeros(6)]))

    def get_estimate(self, context):
        """(R̂, v̂, p̂) at the context's time: the last tick's estimate
        carried to it on that tick's IMU reading."""
        R, v, p = self._now_cache.Eval(context)
        return np.reshape(R, (3, 3)), np.array(v), np.array(p)

    def get_sampled_state(self, context):
        """(t_k, R̂, v̂, p̂, ΔR, Δv, Δp) as the last tick left them: the
        estimate at its sample time t_k and the IMU increments from the
        held frame's capture time to t_k."""
        x = context.get_discrete_state(self._x).value()
        mode = context.get_abstract_state(self._mode).get_value()
        return (mode.last_time, np.reshape(x[_R], (3, 3)), x[_V].copy(),
                x[_P].copy(), np.reshape(x[_DR], (3, 3)), x[_DV].copy(),
                x[_DP].copy())

    # ------------------------------------------------------------- helpers

    def _estimate_now(self, context):
        """(R̂, v̂, p̂) at the context's time as float sequences
        (``get_estimate``)."""
        x = context.get_discrete_state(self._x).value()[:15].tolist()
        mode = context.get_abstract_state(self._mode).get_value()
        R, v, p = x[_R], x[_V], x[_P]
        tau = context.get_time() - mode.last_time
        if tau > 0.0 and mode.reading is not None:
            R, v, p = carry_floats(R, v, p, mode.reading[0],
                                   mode.reading[1], self._g_floats, tau)
        return R, v, p

    def _statistics(self, geometry, floats, tau, R, v, increments):
        """(C, s) of the held frame moved by τ with the increments
        (``kernel.predict_statistics``; all float tuples); as captured for
        τ = 0 or without prediction (``increments`` None)."""
        C, s = floats
        if increments is None or tau == 0.0:
            return C, s
        D, dv, dp = increments
        return kernel.predict_statistics(C, s, tau, R, v, D, dv, dp,
                                         self._g_floats,
                                         geometry.total_weight)

    def _residual(self, context, frame, X, increments, tau):
        """(the residual, the ``held_map`` of ``SampledObserverMode``) of
        the held ``frame`` moved by τ at the estimate X = (R̂, v̂, p̂) (∞
        and None with too few valid landmarks)."""
        geometry, _, _, rows = frame
        if geometry is None:
            return math.inf, None
        R, v, p = X
        moved = None if increments is None or tau == 0.0 else (
            (tau,) + tuple(increments))
        A, b = kernel.held_frame_map(R, p, moved, v, self._g_floats)
        points, weights = self._landmark_floats(geometry)
        residual = kernel.landmark_residual(A, b, points, weights, rows,
                                            geometry.total_weight)
        Sigma = self._covariance_now(context)
        if Sigma is not None:
            Sigma = np.array(Sigma)
        return residual, (A, b, geometry, rows, Sigma)

    def _calc_normalized_residual(self, context, output):
        """r² of ``reference.normalized_residual`` for the held frame as
        the last tick moved it, at that tick's estimate (∞ when
        degraded)."""
        held = context.get_abstract_state(self._mode).get_value().held_map
        if held is None:
            output.SetAtIndex(0, math.inf)
            return
        A, b, geometry, rows, Sigma = held
        Sigma = self._valid_covariances(Sigma, geometry)
        output.SetAtIndex(0, reference.normalized_residual(
            np.reshape(A, (3, 3)), b, self._p_W[geometry.index], rows,
            Sigma, self._floor))

    def _jump_map(self, R, v, p, q, geometry, tau=0.0):
        """``_jump_now`` (``reference.jump``, or at the capture time τ
        ago) on the float tuples of the state."""
        R, v, p = self._jump_now(np.reshape(R, (3, 3)), np.array(v),
                                 np.array(p), q, geometry, max(tau, 0.0))
        return (tuple(R.ravel().tolist()), tuple(v.tolist()),
                tuple(p.tolist()))

    # ----------------------------------------------------------- the tick

    def _tick(self, context, state):
        """One tick (module docstring, steps 1–4), on floats
        (``kernel``; tests/test_sampled_observer.py checks it against
        ``reference``): the housekeeping's jobs in the order of
        ``housekeeping`` (docs/observer.md, "Housekeeping") around the
        step, one method or shared function each:

        1. ``housekeeping.restarted_increments``: a new frame restarts
           the increments at its capture, moved to the interval's start;
        2. ``_kabsch_start``: the first usable frame sets (R̂, p̂);
        3. ``_jump``: the held frame moved to the interval's start; the
           jumps while X̂ is in the jump set;
        4. ``_step``: the exact step to the sample time;
        5. ``_residual`` at the sample time and ``_schedule_gain``.

        The estimate X = (R̂, v̂, p̂) and the increments are float tuples
        throughout.
        """
        before = context.get_abstract_state(self._mode).get_value()
        start = before.last_time
        now = max(context.get_time() - self._lag, start)
        x = context.get_discrete_state(self._x).value().tolist()
        X = (tuple(x[_R]), tuple(x[_V]), tuple(x[_P]))
        increments = (tuple(x[_DR]), tuple(x[_DV]), tuple(x[_DP]))
        gyro, accel = self._imu(context)
        frame = self._frame(context)
        t_c = self._capture(context)
        # τ ≤ 0: the frame was taken within the interval this tick covers.
        tau = 0.0 if t_c is None else start - t_c
        mode = before
        picked_up = is_new_frame(t_c, before.frame_time)
        if picked_up:
            replayed = (replay.replayed_increments(before.steps, t_c, start)
                        if self._replay and tau > 0.0 else None)
            increments = (restarted_increments(gyro, accel, tau)
                          if replayed is None else replayed)
            mode = replace(mode, frame_time=t_c)
        X, mode = self._kabsch_start(frame, X, gyro, accel, tau, mode)
        predicted = self._predict and t_c is not None
        X, statistics, mode = self._jump(
            frame, X, tau, increments if predicted else None, mode)
        jumped = mode.jumps != before.jumps
        # The schedule's residual: at a frame's pickup, the new frame
        # against the estimate before the step uses it (as the continuous
        # form's housekeeping at the pickup sees it).
        scheduled_residual = None
        if self._schedule is not None and picked_up:
            scheduled_residual = self._residual(
                context, frame, X, increments if predicted else None,
                tau)[0]
        k_R = self._k_R
        if self._schedule is not None and before.settled and not jumped:
            k_R = self._schedule.k_R
        X, increments = self._step(frame, X, statistics, increments, gyro,
                                   accel, now - start, k_R,
                                   tau if self._replay and tau > 0.0
                                   else 0.0)
        if not math.isfinite(sum(X[0]) + sum(X[1]) + sum(X[2])):
            raise RuntimeError(
                f"SampledHybridObserver: the estimate became non-finite at "
                f"t = {now:.6g} s")
        residual, held_map = self._residual(
            context, frame, X, increments if predicted else None,
            0.0 if t_c is None else now - t_c)
        mode = replace(mode, last_time=now,
                       reading=(tuple(gyro), tuple(accel)),
                       residual=residual, held_map=held_map)
        if self._replay:
            mode = replace(mode, steps=replay.trimmed(
                before.steps + ((start, now - start, tuple(gyro),
                                 tuple(accel)),), now - self._buffer_s))
        if self._schedule is not None and t_c is None:
            scheduled_residual = residual  # no pickups to wait for
        # The noise floor only where the rule judges a residual (not at
        # every tick: a jump alone leaves the settled gain without it).
        mode = self._schedule_gain(
            mode, now, scheduled_residual, jumped,
            None if scheduled_residual is None
            else self._noise_floor(context, frame[0]))
        state.get_mutable_discrete_state(self._x).SetFromVector(
            X[0] + X[1] + X[2] + increments[0] + increments[1]
            + increments[2])
        state.get_mutable_abstract_state(self._mode).set_value(mode)
        return EventStatus.Succeeded()

    def _kabsch_start(self, frame, X, gyro, accel, tau, mode):
        """Job 2: with ``initialization: kabsch``, (R̂, p̂) of the first
        frame with ≥ 3 valid, non-collinear landmarks (``housekeeping.
        kabsch_start``), carried from its capture by τ on this tick's
        reading; v̂ stays. Returns (X, mode)."""
        if mode.initialized:
            return X, mode
        pose = kabsch_start(frame)
        if pose is None:
            return X, mode
        R0, p0 = pose
        X = carry_floats(tuple(R0.ravel().tolist()), X[1],
                         tuple(p0.tolist()), gyro, accel, self._g_floats,
                         tau)
        return X, replace(mode, initialized=True)

    def _jump(self, frame, X, tau, increments, mode):
        """Job 3: the held frame's statistics moved by τ with the
        ``increments`` (None = as captured), and the jumps while X̂ is in
        the jump set (``housekeeping.jump_while_in_jump_set``). Returns
        (X, the statistics (C, s) at it or None without a usable frame,
        the mode with the jumps counted)."""
        geometry, _, floats, _ = frame
        if geometry is None:
            return X, None, mode

        def predict(X):
            return self._statistics(geometry, floats, tau, X[0], X[1],
                                    increments)

        statistics = predict(X)
        if not self._jumps:
            return X, statistics, mode
        X, statistics, jumps, last_q = jump_while_in_jump_set(
            X, statistics, geometry, self._geometry_floats(geometry)[2],
            lambda X: X[0],
            lambda X, q: self._jump_map(*X, q, geometry, tau), predict)
        if not jumps:
            return X, statistics, mode
        return X, statistics, replace(mode, jumps=mode.jumps + jumps,
                                      last_q=last_q)

    def _step(self, frame, X, statistics, increments, gyro, accel, dt,
              k_R, age=0.0):
        """Job 4: X ← expm(dt (G + Δ)) X expm(dt U) and the increments
        Γ ← Γ expm(dt U) (``kernel.exact_step``, ``kernel.
        increment_step``), Δ the innovation of ``statistics`` at the
        attitude gain k_R (none without a usable frame), for a frame
        captured ``age`` > 0 before the step applied at its capture time
        (``kernel.carried_innovation``; docs/math.md §2.7); nothing for
        dt = 0. Returns (X, increments)."""
        if not dt > 0.0:
            return X, increments
        geometry = frame[0]
        if geometry is None:
            delta = (ZERO3, ZERO3, ZERO3)
        else:
            k_c, p_c = self._geometry_floats(geometry)[:2]
            C, s = statistics
            delta = kernel.innovation(X[0], X[2], C, s, k_c, p_c, k_R,
                                      self._gains.k_v2, self._gains.k_p)
            if age:
                delta = kernel.carried_innovation(delta, self._g_floats,
                                                  age)
        factor = kernel.imu_factor(gyro, accel, dt)
        X = kernel.exact_step(*X, factor, delta, self._g_floats, dt)
        return X, kernel.increment_step(*increments, factor, dt)

    def _schedule_gain(self, mode, t, residual, jumped, noise_floor):
        """Job 5: ``mode`` with the gain schedule's rule (``housekeeping.
        scheduled_mode``) applied to ``residual`` (None = no new residual
        to judge: the rule runs only at a jump, which leaves the settled
        gain) and the frame's ``noise_floor``."""
        if residual is None and not jumped:
            return mode
        return scheduled_mode(self._schedule, mode, t, math.inf
                              if residual is None else residual, jumped,
                              noise_floor)

    # ------------------------------------------------------------ outputs

    def _calc_mode(self, context, output):
        mode = context.get_abstract_state(self._mode).get_value()
        output.SetFromVector([mode.jumps, mode.last_q, float(mode.settled)])
