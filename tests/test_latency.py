"""Late frames (docs/math.md §2.7): the FrameDelay block, the IMU
replay of the hybrid observer's two forms against the prescribed
motion's exact increments, the capture-time jump against carrying the
estimate back and forth by hand, the EKF's rollback against the same
filter given the frames at once, and the one-line errors of
``stereo.latency_s``."""

import math

import numpy as np
import pytest
import rigid_body_truth as rb
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from drake_vio.lie import project_to_so3, rodrigues
from drake_vio.observer import invariant_ekf as ekf
from drake_vio.observer import kernel, reference, replay
from drake_vio.observer.ekf_system import InvariantEkfObserver
from drake_vio.observer.gains import landmark_geometry
from drake_vio.observer.sampled import SampledHybridObserver
from drake_vio.observer.system import HybridObserver, ObserverConfig
from drake_vio.scenario import load_scenario
from drake_vio.sensors.frame_delay import PORTS, FrameDelay
from drake_vio.validation import ScenarioError

RATE = 30.0
T = 1.0 / RATE
N = len(rb.LANDMARKS_6_1)


class _Frames(LeafSystem):
    """A frame source at ``RATE``: landmarks (3n) = the capture time,
    valid, capture time, covariance; frames stop at ``last`` (the held
    frame stays)."""

    def __init__(self, n, last=math.inf):
        super().__init__()
        self._n, self._last = n, last
        self._state = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(T, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        size = {"landmarks": 3 * n, "landmark_valid": n,
                "capture_time": 1, "landmark_covariance": 9 * n}
        for name in PORTS:
            self.DeclareVectorOutputPort(
                name, size[name], self._calc(name, size[name]),
                prerequisites_of_calc={self.all_state_ticket()})

    def _update(self, context, state):
        t = context.get_time()
        if t <= self._last + 1e-12:
            state.get_mutable_vector(self._state).SetAtIndex(0, t)

    def _calc(self, name, size):
        def calc(context, out):
            t_c = context.get_discrete_state(self._state).value()[0]
            out.SetFromVector(np.full(size, 1.0 if name == "landmark_valid"
                                      else 0.0 if name ==
                                      "landmark_covariance" else t_c))
        return calc


@pytest.mark.parametrize("latency", [0.01, 0.05, T, 0.08, 0.12])
def test_a_frame_arrives_latency_after_its_capture_stamped_with_it(latency):
    """Each frame taken at k·T is out at k·T + L, not before, with its
    capture time and data; latencies beyond a frame period queue."""
    builder = DiagramBuilder()
    source = builder.AddSystem(_Frames(2))
    delay = builder.AddSystem(FrameDelay(2, RATE, latency))
    for port in PORTS:
        builder.Connect(source.GetOutputPort(port), delay.GetInputPort(port))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = delay.GetMyContextFromRoot(simulator.get_context())
    for t in np.arange(0.0, 0.6, 0.0037):
        simulator.AdvanceTo(t)
        t_c = delay.GetOutputPort("capture_time").Eval(context)[0]
        newest = math.floor((t - latency) / T + 1e-9) * T
        if newest < 0:
            assert t_c == -math.inf
            continue
        assert math.isclose(t_c, newest, abs_tol=1e-9), (t, t_c, newest)
        assert np.all(delay.GetOutputPort("landmarks").Eval(context) == t_c)
        assert len(delay.queued(context)) <= math.ceil(latency * RATE) + 1


@pytest.mark.parametrize("text, field", [
    ("stereo: {latency_s: -0.01}", "stereo.latency_s"),
    ("stereo: {latency_s: .nan}", "stereo.latency_s"),
    ("stereo: {latency_s: 5.0}", "stereo.latency_s"),
    ("stereo: {latency_s: 0.05, ideal: true, rate_hz: 0}",
     "stereo.latency_s"),
    ("stereo: {visibility: tags}", "stereo.visibility"),
    ("stereo: {tag_size_m: 0}", "stereo.tag_size_m"),
    ("stereo: {tag_size_m: .nan}", "stereo.tag_size_m"),
    ("observer: {replay_imu: 1}", "observer.replay_imu"),
])
def test_bad_latency_and_tag_fields_end_in_one_line_naming_them(text,
                                                                field):
    with pytest.raises(ScenarioError) as error:
        load_scenario(name="realistic", text=text)
    message = str(error.value)
    assert "\n" not in message and field in message, message


# --------------------------------------------------- the IMU replayed


def _exact_increments(t_c, t):
    """Γ(t_c → t) of the prescribed motion: ΔR = R(t_c)ᵀR(t),
    Δv = R(t_c)ᵀ(v(t) − v(t_c) − gτ),
    Δp = R(t_c)ᵀ(p(t) − p(t_c) − v(t_c)τ − ½gτ²)."""
    R0, p0, v0, _ = rb.pose(t_c)
    R1, p1, v1, _ = rb.pose(t)
    tau, g = t - t_c, rb.GRAVITY
    return (R0.T @ R1, R0.T @ (v1 - v0 - g * tau),
            R0.T @ (p1 - p0 - v0 * tau - 0.5 * g * tau * tau))


def _connect_late(builder, truth, observer, latency):
    """Wires ``observer`` (in ``builder`` already) to ``truth``: the IMU at
    once, the frames through a FrameDelay of ``latency`` with zero
    covariances. Returns the zero-covariance source."""
    delay = builder.AddNamedSystem("delay", FrameDelay(N, RATE, latency))
    zeros = builder.AddSystem(ConstantVectorSource(np.zeros(9 * N)))
    for port in PORTS[:3]:
        builder.Connect(truth.GetOutputPort(port), delay.GetInputPort(port))
    builder.Connect(zeros.get_output_port(),
                    delay.GetInputPort("landmark_covariance"))
    for port in ("gyro", "accel"):
        builder.Connect(truth.GetOutputPort(port),
                        observer.GetInputPort(port))
    for port in PORTS:
        builder.Connect(delay.GetOutputPort(port),
                        observer.GetInputPort(port))
    return zeros


def _delayed_loop(observer, latency):
    builder = DiagramBuilder()
    truth = builder.AddNamedSystem("truth", rb.RigidBodyTruth(
        rb.LANDMARKS_6_1, RATE))
    builder.AddNamedSystem("observer", observer)
    _connect_late(builder, truth, observer, latency)
    return builder.Build()


def _increment_errors(make, latency=0.08):
    """Max over pickups of |Δv − exact| and |ΔR − exact| of the observer
    ``make(config)`` with and without the replay, just after each pickup
    of a frame delayed by ``latency``."""
    out = {}
    for replay_imu in (True, False):
        observer = make(ObserverConfig(replay_imu=replay_imu))
        diagram = _delayed_loop(observer, latency)
        simulator = Simulator(diagram)
        context = observer.GetMyContextFromRoot(simulator.get_context())
        errors = []
        for k in range(3, 12):
            t = k * T + latency + 0.003
            simulator.AdvanceTo(t)
            t_c = float(observer.GetInputPort("capture_time")
                        .Eval(context)[0])
            if isinstance(observer, SampledHybridObserver):
                t_k, _, _, _, D, dv, _ = observer.get_sampled_state(context)
            else:
                x = context.get_continuous_state_vector().CopyToVector()
                t_k, D, dv = t, kernel.rotation(x[10:14].tolist()), x[14:17]
            R_e, v_e, _ = _exact_increments(t_c, t_k)
            errors.append((np.abs(np.asarray(dv) - v_e).max(),
                           np.abs(np.reshape(D, (3, 3)) - R_e).max()))
        out[replay_imu] = np.max(errors, axis=0)
    return out


def test_the_continuous_observer_replays_the_imu_from_the_capture():
    """80 ms late frames: the increments the held frame is moved with are
    the motion's own to integration accuracy with the replay, and off by
    the change of ω, a over the latency without it."""
    errors = _increment_errors(lambda config: HybridObserver(
        rb.LANDMARKS_6_1, rb.GRAVITY, config, frame_rate_hz=RATE,
        frame_latency_s=0.08))
    assert errors[True][0] < 1e-4 and errors[True][1] < 1e-5, errors
    assert errors[False][0] > 30 * errors[True][0], errors


@pytest.mark.slow
def test_the_sampled_observer_replays_its_steps_from_the_capture():
    """The same for the sampled form's buffer of readings (a 1 kHz
    sampling of the continuous motion: first-order in the period)."""
    errors = _increment_errors(lambda config: SampledHybridObserver(
        rb.LANDMARKS_6_1, rb.GRAVITY, config, frame_rate_hz=RATE,
        imu_period=1e-3, frame_latency_s=0.08))
    assert errors[True][0] < 2e-3, errors
    assert errors[False][0] > 5 * errors[True][0], errors


def test_a_chain_of_re_expressed_snapshots_keeps_its_accuracy():
    """Each pickup re-expresses the buffer from the new capture: 200
    frames in a row stay within rounding of the increments integrated
    from scratch (an unorthonormalised chain grows its rounding
    geometrically, ~1.6× a frame)."""
    h, latency = 1e-3, 0.08
    readings = [((0.3 * math.sin(0.01 * k), 0.2, -0.1),
                 (9.8, 0.5 * math.sin(0.003 * k), 0.1)) for k in range(7000)]
    integral = [replay.IDENTITY]
    for gyro, accel in readings:
        integral.append(kernel.increment_step(
            *integral[-1], kernel.imu_factor(gyro, accel, h), h))
    state, snapshots = replay.IDENTITY, ()
    captures = {round(j * T / h) for j in range(200)}
    pickups = {round((j * T + latency) / h): round(j * T / h) * h
               for j in range(199)}
    worst = 0.0
    for k, (gyro, accel) in enumerate(readings):
        t = k * h
        if k in pickups:
            t_c = pickups[k]
            base = replay.snapshot_at(snapshots, t_c)
            state = replay.relative_increments(base[1], state, t - t_c)
            snapshots = replay.restart_snapshots(snapshots, t_c)
            exact = replay.relative_increments(
                integral[round(t_c / h)], integral[k], t - t_c)
            worst = max(worst, abs(state[1][0] - exact[1][0]))
        if k in captures and replay.snapshot_at(snapshots, t) is None:
            snapshots = replay.trimmed(snapshots + ((t, state),),
                                       t - (latency + 2 * T))
        state = kernel.increment_step(*state, kernel.imu_factor(
            gyro, accel, h), h)
    assert worst < 1e-9, worst


def test_the_buffered_steps_replay_as_the_steps_themselves():
    """``replayed_increments`` over whole steps is the product of the
    steps, and a partial first step starts at the capture."""
    rng = np.random.default_rng(3)
    steps = tuple((0.005 * k, 0.005, tuple(rng.normal(size=3)),
                   tuple(rng.normal(size=3) + (0, 0, 9.8)))
                  for k in range(20))
    direct = replay.IDENTITY
    for _, dt, gyro, accel in steps[4:]:
        direct = kernel.increment_step(*direct, kernel.imu_factor(
            gyro, accel, dt), dt)
    got = replay.replayed_increments(steps, 0.02, 0.1)
    for a, b in zip(got, direct, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)
    half = replay.replayed_increments(steps, 0.0225, 0.03)
    first = kernel.increment_step(*replay.IDENTITY, kernel.imu_factor(
        *steps[4][2:], 0.0025), 0.0025)
    whole = kernel.increment_step(*first, kernel.imu_factor(
        *steps[5][2:], 0.005), 0.005)
    for a, b in zip(half, whole, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)
    assert replay.replayed_increments(steps, -0.01, 0.1) is None


def test_the_capture_time_jump_is_the_jump_carried_back_and_forth():
    """X̂ carried back τ by the increments Γ (the IMU's motion), jumped
    (``reference.jump``), carried forward: ``capture_time_jump``; at
    τ = 0 it is the jump itself."""
    rng = np.random.default_rng(5)
    geometry = landmark_geometry(rb.LANDMARKS_6_1, np.ones(N, bool),
                                 ObserverConfig())
    g = rb.GRAVITY
    R = rodrigues(2.5, [0.3, -0.5, 0.8] / np.linalg.norm([0.3, -0.5, 0.8]))
    v, p = rng.normal(size=3), rng.normal(size=3)
    tau = 0.09
    dR = project_to_so3(rodrigues(0.2, [0, 0, 1]))
    dv, dp = rng.normal(size=3), rng.normal(size=3)

    def forward(R0, v0, p0):  # X(t_c) → X(t) by Γ and gravity
        return (R0 @ dR, v0 + g * tau + R0 @ dv,
                p0 + v0 * tau + 0.5 * g * tau ** 2 + R0 @ dp)

    R_c = R @ dR.T
    v_c = v - g * tau - R_c @ dv
    p_c = p - v_c * tau - 0.5 * g * tau ** 2 - R_c @ dp
    np.testing.assert_allclose(forward(R_c, v_c, p_c)[2], p, atol=1e-12)
    for q in range(3):
        expected = forward(*reference.jump(R_c, v_c, p_c, q, geometry))
        got = replay.capture_time_jump(R, v, p, q, geometry, tau, g)
        for a, b in zip(got, expected, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-9)
        at_once = reference.jump(R, v, p, q, geometry)
        for a, b in zip(replay.capture_time_jump(R, v, p, q, geometry, 0.0,
                                                 g), at_once, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-12)


def test_a_late_innovation_is_the_correction_at_capture_carried_forward():
    """A world-frame correction ε(δ, Δ_v, Δ_p) applied to X̂(t_c) and
    carried to t by the IMU's increments and gravity moves X̂(t) by
    ε times ``kernel.carried_innovation``'s (δ, Δ_v', Δ_p') acting at t
    (δ×v̂ + Δ_v', δ×p̂ + Δ_p'), to first order in ε; the continuous
    flow's extra terms at that age are the same difference."""
    rng = np.random.default_rng(11)
    g = rb.GRAVITY
    tau = 0.097
    R_c = rodrigues(1.1, np.array([0.2, 0.9, -0.4]) / np.linalg.norm(
        [0.2, 0.9, -0.4]))
    v_c, p_c = rng.normal(size=3), rng.normal(size=3)
    dR = project_to_so3(rodrigues(0.3, [0.6, 0.0, 0.8]))
    dv, dp = rng.normal(size=3), rng.normal(size=3)

    def forward(R0, v0, p0):  # X(t_c) → X(t) by Γ and gravity
        return (R0 @ dR, v0 + g * tau + R0 @ dv,
                p0 + v0 * tau + 0.5 * g * tau ** 2 + R0 @ dp)

    delta = tuple(tuple(rng.normal(size=3)) for _ in range(3))
    d_R, d_v, d_p = (np.array(d) for d in delta)
    R, v, p = forward(R_c, v_c, p_c)
    eps = 1e-6
    R_eps = rodrigues(eps * np.linalg.norm(d_R), d_R / np.linalg.norm(d_R))
    R1, v1, p1 = forward(R_eps @ R_c, R_eps @ v_c + eps * d_v,
                         R_eps @ p_c + eps * d_p)
    carried = [np.array(c) for c in kernel.carried_innovation(
        delta, tuple(g), tau)]
    np.testing.assert_allclose(carried[0], d_R)
    np.testing.assert_allclose((v1 - v) / eps,
                               np.cross(d_R, v) + carried[1], atol=1e-5)
    np.testing.assert_allclose((p1 - p) / eps,
                               np.cross(d_R, p) + carried[2], atol=1e-5)
    # Not the correction at t: the carry moves position by τΔ_v and more.
    assert np.linalg.norm(carried[2] - d_p) > 0.05
    # The flow at that age adds exactly the carried terms.
    geometry = landmark_geometry(rb.LANDMARKS_6_1, np.ones(N, bool),
                                 ObserverConfig())
    C = tuple(project_to_so3(rodrigues(0.1, [0, 1, 0])).ravel())
    s = tuple(rng.normal(size=3))
    # R̂ = I (the unit quaternion), v̂, p̂ = v, p; Γ = identity.
    x = ([1.0, 0.0, 0.0, 0.0] + list(v) + list(p) + [1.0, 0.0, 0.0, 0.0]
         + [0.0] * 6)
    args = (x, (0.1, 0.2, 0.3), (0.0, 0.0, 9.81), C, s,
            geometry.total_weight, tuple(geometry.centroid), 4.0, 25.0,
            6.0, tuple(g))
    now, late = kernel.flow(*args), kernel.flow(*args, age=tau)
    innovation = kernel.innovation(
        tuple(np.eye(3).ravel()), tuple(p), C, s, geometry.total_weight,
        tuple(geometry.centroid), 4.0, 25.0, 6.0)
    carried = kernel.carried_innovation(innovation, tuple(g), tau)
    np.testing.assert_allclose(np.subtract(late, now)[4:10], np.concatenate(
        [np.subtract(carried[1], innovation[1]),
         np.subtract(carried[2], innovation[2])]), atol=1e-12)
    np.testing.assert_array_equal(np.subtract(late, now)[:4], 0.0)


class _StoppingTruth(rb.RigidBodyTruth):
    """The prescribed motion whose camera stops after ``last``."""

    def __init__(self, landmarks, last):
        super().__init__(landmarks, RATE)
        self._stop = last

    def _capture(self, context):
        return min(super()._capture(context),
                   math.floor(self._stop / T + 1e-9) * T)


@pytest.mark.slow
def test_the_ekf_applies_a_late_frame_where_it_was_taken():
    """The filter given each frame 80 ms late ends where the same filter
    given it at once ends, once both have had every frame: the rollback
    applies it at its capture time and replays the same readings."""
    latency, last, end = 0.08, 0.5, 0.7

    def make(L):
        return InvariantEkfObserver(
            rb.LANDMARKS_6_1, rb.GRAVITY, ObserverConfig(
                ekf=ekf.InvariantEkfConfig(rate_hz=1000.0),
                initial_position=[1.05, 0.02, 1.0]), frame_latency_s=L)

    builder = DiagramBuilder()
    truth = builder.AddNamedSystem("truth", _StoppingTruth(
        rb.LANDMARKS_6_1, last))
    at_once = builder.AddNamedSystem("at_once", make(0.0))
    rb.connect(builder, truth, at_once)
    late = builder.AddNamedSystem("late", make(latency))
    zeros = _connect_late(builder, truth, late, latency)
    builder.Connect(zeros.get_output_port(),
                    at_once.GetInputPort("landmark_covariance"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(end)
    root = simulator.get_context()
    a = at_once.get_filter_state(at_once.GetMyContextFromRoot(root))
    b = late.get_filter_state(late.GetMyContextFromRoot(root))
    for x, y in zip((a[0], a[1], a[2], a[4]), (b[0], b[1], b[2], b[4]),
                    strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-12)
    # (and the frames did move it: without the rollback it ends elsewhere)
    assert np.linalg.norm(a[2] - np.asarray([1.05, 0.02, 1.0])) > 1e-3


@pytest.mark.slow
def test_late_noise_free_frames_leave_the_estimate_exact_with_the_replay():
    """The prescribed motion, noise-free frames 80 ms late, from 0.2 rad
    and 6 cm off: with the IMU replayed (and each late innovation applied
    at its capture, so that the estimate carried back to the capture
    follows the on-time observer's dynamics, whose slow pole here is
    −4.8 1/s) the continuous observer is within 0.1 mm from 1.5 s
    (0.07 mm measured); without the buffer the extrapolation over the
    delay leaves 0.3 mm or more (0.9 mm)."""
    worst = {}
    for replay_imu in (True, False):
        observer = HybridObserver(
            rb.LANDMARKS_6_1, rb.GRAVITY, ObserverConfig(
                replay_imu=replay_imu), frame_rate_hz=RATE,
            frame_latency_s=0.08)
        simulator = Simulator(_delayed_loop(observer, 0.08))
        R0, p0, v0, _ = rb.pose(0.0)
        observer.set_estimate(
            observer.GetMyMutableContextFromRoot(
                simulator.get_mutable_context()),
            rodrigues(0.2, [1.0, 0.0, 0.0]).T @ R0, v0 + 0.05,
            p0 + np.array([0.05, -0.03, 0.02]))
        log = rb.error_log(simulator, observer, np.arange(1.5, 2.01, 0.1))
        worst[replay_imu] = log[:, 2].max()
    assert worst[True] < 1e-4 and worst[False] > 3e-4, worst
