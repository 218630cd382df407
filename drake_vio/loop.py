"""The scenario's ``loop`` section: how the closed loop is composed.

The blocks' own sections (``observer``, ``controller``, ...) carry their
parameters; this section carries the choices of *which* block sits in the
loop and how the blocks' beliefs differ from the truth, so that
``diagram.py``, its only reader, decides the composition in one place
(docs/performance.md, "Sampled forms"; README, "How the loop is put
together"). No block reads it: each receives its own section and what the
diagram decided (a constructor argument, a port connection).

* ``estimator``: which estimator sits in the loop (``ESTIMATORS``):
  ``hybrid`` = the hybrid observer of docs/math.md §2 (the default);
  ``flow_only`` = the same observer without its jumps (for comparisons);
  ``invariant_ekf`` = the right-invariant EKF (docs/invariant_ekf.md),
  with its settings in ``observer.ekf``.
* ``observer_form``: ``continuous`` = the HybridObserver, which integrates
  the flow of docs/math.md §2.3 and jumps through a witness function (the
  default; the paper's form); ``sampled`` = the same observer as one
  discrete update at the IMU's rate, the exact step of docs/math.md §2.5
  (``observer.sampled.SampledHybridObserver``; needs a sampled IMU). The
  invariant EKF is a discrete filter at the IMU's rate already and is the
  same block under either form.
* ``controller_law``: which controller (``CONTROLLER_LAWS``):
  ``hybrid_task_space`` = the HybridTaskSpaceController (docs/math.md §3,
  §4; the default); ``joint_space_ik`` = the joint-space baseline a Drake
  user would write (``controller.joint_space.JointSpaceIkController``: an
  IK spline and Drake's InverseDynamicsController on the encoders; it
  reads ``controller.k_c``, ``k_d`` and the friction fields, and no
  estimate).
* ``feedback``: where the pose the task-space law acts on comes from
  (``FEEDBACKS``): ``visual_inertial`` = the estimator's estimate (the
  paper's scheme; the default); ``proprioceptive`` = the encoders through
  the controller's model's forward kinematics
  (``controller.encoder_pose.EncoderPose``, wired into the controller's
  ``estimated_pose`` input in place of the estimate; the estimator runs
  beside the loop for the estimate's figures only, and the controller
  engages as soon as the encoders have a sample);
  ``proprioceptive_compensated`` = the same with the jib's
  load-dependent deflection compensated from the tilt cylinder's chamber
  pressures, as crane makers ship it
  (``controller.deflection.CompensatedEncoderPose``, docs/arm.md §7; on
  a rigid arm there is nothing to compensate and it is
  ``proprioceptive``; a flexible jib needs ``actuation.kind:
  hydraulic``, whose pressure sensors it reads; docs/controller.md,
  "Model errors and feedback").
* ``controller_form``: ``continuous`` = the HybridTaskSpaceController,
  whose θ is a continuous state and whose jumps fire through a witness
  function, sampled by a zero-order hold at ``controller.rate_hz`` (the
  default); ``sampled`` = the same law as one discrete update at
  ``controller.rate_hz``: jump test, θ step and torque, no witness (needs
  ``controller.rate_hz`` > 0).
* ``calibration``: what the estimator and the controller believe about
  the arm, the sensors' placement and the landmark map, against the truth
  the plant and the sensors use (docs/controller.md, "Model errors and
  feedback"): ``model_errors`` (``controller.model.ModelErrors``: the
  diagram builds the controller's plant with them, scales its friction
  compensation, and gives the controller and the encoder pose the joint
  offsets), ``extrinsic_error``
  (``calibration.ExtrinsicError``: applied to the camera-to-IMU transform
  of the measurements and to the controller's IMU-to-tool transform)
  and ``landmark_map_error_m`` (the RMS of a
  seeded error of the map the estimator is given, ``calibration.
  perturbed_landmarks``),
  ``payload_known`` (the controller's model, and with it the encoders'
  schemes, carries the scenario's ``arm.payload``; by default they do
  not, docs/arm.md §6), ``payload_weighed`` (the load the model lacks is
  weighed from the lift and tilt pressures at the first encoder sample,
  at rest, and its gravity added to the torque demand:
  ``controller.weighing.PayloadWeighing``, docs/arm.md §6; hydraulic
  actuation only) and ``jib_compliance_error`` (the compensated
  scheme's jib compliance, from its one-time calibration, × (1 + value),
  > -1; docs/arm.md §7). They are
  not any one block's parameter: each is the gap between what one block
  believes and what another (the plant, a sensor) holds true.

``controller.rate_hz`` stays the controller's own: like ``imu.rate_hz``,
``stereo.rate_hz`` and ``encoders.rate_hz`` it is the rate of a piece of
hardware (the control computer), which every block at that rate reads
(the sampled controller's period, the hydraulic force loop's, the sampled
observer's pickup; sampled encoders need it). What the loop chooses is
the form that rate takes, ``controller_form``: a zero-order hold in the
loop, or a controller that holds its own torque.

The old spellings are still read (``scenario.MOVED_FIELDS``).
"""

