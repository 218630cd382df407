"""The IMU block: Drake's Gyroscope and Accelerometer plus a noise model.

The IMU frame S is rigidly attached to a body B of the plant. Its outputs
follow the paper's measurement model (eq. 8; docs/math.md §2.1):

* ``gyro``  = ω_WS expressed in S (rad/s),
* ``accel`` = specific force R_WSᵀ(a_WS_W − g_W) (m/s², "up-positive" at rest).

In *ideal* mode both are the exact, continuous-time values. Otherwise they are
sampled at ``rate_hz`` and corrupted by white noise and a bias random walk
(the Kalibr IMU noise model): per sample, with Δt = 1/rate,

    y_k    = y(t_k) + b_k + (σ / √Δt)·w_k,
    b_k+1  = b_k + (σ_b · √Δt)·w'_k,      w, w' ~ N(0, I),

where σ is the noise density and σ_b the bias random-walk density. The
standard normals come from Drake's ``RandomSource``, so the noise is seeded
through the diagram's random context (``Diagram.SetRandomContext``).

What y(t_k) is (``ImuConfig.sampling``):

* ``mean``: the mean of the true signal over the sample interval
  [t_{k−1}, t_k] (integrated as continuous state), as a MEMS IMU's
  internal high-rate sampling and decimation filter, or a delta-velocity
  IMU, reports it;
* ``point``: the true signal at the instant t_k. In the closed loop this
  reads the accelerometer in Drake's pre-event context, where a zero-order
  held controller still applies the previous period's torque, so each
  sample is the *previous* control period's acceleration: with the
  realistic 1 kHz controller that is a correlated error of up to
  ~0.01 m/s² (docs/invariant_ekf.md, "IMU sampling and what it does
  to a filter's consistency").
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import RandomSource
from pydrake.systems.sensors import Accelerometer, Gyroscope

from drake_vio.validation import require_nonnegative, require_positive

# What a sample is: the interval's mean, or the instant's value.
SAMPLINGS = ("mean", "point")


@dataclass
class ImuConfig:
    """IMU parameters (defaults: docs/arm.md §4, "realistic").

    Attributes:
        ideal: exact continuous-time readings, no noise, no sampling.
        rate_hz: sample rate when not ideal.
        gyro_noise_density: rad/s/√Hz.
        accel_noise_density: m/s²/√Hz.
        gyro_bias_random_walk: rad/s²/√Hz.
        accel_bias_random_walk: m/s³/√Hz.
        sampling: one of ``SAMPLINGS`` (module docstring).
    """

    ideal: bool = False
    rate_hz: float = 200.0
    gyro_noise_density: float = 1.75e-4
    accel_noise_density: float = 6e-4
    gyro_bias_random_walk: float = 2e-5
    accel_bias_random_walk: float = 3e-3
    sampling: str = "mean"

    def validate(self, prefix="imu"):
        """Raises ValueError naming the first bad field."""
        require_positive(f"{prefix}.rate_hz", self.rate_hz)
        if self.sampling not in SAMPLINGS:
            raise ValueError(f"{prefix}.sampling must be one of "
                             f"{', '.join(SAMPLINGS)} (got "
                             f"{self.sampling!r})")
        for name in ("gyro_noise_density", "accel_noise_density",
                     "gyro_bias_random_walk", "accel_bias_random_walk"):
            require_nonnegative(f"{prefix}.{name}", getattr(self, name))


class ImuNoise(LeafSystem):
    """Samples the true IMU signals at a fixed rate and adds white noise and
    a random-walk bias (module docstring).

    Input ports: ``gyro_true`` (3), ``accel_true`` (3), ``noise`` (12
    standard normals: gyro white, accel white, gyro bias, accel bias).
    Output ports: ``gyro`` (3), ``accel`` (3), both state-only.

    Discrete state: [gyro sample, accel sample, gyro bias, accel bias];
    with ``sampling: mean`` also continuous state: the integral of the true
    [gyro, accel] since the last sample.
    """

    def __init__(self, config: ImuConfig):
        super().__init__()
        config.validate()
        self._dt = 1.0 / config.rate_hz
        sqrt_dt = np.sqrt(self._dt)
        self._white = np.repeat([config.gyro_noise_density,
                                 config.accel_noise_density], 3) / sqrt_dt
        self._walk = np.repeat([config.gyro_bias_random_walk,
                                config.accel_bias_random_walk], 3) * sqrt_dt
        self._mean = config.sampling == "mean"
        self._gyro_true = self.DeclareVectorInputPort("gyro_true", 3)
        self._accel_true = self.DeclareVectorInputPort("accel_true", 3)
        self._noise = self.DeclareVectorInputPort("noise", 12)
        self._state = self.DeclareDiscreteState(12)
        if self._mean:
            self.DeclareContinuousState(6)
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                self._dt, 0.0, self._sample_mean)
            self.DeclareInitializationUnrestrictedUpdateEvent(
                self._first_sample_mean)
        else:
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._dt, offset_sec=0.0, update=self._sample)
            # The first reading is taken at initialization, so the outputs
            # hold a real sample (not zeros) from the start.
            self.DeclareInitializationDiscreteUpdateEvent(
                update=self._first_sample)
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "gyro", 3, lambda c, out: out.SetFromVector(
                c.get_discrete_state(self._state).value()[0:3]),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "accel", 3, lambda c, out: out.SetFromVector(
                c.get_discrete_state(self._state).value()[3:6]),
            prerequisites_of_calc=ticket)

    @property
    def period(self):
        """The sample period Δt in seconds."""
        return self._dt

    def _truth(self, context):
        return np.concatenate([self._gyro_true.Eval(context),
                               self._accel_true.Eval(context)])

    def _reading(self, context, truth, advance_bias):
        """[reading (6), bias (6)] from the true signal ``truth``."""
        x = context.get_discrete_state(self._state).value()
        w = self._noise.Eval(context)
        bias = x[6:12]
        reading = truth + bias + self._white * w[0:6]
        if advance_bias:
            bias = bias + self._walk * w[6:12]
        return np.concatenate([reading, bias])

    def _sample(self, context, discrete_state, advance_bias=True):
        discrete_state.set_value(self._state, self._reading(
            context, self._truth(context), advance_bias))

    def _first_sample(self, context, discrete_state):
        self._sample(context, discrete_state, advance_bias=False)

    def DoCalcTimeDerivatives(self, context, derivatives):
        if self._mean:  # (``point`` has no continuous state)
            derivatives.get_mutable_vector().SetFromVector(
                self._truth(context))

    def _sample_mean(self, context, state):
        mean = context.get_continuous_state_vector().CopyToVector() / self._dt
        state.get_mutable_discrete_state(self._state).SetFromVector(
            self._reading(context, mean, advance_bias=True))
        state.get_mutable_continuous_state().SetFromVector(np.zeros(6))

    def _first_sample_mean(self, context, state):
        # No interval yet: the instant's value.
        state.get_mutable_discrete_state(self._state).SetFromVector(
            self._reading(context, self._truth(context), advance_bias=False))
        state.get_mutable_continuous_state().SetFromVector(np.zeros(6))


class Imu(Diagram):
    """The IMU block, wired like Drake's own sensors.

    Input ports (connect to the plant's ports of the same meaning):
    ``body_poses``, ``body_spatial_velocities``,
    ``body_spatial_accelerations``. Output ports: ``gyro``, ``accel``.

    Args:
        plant: the finalized MultibodyPlant (for gravity).
        frame: the IMU frame S (a frame of the plant).
        config: noise and rate; ``config.ideal`` bypasses the noise model.
    """

    def __init__(self, plant, frame, config: ImuConfig):
        super().__init__()
        config.validate()
        builder = DiagramBuilder()
        body = frame.body()
        X_BS = frame.GetFixedPoseInBodyFrame()
        gravity = plant.gravity_field().gravity_vector()
        gyro = builder.AddNamedSystem("gyroscope", Gyroscope(body, X_BS))
        accel = builder.AddNamedSystem(
            "accelerometer", Accelerometer(body, X_BS, gravity))
        builder.ExportInput(gyro.get_body_poses_input_port(), "body_poses")
        builder.ConnectInput("body_poses", accel.get_body_poses_input_port())
        builder.ExportInput(gyro.get_body_velocities_input_port(),
                            "body_spatial_velocities")
        builder.ConnectInput("body_spatial_velocities",
                             accel.get_body_velocities_input_port())
        builder.ExportInput(accel.get_body_accelerations_input_port(),
                            "body_spatial_accelerations")
        if config.ideal:
            builder.ExportOutput(gyro.get_measurement_output_port(), "gyro")
            builder.ExportOutput(accel.get_measurement_output_port(), "accel")
        else:
            noise = builder.AddNamedSystem("imu_noise", ImuNoise(config))
            source = builder.AddNamedSystem(
                "imu_noise_source",
                RandomSource(RandomDistribution.kGaussian, 12, noise.period))
            builder.Connect(gyro.get_measurement_output_port(),
                            noise.GetInputPort("gyro_true"))
            builder.Connect(accel.get_measurement_output_port(),
                            noise.GetInputPort("accel_true"))
            builder.Connect(source.get_output_port(),
                            noise.GetInputPort("noise"))
            builder.ExportOutput(noise.GetOutputPort("gyro"), "gyro")
            builder.ExportOutput(noise.GetOutputPort("accel"), "accel")
        builder.BuildInto(self)


def add_imu(builder, plant, frame, config: ImuConfig, name="imu"):
    """Adds an Imu on ``frame`` to ``builder`` and wires it to ``plant``."""
    imu = builder.AddNamedSystem(name, Imu(plant, frame, config))
    builder.Connect(plant.get_body_poses_output_port(),
                    imu.GetInputPort("body_poses"))
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    imu.GetInputPort("body_spatial_velocities"))
    builder.Connect(plant.get_body_spatial_accelerations_output_port(),
                    imu.GetInputPort("body_spatial_accelerations"))
    return imu
