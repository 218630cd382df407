"""The observer's math (docs/math.md §2) checked against closed forms."""

import numpy as np
import pytest
import rigid_body_truth as rb
from hypothesis import given, settings
from hypothesis import strategies as st

from drake_vio import lie
from drake_vio.lie import hat, rodrigues, rotation_angle, skew, so3_exp
from drake_vio.observer import kernel
from drake_vio.observer import reference as ref
from drake_vio.observer.gains import (
    ObserverGains,
    delta_bound,
    landmark_geometry,
)

GAINS = ObserverGains(landmark_weight=0.25)  # Σ k_i = 1
K_R = GAINS.attitude_gain(rb.GRAVITY)


def residual_by_identity(R_hat, p_hat, stats, geometry):
    """The residual as the observer once computed it (clipped at 0):
    through 2Φ(R̂) + k_c‖p_c − p̂ − R̂ȳ‖², which equals
    ``ref.landmark_residual`` only for a rotation R̂."""
    k_c = geometry.total_weight
    offset = geometry.centroid - p_hat - R_hat @ (stats.s / k_c)
    total = 2.0 * ref.attitude_cost(R_hat, stats, geometry) + k_c * (
        offset @ offset)
    return float(np.sqrt(max(total, 0.0) / k_c))


def _geometry(gains=GAINS):
    return landmark_geometry(rb.LANDMARKS_6_1, [1, 1, 1, 1], gains)


def _m3(points, weight):
    """Σ k_i (p_i − p_c)(p_i − p_c)ᵀ, written out independently."""
    centroid = points.mean(axis=0)
    return weight * (points - centroid).T @ (points - centroid)


def _random_rotation(rng):
    return so3_exp(rng.normal(size=3) * rng.uniform(0, np.pi) / 1.8)


rotations = st.integers(0, 2**31 - 1).map(
    lambda seed: _random_rotation(np.random.default_rng(seed)))


def test_landmark_geometry_matches_math_md_6_1():
    g = _geometry()
    np.testing.assert_allclose(g.centroid, [0.25, -0.125, 0.55])
    np.testing.assert_allclose(g.eigenvalues, [0.2667, 1.4856, 1.9396],
                               atol=1e-4)
    assert g.delta == pytest.approx(0.951, abs=1e-3)


@settings(max_examples=40, deadline=None)
@given(R=rotations, R_hat=rotations)
def test_attitude_error_is_decoupled_and_phi_decreases(R, R_hat):
    """dR̃/dt = −k_R R̃ skew(M3 R̃), dΦ/dt = −k_R‖skew(M3R̃)‖² (§2.3)."""
    g = _geometry()
    rng = np.random.default_rng(0)
    p, v, p_hat, v_hat, omega, a = rng.normal(size=(6, 3))
    y = (rb.LANDMARKS_6_1 - p) @ R
    stats = ref.frame_statistics(y, g)
    dR_hat, _, _ = ref.flow(R_hat, v_hat, p_hat, omega, a, stats, g, GAINS,
                            rb.GRAVITY)
    R_tilde = R @ R_hat.T
    dR_tilde = R @ hat(omega) @ R_hat.T + R @ dR_hat.T
    M3 = _m3(rb.LANDMARKS_6_1, 0.25)
    np.testing.assert_allclose(
        dR_tilde, -K_R * R_tilde @ skew(M3 @ R_tilde), atol=1e-9)
    # Φ = tr((I − R̃)M3) from measurements, and its rate.
    phi = ref.attitude_cost(R_hat, stats, g)
    assert phi == pytest.approx(np.trace((np.eye(3) - R_tilde) @ M3),
                                abs=1e-9)
    dphi = -np.trace(dR_tilde @ M3)
    S = skew(M3 @ R_tilde)
    assert dphi == pytest.approx(-K_R * np.sum(S * S), abs=1e-8)
    assert dphi <= 1e-12


@settings(max_examples=30, deadline=None)
@given(R=rotations, R_hat=rotations,
       k_R=st.floats(0.1, 500.0, allow_nan=False))
