"""The SampledHybridObserver: the exact step of docs/math.md §2.5 at the
IMU's rate, against independent computations and the continuous form."""

import math

import numpy as np
import pytest
import rigid_body_truth as rb
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_vio.lie import (
    expm_se23,
    hat,
    project_to_so3,
    rodrigues,
    rotation_angle,
    so3_exp,
)
from drake_vio.observer import kernel, reference
from drake_vio.observer.gains import ObserverGains, landmark_geometry
from drake_vio.observer.invariant_ekf import carry_floats
from drake_vio.observer.sampled import (
    SampledHybridObserver,
    stability_margins,
)
from drake_vio.observer.system import ObserverConfig

DT = 0.005  # the realistic scenario's 200 Hz IMU
GEOMETRY = landmark_geometry(rb.LANDMARKS_6_1, [1] * 4,
                             ObserverGains(landmark_weight=0.25))


def _observer(imu_period=DT, pickup_s=1e-6, jumps=True, **kwargs):
    return SampledHybridObserver(
        rb.LANDMARKS_6_1, rb.GRAVITY,
        ObserverConfig(landmark_weight=0.25, **kwargs),
        imu_period=imu_period, pickup_s=pickup_s, jumps=jumps)


def _fixed(observer, y, valid=None, gyro=(0.3, -0.2, 0.5),
           accel=(0.4, 0.1, 9.6), capture_time=0.0):
    """A simulator of the observer alone on constant inputs."""
    simulator = Simulator(observer)
    context = simulator.get_mutable_context()
    n = observer.num_landmarks
    observer.GetInputPort("gyro").FixValue(context, np.array(gyro, float))
    observer.GetInputPort("accel").FixValue(context, np.array(accel, float))
    observer.GetInputPort("landmarks").FixValue(context, np.ravel(y))
    observer.GetInputPort("landmark_valid").FixValue(
        context, np.ones(n) if valid is None else np.asarray(valid, float))
    observer.GetInputPort("capture_time").FixValue(context, [capture_time])
    return simulator, context


def _taylor_expm(W, terms=30, squarings=8):
    """exp(W) by its Taylor series after scaling by 2^-squarings, then
    squaring: independent of ``lie``'s closed forms."""
    A = np.asarray(W, dtype=float) / 2.0**squarings
    out, term = np.eye(len(A)), np.eye(len(A))
    for k in range(1, terms):
        term = term @ A / k
        out = out + term
    for _ in range(squarings):
        out = out @ out
    return out


