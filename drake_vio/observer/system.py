"""The HybridObserver block: docs/math.md §2 as a Drake LeafSystem.

Flows in ``DoCalcTimeDerivatives``; jumps through a witness function on the
jump set with an ``UnrestrictedUpdateEvent`` reset X̂⁺ = X_q⁻¹X̂; the
discrete variable (jump count, last candidate q) in abstract state.

Held camera frames. A stereo frame taken at t_c is held until the next one;
using it unchanged while the IMU moves on biases the innovation. The
observer therefore integrates the IMU increments (ΔR, Δv, Δp) since t_c
beside X̂ and moves each held measurement to the present
(``reference.predict_measurements``). When a new frame arrives the
increments are reset — 1 µs after the capture when the frame rate is known
(``frame_rate_hz``), else at the start of the next integration step — with
the time between the capture and the reset extrapolated at constant ω, a
(``reference.extrapolated_increments``).

The jump test at t = 0 runs in the initialization event and again in the
periodic event at t = 0 of the first step: a sensor that captures its first
frame in its own initialization event is only visible to the latter.

The attitudes R̂ and ΔR are kept as quaternions (``kernel.STATE_SIZE`` = 20
states: q̂, v̂, p̂, Δq, Δv, Δp) and read as R(q/|q|), so that every
output, flow, witness, residual and jump test sees a rotation whatever the
integrator does within a step (docs/observer.md, "The estimate lives on
SO(3)").

Every unrestricted update (initialization, each step, the periodic one,
the witness) runs the same idempotent housekeeping, one method per job in
the order of ``housekeeping`` (docs/observer.md, "Housekeeping"): track a
new frame, the Kabsch start, rescale the quaternions to unit norm, jump
while X̂ is in the jump set (each jump lowers Φ by ≥ δ, so this ends),
and the gain schedule's rule.
Drake dispatches simultaneous events on the same pre-event context, so
identical handlers cannot overwrite each other's work.
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import (
    BasicVector,
    EventStatus,
    LeafSystem,
    UnrestrictedUpdateEvent,
    ValueProducer,
    WitnessFunctionDirection,
)

from drake_vio.landmarks import validate_landmarks
from drake_vio.lie import (
    project_to_so3,
    quaternion_exp,
    quaternion_from_rotation,
    quaternion_to_rotation,
    rotation_from_rpy_deg,
)
from drake_vio.observer import kernel, reference, replay
from drake_vio.observer.gains import ObserverGains, landmark_geometry
from drake_vio.observer.housekeeping import (
    is_new_frame,
    jump_while_in_jump_set,
    kabsch_start,
    restarted_increments,
    scheduled_mode,
)
from drake_vio.observer.invariant_ekf import InvariantEkfConfig
from drake_vio.observer.ports import declare_inputs
from drake_vio.scratch import declare_scratch
from drake_vio.validation import (
    require_nonnegative,
    require_positive,
    require_shape,
)

_Q, _V, _P = kernel.Q_HAT, kernel.V_HAT, kernel.P_HAT
_DQ, _DV, _DP = kernel.DELTA_Q, kernel.DELTA_V, kernel.DELTA_P
_UNIT_Q = np.array([1.0, 0.0, 0.0, 0.0])
# How the initial estimate is set (ObserverConfig.initialization).
INITIALIZATIONS = ("given", "kabsch")
# With a known frame rate, a new frame is picked up this long after capture.
_FRAME_PICKUP_S = 1e-6


@dataclass(frozen=True)
class ObserverMode:
    """The observer's discrete variable and frame bookkeeping.

    Attributes:
        jumps: number of jumps so far.
        last_q: candidate applied at the last jump (1, 2, 3; 0 = none).
        frame_time: capture time of the frame the IMU increments start at.
        initialized: the initial estimate is set (False, with
            ``initialization: kabsch``, until the first frame with at least
            3 valid, non-collinear landmarks).
        settled: the settled attitude gain is in use (``schedule``).
        below_since: since when the residual has been below the schedule's
            ``residual_m`` (NaN = it is not).
        snapshots: with a delayed camera and ``replay_imu``, the IMU
            increments at each recent capture time, (t_k, (ΔR, Δv, Δp))
            from ``frame_time`` on (``replay``; docs/math.md §2.7).
    """

    jumps: int = 0
    last_q: int = 0
    frame_time: float = float("nan")
    initialized: bool = True
    settled: bool = False
    below_since: float = float("nan")
    snapshots: tuple = ()

    def __deepcopy__(self, memo):
        return self  # immutable; Drake clones abstract state often


@dataclass
class ObserverConfig(ObserverGains):
    """Everything the observer needs besides the landmarks and the camera's
    frame rate: its gains (``ObserverGains``, docs/math.md §2.2, whose
    fields it has) and the following. The defaults are the paper
    scenario's. It is the scenario's ``observer`` section as it is: the
    estimator's own parameters. Which estimator sits in the loop and the
    calibration errors of what it is given are the loop's
    (``loop.estimator``, ``loop.calibration``: drake_vio/loop.py).

    Attributes:
        ekf: the invariant EKF's settings (``invariant_ekf.
            InvariantEkfConfig``), read when ``loop.estimator:
            invariant_ekf`` puts that filter in the loop.
        initial_position, initial_velocity: p̂(0), v̂(0) in world.
        initial_rpy_deg: R̂(0) as roll-pitch-yaw in degrees.
        predict_held_measurements: move held frames to the present with
            the IMU (module docstring); False = use them as they are.
        reorthonormalize_hz: rate of the periodic housekeeping update
            (rescales the quaternions to unit norm; R̂ is a rotation at
            every evaluation regardless).
        initialization: one of ``INITIALIZATIONS``: "given" = the initial
            estimate above; "kabsch" = (R̂, p̂) in closed form
            (``reference.kabsch``) from the first frame with ≥ 3 valid,
            non-collinear landmarks (v̂ stays the given one): the honest
            "global" baseline of a local observer plus a one-shot solve.
        residual_floor_m: σ₀ of the ``normalized_residual`` output, the
            floor of each landmark's noise for noise-free sensors [A]
            (docs/controller.md, "Start-up").
        replay_imu: with a delayed camera (``stereo.latency_s`` > 0), keep
            the IMU since each capture and replay it to move the frame to
            the present, and jump at the capture time (docs/math.md §2.7);
            false = extrapolate at constant ω, a from the frame's arrival.
            No effect without latency.
    """

    ekf: InvariantEkfConfig = field(default_factory=InvariantEkfConfig)
    initial_position: list[float] = field(
        default_factory=lambda: [3.6, 0.0, 1.0])
    initial_velocity: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.0])
    initial_rpy_deg: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.0])
    predict_held_measurements: bool = True
    reorthonormalize_hz: float = 10.0
    initialization: str = "given"
    residual_floor_m: float = 1e-4
    replay_imu: bool = True

    def validate(self, prefix="observer"):
        """Raises ValueError naming the first bad field; returns ``self``."""
        super().validate(prefix)
        self.ekf.validate(f"{prefix}.ekf")
        for name in ("initial_position", "initial_velocity",
                     "initial_rpy_deg"):
            require_shape(f"{prefix}.{name}", getattr(self, name), (3,))
        for name in ("predict_held_measurements", "replay_imu"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{prefix}.{name} must be true or false "
                                 f"(got {getattr(self, name)!r})")
        require_positive(f"{prefix}.reorthonormalize_hz",
                         self.reorthonormalize_hz)
        if self.initialization not in INITIALIZATIONS:
            raise ValueError(f"{prefix}.initialization must be one of "
                             f"{', '.join(INITIALIZATIONS)} (got "
                             f"{self.initialization!r})")
        require_positive(f"{prefix}.residual_floor_m", self.residual_floor_m)
        return self

    def initial_rotation(self):
        """R̂(0), the RotationMatrix of ``initial_rpy_deg``."""
        return rotation_from_rpy_deg(self.initial_rpy_deg)


class HeldFrameMixin:
    """What both forms of the hybrid observer (this module's block and
    ``sampled.SampledHybridObserver``) read of the held camera frame and
    the IMU: the landmark geometry of a validity mask, the frame's
    statistics (a cache entry on the landmark inputs), its capture time,
    the constants as floats, and the ``degraded`` and ``landmark_count``
    outputs. The block calls ``_set_constants`` (``_p_W``, ``_n``,
    ``_gains`` and the rest), declares the input ports, then calls
    ``_declare_frame_cache``.
    """

    def _set_constants(self, landmarks_W, gravity, config, jumps):
        """The landmarks, gravity, gains and switches both forms keep
        (``jumps`` False: the flow alone)."""
        self._p_W = validate_landmarks(landmarks_W)
        self._n = self._p_W.shape[0]
        self._g = require_shape("gravity", gravity, (3,))
        self._g_floats = tuple(self._g.tolist())
        self._gains = config
        self._jumps = bool(jumps)
        self._k_R = config.attitude_gain(self._g)
        self._schedule = (config.schedule if config.schedule.k_R is not None
                          else None)
        self._predict = config.predict_held_measurements
        self._geometries = {}
        self._floats = {}

    def _set_latency(self, frame_latency_s, frame_rate_hz):
        """The frames' latency L and whether the IMU is replayed over it
        (``ObserverConfig.replay_imu``, with prediction and L > 0)."""
        self._latency = float(require_nonnegative(
            "frame_latency_s", frame_latency_s))
        self._replay = bool(self._predict and self._gains.replay_imu
                            and self._latency > 0 and frame_rate_hz)
        # How far back the buffer reaches: the latency and two frames.
        self._buffer_s = (self._latency + 2.0 / frame_rate_hz
                          if self._replay else 0.0)

    @property
    def jumps(self):
        """Whether the observer jumps (False: the flow alone)."""
        return self._jumps

    def _jump_now(self, R, v, p, q, geometry, tau):
        """The jump map to candidate q: at the capture time τ ago with a
        replayed IMU (``replay.capture_time_jump``), else now
        (``reference.jump``); numpy in and out."""
        if self._replay and tau:
            return replay.capture_time_jump(R, v, p, q, geometry, tau,
                                            self._g)
        return reference.jump(R, v, p, q, geometry)

    def _covariance_now(self, context):
        """The ``landmark_covariance`` input (9n), or None unconnected."""
        return (self._covariance.Eval(context)
                if self._covariance.HasValue(context) else None)

    @staticmethod
    def _valid_covariances(covariance, geometry):
        """The m×3×3 covariances of ``geometry``'s valid landmarks from the
        9n ``covariance`` (None: noise-free, zeros)."""
        if covariance is None:
            return np.zeros((len(geometry.index), 3, 3))
        return np.reshape(covariance, (-1, 3, 3))[geometry.index]

    def _noise_floor(self, context, geometry):
        """``reference.residual_noise_floor`` of the valid landmarks of
        ``geometry`` from the ``landmark_covariance`` input (None without
        a frame; σ₀ alone without the input)."""
        if geometry is None:
            return None
        return reference.residual_noise_floor(
            geometry.weights, self._valid_covariances(
                self._covariance_now(context), geometry), self._floor)

    def _declare_frame_cache(self):
        # The frame's geometry and statistics change only with the inputs
        # (30 Hz), not with every derivative evaluation.
        self._frame_cache = self.DeclareCacheEntry(
            "landmark frame", ValueProducer(
                allocate=lambda: AbstractValue.Make((None,) * 4),
                calc=self._calc_frame),
            prerequisites_of_calc={self._landmarks.ticket(),
                                   self._valid.ticket()})

    def _declare_frame_outputs(self):
        """Declares ``degraded`` and ``landmark_count`` (inputs only)."""
        frame = {self._valid.ticket(), self._landmarks.ticket()}
        self.DeclareVectorOutputPort(
            "degraded", 1, self._calc_degraded, prerequisites_of_calc=frame)
        self.DeclareVectorOutputPort(
            "landmark_count", 1, self._calc_landmark_count,
            prerequisites_of_calc=frame)

    @property
    def num_landmarks(self):
        return self._n

    def geometry(self, valid):
        """LandmarkGeometry of a validity mask (cached), or None."""
        key = np.asarray(valid, dtype=bool).tobytes()
        if key not in self._geometries:
            self._geometries[key] = landmark_geometry(
                self._p_W, np.frombuffer(key, dtype=bool), self._gains)
        return self._geometries[key]

    def _imu(self, context):
        """(gyro, accel) as lists of floats; raises on a non-finite one."""
        gyro = self._gyro.Eval(context).tolist()
        accel = self._accel.Eval(context).tolist()
        if not math.isfinite(sum(gyro) + sum(accel)):
            raise RuntimeError(
                f"{type(self).__name__}: the IMU input is not finite at t = "
                f"{context.get_time():.6g} s (gyro {gyro}, accel {accel})")
        return gyro, accel

    def _calc_frame(self, context, value):
        """(geometry, valid mask, (C, s) at capture, the valid rows y_i) of
        the held frame, on floats; non-finite rows are rejected as
        invalid."""
        y = np.reshape(self._landmarks.Eval(context), (self._n, 3))
        valid = self._valid.Eval(context) > 0.5
        if not np.isfinite(y.sum()):
            valid &= np.all(np.isfinite(y), axis=1)
        geometry = self.geometry(valid)
        if geometry is None:
            value.set_value((None, valid, None, None))
            return
        rows = [tuple(row) for row in y[geometry.index].tolist()]
        _, _, _, weights, weighted_offsets = self._geometry_floats(geometry)
        value.set_value((geometry, valid, kernel.frame_statistics(
            rows, weights, weighted_offsets), rows))

    def _frame(self, context):
        return self._frame_cache.Eval(context)

    def _capture(self, context):
        """Capture time of the held frame; None if unconnected or if no
        frame has been taken yet (the sensor reports −∞)."""
        if not self._capture_time.HasValue(context):
            return None
        t_c = float(self._capture_time.Eval(context)[0])
        return t_c if np.isfinite(t_c) else None

    def _geometry_floats(self, geometry):
        """(k_c, p_c, the candidates R_q, the weights k_i, the weighted
        offsets k_i o_i) of ``geometry`` as floats (constants of the
        landmark subset, shared by every context)."""
        key = id(geometry)  # geometries live as long as this system
        if key not in self._floats:
            self._floats[key] = (
                geometry.total_weight, tuple(geometry.centroid.tolist()),
                [tuple(R.ravel().tolist()) for R in geometry.candidates],
                tuple(geometry.weights.tolist()),
                [tuple(w) for w in geometry.weighted_offsets.tolist()])
        return self._floats[key]

    def _landmark_floats(self, geometry):
        """(p_i, k_i) of ``geometry``'s landmarks as float tuples."""
        key = ("points", id(geometry))  # geometries live as long as this
        if key not in self._floats:
            self._floats[key] = (
                [tuple(p) for p in self._p_W[geometry.index].tolist()],
                geometry.weights.tolist())
        return self._floats[key]

    def _calc_degraded(self, context, output):
        output.SetFromVector([float(self._frame(context)[0] is None)])

    def _calc_landmark_count(self, context, output):
        geometry = self._frame(context)[0]
        output.SetAtIndex(0, 0.0 if geometry is None else
                          float(geometry.index.size))