from dataclasses import dataclass, field

from drake_vio.calibration import ExtrinsicError
from drake_vio.controller.model import ModelErrors
from drake_vio.validation import require_nonnegative, require_shape

FORMS = ("continuous", "sampled")
# The compensated scheme's calibrated compliance is at most this fraction
# too large (ten times the truth): beyond, the small-angle sag it computes
# leaves the lumped model (docs/reliability.md, "Bounds") [A].
MAX_COMPLIANCE_ERROR = 9.0
# The estimators: the hybrid observer, its flow alone (no jumps), and the
# right-invariant EKF (``observer.ekf_system``).
ESTIMATORS = ("hybrid", "flow_only", "invariant_ekf")
# The control law the diagram builds: the hybrid task-space controller, or
# the joint-space baseline.
CONTROLLER_LAWS = ("hybrid_task_space", "joint_space_ik")
# Where the pose the task-space law acts on comes from.
FEEDBACKS = ("visual_inertial", "proprioceptive",
             "proprioceptive_compensated")


@dataclass
class Calibration:
    """The loop's calibration errors (module docstring); zeros = every
    block believes the truth."""

    model_errors: ModelErrors = field(default_factory=ModelErrors)
    extrinsic_error: ExtrinsicError = field(default_factory=ExtrinsicError)
    landmark_map_error_m: float = 0.0
    payload_known: bool = False
    payload_weighed: bool = False
    jib_compliance_error: float = 0.0

    def validate(self, prefix="loop.calibration"):
        """Raises ValueError naming the first bad field; returns ``self``."""
        if not isinstance(self.model_errors, ModelErrors):
            raise ValueError(f"{prefix}.model_errors must be a ModelErrors, "
                             f"got {type(self.model_errors).__name__}")
        self.model_errors.validate(f"{prefix}.model_errors")
        self.extrinsic_error.validate(f"{prefix}.extrinsic_error")
        name = f"{prefix}.landmark_map_error_m"
        require_nonnegative(name, require_shape(
            name, self.landmark_map_error_m, ()))
        for name in ("payload_known", "payload_weighed"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{prefix}.{name} must be true or false "
                                 f"(got {getattr(self, name)!r})")
        if self.payload_known and self.payload_weighed:
            raise ValueError(
                f"{prefix}.payload_weighed weighs the load the model lacks: "
                f"it cannot be set with payload_known (the model carries "
                f"the payload already)")
        name = f"{prefix}.jib_compliance_error"
        if not float(require_shape(name, self.jib_compliance_error,
                                   ())) > -1.0:
            raise ValueError(f"{name} must be > -1 (got "
                             f"{self.jib_compliance_error!r})")
        if self.jib_compliance_error > MAX_COMPLIANCE_ERROR:
            raise ValueError(f"{name} must be <= {MAX_COMPLIANCE_ERROR:g} "
                             f"(got {self.jib_compliance_error!r})")
        return self


@dataclass
class LoopConfig:
    """The loop's composition (module docstring)."""

    estimator: str = "hybrid"
    observer_form: str = "continuous"
    controller_law: str = "hybrid_task_space"
    feedback: str = "visual_inertial"
    controller_form: str = "continuous"
    calibration: Calibration = field(default_factory=Calibration)

    def validate(self, prefix="loop"):
        """Raises ValueError naming the first bad field (the message starts
        with its name); returns ``self``."""
        for name, known in (("estimator", ESTIMATORS),
                            ("observer_form", FORMS),
                            ("controller_law", CONTROLLER_LAWS),
                            ("feedback", FEEDBACKS),
                            ("controller_form", FORMS)):
            value = getattr(self, name)
            if value not in known:
                raise ValueError(f"{prefix}.{name} must be one of "
                                 f"{', '.join(known)} (got {value!r})")
        self.calibration.validate(f"{prefix}.calibration")
        return self

    @property
    def sampled_observer(self):
        return self.observer_form == "sampled"

    @property
    def sampled_controller(self):
        return self.controller_form == "sampled"