def test_one_tick_is_the_exact_step():
    """After the tick that covers [0, dt]: X̂⁺ = exp(dt(G + Δ)) X̂ exp(dt U)
    with Δ formed from the residuals e_i of the raw landmarks (docs/math.md
    §2.3: Δ_R = k_R skew(Σ k_i e_i o_iᵀ), ē = Σ k_i e_i) and a Taylor
    series exponential; the residual output is that of the frame moved to
    dt by the increments, at X̂⁺."""
    R_true, p_true = rodrigues(0.4, [0.2, 0.5, 1.0]), np.array([0.3, -0.2,
                                                                0.8])
    y = (rb.LANDMARKS_6_1 - p_true) @ R_true
    observer = _observer()
    gyro, accel = np.array([0.3, -0.2, 0.5]), np.array([0.4, 0.1, 9.6])
    simulator, context = _fixed(observer, y, gyro=gyro, accel=accel)
    R0 = rodrigues(np.radians(10.0), [1.0, -1.0, 0.5]) @ R_true
    v0, p0 = np.array([0.05, -0.1, 0.02]), p_true + [0.05, -0.03, 0.04]
    observer.set_estimate(context, R0, v0, p0)
    simulator.AdvanceTo(DT + 2e-6)  # ticks at 1 µs (pickup) and dt + 1 µs
    t_k, R, v, p, dR, dv, dp = observer.get_sampled_state(context)
    assert t_k == pytest.approx(DT, abs=1e-12)

    k = 0.25
    p_c = rb.LANDMARKS_6_1.mean(axis=0)
    e = rb.LANDMARKS_6_1 - p0 - y @ R0.T
    A1 = k * e.T @ (rb.LANDMARKS_6_1 - p_c)
    delta_R = 9.81**2 * 0.5 * (A1 - A1.T)
    e_bar = k * e.sum(axis=0)
    delta = np.zeros((5, 5))
    delta[:3, :3] = delta_R
    delta[:3, 3] = 25.0 * e_bar
    delta[:3, 4] = 6.0 * e_bar - delta_R @ p_c
    G, U = np.zeros((5, 5)), np.zeros((5, 5))
    G[:3, 3], G[3, 4] = rb.GRAVITY, -1.0
    U[:3, :3], U[:3, 3], U[3, 4] = hat(gyro), accel, 1.0
    X = np.eye(5)
    X[:3, :3], X[:3, 3], X[:3, 4] = R0, v0, p0
    right = _taylor_expm(DT * U)
    X = _taylor_expm(DT * (G + delta)) @ X @ right
    np.testing.assert_allclose(R, project_to_so3(X[:3, :3]), atol=1e-12)
    np.testing.assert_allclose(v, X[:3, 3], atol=1e-12)
    np.testing.assert_allclose(p, X[:3, 4], atol=1e-12)
    # The increments from the capture at 0: exp(dt U).
    np.testing.assert_allclose(dR, right[:3, :3], atol=1e-14)
    np.testing.assert_allclose(dv, right[:3, 3], atol=1e-14)
    np.testing.assert_allclose(dp, right[:3, 4], atol=1e-14)
    # The residual: the frame moved to dt, at the new estimate.
    y_now = reference.predict_measurements(y, DT, dR, dv, dp, R, v,
                                           rb.GRAVITY)
    expected = reference.landmark_residual(R, p, y_now, GEOMETRY)
    assert observer.GetOutputPort("residual").Eval(context)[0] == \
        pytest.approx(expected, rel=1e-12)
    assert expected > 1e-3  # the estimate is still off: a real check
    # The normalized residual (covariance unconnected: the floor σ₀ alone):
    # Σ‖e_i‖² / (3 m σ₀²) of the same moved frame.
    e_now = rb.LANDMARKS_6_1 - p - y_now @ R.T
    sigma0 = ObserverConfig().residual_floor_m
    assert observer.GetOutputPort("normalized_residual").Eval(context)[0] \
        == pytest.approx(np.sum(e_now**2) / (3 * 4 * sigma0**2), rel=1e-9)
    np.testing.assert_array_equal(
        observer.GetOutputPort("mode").Eval(context), [0, 0, 0])
    # Between ticks the estimate is carried on the IMU alone.
    R_now, v_now, p_now = observer.get_estimate(context)
    R_c, v_c, p_c = carry_floats(tuple(R.ravel()), tuple(v), tuple(p),
                                 tuple(gyro), tuple(accel),
                                 tuple(rb.GRAVITY), 2e-6)
    np.testing.assert_allclose(R_now.ravel(), R_c, atol=1e-15)
    np.testing.assert_allclose(p_now, p_c, atol=1e-15)


def _rk4_increments(gyro, accel, T, steps):
    """(ΔR, Δv, Δp) by RK4 on dΔR/dt = ΔR hat(ω), dΔv/dt = ΔR a,
    dΔp/dt = Δv from (I, 0, 0)."""
    W = hat(gyro)

    def f(state):
        D, dv = state[0], state[1]
        return (D @ W, D @ accel, dv)

    state = (np.eye(3), np.zeros(3), np.zeros(3))
    h = T / steps
    for _ in range(steps):
        k1 = f(state)
        k2 = f(tuple(s + 0.5 * h * k for s, k in zip(state, k1, strict=True)))
        k3 = f(tuple(s + 0.5 * h * k for s, k in zip(state, k2, strict=True)))
        k4 = f(tuple(s + h * k for s, k in zip(state, k3, strict=True)))
        state = tuple(s + h / 6.0 * (a + 2 * b + 2 * c + d) for s, a, b, c, d
                      in zip(state, k1, k2, k3, k4, strict=True))
    return state