def test_phi_is_a_lyapunov_function_for_every_attitude_gain(R, R_hat, k_R):
    """The gain schedule's argument (docs/math.md §2.4, "Gain schedule"):
    dΦ/dt = −k_R‖skew(M3R̃)‖² ≤ 0 for any k_R > 0, and the jump set, δ and
    the jump map do not depend on k_R, so Φ serves both gains."""
    gains = ObserverGains(landmark_weight=0.25, k_R=k_R)
    g = _geometry(gains)
    rng = np.random.default_rng(1)
    p, v, p_hat, v_hat, omega, a = rng.normal(size=(6, 3))
    stats = ref.frame_statistics((rb.LANDMARKS_6_1 - p) @ R, g)
    dR_hat, dv_hat, dp_hat = ref.flow(R_hat, v_hat, p_hat, omega, a, stats,
                                      g, gains, rb.GRAVITY)
    R_tilde = R @ R_hat.T
    M3 = _m3(rb.LANDMARKS_6_1, 0.25)
    dphi = -np.trace((R @ hat(omega) @ R_hat.T + R @ dR_hat.T) @ M3)
    S = skew(M3 @ R_tilde)
    assert dphi == pytest.approx(-k_R * np.sum(S * S), abs=1e-8 * k_R)
    assert dphi <= 1e-12 * k_R
    # The translational rates do not see k_R except through Δ_R.
    _, dv_paper, dp_paper = ref.flow(R_hat, v_hat, p_hat, omega, a, stats,
                                     _geometry(), GAINS, rb.GRAVITY)
    Delta_R = dR_hat @ R_hat.T - R_hat @ hat(omega) @ R_hat.T
    Delta_paper = Delta_R * K_R / k_R
    np.testing.assert_allclose(dv_hat - Delta_R @ v_hat,
                               dv_paper - Delta_paper @ v_hat, atol=1e-9)
    paper = _geometry()
    assert g.delta == paper.delta
    np.testing.assert_array_equal(g.candidates, paper.candidates)
    assert ref.jump_margin(R_hat, stats, g) == ref.jump_margin(
        R_hat, stats, paper)


@settings(max_examples=20, deadline=None)
@given(R=rotations, R_hat=rotations)
def test_translational_error_is_lti_with_poles_minus_3_pm_4j(R, R_hat):
    """dp̃_c = ṽ − k_p k_c p̃_c, dṽ = −k_v2 k_c p̃_c + (I − R̃)g (§2.3)."""
    g = _geometry()
    rng = np.random.default_rng(1)
    p, v, p_hat, v_hat, omega, accel_true = rng.normal(size=(6, 3))
    y = (rb.LANDMARKS_6_1 - p) @ R
    a = R.T @ (accel_true - rb.GRAVITY)  # specific force
    dR_hat, dv_hat, dp_hat = ref.flow(R_hat, v_hat, p_hat, omega, a,
                                      ref.frame_statistics(y, g), g, GAINS,
                                      rb.GRAVITY)
    p_c = g.centroid
    R_tilde = R @ R_hat.T
    dR_tilde = R @ hat(omega) @ R_hat.T + R @ dR_hat.T
    p_err = (p - p_c) - R_tilde @ (p_hat - p_c)
    v_err = v - R_tilde @ v_hat
    dp_err = v - dR_tilde @ (p_hat - p_c) - R_tilde @ dp_hat
    dv_err = accel_true - dR_tilde @ v_hat - R_tilde @ dv_hat
    np.testing.assert_allclose(dp_err, v_err - 6.0 * p_err, atol=1e-9)
    np.testing.assert_allclose(
        dv_err, -25.0 * p_err + (np.eye(3) - R_tilde) @ rb.GRAVITY,
        atol=1e-9)
    A = np.array([[-6.0, 1.0], [-25.0, 0.0]])
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)),
                               [-3 - 4j, -3 + 4j])


