"""The frame delay block: a stereo frame captured at t reaches the
estimator at t + L, stamped with its capture time (docs/math.md §2.7).

It sits between a stereo sensor's four outputs (``landmarks``,
``landmark_valid``, ``capture_time``, ``landmark_covariance``) and the
estimator's landmark ports (``observer/ports.py``), whatever the sensor
model. Frames wait in a first-in-first-out queue, so a latency longer
than a frame period works: at most ⌈L·rate⌉ + 1 frames wait at once.
(Drake's ``RgbdSensorAsync`` delays one render by less than a frame
period only, so it is not this block.)

Timing. The sensor captures at k·T (T = 1/rate) and holds each frame
until the next. The block ticks at j·T + δ, δ = L mod T: a tick queues
the held frame if it is new and releases every queued frame captured at
least L ago; its outputs hold the newest released frame. A frame taken
at k·T is therefore released at exactly k·T + L. Before the first
release the outputs are the sensor's empty frame (capture time −∞, no
valid landmark).
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

# The four landmark ports of a stereo sensor and of the estimators.
PORTS = ("landmarks", "landmark_valid", "capture_time",
         "landmark_covariance")
# Slack in "captured at least L ago" for the event times' rounding [A].
_SLACK_S = 1e-9


def _sizes(n):
    return (3 * n, n, 1, 9 * n)


class FrameDelay(LeafSystem):
    """Delays stereo frames by ``latency_s`` (module docstring).

    Input and output ports: ``PORTS``, sized for n landmarks.

    Args:
        num_landmarks: n.
        rate_hz: the sensor's frame rate (> 0).
        latency_s: L > 0.
    """

    def __init__(self, num_landmarks, rate_hz, latency_s):
        super().__init__()
        n = int(num_landmarks)
        if not rate_hz > 0 or not math.isfinite(rate_hz):
            raise ValueError(f"FrameDelay: rate_hz must be positive (got "
                             f"{rate_hz!r})")
        if not latency_s > 0 or not math.isfinite(latency_s):
            raise ValueError(f"FrameDelay: latency_s must be positive "
                             f"(got {latency_s!r})")
        self._latency = float(latency_s)
        sizes = _sizes(n)
        self._inputs = [self.DeclareVectorInputPort(name, size)
                        for name, size in zip(PORTS, sizes, strict=True)]
        self._offsets = np.cumsum((0,) + sizes)
        empty = np.concatenate([np.zeros(4 * n), [-np.inf],
                                np.zeros(9 * n)])
        self._released = self.DeclareDiscreteState(empty)
        # The queue: capture-time-ordered tuple of frames (13n + 1 each).
        self._queue = self.DeclareAbstractState(AbstractValue.Make(()))
        period = 1.0 / rate_hz
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period, math.fmod(self._latency, period), self._tick)
        ticket = {self.discrete_state_ticket(self._released)}
        for k, (name, size) in enumerate(zip(PORTS, sizes, strict=True)):
            self.DeclareVectorOutputPort(
                name, size, self._output(k), prerequisites_of_calc=ticket)

    @property
    def latency_s(self):
        return self._latency

    def _output(self, k):
        start, stop = self._offsets[k], self._offsets[k + 1]

        def calc(context, output):
            output.SetFromVector(
                context.get_discrete_state(self._released).value()[
                    start:stop])
        return calc

    def queued(self, context):
        """The frames waiting in ``context`` (capture times)."""
        return [float(frame[self._offsets[2]])
                for frame in context.get_abstract_state(
                    self._queue).get_value()]

    def _tick(self, context, state):
        queue = list(context.get_abstract_state(self._queue).get_value())
        released = context.get_discrete_state(self._released).value()
        time_index = self._offsets[2]
        t_c = float(self._inputs[2].Eval(context)[0])
        newest = queue[-1][time_index] if queue else released[time_index]
        if math.isfinite(t_c) and t_c > newest:
            queue.append(np.concatenate(
                [port.Eval(context) for port in self._inputs]))
        now = context.get_time()
        out = None
        while queue and queue[0][time_index] + self._latency \
                <= now + _SLACK_S:
            out = queue.pop(0)
        if out is not None:
            state.get_mutable_discrete_state(self._released).SetFromVector(
                out)
        state.get_mutable_abstract_state(self._queue).set_value(
            tuple(queue))
        return EventStatus.Succeeded()


def add_frame_delay(builder, sensor, num_landmarks, config,
                    name="stereo_delay"):
    """Puts a FrameDelay of ``config.latency_s`` (a StereoConfig) after
    ``sensor``'s ``PORTS`` in ``builder``; returns the system whose
    ``PORTS`` the estimator reads: the delay, or ``sensor`` itself for no
    latency (nothing added: the loop stays as it was)."""
    if not config.latency_s > 0:
        return sensor
    delay = builder.AddNamedSystem(name, FrameDelay(
        num_landmarks, config.rate_hz, config.latency_s))
    for port in PORTS:
        builder.Connect(sensor.GetOutputPort(port), delay.GetInputPort(port))
    return delay