def test_increments_after_n_ticks_are_the_preintegration():
    """Constant ω, a, no valid landmarks: after N ticks the increments
    equal a fine RK4 integration, and the IMU-only estimate the closed
    form exp(T G) X̂ exp(T U) over T = N dt."""
    gyro, accel = np.array([0.9, -0.4, 1.3]), np.array([0.7, -0.5, 9.9])
    observer = _observer()
    y = rb.measurements(0.0, rb.LANDMARKS_6_1)
    simulator, context = _fixed(observer, y, valid=[0, 0, 0, 0],
                                gyro=gyro, accel=accel)
    R0, v0, p0 = rodrigues(0.3, [1, 2, 3]), np.array([0.1, 0.2, -0.3]), \
        np.array([1.0, -2.0, 0.5])
    observer.set_estimate(context, R0, v0, p0)
    N = 200
    simulator.AdvanceTo(N * DT + 2e-6)
    t_k, R, v, p, dR, dv, dp = observer.get_sampled_state(context)
    assert t_k == pytest.approx(N * DT, abs=1e-9)
    T = t_k
    D_ref, dv_ref, dp_ref = _rk4_increments(gyro, accel, T, 4000)
    np.testing.assert_allclose(dR, D_ref, atol=1e-10)
    np.testing.assert_allclose(dv, dv_ref, atol=1e-10)
    np.testing.assert_allclose(dp, dp_ref, atol=1e-10)
    np.testing.assert_allclose(dR, so3_exp(gyro * T), atol=1e-12)
    R_c, v_c, p_c = carry_floats(tuple(R0.ravel()), tuple(v0), tuple(p0),
                                 tuple(gyro), tuple(accel),
                                 tuple(rb.GRAVITY), T)
    np.testing.assert_allclose(R.ravel(), R_c, atol=1e-12)
    np.testing.assert_allclose(v, v_c, atol=1e-10)
    np.testing.assert_allclose(p, p_c, atol=1e-10)
    assert observer.GetOutputPort("degraded").Eval(context)[0] == 1.0
    assert math.isinf(observer.GetOutputPort("residual").Eval(context)[0])


@pytest.mark.parametrize("scale", [0.0, 1e-5, 0.01, 0.3, 3.0])
def test_the_float_step_is_the_reference_step(scale):
    """kernel.innovation / imu_factor / exact_step / increment_step against
    reference.innovation / exact_step / increment_step (numpy, lie)."""
    rng = np.random.default_rng(int(scale * 1e5) + 3)
    R = rodrigues(2.0, rng.normal(size=3))
    v, p = rng.normal(size=3), rng.normal(size=3)
    gyro, accel = scale * rng.normal(size=3), rng.normal(size=3)
    y = (rb.LANDMARKS_6_1 - rng.normal(size=3)) @ rodrigues(
        0.5, rng.normal(size=3))
    stats = reference.frame_statistics(y, GEOMETRY)
    k_R = 40.0 * scale + 1.0
    delta = reference.innovation(R, p, stats, GEOMETRY, k_R, 25.0, 6.0)
    floats = kernel.innovation(
        tuple(R.ravel()), tuple(p), tuple(stats.C.ravel()), tuple(stats.s),
        GEOMETRY.total_weight, tuple(GEOMETRY.centroid), k_R, 25.0, 6.0)
    np.testing.assert_allclose(hat(floats[0]), delta[:3, :3], atol=1e-13)
    np.testing.assert_allclose(floats[1], delta[:3, 3], atol=1e-13)
    np.testing.assert_allclose(floats[2], delta[:3, 4], atol=1e-13)
    factor = kernel.imu_factor(tuple(gyro), tuple(accel), DT)
    R1, v1, p1 = reference.exact_step(R, v, p, gyro, accel, delta,
                                      rb.GRAVITY, DT)
    R2, v2, p2 = kernel.exact_step(tuple(R.ravel()), tuple(v), tuple(p),
                                   factor, floats, tuple(rb.GRAVITY), DT)
    np.testing.assert_allclose(np.reshape(R2, (3, 3)), R1, atol=1e-14)
    np.testing.assert_allclose(v2, v1, atol=1e-13)
    np.testing.assert_allclose(p2, p1, atol=1e-13)
    D1, dv1, dp1 = reference.increment_step(R, v, p, gyro, accel, DT)
    D2, dv2, dp2 = kernel.increment_step(tuple(R.ravel()), tuple(v),
                                         tuple(p), factor, DT)
    np.testing.assert_allclose(np.reshape(D2, (3, 3)), D1, atol=1e-14)
    np.testing.assert_allclose(dv2, dv1, atol=1e-14)
    np.testing.assert_allclose(dp2, dp1, atol=1e-14)
    W = np.zeros((5, 5))
    W[:3, :3], W[:3, 3], W[:3, 4], W[3, 4] = hat(gyro), accel, v, -0.7
    R3, a3, b3 = kernel.expm_se23(tuple(gyro), tuple(accel), tuple(v), -0.7)
    E = expm_se23(W)
    np.testing.assert_allclose(np.reshape(R3, (3, 3)), E[:3, :3],
                               atol=1e-15)
    np.testing.assert_allclose(a3, E[:3, 3], atol=1e-14)
    np.testing.assert_allclose(b3, E[:3, 4], atol=1e-14)