@settings(max_examples=40, deadline=None)
@given(R_hat=rotations, seed=st.integers(0, 2**31 - 1))
def test_statistics_form_equals_the_per_landmark_formulas(R_hat, seed):
    """docs/math.md §2.3 component form, written out landmark by landmark."""
    g = _geometry()
    rng = np.random.default_rng(seed)
    v_hat, p_hat, omega, a = rng.normal(size=(4, 3))
    y = rng.normal(size=(4, 3))
    k = 0.25
    p_c = rb.LANDMARKS_6_1.mean(axis=0)
    e = rb.LANDMARKS_6_1 - p_hat - y @ R_hat.T
    A1 = sum(k * np.outer(e_i, p_i - p_c)
             for e_i, p_i in zip(e, rb.LANDMARKS_6_1, strict=True))
    e_bar = k * e.sum(axis=0)
    delta_R = K_R * skew(A1)
    expected = (R_hat @ hat(omega) + delta_R @ R_hat,
                R_hat @ a + rb.GRAVITY + delta_R @ v_hat + 25 * e_bar,
                v_hat + delta_R @ (p_hat - p_c) + 6 * e_bar)
    stats = ref.frame_statistics(y, g)
    got = ref.flow(R_hat, v_hat, p_hat, omega, a, stats, g, GAINS,
                   rb.GRAVITY)
    for x, x_ref in zip(got, expected, strict=True):
        np.testing.assert_allclose(x, x_ref, atol=1e-9)
    y_bar = y.mean(axis=0)
    phi = 0.5 * k * sum(np.sum((p_i - p_c - R_hat @ (y_i - y_bar)) ** 2)
                        for p_i, y_i in zip(rb.LANDMARKS_6_1, y,
                                            strict=True))
    assert ref.attitude_cost(R_hat, stats, g) == pytest.approx(phi)
    margin, q = ref.jump_margin(R_hat, stats, g)
    costs = [ref.attitude_cost(R_q.T @ R_hat, stats, g)
             for R_q in g.candidates]
    assert margin == pytest.approx(phi - min(costs))
    assert q == int(np.argmin(costs))


@pytest.mark.parametrize("k, gap", [(0, 6.196), (1, 3.991), (2, 3.170)])
def test_undesired_critical_points_lie_in_the_jump_set(k, gap):
    g = _geometry()
    R = np.eye(3)
    y = rb.LANDMARKS_6_1 @ R  # p = 0
    R_hat = rodrigues(np.pi, g.eigenvectors[:, k]).T  # R̃ = ℜ(π, u_k)
    margin, q = ref.jump_margin(R_hat, ref.frame_statistics(y, g), g)
    assert margin == pytest.approx(gap, abs=1e-3)
    assert margin == pytest.approx(
        (1 - np.cos(0.8 * np.pi)) * (g.eigenvalues.sum() - g.eigenvalues[k]),
        rel=1e-9)
    assert margin > g.delta
    assert q == k  # the best candidate turns about the same axis


@settings(max_examples=40, deadline=None)
@given(axis=st.tuples(*[st.floats(-1, 1)] * 3).filter(
    lambda a: np.linalg.norm(a) > 0.1), angle=st.floats(0, np.radians(30)))
def test_no_jump_near_convergence(axis, angle):
    g = _geometry()
    y = rb.LANDMARKS_6_1.copy()
    R_hat = rodrigues(angle, axis)
    margin, _ = ref.jump_margin(R_hat, ref.frame_statistics(y, g), g)
    assert margin < g.delta


def test_jump_rotates_about_the_centroid_and_keeps_translational_error():
    g = _geometry()
    rng = np.random.default_rng(3)
    R, R_hat = _random_rotation(rng), _random_rotation(rng)
    p, v, p_hat, v_hat = rng.normal(size=(4, 3))
    for q in range(3):
        R_new, v_new, p_new = ref.jump(R_hat, v_hat, p_hat, q, g)
        R_q = g.candidates[q]
        R_tilde, R_tilde_new = R @ R_hat.T, R @ R_new.T
        np.testing.assert_allclose(R_tilde_new, R_tilde @ R_q, atol=1e-12)
        p_c = g.centroid
        np.testing.assert_allclose(
            (p - p_c) - R_tilde_new @ (p_new - p_c),
            (p - p_c) - R_tilde @ (p_hat - p_c), atol=1e-12)
        np.testing.assert_allclose(v - R_tilde_new @ v_new,
                                   v - R_tilde @ v_hat, atol=1e-12)