class HybridObserver(HeldFrameMixin, LeafSystem):
    """Hybrid visual-inertial observer of the IMU frame S (docs/math.md §2).

    Input ports: ``gyro`` (3), ``accel`` (3), ``landmarks`` (3n, y_i in S),
    ``landmark_valid`` (n), ``capture_time`` (1, optional: unconnected =
    frames are current).

    Output ports (state-only unless noted): ``pose`` (RigidTransform
    X̂_WS), ``estimate`` (15: [R̂ row-major, v̂, p̂]), ``mode`` (3: jump
    count, last q, 1 while the settled attitude gain of ``schedule`` is in
    use); depending on the inputs too: ``residual`` (1: RMS
    landmark residual √(Σ k_i‖p_i − p̂ − R̂ y_i‖²/k_c) in metres, computed
    from the residuals of the valid landmarks, ∞ when degraded),
    ``normalized_residual`` (1: the residual per degree of freedom in units
    of the measurement noise, ``reference.normalized_residual``, from the
    optional input ``landmark_covariance``, 9n; ∞ when degraded),
    ``degraded`` (1: 1 while fewer than 3 non-collinear landmarks are
    valid) and ``landmark_count`` (1: landmarks the correction uses, 0
    when degraded).

    Args:
        landmarks_W: n×3 known landmark positions p_i.
        gravity: g in world (the plant's gravity vector).
        config: ObserverConfig.
        frame_rate_hz: the camera's frame rate, if known: new frames are
            then picked up by a periodic update 1 µs after each capture
            instead of a per-step update (much cheaper on a 1 ms step grid).
            None = detect new frames at every step.
        jumps: False = the flow alone, no jumps (``loop.estimator:
            flow_only``, for comparisons).
        frame_latency_s: L, how long after its capture a frame arrives
            (``sensors.frame_delay``): the pickup follows L after each
            capture, and with ``replay_imu`` (and a known frame rate) the
            increments at each capture time are kept to replay the IMU
            (``replay``; docs/math.md §2.7).
    """

    def __init__(self, landmarks_W, gravity, config: ObserverConfig,
                 frame_rate_hz=None, jumps=True, frame_latency_s=0.0):
        super().__init__()
        config.validate()
        if frame_rate_hz is not None:
            frame_rate_hz = require_positive("frame_rate_hz", frame_rate_hz)
        self._set_constants(landmarks_W, gravity, config, jumps)
        self._set_latency(frame_latency_s, frame_rate_hz)
        n = self._n
        # Per context: the witness's last answer.
        self._scratch = declare_scratch(self, "observer scratch")

        x0 = np.concatenate([
            quaternion_from_rotation(config.initial_rotation().matrix()),
            config.initial_velocity, config.initial_position,
            _UNIT_Q, np.zeros(6)])
        self.DeclareContinuousState(BasicVector(x0))
        self._mode = self.DeclareAbstractState(
            AbstractValue.Make(ObserverMode(
                initialized=config.initialization == "given")))

        (self._gyro, self._accel, self._landmarks, self._valid,
         self._capture_time) = declare_inputs(self, n)
        # Each y_i's covariance in S (the stereo sensor's; unconnected =
        # noise-free), for the normalized residual only.
        self._covariance = self.DeclareVectorInputPort(
            "landmark_covariance", 9 * n)
        self._floor = float(config.residual_floor_m)

        self._declare_frame_cache()

        # The held frame moved to the present, shared by the derivative, the
        # witness and the residual output at one context.
        self._now_cache = self.DeclareCacheEntry(
            "statistics now", ValueProducer(
                allocate=lambda: AbstractValue.Make((None,) * 4),
                calc=lambda c, value: value.set_value(self._statistics_now(
                    c, c.get_continuous_state_vector().CopyToVector()
                    .tolist(), c.get_abstract_state(self._mode).get_value()))),
            prerequisites_of_calc={
                self.xc_ticket(), self.abstract_state_ticket(self._mode),
                self._frame_cache.ticket(), self._capture_time.ticket(),
                self._gyro.ticket(), self._accel.ticket(),
                self.time_ticket()})

        state_only = {self.xc_ticket()}
        self.DeclareAbstractOutputPort(
            "pose", lambda: AbstractValue.Make(RigidTransform()),
            self._calc_pose, prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort(
            "estimate", 15, self._calc_estimate,
            prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort(
            "mode", 3, self._calc_mode,
            prerequisites_of_calc={self.abstract_state_ticket(self._mode)})
        # The residuals: the state, the frame and its move to the present.
        frame_now = {
            self.xc_ticket(), self.abstract_state_ticket(self._mode),
            self._landmarks.ticket(), self._valid.ticket(),
            self._capture_time.ticket(), self._gyro.ticket(),
            self._accel.ticket(), self.time_ticket()}
        self.DeclareVectorOutputPort(
            "residual", 1, self._calc_residual,
            prerequisites_of_calc=frame_now)
        self.DeclareVectorOutputPort(
            "normalized_residual", 1, self._calc_normalized_residual,
            prerequisites_of_calc=frame_now | {self._covariance.ticket()})
        self._declare_frame_outputs()

        self.DeclareInitializationUnrestrictedUpdateEvent(self._housekeeping)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            1.0 / config.reorthonormalize_hz, 0.0, self._housekeeping)
        if self._predict and frame_rate_hz:
            period = 1.0 / frame_rate_hz
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                period, math.fmod(self._latency, period) + _FRAME_PICKUP_S,
                self._housekeeping)
        elif self._predict:
            self.DeclarePerStepUnrestrictedUpdateEvent(self._housekeeping)
        if self._replay:  # (then frame_rate_hz is known)
            self._snapshot_period = 1.0 / frame_rate_hz
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                self._snapshot_period, 0.0, self._snapshot)
        self._witness = self.MakeWitnessFunction(
            "observer_jump_set",
            WitnessFunctionDirection.kPositiveThenNonPositive,
            self._jump_witness,
            UnrestrictedUpdateEvent(
                lambda context, event, state: self._housekeeping(
                    context, state)))

    # ----------------------------------------------------------------- API

    def set_estimate(self, context, R_WS, v_WS, p_WS):
        """Sets X̂ in ``context`` (its own context); R_WS is projected onto
        SO(3) first."""
        x = context.get_mutable_continuous_state_vector()
        R = RotationMatrix(R_WS).matrix() if not isinstance(
            R_WS, np.ndarray) else project_to_so3(R_WS)
        x.SetFromVector(np.concatenate([
            quaternion_from_rotation(R), v_WS, p_WS, _UNIT_Q, np.zeros(6)]))

    def get_estimate(self, context):
        """(R̂, v̂, p̂) from ``context``; R̂ = R(q̂/|q̂|) is a rotation."""
        x = context.get_continuous_state_vector().CopyToVector()
        return quaternion_to_rotation(x[_Q]), x[_V], x[_P]

    # ------------------------------------------------------------- helpers

    def _increments_now(self, context, x, mode):
        """(τ, ΔR, Δv, Δp) that move the held frame to the present, for
        the state list ``x``; None when the frame needs no prediction (no
        prediction configured, no capture time, or τ = 0)."""
        t_c = self._capture(context)
        if not self._predict or t_c is None:
            return None
        tau = context.get_time() - t_c
        if tau == 0.0:  # a continuous sensor, or a frame taken just now
            return None
        if is_new_frame(t_c, mode.frame_time):  # not tracked yet
            gyro, accel = self._imu(context)
            return (tau,) + restarted_increments(gyro, accel, tau)
        return (tau, kernel.rotation(x[10:14]), tuple(x[14:17]),
                tuple(x[17:20]))

    def _statistics_now(self, context, x, mode):
        """(geometry, C, s, increments) of the held frame moved to the
        present (module docstring), C and s as float tuples (row-major C),
        for the state list ``x``; geometry None = too few valid landmarks.
        """
        geometry, _, floats, _ = self._frame(context)
        if geometry is None:
            return None, None, None, None
        C, s = floats
        increments = self._increments_now(context, x, mode)
        if increments is None:
            return geometry, C, s, None
        tau, D, dv, dp = increments
        R = kernel.rotation(x[0:4])
        C, s = kernel.predict_statistics(
            C, s, tau, R, x[4:7], D, dv, dp, self._g_floats,
            geometry.total_weight)
        return geometry, C, s, increments

    # ---------------------------------------------------------- callbacks

    def DoCalcTimeDerivatives(self, context, derivatives):
        """docs/math.md §2.3 and the IMU increments (``kernel.flow``)."""
        x = context.get_continuous_state_vector().CopyToVector().tolist()
        gyro, accel = self._imu(context)
        geometry, C, s, increments = self._now_cache.Eval(context)
        # A late frame's innovation is applied at its capture time.
        age = (increments[0] if self._replay and increments is not None
               else 0.0)
        if geometry is None:
            k_c = p_c = None
        else:
            k_c, p_c = self._geometry_floats(geometry)[:2]
        k_R = self._k_R
        if self._schedule is not None and context.get_abstract_state(
                self._mode).get_value().settled:
            k_R = self._schedule.k_R
        derivatives.get_mutable_vector().SetFromVector(kernel.flow(
            x, gyro, accel, C, s, k_c, p_c, k_R,
            self._gains.k_v2, self._gains.k_p, self._g_floats, age))

    def DoGetWitnessFunctions(self, context):
        return [self._witness]

    def _jump_witness(self, context):
        """δ − margin (docs/math.md §2.4). The last answer is kept with the
        statistics and R̂ it came from: the witness is evaluated at the end
        of a step and again, on the same state, at the start of the next.
        """
        if not self._jumps:
            return 1.0
        now = self._now_cache.Eval(context)
        geometry = now[0]
        if geometry is None:
            return 1.0
        R_hat = kernel.rotation(
            context.get_continuous_state_vector().CopyToVector()[_Q]
            .tolist())
        scratch = self._scratch.Eval(context)
        last = scratch.get("last_witness")
        if last is not None and last[0] is now and last[1] == R_hat:
            return last[2]
        margin, _ = kernel.jump_margin(
            R_hat, now[1], self._geometry_floats(geometry)[2])
        value = geometry.delta - margin
        scratch["last_witness"] = (now, R_hat, value)
        return value

    def _housekeeping(self, context, state):
        """The one unrestricted update (module docstring): its jobs, one
        method each, in the order of ``housekeeping`` (docs/observer.md,
        "Housekeeping"):

        1. ``_track_frame``: a new frame restarts the IMU increments;
        2. ``_kabsch_start``: the first usable frame sets (R̂, p̂);
        3. ``_renormalize``: q̂ and Δq to unit norm;
        4. ``_jump``: the jumps while X̂ is in the jump set;
        5. ``_schedule_gain``: the gain schedule's rule.

        Each job takes the state x (a numpy copy it may change in place)
        and the mode as the jobs before it left them.
        """
        x = context.get_continuous_state_vector().CopyToVector()
        before = context.get_abstract_state(self._mode).get_value()
        mode = self._track_frame(context, x, before)
        mode = self._kabsch_start(context, x, mode)
        self._renormalize(context, x)
        mode = self._jump(context, x, mode)
        mode = self._schedule_gain(context, x, mode,
                                   jumped=mode.jumps != before.jumps)
        if self._replay and replay.is_capture_time(
                context.get_time(), self._snapshot_period):
            # (as ``_snapshot``, whichever of the two runs first)
            mode = self._snapshot_mode(context.get_time(), x, mode)
        state.get_mutable_continuous_state().SetFromVector(x)
        state.get_mutable_abstract_state(self._mode).set_value(mode)
        return EventStatus.Succeeded()

    def _track_frame(self, context, x, mode):
        """Job 1: with held-frame prediction, a new frame restarts Δq, Δv,
        Δp at its capture time t_c, extrapolated over τ = t − t_c at
        constant ω, a; returns the mode with the frame's time."""
        t_c = self._capture(context)
        if not self._predict or not is_new_frame(t_c, mode.frame_time):
            return mode
        tau = context.get_time() - t_c
        base = (replay.snapshot_at(mode.snapshots, t_c) if self._replay
                else None)
        if base is not None:  # replayed: Γ(o → t_c)⁻¹ Γ(o → t)
            D, dv, dp = replay.relative_increments(
                base[1], self._increments_of(x), tau)
            x[_DQ] = quaternion_from_rotation(np.reshape(D, (3, 3)))
            x[_DV], x[_DP] = dv, dp
            return replace(mode, frame_time=t_c, snapshots=(
                replay.restart_snapshots(mode.snapshots, t_c)))
        gyro, accel = self._imu(context)
        _, dv, dp = reference.extrapolated_increments(gyro, accel, tau)
        x[_DQ] = quaternion_exp(np.asarray(gyro) * tau)
        x[_DV], x[_DP] = dv, dp
        if self._replay:  # the buffer did not reach back: start it anew
            return replace(mode, frame_time=t_c, snapshots=())
        return replace(mode, frame_time=t_c)

    @staticmethod
    def _increments_of(x):
        """(ΔR row-major, Δv, Δp) of the state x as float tuples."""
        return (tuple(kernel.rotation(x[_DQ].tolist())),
                tuple(x[_DV].tolist()), tuple(x[_DP].tolist()))

    def _snapshot(self, context, state):
        """With ``replay_imu`` and a delayed camera, at each capture time:
        keep the increments now (``replay``; docs/math.md §2.7), the
        buffer trimmed to ``_buffer_s``. Reads the mode from ``state``,
        where a simultaneous housekeeping may have left it."""
        x = context.get_continuous_state_vector().CopyToVector()
        state.get_mutable_abstract_state(self._mode).set_value(
            self._snapshot_mode(context.get_time(), x,
                                state.get_abstract_state(
                                    self._mode).get_value()))
        return EventStatus.Succeeded()

    def _snapshot_mode(self, t, x, mode):
        """``mode`` with the increments of x kept at time t (once)."""
        if replay.snapshot_at(mode.snapshots, t) is not None:
            return mode
        return replace(mode, snapshots=replay.trimmed(
            mode.snapshots + ((t, self._increments_of(x)),),
            t - self._buffer_s))

    def _kabsch_start(self, context, x, mode):
        """Job 2: with ``initialization: kabsch``, (q̂, p̂) of the first
        frame with ≥ 3 valid, non-collinear landmarks (``housekeeping.
        kabsch_start``); v̂ stays."""
        if mode.initialized:
            return mode
        pose = kabsch_start(self._frame(context))
        if pose is None:
            return mode
        x[_Q], x[_P] = quaternion_from_rotation(pose[0]), pose[1]
        return replace(mode, initialized=True)

    def _renormalize(self, context, x):
        """Job 3: q̂ and Δq rescaled to unit norm (R̂ and ΔR do not
        change); raises when one is zero or not finite."""
        for part in (_Q, _DQ):
            norm = np.linalg.norm(x[part])
            if not norm > 0.0 or not math.isfinite(norm):
                raise RuntimeError(
                    f"HybridObserver: the attitude estimate became "
                    f"{'zero' if norm == 0.0 else 'non-finite'} at t = "
                    f"{context.get_time():.6g} s")
            x[part] /= norm

    def _jump(self, context, x, mode):
        """Job 4: the jumps while X̂ is in the jump set (``housekeeping.
        jump_while_in_jump_set``), the held frame moved to the present
        after each; returns the mode with them counted."""
        if not self._jumps:
            return mode
        geometry, C, s, _ = self._statistics_now(context, x.tolist(), mode)
        if geometry is None:
            return mode

        increments = self._increments_now(context, x.tolist(), mode)
        tau = 0.0 if increments is None else increments[0]

        def jump(x, q):
            R_new, v_new, p_new = self._jump_now(
                quaternion_to_rotation(x[_Q]), x[_V], x[_P], q, geometry,
                tau)
            x[_Q], x[_V], x[_P] = (quaternion_from_rotation(R_new), v_new,
                                   p_new)
            return x

        _, _, jumps, last_q = jump_while_in_jump_set(
            x, (C, s), geometry, self._geometry_floats(geometry)[2],
            lambda x: tuple(quaternion_to_rotation(x[_Q]).ravel().tolist()),
            jump,
            lambda x: self._statistics_now(context, x.tolist(), mode)[1:3])
        if not jumps:
            return mode
        return replace(mode, jumps=mode.jumps + jumps, last_q=last_q)

    def _schedule_gain(self, context, x, mode, jumped):
        """Job 5: ``mode`` with the gain schedule's rule
        (``housekeeping.scheduled_mode``) applied at the state x."""
        if self._schedule is None:
            return mode
        return scheduled_mode(
            self._schedule, mode, context.get_time(),
            self._residual_at(context, x.tolist(), mode), jumped,
            self._noise_floor(context, self._frame(context)[0]))

    # ------------------------------------------------------------ outputs

    def _calc_pose(self, context, output):
        x = context.get_continuous_state_vector().CopyToVector()
        R_hat = np.reshape(kernel.rotation(x[_Q].tolist()), (3, 3))
        output.set_value(RigidTransform(RotationMatrix(R_hat), x[_P]))

    def _calc_estimate(self, context, output):
        R_hat, v_hat, p_hat = self.get_estimate(context)
        output.SetFromVector(np.concatenate([R_hat.ravel(), v_hat, p_hat]))

    def _calc_mode(self, context, output):
        mode = context.get_abstract_state(self._mode).get_value()
        output.SetFromVector([mode.jumps, mode.last_q, float(mode.settled)])

    def _calc_residual(self, context, output):
        """√(Σ k_i‖p_i − p̂ − R̂ y_i‖²/k_c) over the valid landmarks, with
        the held frame's y_i moved to the present (``kernel.
        landmark_residual``: from the residuals, never clipped)."""
        output.SetAtIndex(0, self._residual_at(
            context, context.get_continuous_state_vector().CopyToVector()
            .tolist(), context.get_abstract_state(self._mode).get_value()))

    def _residual_at(self, context, x, mode):
        """The ``residual`` output for the state list ``x`` and ``mode``
        (∞ with too few valid landmarks)."""
        geometry, _, _, y = self._frame(context)
        if geometry is None:
            return math.inf
        R = kernel.rotation(x[0:4])
        A, b = kernel.held_frame_map(
            R, x[7:10], self._increments_now(context, x, mode), x[4:7],
            self._g_floats)
        points, weights = self._landmark_floats(geometry)
        return kernel.landmark_residual(
            A, b, points, weights, y, geometry.total_weight)

    def _calc_normalized_residual(self, context, output):
        """r² of ``reference.normalized_residual`` over the valid landmarks
        (∞ when degraded), the held frame moved to the present as for
        ``residual``."""
        geometry, _, _, y = self._frame(context)
        if geometry is None:
            output.SetAtIndex(0, math.inf)
            return
        x = context.get_continuous_state_vector().CopyToVector().tolist()
        mode = context.get_abstract_state(self._mode).get_value()
        A, b = kernel.held_frame_map(
            kernel.rotation(x[0:4]), x[7:10],
            self._increments_now(context, x, mode), x[4:7], self._g_floats)
        Sigma = self._valid_covariances(self._covariance_now(context),
                                        geometry)
        output.SetAtIndex(0, reference.normalized_residual(
            np.reshape(A, (3, 3)), b, self._p_W[geometry.index], y, Sigma,
            self._floor))