def _run(R_err, duration=3.0, v_hat=(0.0, 0.0, 0.0), **kwargs):
    """The observer on the prescribed motion with 30 Hz held frames, from
    R̃(0) = R_err; returns the error log and the mode output."""
    observer = _observer(**kwargs)
    diagram, _, observer = rb.build(observer, rb.LANDMARKS_6_1, 30.0)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    R0, _, _, _ = rb.pose(0.0)
    observer.set_estimate(observer.GetMyMutableContextFromRoot(context),
                          R_err.T @ R0, np.array(v_hat), np.zeros(3))
    log = rb.error_log(simulator, observer,
                       np.arange(0.01, duration + 1e-9, 0.01))
    mode = observer.GetOutputPort("mode").Eval(
        observer.GetMyContextFromRoot(context))
    return log, mode


AXES = [("u1", GEOMETRY.eigenvectors[:, 0]),
        ("u3", GEOMETRY.eigenvectors[:, 2]),
        ("random", np.array([0.3, -0.8, 0.52]))]


@pytest.mark.parametrize("name, axis", AXES)
def test_from_180_degrees_the_sampled_observer_jumps(name, axis):
    """docs/math.md §6.1 on the sampled form: one jump, decided at the
    first sample and counted in ``mode``, then convergence."""
    log, mode = _run(rodrigues(np.pi, axis))
    t, att, pos = log.T
    assert mode[0] == 1
    if name.startswith("u"):
        assert mode[1] == int(name[1])
    assert att[0] < 170.0
    late = t > 0.5
    assert att[late].max() < 1.0
    assert pos[t > 2.5].max() < 0.01


def test_flow_only_does_not_jump():
    log, mode = _run(rodrigues(np.pi, GEOMETRY.eigenvectors[:, 2]),
                     duration=0.2, jumps=False)
    assert mode[0] == 0
    # The π-sphere is invariant under the flow: it leaves by round-off
    # and prediction error only, while the hybrid form leaves at once.
    assert log[log[:, 0] <= 0.05, 1].min() > 179.0


def _attitude_error_after(k_R, steps=60):
    """|R̃| after ``steps`` float steps at rest from a 1 mrad error about
    u1, the eigenvector of the fastest attitude rate (k_R/2)(λ2 + λ3)."""
    R_true, p_true = np.eye(3), np.array([0.0, 0.0, 1.0])
    y = (rb.LANDMARKS_6_1 - p_true) @ R_true
    stats = reference.frame_statistics(y, GEOMETRY)
    C, s = tuple(stats.C.ravel()), tuple(stats.s)
    R = tuple(rodrigues(1e-3, GEOMETRY.eigenvectors[:, 0]).ravel())
    v, p = (0.0, 0.0, 0.0), tuple(p_true)
    factor = kernel.imu_factor((0.0, 0.0, 0.0), (0.0, 0.0, 9.81), DT)
    for _ in range(steps):
        delta = kernel.innovation(R, p, C, s, GEOMETRY.total_weight,
                                  tuple(GEOMETRY.centroid), k_R, 25.0, 6.0)
        R, v, p = kernel.exact_step(R, v, p, factor, delta,
                                    tuple(rb.GRAVITY), DT)
    return rotation_angle(np.reshape(R, (3, 3)))