def test_delta_bound_rules():
    theta = 0.8 * np.pi
    c = 1 - np.cos(theta)
    assert delta_bound([1, 2, 4], theta) == pytest.approx(3 * c)
    assert delta_bound([2, 2, 2], theta) == pytest.approx(4 / 3 * c)
    assert delta_bound([1, 3, 3], theta) == pytest.approx(
        min(6, 1) * c)
    assert delta_bound([1, 1, 3], theta) == pytest.approx(
        min(2, 3) * c)


def test_collinear_or_too_few_valid_landmarks_give_no_geometry():
    assert landmark_geometry(rb.LANDMARKS_6_1, [1, 1, 0, 0],
                                 GAINS) is None
    line = np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2.0], [5, 0, 0]])
    assert landmark_geometry(line, [1, 1, 1, 0], GAINS) is None
    assert landmark_geometry(line, [1, 1, 1, 1], GAINS) is not None


def _increments(t0, t1, steps=2000):
    """RK4 of dΔR = ΔR hat(ω), dΔv = ΔR a, dΔp = Δv along the motion."""
    def f(t, x):
        dR = x[:9].reshape(3, 3)
        omega, a = rb.imu(t)
        return np.concatenate([(dR @ hat(omega)).ravel(), dR @ a, x[9:12]])
    x = np.concatenate([np.eye(3).ravel(), np.zeros(6)])
    h = (t1 - t0) / steps
    t = t0
    for _ in range(steps):
        k1 = f(t, x)
        k2 = f(t + h / 2, x + h / 2 * k1)
        k3 = f(t + h / 2, x + h / 2 * k2)
        k4 = f(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    return x[:9].reshape(3, 3), x[9:12], x[12:15]


@pytest.mark.parametrize("t_c, tau", [(0.3, 0.033), (2.0, 0.05)])
def test_held_measurements_predicted_exactly_with_true_state(t_c, tau):
    t = t_c + tau
    dR, dv, dp = _increments(t_c, t)
    R, _, v, _ = rb.pose(t)
    y_held = rb.measurements(t_c, rb.LANDMARKS_6_1)
    predicted = ref.predict_measurements(y_held, tau, dR, dv, dp, R, v,
                                         rb.GRAVITY)
    truth = rb.measurements(t, rb.LANDMARKS_6_1)
    np.testing.assert_allclose(predicted, truth, atol=1e-10)
    assert np.abs(y_held - truth).max() > 1e-2  # holding alone is biased
    # The same prediction on the statistics the observer works with.
    g = _geometry()
    moved = ref.predict_statistics(ref.frame_statistics(y_held, g), tau,
                                   dR, dv, dp, R, v, rb.GRAVITY, 1.0)
    direct = ref.frame_statistics(truth, g)
    np.testing.assert_allclose(moved.C, direct.C, atol=1e-10)
    np.testing.assert_allclose(moved.s, direct.s, atol=1e-10)
    assert moved.q == pytest.approx(direct.q)


def _truth_table(duration, dt):
    """Exact IMU and landmark signals at t_k, t_k + dt/2 (shared by all
    runs of the Monte Carlo)."""
    times = np.arange(0.0, duration + dt, dt / 2)
    g = _geometry()
    return {t: (*rb.imu(t), ref.frame_statistics(
        rb.measurements(t, rb.LANDMARKS_6_1), g), rb.pose(t))
        for t in np.round(times, 12)}


def _simulate_law(R_hat, v_hat, p_hat, duration, dt, table, gains=GAINS):
    """RK4 of the hybrid observer on the exact measurements, the jump test
    before each step; returns the log (t, attitude error °, position
    error m) and the jumps (t, attitude error ° before the jump)."""
    g = landmark_geometry(rb.LANDMARKS_6_1, [1] * 4, gains)

    def f(t, x):
        omega, a, stats, _ = table[round(t, 12)]
        dR, dv, dp = ref.flow(x[:9].reshape(3, 3), x[9:12], x[12:], omega,
                              a, stats, g, gains, rb.GRAVITY)
        return np.concatenate([dR.ravel(), dv, dp])

    x = np.concatenate([R_hat.ravel(), v_hat, p_hat])
    log, jumps = [], []
    for k in range(int(round(duration / dt)) + 1):
        t = k * dt
        _, _, stats, (R, p, _, _) = table[round(t, 12)]
        while True:
            margin, q = ref.jump_margin(x[:9].reshape(3, 3), stats, g)
            if margin < g.delta:
                break
            jumps.append((t, np.degrees(rotation_angle(
                R @ x[:9].reshape(3, 3).T))))
            R_new, v_new, p_new = ref.jump(x[:9].reshape(3, 3), x[9:12],
                                           x[12:], q, g)
            x = np.concatenate([R_new.ravel(), v_new, p_new])
        log.append((t, np.degrees(rotation_angle(R @ x[:9].reshape(3, 3).T)),
                    np.linalg.norm(p - x[12:])))
        if k * dt >= duration:
            break
        k1 = f(t, x)
        k2 = f(t + dt / 2, x + dt / 2 * k1)
        k3 = f(t + dt / 2, x + dt / 2 * k2)
        k4 = f(t + dt, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(log), jumps


@pytest.mark.slow
def test_monte_carlo_200_random_initial_errors_all_converge():
    """Uniform attitude, position within ±3 m, velocity within ±2 m/s."""
    rng = np.random.default_rng(2026)
    dt, duration = 0.005, 3.0  # RK4: max rate·dt = 0.82, well inside
    table = _truth_table(duration, dt)
    worst_att, worst_pos, jumped = 0.0, 0.0, 0
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w, xyz = q[0], q[1:]
        R_err = (w * w - xyz @ xyz) * np.eye(3) + 2 * np.outer(xyz, xyz) \
            + 2 * w * hat(xyz)  # uniform on SO(3)
        R0, p0, v0, _ = rb.pose(0.0)
        log, jumps = _simulate_law(R_err.T @ R0, v0 + rng.uniform(-2, 2, 3),
                                   p0 + rng.uniform(-3, 3, 3), duration,
                                   dt, table)
        t, att, pos = log.T
        assert att[-1] < 1.0 and pos[-1] < 0.01
        above_att = np.flatnonzero(att >= 1.0)
        above_pos = np.flatnonzero(pos >= 0.01)
        worst_att = max(worst_att, t[above_att[-1] + 1] if above_att.size
                        else 0.0)
        worst_pos = max(worst_pos, t[above_pos[-1] + 1] if above_pos.size
                        else 0.0)
        # No jump once the attitude error is below 5°.
        assert all(angle >= 5.0 for _, angle in jumps)
        jumped += bool(jumps)
    assert worst_att < 0.5 and worst_pos < 3.0
    assert jumped > 20  # the hybrid part was exercised


def test_landmark_residual_is_the_rms_of_the_residuals():
    g = _geometry()
    rng = np.random.default_rng(5)
    R_hat, p_hat = _random_rotation(rng), rng.normal(size=3)
    y = rng.normal(size=(4, 3))
    e = rb.LANDMARKS_6_1 - p_hat - y @ R_hat.T
    expected = np.sqrt(np.mean(np.sum(e * e, axis=1)))
    assert ref.landmark_residual(R_hat, p_hat, y, g) == pytest.approx(
        expected, rel=1e-12)
    R, p = _random_rotation(rng), rng.normal(size=3)
    exact = (rb.LANDMARKS_6_1 - p) @ R
    assert ref.landmark_residual(R, p, exact, g) < 1e-12


def test_residual_tells_the_truth_off_so3():
    """With R̂ = 1.035·R (det R̂ = 1.11, the kind of non-rotation an RK2
    step left in the old matrix state) and p̂ where the old identity
    2Φ + k_c‖offset‖² goes negative, the identity read 0 (clipped) while
    the residuals themselves are centimetres."""
    g = _geometry()
    rng = np.random.default_rng(8)
    R, p = _random_rotation(rng), rng.normal(size=3)
    y = (rb.LANDMARKS_6_1 - p) @ R  # exact measurements
    R_hat = 1.035 * R
    stats = ref.frame_statistics(y, g)
    p_hat = g.centroid - R_hat @ (stats.s / g.total_weight)
    assert residual_by_identity(R_hat, p_hat, stats, g) == 0.0
    e = rb.LANDMARKS_6_1 - p_hat - y @ R_hat.T
    direct = ref.landmark_residual(R_hat, p_hat, y, g)
    assert direct == pytest.approx(
        np.sqrt(np.mean(np.sum(e * e, axis=1))), rel=1e-12)
    assert direct > 0.05
    # On SO(3) both forms agree.
    R_hat = _random_rotation(rng)
    assert residual_by_identity(R_hat, p, stats, g) == pytest.approx(
        ref.landmark_residual(R_hat, p, y, g), rel=1e-6)


def _quaternion_product(a, b):
    a0, av, b0, bv = a[0], np.asarray(a[1:]), b[0], np.asarray(b[1:])
    return np.concatenate([[a0 * b0 - av @ bv],
                           a0 * bv + b0 * av + np.cross(av, bv)])


def _rotation_rate(q, qdot):
    """dR/dt of R(q) for a unit q: R hat(ω) with (0, ω) = 2 q* ⊗ q̇."""
    conj = np.array([q[0], -q[1], -q[2], -q[3]])
    body = 2.0 * _quaternion_product(conj, qdot)
    assert abs(body[0]) < 1e-12  # q̇ ⟂ q: the norm does not change
    return lie.quaternion_to_rotation(q) @ hat(body[1:])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_float_forms_match_numpy_forms(seed):
    """The kernel's frame_statistics, flow, predict_statistics and
    jump_margin (the hot path, on the quaternion state) equal the
    reference's (on matrices)."""
    rng = np.random.default_rng(seed)
    geometry = _geometry()
    q, dq = rng.normal(size=(2, 4))
    q, dq = q / np.linalg.norm(q), dq / np.linalg.norm(dq)
    R, dR = lie.quaternion_to_rotation(q), lie.quaternion_to_rotation(dq)
    v, p, dv, dp = rng.normal(size=(4, 3))
    gyro, accel = rng.normal(size=(2, 3))
    y = rng.normal(size=(4, 3))
    stats = ref.frame_statistics(y, geometry)
    x = np.concatenate([q, v, p, dq, dv, dp]).tolist()
    np.testing.assert_allclose(kernel.rotation(x[0:4]), R.ravel(),
                               atol=1e-15)
    C, s = tuple(stats.C.ravel()), tuple(stats.s)
    C_k, s_k = kernel.frame_statistics(
        [tuple(row) for row in y[geometry.index]], tuple(geometry.weights),
        [tuple(w) for w in geometry.weighted_offsets])
    np.testing.assert_allclose(C_k, C, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(s_k, s, rtol=1e-13, atol=1e-14)
    g = tuple(rb.GRAVITY)

    for landmarks in (True, False):
        args = ((C, s, geometry.total_weight, tuple(geometry.centroid))
                if landmarks else (None,) * 4)
        flow = np.array(kernel.flow(x, tuple(gyro), tuple(accel), *args,
                                        K_R, GAINS.k_v2, GAINS.k_p, g))
        dR_hat, dv_hat, dp_hat = ref.flow(
            R, v, p, gyro, accel, stats if landmarks else None,
            geometry if landmarks else None, GAINS, rb.GRAVITY)
        np.testing.assert_allclose(_rotation_rate(q, flow[0:4]), dR_hat,
                                   atol=1e-10)
        np.testing.assert_allclose(flow[4:10], np.concatenate(
            [dv_hat, dp_hat]), atol=1e-10)
        np.testing.assert_allclose(_rotation_rate(dq, flow[10:14]),
                                   dR @ hat(gyro), atol=1e-12)
        np.testing.assert_allclose(flow[14:20], np.concatenate(
            [dR @ accel, dv]), atol=1e-12)

    tau = rng.uniform(0.0, 0.05)
    now = ref.predict_statistics(stats, tau, dR, dv, dp, R, v, rb.GRAVITY,
                                 geometry.total_weight)
    C_now, s_now = kernel.predict_statistics(
        C, s, tau, tuple(R.ravel()), tuple(v), tuple(dR.ravel()), tuple(dv),
        tuple(dp), g, geometry.total_weight)
    np.testing.assert_allclose(np.reshape(C_now, (3, 3)), now.C, atol=1e-12)
    np.testing.assert_allclose(s_now, now.s, atol=1e-12)

    margin, q_star = ref.jump_margin(R, stats, geometry)
    margin_f, q_f = kernel.jump_margin(
        tuple(R.ravel()), C, [tuple(c.ravel()) for c in geometry.candidates])
    assert q_f == q_star
    assert margin_f == pytest.approx(margin, abs=1e-12)


def test_kernel_jump_test_matches_the_reference_in_and_out_of_the_jump_set():
    """Margin, candidate and membership (margin ≥ δ) of the kernel's jump
    test against the reference's, half of the estimates within 0.3 rad of
    an undesired critical point ℜ(π, u_k), where the jump set is."""
    rng = np.random.default_rng(7)
    geometry = _geometry()
    candidates = [tuple(c.ravel()) for c in geometry.candidates]
    inside = 0
    for k in range(600):
        R = lie.rodrigues(rng.uniform(0, np.pi), rng.normal(size=3))
        y = (rb.LANDMARKS_6_1 - rng.normal(size=3)) @ R + rng.normal(
            scale=0.01, size=(4, 3))
        R_err = (lie.rodrigues(np.pi - abs(rng.normal(scale=0.3)),
                               geometry.eigenvectors[:, k % 3])
                 if k % 2 == 0 else lie.rodrigues(rng.uniform(0, np.pi),
                                                  rng.normal(size=3)))
        R_hat = R_err.T @ R
        stats = ref.frame_statistics(y, geometry)
        margin, q = ref.jump_margin(R_hat, stats, geometry)
        margin_k, q_k = kernel.jump_margin(
            tuple(R_hat.ravel()), tuple(stats.C.ravel()), candidates)
        assert margin_k == pytest.approx(margin, rel=1e-12, abs=1e-12)
        assert q_k == q
        inside += margin_k >= geometry.delta
    assert 50 < inside < 550


def test_frame_statistics_are_the_defining_sums():
    """C = Σ k_i y_i o_iᵀ, s = Σ k_i y_i, q = Σ k_i ‖y_i − ȳ‖² over the valid
    rows only, written out term by term."""
    rng = np.random.default_rng(11)
    valid = [True, False, True, True, True, False]
    landmarks = rng.normal(size=(6, 3))
    g = landmark_geometry(landmarks, valid, GAINS)
    y = rng.normal(size=(6, 3)) * 2.0
    y[1] = np.nan  # invalid rows are never read
    stats = ref.frame_statistics(y, g)
    rows = np.flatnonzero(valid)
    k = GAINS.landmark_weight
    p_c = landmarks[rows].mean(axis=0)
    y_bar = y[rows].mean(axis=0)
    C = sum(k * np.outer(y[i], landmarks[i] - p_c) for i in rows)
    q = sum(k * (y[i] - y_bar) @ (y[i] - y_bar) for i in rows)
    np.testing.assert_allclose(stats.C, C, atol=1e-12)
    np.testing.assert_allclose(stats.s, k * y[rows].sum(axis=0), atol=1e-12)
    assert stats.q == pytest.approx(q, rel=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_residual_kernel_matches_the_reference(seed):
    """landmark_residual_floats with held_frame_map_floats (what the
    observer runs) equals landmark_residual on predict_measurements."""
    rng = np.random.default_rng(seed)
    g = _geometry()
    R, dR = _random_rotation(rng), _random_rotation(rng)
    p, v, dv, dp = rng.normal(size=(4, 3))
    y = rng.normal(size=(4, 3))
    tau = rng.uniform(0.0, 0.05)
    expected = ref.landmark_residual(
        R, p, ref.predict_measurements(y, tau, dR, dv, dp, R, v,
                                       rb.GRAVITY), g)
    A, b = kernel.held_frame_map(
        tuple(R.ravel()), tuple(p), (tau, tuple(dR.ravel()), tuple(dv),
                                     tuple(dp)), tuple(v), tuple(rb.GRAVITY))
    points = [tuple(q) for q in (g.centroid + g.offsets).tolist()]
    got = kernel.landmark_residual(A, b, points, g.weights.tolist(),
                                       [tuple(r) for r in y.tolist()],
                                       g.total_weight)
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-14)
    current = kernel.landmark_residual(
        tuple(R.ravel()), tuple(p), points, g.weights.tolist(),
        [tuple(r) for r in y.tolist()], g.total_weight)
    assert current == pytest.approx(ref.landmark_residual(R, p, y, g),
                                    rel=1e-12)
