"""The HybridTaskSpaceController block: docs/math.md §3 and §4 as a LeafSystem.

The tool frame T tracks a desired pose X_WTd(t). The controller sees the
tool through the observer's estimate of the IMU frame S,
X̂_WT = X̂_WS·X_ST, and the arm through its encoders (q, q̇) and its own
model of the arm (``model.make_controller_plant``, possibly with model
errors).

Flows. θ is continuous state, θ̇ = −k_θ ∂Φ/∂θ (docs/math.md §3.4) in
``DoCalcTimeDerivatives``. The torque (docs/math.md §4) is

    X_e = X_WTd⁻¹ X̂_WT,  z = J_E q̇,
    J_E = CalcJacobianSpatialVelocity(kV, T, 0, W, T)   (body twist [ω; v])
    ż_cmd = Ad_{X_e⁻¹} ż_d + ad_a y − g(X_e, θ, j) − K_d y   (docs/math.md §3.4)
    J̇q̇ = A_bias_E − [0; ω × v]
    v̇_des = J_E⁻¹ (ż_cmd − J̇q̇)    (damped least squares near singularities)
    τ = M v̇_des + C(q, q̇) q̇ − τ_g(q) + F̂(q̇)

computed as one ``CalcInverseDynamics`` with the gravity force element.
The ``−[0; ω × v]`` converts Drake's bias of the spatial acceleration
(the world-frame derivative, re-expressed in T) into the bias of the body
twist's own derivative (docs/math.md §4, erratum E15).

Damped least squares. With σ_min the smallest singular value of J_E and
ε = ``singular_value_threshold``, v̇_des = Σ_i v_i σ_i/(σ_i² + λ²) u_iᵀ b
with λ² = (1 − (σ_min/ε)²) λ_max² below ε and λ = 0 above (exact inverse;
the damping is continuous in σ_min and bounds the gain to 1/(2 λ_max)).

Friction compensation F̂(q̇) = F_C tanh(q̇/ε_c) + b q̇ uses
``config.friction`` and a *wider* tanh, ε_c = ``friction_compensation_
epsilon`` (default 0.05 rad/s against the plant's 0.02): noisy encoder
velocities that cross zero would otherwise make the compensation chatter
by ±F_C (up to 1.3 kN·m on lift and tilt).

Jumps (docs/math.md §3.5). A witness function on the jump set, δ − margin with
margin = Φ(X_e, θ, j) − min_c Φ(X_e, c), triggers an
``UnrestrictedUpdateEvent`` reset (θ, j)⁺ = argmin_c Φ(X_e, c). Jumps are
active only while engaged and with ``hybrid``.

Start-up (``engagement``; docs/controller.md, "Start-up"). Until engaged
the torque is a joint-space hold at q_hold (the encoder q at t = 0, or at
the fallback): τ = −τ_g(q) + K_p (q_hold − q) − K_d q̇ (+ F̂(q̇))
(``hold.JointHold``; docs/controller.md, "The joint hold"), θ does not
flow and no jumps happen. The controller engages once the estimate has
been consistent for ``engage_dwell_s`` (``observer_residual`` <
``engage_residual_m`` with ≥ ``engage_min_landmarks`` landmarks), then
tracks a transition from the estimated tool pose to the path
(``engage_blend``) that keeps the joints within a fraction of their speed
limits. It falls back to the hold at the current q when the estimate stops
being consistent, and re-engages by the same rule. The rule is checked by
a periodic update at ``startup_check_hz`` (100 Hz): a witness on the
residual crossing cost ~70 integrator steps per crossing under the
fixed-step integrators (Drake creeps up to the crossing), and a check at
every 1 ms step cost ~10 % of a ``realistic`` run, for a precision the
dwell does not need.

Housekeeping. The same idempotent update runs at initialization, at the
start of every integration step, on the jump witness and as a forced
event: store q_hold, apply the start-up rule (engage, fall back), and jump
while in the jump set (each jump lowers Φ by ≥ δ, so this ends). The
per-step run is not optional: Drake computes all initialization events on
the same pre-event context, so a jump the observer makes at t = 0 is only
visible to the controller at the start of the first step; and a witness
only sees sign changes during a step, so a discontinuous input (an
observer jump, a new camera frame moving the residual) that lands the
state in the jump set is caught only by the per-step check (with a delay
of at most one step). The jump witness is active only while engaged
(``DoGetWitnessFunctions``).

Sampled form (``sampled_period``; the scenario's ``loop.controller_form:
sampled``, docs/controller.md, "The sampled form"). The same law as one
periodic update at the control rate, for loops whose torque is held by a
zero-order hold anyway: at each sample t_k it runs the housekeeping above
(q_hold, the start-up rule on its check times, the jumps while in the jump
set: each one counted in ``mode`` as in the continuous form), then computes
the torque of the post-jump (θ, j) and steps θ by forward Euler,
θ_{k+1} = θ_k⁺ + h θ̇_k. θ and the held torque τ (nv) are two groups of
discrete state; the ``torque`` output is the held τ's state output port
(Drake's, no Python call), so the diagram needs no zero-order hold.
There is no witness, no continuous state and no per-step update: jumps
are decided at the samples, where the held torque could use them first
anyway.

Cost. Kinematics (J_E, bias, z), the (damped) inverse of J_E, the error
X_e and the commanded ż_cmd are Drake cache entries, so torque, θ̇ and the
outputs at the same context share them. The kinematics and the inverse
dynamics are the ``model`` argument's (``dynamics``: Pinocchio in the
loop, the controller plant by default). The
SVD is skipped while the cheap bound 1/‖J_E⁻¹‖_F ≤ σ_min clears the
threshold (then the ``sigma_min`` output computes σ_min on demand). The law is
evaluated with ``kernel`` (plain floats, about 3× faster than the numpy
``reference``, which tests/test_controller_kernel.py checks it against).
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import (
    BasicVector,
    EventStatus,
    LeafSystem,
    UnrestrictedUpdateEvent,
    ValueProducer,
    WitnessFunctionDirection,
)

from drake_vio.arm import Arm
from drake_vio.controller import compiled
from drake_vio.controller.compiled import CompiledLaw
from drake_vio.controller.dynamics import ControllerModel, DrakeModel
from drake_vio.controller.engagement import (
    ENGAGE,
    Blend,
    blended_pose,
    blended_twists,
    consistency,
    start_blend,
    start_up_rule,
)
from drake_vio.controller.gains import VARIANTS, ControllerGains
from drake_vio.controller.hold import HOLD_KD, HOLD_KP, JointHold
from drake_vio.controller.integral import IntegralConfig
from drake_vio.controller.kernel import make_law
from drake_vio.friction import (
    FrictionParams,
    default_friction,
)
from drake_vio.lie import rotation_angle
from drake_vio.scratch import declare_scratch
from drake_vio.validation import (
    require_nonnegative,
    require_positive,
    require_shape,
)

STARTUPS = ("hold_until_observer_converged", "none")
_ZERO6 = np.zeros(6)

_MAX_JUMPS_PER_UPDATE = 100  # a guard: each jump lowers Φ by ≥ δ


@dataclass
class ControllerConfig(ControllerGains):
    """Everything the controller needs besides its model and X_ST: its gains
    (``ControllerGains``, docs/math.md §3.2-3.6, whose fields it has) and
    the following. The defaults are the paper scenario's. It is the
    scenario's ``controller`` section as it is: the controller's own
    parameters. Which controller sits in the loop, where its pose comes
    from and its model's errors are the loop's (``loop.controller_law``,
    ``loop.feedback``, ``loop.calibration.model_errors``:
    drake_vio/loop.py); the diagram passes what they decide to the
    constructor.

    Attributes:
        hybrid: False = the smooth law: θ ≡ 0, no jumps.
        variant: one of ``gains.VARIANTS``: "corrected" (docs/math.md §3) or
            "paper_literal" (paper eqs. 26-29, 37; kept to reproduce
            erratum E8: it does not converge).
        rate_hz: the control rate [Hz]: 0 = continuous; otherwise the
            diagram samples the torque at this rate, by a zero-order hold
            or, with ``loop.controller_form: sampled``, by this system's
            own update (``sampled_period``).
        compensate_friction: add F̂(q̇) to the torque.
        friction: the friction model used for compensation (default: the
            plant's).
        friction_compensation_epsilon: ε_c of the compensation's tanh
            [rad/s]; a wider one than the plant's ε keeps noisy encoder
            velocities crossing zero from making it chatter. None = use
            ``friction.epsilon`` (exact compensation).
        singular_value_threshold: σ_min of J_E below which damped least
            squares starts.
        max_damping: λ_max of the damped least squares (reached at
            σ_min = 0), > 0.
        startup: one of ``STARTUPS``: "hold_until_observer_converged" =
            joint-space hold at the encoder q of t = 0 until the estimate
            has been consistent (``engagement`` module); "none" =
            task-space law from t = 0.
        engage_residual_m: the residual threshold [m] (2 mm: with the
            paper's landmarks, an attitude error below 0.6°;
            docs/controller.md, "Start-up").
        engage_dwell_s: how long the estimate must stay consistent before
            the controller engages [s].
        engage_min_landmarks: landmarks the observer must use, at least
            (3: the pose is then determined).
        engage_blend: at engagement, move the desired pose from the
            estimated tool pose to the path (else: track the path at once,
            the jumps handling a large error).
        engage_speed_fraction: the fraction of each joint's velocity limit
            the transition is planned for, in (0, 1].
        engage_blend_min_s: the shortest transition [s].
        fallback_lost_s: fall back to the hold after this long with fewer
            than ``engage_min_landmarks`` landmarks [s].
        fallback_residual_m: fall back to the hold when the residual
            exceeds this [m] (and, with ``observer_normalized_residual``
            connected, the normalized residual exceeds
            ``fallback_normalized_residual``).
        engage_normalized_residual: the noise-aware engagement bound: the
            estimate also counts as consistent while the observer's
            normalized residual r² (the residual per degree of freedom in
            units of the measurement noise) stays at or below this; None =
            the absolute rule alone (docs/controller.md, "Start-up").
        fallback_normalized_residual: the normalized residual above which
            a residual over ``fallback_residual_m`` is not explained by the
            measurement noise.
        startup_check_hz: rate at which the start-up rule (engage, fall
            back) is evaluated [Hz].
        hold_kp, hold_kd: per-joint hold gains [N·m/rad], [N·m·s/rad]
            (``hold.JointHold``).
        integral: integral action as a reference offset (``integral.
            IntegralConfig``; off by default, not the paper's).
    """

    hybrid: bool = True
    variant: str = "corrected"
    rate_hz: float = 0.0
    compensate_friction: bool = True
    friction: FrictionParams = field(default_factory=default_friction)
    friction_compensation_epsilon: float | None = None
    singular_value_threshold: float = 0.05
    max_damping: float = 0.05
    startup: str = "hold_until_observer_converged"
    engage_residual_m: float = 0.002
    engage_dwell_s: float = 0.25
    engage_min_landmarks: int = 3
    engage_blend: bool = True
    engage_speed_fraction: float = 0.6
    engage_blend_min_s: float = 0.5
    fallback_lost_s: float = 0.5
    fallback_residual_m: float = 0.05
    engage_normalized_residual: float | None = 9.0
    fallback_normalized_residual: float = 100.0
    startup_check_hz: float = 100.0
    hold_kp: list[float] = field(default_factory=lambda: list(HOLD_KP))
    hold_kd: list[float] = field(default_factory=lambda: list(HOLD_KD))
    integral: IntegralConfig = field(default_factory=IntegralConfig)

    def validate(self, prefix="controller", num_joints=6):
        """Checks every field; returns ``self``.

        Raises:
            ValueError: A one-line message naming the first bad field as
                ``{prefix}.{field}``.
        """
        super().validate(prefix)
        for name in ("hybrid", "compensate_friction", "engage_blend"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{prefix}.{name} must be true or false, "
                                 f"got {getattr(self, name)!r}")
        for name, known in (("variant", VARIANTS), ("startup", STARTUPS)):
            if getattr(self, name) not in known:
                raise ValueError(f"{prefix}.{name} must be one of "
                                 f"{', '.join(known)} (got "
                                 f"{getattr(self, name)!r})")
        if self.k_d_twist is not None and self.variant != "corrected":
            raise ValueError(f"{prefix}.k_d_twist is for the corrected law "
                             f"only (variant: corrected)")
        require_nonnegative(f"{prefix}.rate_hz",
                            require_shape(f"{prefix}.rate_hz", self.rate_hz,
                                          ()))
        if not isinstance(self.friction, FrictionParams):
            raise ValueError(f"{prefix}.friction must be a FrictionParams, "
                             f"got {type(self.friction).__name__}")
        self.friction.validate(num_joints=num_joints,
                               prefix=f"{prefix}.friction")
        if self.friction_compensation_epsilon is not None:
            require_positive(f"{prefix}.friction_compensation_epsilon",
                             self.friction_compensation_epsilon)
        for name in ("singular_value_threshold", "max_damping",
                     "engage_residual_m", "engage_speed_fraction",
                     "engage_blend_min_s", "fallback_lost_s",
                     "fallback_residual_m", "startup_check_hz"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        if self.engage_speed_fraction > 1.0:
            raise ValueError(f"{prefix}.engage_speed_fraction must be in "
                             f"(0, 1], got {self.engage_speed_fraction!r}")
        if self.fallback_residual_m <= self.engage_residual_m:
            raise ValueError(
                f"{prefix}.fallback_residual_m must exceed "
                f"{prefix}.engage_residual_m, got "
                f"{self.fallback_residual_m!r} <= "
                f"{self.engage_residual_m!r}")
        require_positive(f"{prefix}.fallback_normalized_residual",
                         self.fallback_normalized_residual)
        if self.engage_normalized_residual is not None:
            require_positive(f"{prefix}.engage_normalized_residual",
                             self.engage_normalized_residual)
            if (self.fallback_normalized_residual
                    <= self.engage_normalized_residual):
                raise ValueError(
                    f"{prefix}.fallback_normalized_residual must exceed "
                    f"{prefix}.engage_normalized_residual, got "
                    f"{self.fallback_normalized_residual!r} <= "
                    f"{self.engage_normalized_residual!r}")
        require_nonnegative(f"{prefix}.engage_dwell_s", require_shape(
            f"{prefix}.engage_dwell_s", self.engage_dwell_s, ()))
        if (isinstance(self.engage_min_landmarks, bool)
                or not isinstance(self.engage_min_landmarks, int)
                or self.engage_min_landmarks < 3):
            raise ValueError(f"{prefix}.engage_min_landmarks must be a "
                             f"whole number >= 3, got "
                             f"{self.engage_min_landmarks!r}")
        for name in ("hold_kp", "hold_kd"):
            require_nonnegative(f"{prefix}.{name}", require_shape(
                f"{prefix}.{name}", getattr(self, name), (num_joints,)))
        self.integral.validate(f"{prefix}.integral")
        if self.integral.enabled and not self.rate_hz > 0:
            raise ValueError(
                f"{prefix}.integral.k_i > 0 needs a sampled controller: set "
                f"{prefix}.rate_hz > 0 (the offset is updated at the control "
                f"rate)")
        return self

    def compensated_friction(self):
        """The friction model F̂ the torque adds, with the tanh width
        ε_c = ``friction_compensation_epsilon`` (or ``friction.epsilon``);
        None without compensation."""
        if not self.compensate_friction:
            return None
        epsilon = (self.friction.epsilon
                   if self.friction_compensation_epsilon is None
                   else self.friction_compensation_epsilon)
        return FrictionParams(coulomb=list(self.friction.coulomb),
                              viscous=list(self.friction.viscous),
                              epsilon=epsilon)


@dataclass(frozen=True)
class ControllerMode:
    """The controller's discrete variables (abstract state).

    Attributes:
        j: axis index of R_θ = Re(θ, e_j), 1, 2 or 3 (docs/math.md §3.2).
        jumps: number of jumps so far.
        engaged: the task-space law is active.
        engage_time: when it was last engaged [s] (NaN = not yet).
        q_hold: the hold configuration (encoder q at t = 0, or at the last
            fallback); None until the first housekeeping update.
        consistent_since: start of the current run of consistent
            estimates while waiting [s] (NaN = none).
        lost_since: since when too few landmarks are in use while engaged
            [s] (NaN = enough).
        fallbacks: falls back to the hold so far.
        blend: the transition to the path (``engagement.Blend``) or None.
    """

    j: int = 1
    jumps: int = 0
    engaged: bool = False
    engage_time: float = float("nan")
    q_hold: tuple | None = None
    consistent_since: float = float("nan")
    lost_since: float = float("nan")
    fallbacks: int = 0
    blend: Blend | None = None

    def __deepcopy__(self, memo):
        return self  # immutable; Drake clones abstract state often


class HybridTaskSpaceController(LeafSystem):
    """Hybrid task-space controller of the tool frame T (docs/math.md §3, §4).

    Input ports:
        ``estimated_pose``: RigidTransform X̂_WS the law acts on: the
            observer's ``pose`` (visual-inertial feedback), or the
            encoders' through the controller's model
            (``encoder_pose.EncoderPose``, proprioceptive feedback).
        ``joint_state``: encoder [q; q̇] (nq + nv of the controller plant).
        ``desired_pose``: RigidTransform X_WTd.
        ``desired_pose_vector``: (12) X_WTd as [R_WTd row-major; p_WTd]
            (``trajectory.SquareTrajectory``'s, from Drake's blocks); when
            connected it is read instead of ``desired_pose``.
        ``desired_twist``: z_d (6), body twist of T_d in T_d, [ω; v];
            unconnected = 0.
        ``desired_twist_rate``: ż_d (6); unconnected = 0.
        ``observer_residual``: (1) [m]; the controller engages once it has
            stayed below ``engage_residual_m`` for ``engage_dwell_s``;
            unconnected = engaged from the first housekeeping update
            (t = 0).
        ``observer_landmark_count``: (1) landmarks the observer uses;
            unconnected = enough.
        ``observer_normalized_residual``: (1) the observer's residual in
            units of the measurement noise; unconnected = the absolute
            rule alone.
        ``observer_settled``: (1) 1 once the observer's gain schedule has
            settled (its ``mode`` output's third entry); the controller
            engages only on a settled estimate; unconnected = settled
            (an observer without a schedule).

    Output ports:
        ``torque``: τ (nv) for the plant's actuation input (the arm's
            actuation matrix is the identity; checked).
        ``mode``: [θ, j, jump count, engaged, fallback count] (state
            only).
        ``sigma_min``: smallest singular value of J_E (joint_state only).
        ``lyapunov``: [Φ, V = Φ + ½‖y‖²] (docs/math.md §3.4; the paper's U and
            eq. 32 for "paper_literal"); NaN before engagement.
        ``tracking_error``: [attitude error of X_e [rad], position error
            [m]] (the estimated and desired poses only).

    Args:
        controller_plant: the controller's own finalized plant of the arm
            (``model.make_controller_plant``; may carry model errors). Its
            context is owned by this system; keep the plant alive.
        arm: the arm's handles in ``controller_plant``.
        X_ST: the fixed pose of T in the IMU frame S.
        config: ControllerConfig.
        sampled_period: None = the continuous form (θ continuous state,
            jumps by a witness); h > 0 = the sampled form at period h
            (module docstring), whose sample times must include the
            start-up check times (1/h a multiple of
            ``startup_check_hz``).
        joint_offsets: the controller model's zero-position errors [rad]
            (nq), added to the encoder angles as the model reads them
            (``loop.calibration.model_errors.joint_offset_deg``); None =
            none.
        estimate_in_loop: ``estimated_pose`` is an estimate to wait for
            (an observer's: the start-up rule watches its residual);
            False = the pose is known from the encoders' first sample
            (proprioceptive feedback): the controller engages then, through
            the transition of ``engage_blend``, whatever ``startup`` says
            (docs/controller.md, "Model errors and feedback").
        model: the model's kinematics and inverse dynamics
            (``dynamics.ControllerModel``, with ``joint_offsets`` of its
            own); None = ``dynamics.DrakeModel`` of ``controller_plant``
            and ``joint_offsets``.
    """

    def __init__(self, controller_plant: MultibodyPlant, arm: Arm,
                 X_ST: RigidTransform, config: ControllerConfig,
                 sampled_period=None, joint_offsets=None,
                 estimate_in_loop=True, model: ControllerModel | None = None):
        super().__init__()
        plant = controller_plant
        if not plant.is_finalized():
            raise ValueError("HybridTaskSpaceController needs a finalized "
                             "controller plant")
        nq, nv = plant.num_positions(), plant.num_velocities()
        if nv != 6:
            raise ValueError(f"HybridTaskSpaceController needs a 6-DOF "
                             f"controller plant, got nv = {nv}")
        config.validate(num_joints=nv)
        if not np.array_equal(plant.MakeActuationMatrix(), np.eye(nv)):
            raise ValueError("HybridTaskSpaceController: the controller "
                             "plant's actuation matrix must be the identity")
        self._config = config
        self._delta = config.delta_value
        self._paper = config.variant == "paper_literal"
        self._hybrid = config.hybrid
        self._nq = nq
        self._plant = plant
        # Per context: the last jump test, which inputs are connected.
        self._scratch = declare_scratch(self, "controller scratch", lambda: {
            "last_jump_test": None, "connected": {}})
        self._X_ST = RigidTransform(X_ST)
        self._X_ST34 = self._X_ST.GetAsMatrix34()
        self._estimate_in_loop = bool(estimate_in_loop)
        # The model's kinematics and inverse dynamics (``dynamics``): the
        # plant's own when none is given.
        self._model = (DrakeModel(plant, arm, joint_offsets) if model is None
                       else model)
        self._threshold = float(config.singular_value_threshold)
        self._threshold_sq = self._threshold**2
        self._max_damping_sq = float(config.max_damping) ** 2
        compensated = config.compensated_friction()
        self._compensation = None if compensated is None else (
            np.array(compensated.coulomb, dtype=float),
            np.array(compensated.viscous, dtype=float),
            float(compensated.epsilon))
        self._hold = JointHold(plant, config.hold_kp, config.hold_kd,
                               self._friction)
        # The law on compiled kernels (``compiled``; the paper's literal
        # law on floats, ``kernel``); it holds constants only.
        self._law = (make_law(config, config.variant, config.hybrid)
                     if config.variant == "paper_literal"
                     else CompiledLaw(config, config.hybrid))
        self._velocity_limits = [float(joint.velocity_upper_limits()[0])
                                 for joint in arm.joints]

        self._period = None
        if sampled_period is not None:
            self._period = require_positive("controller sampled_period",
                                            sampled_period)
            ratio = 1.0 / (self._period * config.startup_check_hz)
            if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
                raise ValueError(
                    f"controller.startup_check_hz must divide the control "
                    f"rate in the sampled form (rate "
                    f"{1.0 / self._period:g} Hz, check "
                    f"{config.startup_check_hz:g} Hz)")
            # θ, and the held τ (a state output port: no Python call
            # when the plant reads it)
            self._held = self.DeclareDiscreteState(1)
            self._held_torque = self.DeclareDiscreteState(nv)
            theta_ticket = self.xd_ticket()
        else:
            self.DeclareContinuousState(BasicVector([0.0]))
            theta_ticket = self.xc_ticket()
        engaged = config.startup == "none" and self._estimate_in_loop
        self._mode = self.DeclareAbstractState(AbstractValue.Make(
            ControllerMode(engaged=engaged,
                           engage_time=0.0 if engaged else float("nan"))))

        self._estimated_pose = self.DeclareAbstractInputPort(
            "estimated_pose", AbstractValue.Make(RigidTransform()))
        self._joint_state = self.DeclareVectorInputPort(
            "joint_state", nq + nv)
        self._desired_pose = self.DeclareAbstractInputPort(
            "desired_pose", AbstractValue.Make(RigidTransform()))
        self._desired_pose_vector = self.DeclareVectorInputPort(
            "desired_pose_vector", 12)
        self._desired_twist = self.DeclareVectorInputPort("desired_twist", 6)
        self._desired_twist_rate = self.DeclareVectorInputPort(
            "desired_twist_rate", 6)
        self._residual = self.DeclareVectorInputPort("observer_residual", 1)
        self._landmark_count = self.DeclareVectorInputPort(
            "observer_landmark_count", 1)
        self._normalized = self.DeclareVectorInputPort(
            "observer_normalized_residual", 1)
        self._settled = self.DeclareVectorInputPort("observer_settled", 1)

        mode_ticket = self.abstract_state_ticket(self._mode)
        encoders = {self._joint_state.ticket()}
        poses = {self._desired_pose.ticket(),
                 self._desired_pose_vector.ticket(),
                 self._estimated_pose.ticket()}
        twists = {self._desired_twist.ticket(),
                  self._desired_twist_rate.ticket()}
        # X_e of the desired pose, and (only during the transition after
        # engagement) of the blended desired pose: the first depends on the
        # poses alone, so that it survives the per-step state copy of the
        # housekeeping (the jump test keeps its last answer by it).
        self._raw_error_cache = self.DeclareCacheEntry(
            "tracking error X_e", ValueProducer(
                allocate=lambda: AbstractValue.Make((None, None)),
                calc=self._calc_raw_error),
            prerequisites_of_calc=poses)
        self._blended_error_cache = self.DeclareCacheEntry(
            "tracking error X_e in the transition", ValueProducer(
                allocate=lambda: AbstractValue.Make((None, None)),
                calc=self._calc_blended_error),
            prerequisites_of_calc=poses | {mode_ticket, self.time_ticket()})
        errors = {self._raw_error_cache.ticket(),
                  self._blended_error_cache.ticket()}
        self._kinematics_cache = self.DeclareCacheEntry(
            "tool kinematics", ValueProducer(
                allocate=lambda: AbstractValue.Make(None),
                calc=self._calc_kinematics),
            prerequisites_of_calc=encoders)
        self._inverse_cache = self.DeclareCacheEntry(
            "damped inverse of J_E", ValueProducer(
                allocate=lambda: AbstractValue.Make(None),
                calc=self._calc_inverse),
            prerequisites_of_calc=encoders)
        self._jump_test_cache = self.DeclareCacheEntry(
            "jump test", ValueProducer(
                allocate=lambda: AbstractValue.Make((None, None)),
                calc=self._calc_jump_test),
            prerequisites_of_calc=errors | {theta_ticket, mode_ticket})
        law_inputs = (poses | encoders | twists
                      | {theta_ticket, mode_ticket, self.time_ticket()})
        self._command_cache = self.DeclareCacheEntry(
            "commanded twist rate", ValueProducer(
                allocate=lambda: AbstractValue.Make((None, 0.0)),
                calc=self._calc_command),
            prerequisites_of_calc=law_inputs | twists)

        if self._period is None:
            self.DeclareVectorOutputPort(
                "torque", nv, self._calc_torque,
                prerequisites_of_calc=law_inputs | twists)
        else:
            self.DeclareStateOutputPort("torque", self._held_torque)
        self.DeclareVectorOutputPort(
            "mode", 5, self._calc_mode,
            prerequisites_of_calc={theta_ticket, mode_ticket})
        self.DeclareVectorOutputPort(
            "sigma_min", 1, self._calc_sigma_min,
            prerequisites_of_calc=encoders)
        self.DeclareVectorOutputPort(
            "lyapunov", 2, self._calc_lyapunov,
            prerequisites_of_calc=law_inputs)
        self.DeclareVectorOutputPort(
            "tracking_error", 2, self._calc_tracking_error,
            prerequisites_of_calc=errors | {mode_ticket, self.time_ticket()})

        # Every update runs the same housekeeping (Drake dispatches
        # simultaneous events on the same pre-event context, so they must
        # agree); the periodic one puts a step boundary on each check time.
        self._check_hz = float(config.startup_check_hz)
        if self._period is not None:
            # At initialization: the housekeeping and a first torque, with
            # no θ step (the sample at t = 0 takes the first).
            self.DeclareInitializationUnrestrictedUpdateEvent(
                lambda context, state: self._sample(context, state,
                                                    advance=False))
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                self._period, 0.0, self._sample)
            self.DeclareForcedUnrestrictedUpdateEvent(self._sample)
            return
        self.DeclareInitializationUnrestrictedUpdateEvent(self._housekeeping)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            1.0 / self._check_hz, 0.0, self._housekeeping)
        self.DeclarePerStepUnrestrictedUpdateEvent(self._housekeeping)
        self.DeclareForcedUnrestrictedUpdateEvent(self._housekeeping)
        reset = UnrestrictedUpdateEvent(
            lambda context, event, state: self._housekeeping(context, state))
        self._jump_set_witness = self.MakeWitnessFunction(
            "controller_jump_set",
            WitnessFunctionDirection.kPositiveThenNonPositive,
            self._jump_witness, reset)

    # ----------------------------------------------------------------- API

    @property
    def config(self) -> ControllerConfig:
        return self._config

    @property
    def delta(self) -> float:
        """The jump threshold δ (docs/math.md §3.5)."""
        return self._delta

    def get_mode(self, context) -> ControllerMode:
        """The discrete state in ``context`` (this system's context)."""
        return context.get_abstract_state(self._mode).get_value()

    @property
    def sampled(self) -> bool:
        """The sampled form (``sampled_period``)."""
        return self._period is not None

    def get_theta(self, context) -> float:
        return float(self._state(context)[0])

    def set_hybrid_state(self, context, theta, j, engaged=None):
        """Sets (θ, j) (and optionally the engaged flag) in ``context``."""
        mode = self.get_mode(context)
        if j not in (1, 2, 3):
            raise ValueError(f"j must be 1, 2 or 3, got {j!r}")
        if engaged is None:
            engaged = mode.engaged
        engage_time = (mode.engage_time if engaged == mode.engaged
                       else (context.get_time() if engaged else math.nan))
        if self._period is None:
            context.get_mutable_continuous_state_vector().SetFromVector(
                [float(theta)])
        else:
            context.get_mutable_discrete_state(self._held).SetAtIndex(
                0, float(theta))
        context.get_mutable_abstract_state(self._mode).set_value(replace(
            mode, j=int(j), engaged=bool(engaged), engage_time=engage_time))

    # ------------------------------------------------------------- helpers

    @staticmethod
    def _checked(x):
        """The encoder state x, checked finite."""
        if not math.isfinite(x.sum()):  # any NaN or ±inf
            raise RuntimeError(
                "HybridTaskSpaceController: the joint_state input is not "
                "finite (a sampled encoder before its first sample, or "
                "a diverged simulation)")
        return x

    def _connected(self, context, port):
        """Whether ``port`` has a value in ``context``, asked once per
        context (``HasValue`` of a connected port evaluates its source)."""
        flags = self._scratch.Eval(context)["connected"]
        index = port.get_index()
        connected = flags.get(index)
        if connected is None:
            connected = flags[index] = port.HasValue(context)
        return connected

    def _friction(self, v):
        """F̂(q̇) (``compiled.friction``), or 0.0 without compensation."""
        if self._compensation is None:
            return 0.0
        return compiled.friction(v, *self._compensation)

    def _twists(self, context):
        """(z_d, ż_d) inputs as arrays; unconnected = zero."""
        flags = self._scratch.Eval(context)["connected"]
        out = []
        for port in (self._desired_twist, self._desired_twist_rate):
            index = port.get_index()
            connected = flags.get(index)
            if connected is None:
                connected = flags[index] = port.HasValue(context)
            out.append(port.Eval(context) if connected else _ZERO6)
        return out

    def _state(self, context):
        """(θ, the mode) of ``context``."""
        theta = (context.get_continuous_state_vector().GetAtIndex(0)
                 if self._period is None else
                 context.get_discrete_state(self._held).GetAtIndex(0))
        return theta, context.get_abstract_state(self._mode).get_value()

    # -------------------------------------------------------- cache entries

    def _desired(self, context):
        """X_WTd: the ``desired_pose_vector`` input when it is connected,
        else ``desired_pose``."""
        if self._connected(context, self._desired_pose_vector):
            y = self._desired_pose_vector.Eval(context)
            return RigidTransform(RotationMatrix(np.reshape(y[:9], (3, 3))),
                                  y[9:])
        return self._desired_pose.Eval(context)

    def _pose_source(self, context):
        """X_WS the law acts on: the ``estimated_pose`` input."""
        return self._estimated_pose.Eval(context)

    def _calc_raw_error(self, context, value):
        """X_e = X_WTd⁻¹ X̂_WS X_ST (docs/math.md §3.1) as (R_e, p_e) tuples,
        R_e row-major."""
        if self._connected(context, self._desired_pose_vector):
            value.set_value(compiled.tool_error(
                self._desired_pose_vector.Eval(context),
                self._pose_source(context).GetAsMatrix34(), self._X_ST34))
            return
        value.set_value(self._error_between(
            self._desired_pose.Eval(context), self._pose_source(context)))

    def _calc_blended_error(self, context, value):
        """X_e of the transition's desired pose
        (``engagement.blended_pose``)."""
        mode = context.get_abstract_state(self._mode).get_value()
        value.set_value(self._error_between(
            blended_pose(mode.blend, context.get_time(),
                         self._desired(context)),
            self._pose_source(context)))

    def _error(self, context, mode=None):
        """X_e the law acts on: of the desired pose, or of the transition
        to it while one is active."""
        if mode is None:
            mode = context.get_abstract_state(self._mode).get_value()
        blend = mode.blend
        if blend is not None and (context.get_time() < blend.start_s
                                  + blend.duration_s):
            return self._blended_error_cache.Eval(context)
        return self._raw_error_cache.Eval(context)

    def _error_between(self, X_WTd, X_WS):
        """X_e = X_WTd⁻¹ X_WS X_ST as (R_e row-major (9), p_e (3)) arrays
        (``compiled.split_pose``)."""
        return compiled.split_pose(X_WTd.InvertAndCompose(
            X_WS.multiply(self._X_ST)).GetAsMatrix34())

    def _calc_kinematics(self, context, value):
        """(J_E, z = J_E q̇, J̇q̇ = A_bias_E − [0; ω × v]) (docs/math.md §4)."""
        x = self._checked(self._joint_state.Eval(context))
        v = x[self._nq:]
        J, bias = self._model.tool_kinematics(x[:self._nq], v)
        value.set_value((J, J @ v, bias))

    def _calc_inverse(self, context, value):
        """(the damped least-squares inverse of J_E, σ_min or None).

        1/‖J_E⁻¹‖_F ≤ σ_min, so when that bound clears the threshold the
        plain inverse is the answer and the SVD is skipped (σ_min is then
        left to the ``sigma_min`` output, computed only when asked for).
        """
        J = self._kinematics_cache.Eval(context)[0]
        J_inv, regular = compiled.inverse_6x6(J)
        if regular and (compiled.frobenius_sq(J_inv) * self._threshold_sq
                        <= 1.0):
            value.set_value((J_inv, None))
            return
        U, S, Vt = np.linalg.svd(J)
        sigma_min = float(S[-1])
        value.set_value(((Vt.T * (S / (S * S + self._damping_sq(sigma_min))))
                         @ U.T, sigma_min))

    def _damping_sq(self, sigma_min):
        """λ² = (1 − (σ_min/ε)²) λ_max² below ε, else 0."""
        ratio = sigma_min / self._threshold
        return (self._max_damping_sq * (1.0 - ratio * ratio)
                if ratio < 1.0 else 0.0)

    def _calc_command(self, context, value):
        """(ż_cmd, θ̇) at the context's own (θ, mode)."""
        value.set_value(self._command_for(context, *self._state(context)))

    def _command_for(self, context, theta, mode):
        """(ż_cmd, θ̇) of docs/math.md §3.4 (or the paper's eq. 37) for
        (θ, ``mode``) at the context's inputs; θ̇ = 0 where θ does not
        flow (the smooth law, the paper's)."""
        z = self._kinematics_cache.Eval(context)[1]
        z_d, zdot_d = blended_twists(mode.blend, context.get_time(),
                                     *self._twists(context))
        zdot, thetadot, _ = self._law.flow(
            *self._error_at(context, mode), z, theta, mode.j,
            np.asarray(z_d, dtype=float), np.asarray(zdot_d, dtype=float))
        return np.asarray(zdot, dtype=float), thetadot

    # ---------------------------------------------------------- callbacks

    def DoCalcTimeDerivatives(self, context, derivatives):
        """θ̇ = −k_θ ∂Φ/∂θ while engaged (docs/math.md §3.4), else 0.

        θ̇ depends on X_e and (θ, j) only. When the torque has just been
        computed at this context, the command cache holds θ̇ already;
        otherwise (e.g. a zero-order hold samples the torque at the
        control rate) it is computed alone (``kernel``'s ``theta_rate``),
        which needs neither the kinematics nor the full law.
        """
        if self._period is not None:
            return  # the sampled form has no continuous state
        theta, mode = self._state(context)
        thetadot = 0.0
        if mode.engaged and self._hybrid and not self._paper:
            if not self._command_cache.is_out_of_date(context):
                thetadot = self._command_cache.Eval(context)[1]
            else:
                thetadot = self._law.theta_rate(
                    self._error(context, mode)[0], theta, mode.j)
        derivatives.get_mutable_vector().SetAtIndex(0, thetadot)

    def DoGetWitnessFunctions(self, context):
        mode = context.get_abstract_state(self._mode).get_value()
        if self._period is not None or not mode.engaged:
            return []
        return [self._jump_set_witness] if self._hybrid else []

    def _calc_jump_test(self, context, value):
        """The jump test at the context's (θ, j). The last answer is kept
        with the X_e it was computed from: the per-step housekeeping
        rewrites the state (Drake applies an unrestricted update even when
        it did nothing), which would otherwise recompute the test at the
        start of every step on the state the end of the last step tested.
        """
        theta, mode = self._state(context)
        error = self._error(context, mode)
        key = (error, theta, mode.j)
        scratch = self._scratch.Eval(context)
        last = scratch["last_jump_test"]
        if last is not None and last[0][0] is error and last[0][1:] == \
                key[1:]:
            value.set_value(last[1])
            return
        result = self._law.jump_test(*error, theta, mode.j)
        scratch["last_jump_test"] = (key, result)
        value.set_value(result)

    def _jump_witness(self, context):
        mode = context.get_abstract_state(self._mode).get_value()
        if not (self._hybrid and mode.engaged):
            return 1.0
        return self._delta - self._jump_test_cache.Eval(context)[0]

    def _observer_health(self, context):
        """(consistent, inconsistent, enough landmarks) of the observer's
        inputs (``engagement.consistency``); an unconnected residual reads
        0 and an unconnected count enough."""
        residual = (float(self._residual.Eval(context)[0])
                    if self._connected(context, self._residual) else 0.0)
        normalized = (float(self._normalized.Eval(context)[0])
                      if self._connected(context, self._normalized)
                      else None)
        enough = (not self._connected(context, self._landmark_count)
                  or self._landmark_count.Eval(context)[0]
                  >= self._config.engage_min_landmarks)
        consistent, inconsistent = consistency(residual, normalized,
                                               self._config)
        return consistent, inconsistent, enough

    def _observer_settled(self, context):
        """Whether the observer's gain schedule has settled (its ``mode``
        output's third entry); unconnected = settled (docs/controller.md,
        "Engaging on a settled estimate")."""
        return (not self._connected(context, self._settled)
                or self._settled.Eval(context)[0] > 0.5)

    def _start_up(self, context, mode, q_now):
        """The engagement rule (``engagement`` module): returns the
        fields of the mode it changes."""
        config = self._config
        t = context.get_time()
        if not self._estimate_in_loop:
            # No estimate to wait for: engage once the encoders have their
            # first sample (the pose is their forward kinematics).
            if mode.engaged or q_now is None:
                return {}
            return self._engage(context, t, t)
        if config.startup == "none" or not self._connected(
                context, self._residual):
            if mode.engaged:
                return {}
            return dict(engaged=True, engage_time=t)
        action, changes = start_up_rule(
            mode, t, config, self._observer_health(context), q_now,
            self._observer_settled(context))
        if action == ENGAGE:
            return self._engage(context, t, changes["consistent_since"])
        return changes

    def _engage(self, context, t, since):
        """The mode's changes at engagement: the transition from the pose
        the law acts on to the path (``engage_blend``)."""
        config = self._config
        blend = None
        if config.engage_blend:
            X_WT_hat = self._pose_source(context).multiply(self._X_ST)
            blend = start_blend(
                t, self._desired(context), X_WT_hat,
                self._kinematics_cache.Eval(context)[0],
                self._velocity_limits, config.engage_speed_fraction,
                config.engage_blend_min_s)
        return dict(engaged=True, engage_time=t, consistent_since=since,
                    lost_since=math.nan, blend=blend)

    def _on_check_time(self, t):
        """t is a multiple of 1/``startup_check_hz`` (to rounding)."""
        ticks = t * self._check_hz
        return abs(ticks - round(ticks)) <= 1e-9 * max(1.0, ticks)

    def _housekeeping(self, context, state):
        """q_hold, the start-up rule (on the check times of
        ``startup_check_hz``) and the jumps."""
        theta, mode, new_mode = self._decide(context)
        if new_mode == mode and theta == self.get_theta(context):
            return EventStatus.DidNothing()
        state.get_mutable_continuous_state().get_mutable_vector() \
            .SetAtIndex(0, theta)
        state.get_mutable_abstract_state(self._mode).set_value(new_mode)
        return EventStatus.Succeeded()

    def _sample(self, context, state, advance=True):
        """The sampled form's update (module docstring): the housekeeping,
        then the torque of the post-jump (θ, j), held until the next
        sample, and (``advance``) θ's forward-Euler step. Before the
        encoders' first sample (NaN at initialization) the held torque is
        zero."""
        theta, _, mode = self._decide(context)
        x = self._joint_state.Eval(context)
        tau, thetadot = np.zeros(x.size - self._nq), 0.0
        if math.isfinite(x.sum()):
            tau, thetadot = self._torque_for(context, x, theta, mode)
        state.get_mutable_discrete_state(self._held).SetAtIndex(
            0, theta + self._period * thetadot if advance else theta)
        state.get_mutable_discrete_state(self._held_torque).SetFromVector(
            tau)
        state.get_mutable_abstract_state(self._mode).set_value(mode)
        return EventStatus.Succeeded()

    def _torque_for(self, context, x, theta, mode):
        """(τ, θ̇) of (θ, ``mode``) at the context's inputs: the law's
        torque and θ̇ while engaged (θ̇ = 0 when θ does not flow), else
        the hold's."""
        if not mode.engaged:
            return self._hold_torque(context, x, mode), 0.0
        zdot, thetadot = self._command_for(context, theta, mode)
        return self._inverse_dynamics(context, x, zdot), thetadot

    def _decide(self, context):
        """(θ⁺, the mode before, the mode after) of the housekeeping: q_hold,
        the start-up rule (on its check times) and the jumps."""
        theta, mode = self._state(context)
        start_up = self._on_check_time(context.get_time())
        changes = {}
        if start_up or mode.q_hold is None:
            q_now = self._joint_state.Eval(context)[:self._nq]
            # Sampled encoders report NaN until their own initialization
            # event has run (all initialization events see the pre-event
            # context).
            q_now = (tuple(q_now.tolist()) if np.all(np.isfinite(q_now))
                     else None)
            if start_up:
                changes = self._start_up(context, mode, q_now)
            if mode.q_hold is None and "q_hold" not in changes:
                changes["q_hold"] = q_now
        new_mode = replace(mode, **changes) if changes else mode
        if mode.engaged and not new_mode.engaged:
            theta = 0.0  # the hold; θ restarts at 0 on re-engagement
        j, jumps = new_mode.j, new_mode.jumps
        if new_mode.engaged and self._hybrid:
            if new_mode is mode:
                # The first test is at the context's own (θ, j): cached,
                # and shared with the witness at the start of the next step.
                margin, best = self._jump_test_cache.Eval(context)
            else:  # engaged just now: X_e of the new transition
                margin, best = self._law.jump_test(
                    *self._error_at(context, new_mode), theta, j)
            for _ in range(_MAX_JUMPS_PER_UPDATE):
                if margin < self._delta:
                    break
                (theta, j), jumps = best, jumps + 1
                margin, best = self._law.jump_test(
                    *self._error_at(context, new_mode), theta, j)
            if (j, jumps) != (new_mode.j, new_mode.jumps):
                new_mode = replace(new_mode, j=j, jumps=jumps)
        return theta, mode, new_mode

    def _error_at(self, context, mode):
        """X_e for ``mode``'s transition (the error cache when it is the
        context's own mode)."""
        if mode is self.get_mode(context):
            return self._error(context, mode)
        X_WTd = blended_pose(mode.blend, context.get_time(),
                             self._desired(context))
        return self._error_between(X_WTd, self._pose_source(context))

    # ------------------------------------------------------------ outputs

    def _calc_torque(self, context, output):
        x = self._joint_state.Eval(context)
        mode = context.get_abstract_state(self._mode).get_value()
        if not mode.engaged:
            output.SetFromVector(self._hold_torque(context, x, mode))
            return
        zdot_cmd, _ = self._command_cache.Eval(context)
        output.SetFromVector(self._inverse_dynamics(context, x, zdot_cmd))

    def _inverse_dynamics(self, context, x, zdot_cmd):
        """τ = M v̇_des + C q̇ − τ_g + F̂(q̇) for ż_cmd (module docstring)."""
        v = x[self._nq:]
        jdot_qdot = self._kinematics_cache.Eval(context)[2]
        vdot = compiled.task_acceleration(
            self._inverse_cache.Eval(context)[0], zdot_cmd, jdot_qdot)
        tau = self._model.inverse_dynamics(self._checked(x)[:self._nq], v,
                                           vdot)
        return tau + self._friction(v)

    def _hold_torque(self, context, x, mode):
        """The joint hold's torque at ``mode``'s q_hold (``hold.
        JointHold``), τ_g at the model's reading of the encoders."""
        q = self._checked(x)[:self._nq]
        return self._hold.torque_from(self._model.gravity_forces(q), q,
                                      x[self._nq:], mode.q_hold)

    def _calc_mode(self, context, output):
        theta, mode = self._state(context)
        output.SetFromVector([theta, mode.j, mode.jumps, float(mode.engaged),
                              mode.fallbacks])

    def _calc_sigma_min(self, context, output):
        sigma_min = self._inverse_cache.Eval(context)[1]
        if sigma_min is None:
            sigma_min = np.linalg.svd(self._kinematics_cache.Eval(context)[0],
                                      compute_uv=False)[-1]
        output.SetAtIndex(0, sigma_min)

    def _calc_lyapunov(self, context, output):
        theta, mode = self._state(context)
        if not mode.engaged:
            output.SetFromVector([math.nan, math.nan])
            return
        R_e, p_e = self._error(context)
        z = self._kinematics_cache.Eval(context)[1]
        z_d = blended_twists(mode.blend, context.get_time(),
                             self._twists(context)[0], _ZERO6)[0]
        phi, V = self._law.lyapunov(R_e, p_e, z, z_d, theta, mode.j)
        output.SetFromVector([phi, V])

    def _calc_tracking_error(self, context, output):
        R_e, p_e = self._error(context)
        output.SetFromVector([
            rotation_angle(np.reshape(R_e, (3, 3))),
            math.sqrt(p_e[0] ** 2 + p_e[1] ** 2 + p_e[2] ** 2)])


__all__ = [
    "ControllerConfig",
    "ControllerMode",
    "HybridTaskSpaceController",
    "STARTUPS",
    "VARIANTS",
]