def test_the_attitude_stability_bound_is_sharp():
    """dt (k_R/2)(λ2 + λ3) < 2 (docs/math.md §2.5): just below it the
    error decays, just above it grows."""
    lam = np.sort(GEOMETRY.eigenvalues)
    k_bound = 4.0 / (DT * (lam[1] + lam[2]))
    assert stability_margins(GEOMETRY, k_bound, 25.0, 6.0, DT)["k_R"] == \
        pytest.approx(2.0)
    assert _attitude_error_after(0.95 * k_bound) < 1e-4
    assert _attitude_error_after(1.05 * k_bound) > 1e-3


@pytest.mark.parametrize("kwargs, field", [
    ({"k_R": 400.0, "imu_period": 0.05}, "observer.k_R"),
    ({"schedule": {"k_R": 2000.0}}, "observer.schedule.k_R"),
    ({"k_p": 500.0}, "observer.k_p"),
    ({"k_v2": 3.0, "k_p": 0.004, "imu_period": 0.003}, "observer.k_v2"),
])
def test_unstable_gains_are_rejected_naming_the_field(kwargs, field):
    kwargs = dict(kwargs)
    if "schedule" in kwargs:
        from drake_vio.observer.gains import AttitudeGainSchedule
        kwargs["schedule"] = AttitudeGainSchedule(**kwargs["schedule"])
    with pytest.raises(ValueError, match=f"^{field}: .*unstable") as error:
        _observer(**kwargs)
    assert "\n" not in str(error.value)


def test_imu_period_is_required():
    with pytest.raises(ValueError, match="imu_period"):
        SampledHybridObserver(rb.LANDMARKS_6_1, rb.GRAVITY,
                              ObserverConfig(landmark_weight=0.25))


def test_the_realistic_gains_are_stable_at_200_hz():
    """The realistic scenario's k_R = ḡ² (and 6 once settled), k_p, k_v2
    at dt = 5 ms on its six landmarks, weight 0.5: far inside the bound."""
    from drake_vio.scenario import load_scenario
    scenario = load_scenario(name="realistic")
    o = scenario.observer
    geometry = landmark_geometry(scenario.landmarks,
                                 [1] * len(scenario.landmarks), o)
    dt = 1.0 / scenario.imu.rate_hz
    for k_R in (o.attitude_gain(rb.GRAVITY), o.schedule.k_R):
        margins = stability_margins(geometry, k_R, o.k_v2, o.k_p, dt)
        assert max(margins.values()) < 0.5, margins


def _closed_loop(form):
    from scenario_runs import run_metrics
    return run_metrics(f"duration: 7.0\nloop: {{observer_form: {form}}}",
                       name="realistic")


@pytest.mark.slow
def test_sampled_and_continuous_closed_loops_agree():
    """A short realistic closed loop with either form: both ok, and the
    sampled form's estimate RMS (lap window 3-7 s) within 0.5 mm and
    0.04° of the continuous form's (measured: 1.15 vs 0.91 mm, 0.051 vs
    0.032°)."""
    from drake_vio.diagram import build_closed_loop
    from drake_vio.scenario import load_scenario
    handles = build_closed_loop(load_scenario(
        name="realistic", text="loop: {observer_form: sampled}"), log=False)
    assert isinstance(handles.observer, SampledHybridObserver)
    sampled, continuous = _closed_loop("sampled"), _closed_loop("continuous")
    for m in (sampled, continuous):
        assert m["status"] == "ok", m["reason"]
        assert m["observer"]["jumps"] == 0
    s, c = sampled["observer"], continuous["observer"]
    assert abs(s["rms_position_error_m"] - c["rms_position_error_m"]) \
        < 5e-4
    assert abs(s["rms_attitude_error_deg"] - c["rms_attitude_error_deg"]) \
        < 0.04
    assert s["settled_gain_at_s"] is not None
    assert abs(sampled["tracking"]["rms_position_error_m"]
               - continuous["tracking"]["rms_position_error_m"]) < 1e-3


def test_the_pickup_delay_does_not_change_the_estimate():
    """The tick's delay after the sample (1 µs, or the diagram's one
    control period) changes when the step runs, not what it computes."""
    R_true, p_true = rodrigues(0.4, [0.2, 0.5, 1.0]), np.array([0.3, -0.2,
                                                                0.8])
    y = (rb.LANDMARKS_6_1 - p_true) @ R_true
    states = []
    for pickup_s in (1e-6, 1e-3):
        observer = SampledHybridObserver(
            rb.LANDMARKS_6_1, rb.GRAVITY,
            ObserverConfig(landmark_weight=0.25), imu_period=DT,
            pickup_s=pickup_s)
        simulator, context = _fixed(observer, y)
        observer.set_estimate(context, R_true, np.zeros(3),
                              p_true + [0.1, 0.0, 0.0])
        simulator.AdvanceTo(10 * DT + 0.002)
        states.append(observer.get_sampled_state(context))
    for a, b in zip(*states, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-13)
    with pytest.raises(ValueError, match="pickup_s"):
        SampledHybridObserver(rb.LANDMARKS_6_1, rb.GRAVITY,
                              ObserverConfig(), imu_period=DT, pickup_s=DT)


def test_kabsch_initialization_converges_without_a_jump():
    """``initialization: kabsch`` on the sampled form: (R̂, p̂) from the
    first frame (carried from its capture to the step's start), so from
    180° and 1 m off no jump is needed (v̂ stays the given one: the
    true velocity here, the motion's 0.5 m/s)."""
    log, mode = _run(rodrigues(np.pi, [0.3, -0.8, 0.52]), duration=0.1,
                     v_hat=rb.pose(0.0)[2], initialization="kabsch")
    assert mode[0] == 0
    assert log[:, 1].max() < 0.5  # degrees, from the first sample on
    assert log[:, 2].max() < 0.01  # metres


class _MeanImu(LeafSystem):
    """The prescribed motion's IMU as a sampled IMU reports it
    (``imu.sampling: mean``): each sample at t_k the mean of ω, a over
    [t_k − dt, t_k] (Gauss–Legendre), held until the next."""

    def __init__(self):
        super().__init__()
        self._nodes, self._weights = np.polynomial.legendre.leggauss(6)
        self._s = self.DeclareDiscreteState(6)
        self.DeclarePeriodicDiscreteUpdateEvent(DT, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._first)
        ticket = {self.discrete_state_ticket(self._s)}
        for name, part in (("gyro", slice(0, 3)), ("accel", slice(3, 6))):
            self.DeclareVectorOutputPort(
                name, 3, lambda c, o, part=part: o.SetFromVector(
                    c.get_discrete_state(self._s).value()[part]),
                prerequisites_of_calc=ticket)

    def _first(self, context, state):
        state.set_value(self._s, np.concatenate(rb.imu(context.get_time())))

    def _sample(self, context, state):
        t = context.get_time() - 0.5 * DT + 0.5 * DT * self._nodes
        values = np.array([np.concatenate(rb.imu(ti)) for ti in t])
        state.set_value(self._s, 0.5 * self._weights @ values)


def test_with_interval_means_the_estimate_is_on_time():
    """Started at the truth, with exact interval-mean IMU samples and
    30 Hz held frames, the sampled form stays on the motion (0.5 m/s) to
    micrometres: each reading is used over the interval it describes, and
    between ticks the estimate is carried to the present (a 1 ms lag
    would show as 0.5 mm)."""
    builder = DiagramBuilder()
    truth = builder.AddSystem(rb.RigidBodyTruth(rb.LANDMARKS_6_1, 30.0))
    imu = builder.AddSystem(_MeanImu())
    observer = builder.AddSystem(_observer(pickup_s=1e-3))
    for name in ("landmarks", "landmark_valid", "capture_time"):
        builder.Connect(truth.GetOutputPort(name),
                        observer.GetInputPort(name))
    for name in ("gyro", "accel"):
        builder.Connect(imu.GetOutputPort(name), observer.GetInputPort(name))
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    R0, p0, v0, _ = rb.pose(0.0)
    observer.set_estimate(observer.GetMyMutableContextFromRoot(context), R0,
                          v0, p0)
    errors = []
    for t in np.arange(0.5, 1.5, 0.0013):
        simulator.AdvanceTo(t)
        _, _, p_hat = observer.get_estimate(
            observer.GetMyContextFromRoot(context))
        errors.append(np.linalg.norm(p_hat - rb.pose(t)[1]))
    assert max(errors) < 1e-5, max(errors)  # measured 1.2 µm
