"""Tests of the controller's reference law (``reference``, ``paper_literal``,
``gains``, ``rigid_body_closed_loop``) against docs/math.md §3 (and errata
E8-E17), each checked against an independent reference: finite
differences, the matrix form of the potential, sampled critical points,
Lyapunov monotonicity along simulations, and section 6.2's numbers."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from rigid_body_closed_loop import simulate_rigid_body

from drake_vio import lie
from drake_vio.controller import reference
from drake_vio.controller.gains import ControllerGains, candidates, gap_star
from drake_vio.controller.paper_literal import (
    paper_literal_gradient,
    paper_literal_jump_target,
    paper_literal_lyapunov,
    paper_literal_potential,
    paper_literal_twist_rate,
    paper_literal_weight,
)

SETTINGS = settings(max_examples=60, deadline=None)

# docs/math.md section 6.2 set-up
Z_D = np.array([0.0, 0.0, 0.4, 0.15, 0.0, 0.05])
P_E0 = np.array([1.0, -0.5, 0.8])
X_D0 = lie.psi(lie.rodrigues(0.3, [0.0, 1.0, 0.0]), [0.6, 0.0, 0.8])
AXIS_111 = np.ones(3) / math.sqrt(3.0)
AXIS_RANDOM = np.array([0.2, -0.5, 0.84])  # docs/math.md's "random" axis


# --------------------------------------------------------------------------
# helpers independent of the law's modules


def floats(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False,
                     allow_subnormal=False)


def quaternion_rotation(q):
    """Rotation matrix of a quaternion (w, x, y, z), normalised here."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@st.composite
def error_states(draw):
    """(X_e, theta, j, unit direction y, gains with random distinct k_c)."""
    q = draw(arrays(np.float64, 4, elements=floats(-1.0, 1.0)))
    assume(np.linalg.norm(q) > 0.1)
    p = draw(arrays(np.float64, 3, elements=floats(-2.0, 2.0)))
    y = draw(arrays(np.float64, 6, elements=floats(-1.0, 1.0)))
    assume(np.linalg.norm(y) > 0.1)
    k_c = draw(arrays(np.float64, 4, elements=floats(1.0, 500.0)))
    theta = draw(floats(-3.0, 3.0))
    j = draw(st.sampled_from([1, 2, 3]))
    gains = ControllerGains(k_c=list(k_c), gamma=draw(floats(1.0, 200)))
    return (lie.psi(quaternion_rotation(q), p), theta, j,
            y / np.linalg.norm(y), gains)


def five_point(f, h):
    """(8 (f(h) - f(-h)) - (f(2h) - f(-2h))) / (12 h): error O(h^4)."""
    return (8.0 * (f(h) - f(-h)) - (f(2 * h) - f(-2 * h))) / (12.0 * h)


def phi_bar_ref(B):
    """phi_bar written out from docs/math.md section 1."""
    return 0.5 * np.array([B[2, 1] - B[1, 2], B[0, 2] - B[2, 0],
                           B[1, 0] - B[0, 1], B[0, 3], B[1, 3], B[2, 3]])


def settle_time(t, err, threshold):
    """Last time the error is >= threshold (0 if never): docs/math.md's
    convergence time."""
    above = np.nonzero(err >= threshold)[0]
    return float(t[above[-1]]) if len(above) else 0.0


def hat_b(w):
    H = np.zeros(w.shape[:-1] + (3, 3))
    H[..., 0, 1], H[..., 0, 2] = -w[..., 2], w[..., 1]
    H[..., 1, 0], H[..., 1, 2] = w[..., 2], -w[..., 0]
    H[..., 2, 0], H[..., 2, 1] = -w[..., 1], w[..., 0]
    return H


def expm_b(w):
    """Batched Rodrigues (independent of lie.py)."""
    t = np.linalg.norm(w, axis=-1)[..., None, None]
    H = hat_b(w)
    safe = np.maximum(t, 1e-8)
    A = np.where(t > 1e-8, np.sin(t) / safe, 1.0)
    B = np.where(t > 1e-8, (1.0 - np.cos(t)) / safe**2, 0.5)
    return np.eye(3) + A * H + B * H @ H


def phi_b(M):
    return 0.5 * np.stack([M[..., 2, 1] - M[..., 1, 2],
                           M[..., 0, 2] - M[..., 2, 0],
                           M[..., 1, 0] - M[..., 0, 1]], axis=-1)


def random_axes(rng, n):
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def critical_points(K1, R, iterations=80):
    """Gauss-Newton on phi(K1 R) = 0 (the critical-point condition of
    tr(K1 (I - R)), since its gradient is 2 phi(K1 R)), steps limited to
    0.3 rad; returns (R, residual)."""
    E = np.eye(3)
    for _ in range(iterations):
        r = phi_b(K1 @ R)
        J = np.stack([phi_b(K1 @ R @ hat_b(E[m])) for m in range(3)], -1)
        d = -np.einsum("bij,bj->bi", np.linalg.pinv(J, rcond=1e-10), r)
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        R = R @ expm_b(d * np.minimum(1.0, 0.3 / np.maximum(n, 1e-300)))
    return R, np.linalg.norm(phi_b(K1 @ R), axis=-1)


def best_decrease(gains, R):
    """Phi(R, 0) - min over the 7 candidates of Phi(R, c), batched, from
    tr(K1 (I - R R_c)) + gamma theta_c^2 / 2 (p_e = 0)."""
    K1 = np.diag(np.asarray(gains.k_c[:3], dtype=float))
    cands = [(0.0, 0)] + [(s * gains.theta_bar, j) for j in range(3)
                          for s in (1.0, -1.0)]
    Rc = expm_b(np.array([t * np.eye(3)[j] for t, j in cands]))
    s = np.array([0.5 * gains.gamma * t * t for t, _ in cands])
    phi0 = np.trace(K1 - K1 @ R, axis1=-2, axis2=-1)
    phic = np.trace(K1 - np.einsum("ij,bjk,ckl->bcil", K1, R, Rc),
                    axis1=-2, axis2=-1) + s
    return phi0 - phic.min(axis=1)


def start(axis, angle=math.pi):
    return lie.psi(lie.rodrigues(angle, axis), P_E0)


# --------------------------------------------------------------------------
# potential and gradient (docs/math.md sections 3.2, 3.3)


@SETTINGS
@given(error_states())
def test_gradient_matches_finite_differences_along_y(state):
    X_e, theta, j, y, gains = state
    g = reference.gradient(X_e, theta, j, gains)

    def f(h):
        return reference.potential(X_e @ lie.se3_exp(h * y), theta, j, gains)

    h = 1e-5
    central = (f(h) - f(-h)) / (2 * h)  # docs/math.md section 7 item 2
    scale = max(np.linalg.norm(g), 1.0)  # |y| = 1
    assert abs(central - g @ y) <= 1e-6 * scale
    assert abs(five_point(f, 1e-3) - g @ y) <= 1e-9 * scale


@SETTINGS
@given(error_states())
def test_dpotential_dtheta_matches_finite_differences(state):
    X_e, theta, j, _, gains = state
    d = reference.dpotential_dtheta(X_e, theta, j, gains)

    def f(h):
        return reference.potential(X_e, theta + h, j, gains)

    h = 1e-5
    assert abs((f(h) - f(-h)) / (2 * h) - d) <= 1e-6 * max(abs(d), 1.0)
    assert abs(five_point(f, 1e-3) - d) <= 1e-9 * max(abs(d), 1.0)
    assert reference.theta_rate(X_e, theta, j, gains) == pytest.approx(
        -gains.k_theta * d)


@SETTINGS
@given(error_states())
def test_potential_equals_matrix_form(state):
    X_e, theta, j, _, gains = state
    X = X_e @ lie.psi(lie.rodrigues(theta, np.eye(3)[j - 1]), np.zeros(3))
    E = np.eye(4) - X
    ref = (0.5 * np.trace(E @ np.diag(gains.k_c) @ E.T)
           + 0.5 * gains.gamma * theta**2)
    assert reference.potential(X_e, theta, j, gains) == pytest.approx(ref,
                                                                rel=1e-12)
    assert reference.potential(X_e, theta, j, gains) >= 0.0


def test_potential_zero_only_at_target():
    gains = ControllerGains()
    assert reference.potential(np.eye(4), 0.0, 2, gains) == 0.0
    assert reference.potential(np.eye(4), 0.1, 2, gains) > 0.0
    # X_e = X_theta^-1 makes the first term vanish, not gamma theta^2 / 2
    X = lie.psi(lie.rodrigues(-0.1, [0, 1, 0]), np.zeros(3))
    assert reference.potential(X, 0.1, 2, gains) == pytest.approx(0.5)


@SETTINGS
@given(error_states())
def test_gradient_at_theta_zero_is_twice_paper_eq27(state):
    """docs/math.md section 3.3 / erratum E10 (symmetric K_c)."""
    X_e, _, j, _, gains = state
    assume(lie.rotation_angle(X_e[:3, :3]) > 1e-2)
    assume(np.linalg.norm(X_e[:3, 3]) > 1e-2)
    eq27 = phi_bar_ref((np.eye(4) - np.linalg.inv(X_e))
                       @ np.diag(gains.k_c))
    g = reference.gradient(X_e, 0.0, j, gains)
    np.testing.assert_allclose(g, 2.0 * eq27, rtol=1e-12, atol=1e-9)
    assert not np.allclose(g, eq27, rtol=1e-3, atol=1e-6)


def test_twist_error_matches_section_3_1():
    rng = np.random.default_rng(1)
    R = quaternion_rotation(rng.normal(size=4))
    p, z, z_d = rng.normal(size=3), rng.normal(size=6), rng.normal(size=6)
    a, y = reference.twist_error(lie.psi(R, p), z, z_d)
    ref = np.concatenate([R.T @ z_d[:3],
                          R.T @ (z_d[3:] + np.cross(z_d[:3], p))])
    np.testing.assert_allclose(a, ref, atol=1e-14)
    np.testing.assert_allclose(y, z - ref, atol=1e-14)


# --------------------------------------------------------------------------
# the paper's literal weight and "gradient" (errata E8, E10)


@pytest.mark.parametrize("theta_h", [math.pi / 10, -math.pi / 10, 0.2])
@pytest.mark.parametrize("j_h", [1, 2, 3])
def test_paper_weight_is_not_positive_definite(theta_h, j_h):
    """E8: K_c = k_c (I - X_h) has symmetric part k (1 - cos)(I - e e^T)
    + 0: rank 2, zero (4, 4) entry."""
    gains = ControllerGains()
    K_c = paper_literal_weight(theta_h, j_h, gains)
    sym = 0.5 * (K_c + K_c.T)
    eig = np.sort(np.linalg.eigvalsh(sym))
    c = 300.0 * (1.0 - math.cos(theta_h))
    np.testing.assert_allclose(eig, [0.0, 0.0, c, c], atol=1e-10)
    assert np.linalg.matrix_rank(sym, tol=1e-9) == 2
    assert K_c[3, 3] == 0.0
    assert not np.allclose(K_c, K_c.T)
    e = np.eye(3)[j_h - 1]
    np.testing.assert_allclose(
        sym[:3, :3], c * (np.eye(3) - np.outer(e, e)), atol=1e-10)


def test_paper_weight_vanishes_at_theta_zero():
    gains = ControllerGains()
    for j in (1, 2, 3):
        assert np.all(paper_literal_weight(0.0, j, gains) == 0.0)
        X = start(AXIS_111)
        assert paper_literal_potential(X, 0.0, j, gains) == 0.0


def test_paper_gradient_has_no_position_part_and_is_not_a_gradient():
    """E8/E10: the translational part of phi_bar((I - X^-1) K_c) is 0 for
    every h, and the eq. 27 vector (or twice it) is not the derivative of
    U; 2 phi_bar((I - X^-1) sym(K_c)) is."""
    gains = ControllerGains(k_c=[250.0, 300.0, 350.0, 300.0])
    rng = np.random.default_rng(2)
    for _ in range(5):
        X = lie.psi(quaternion_rotation(rng.normal(size=4)),
                    rng.normal(size=3))
        y = rng.normal(size=6)
        theta_h, j_h = 0.3, int(rng.integers(1, 4))
        b = paper_literal_gradient(X, theta_h, j_h, gains)
        assert np.all(b[3:] == 0.0)
        fd = five_point(lambda h, X=X, y=y, t=theta_h, j=j_h:
                        paper_literal_potential(
              X @ lie.se3_exp(h * y), t, j, gains), 1e-3)
        K_c = paper_literal_weight(theta_h, j_h, gains)
        sym = 0.5 * (K_c + K_c.T)
        true = 2.0 * phi_bar_ref((np.eye(4) - np.linalg.inv(X)) @ sym)
        assert fd == pytest.approx(true @ y, rel=1e-8, abs=1e-8)
        assert abs(fd - b @ y) > 1e-3 * abs(fd)
        assert abs(fd - 2.0 * b @ y) > 1e-3 * abs(fd)


@pytest.mark.slow
def test_paper_jump_target_matches_dense_grid():
    gains = ControllerGains(k_c=[200.0, 300.0, 450.0, 300.0])
    rng = np.random.default_rng(3)
    grid = np.linspace(-gains.theta_bar, gains.theta_bar, 4001)
    for _ in range(5):
        X = lie.psi(quaternion_rotation(rng.normal(size=4)),
                    rng.normal(size=3))
        theta_h, j_h = 0.2, 2
        margin, (t_best, j_best) = paper_literal_jump_target(
X, theta_h, j_h, gains)
        values = [paper_literal_potential(X, t, j, gains)
    for j in (1, 2, 3) for t in grid]
        u = paper_literal_potential(X, theta_h, j_h, gains)
        assert margin == pytest.approx(u - min(values), abs=1e-5)
        assert margin >= u - min(values) - 1e-9
        assert abs(t_best) <= gains.theta_bar
        assert paper_literal_potential(X, t_best, j_best, gains) == \
            pytest.approx(u - margin, abs=1e-9)


# --------------------------------------------------------------------------
# candidates, jump target, gap* (section 3.5)


def test_candidates_and_jump_target():
    gains = ControllerGains()
    c = candidates(gains)
    assert len(c) == 7
    assert sum(1 for t, _ in c if t == 0.0) == 1
    assert sorted((t, j) for t, j in c if t != 0.0) == sorted(
        (s * math.pi / 10, j) for j in (1, 2, 3) for s in (1, -1))
    rng = np.random.default_rng(4)
    for _ in range(20):
        X = lie.psi(quaternion_rotation(rng.normal(size=4)),
                    rng.normal(size=3))
        theta, j = float(rng.uniform(-2, 2)), int(rng.integers(1, 4))
        margin, best = reference.jump_target(X, theta, j, gains)
        values = [reference.potential(X, t, jj, gains) for t, jj in c]
        assert margin == pytest.approx(
            reference.potential(X, theta, j, gains) - min(values))
        assert reference.potential(X, *best, gains) == pytest.approx(
            min(values))
        assert reference.in_jump_set(X, theta, j, gains) == (
            margin >= gains.delta_value)


def test_gap_star_section_3_5_values():
    assert gap_star(ControllerGains.paper()) == pytest.approx(
        4.85, abs=5e-3)
    assert gap_star(ControllerGains.damped()) == pytest.approx(
        2.39, abs=5e-3)
    assert ControllerGains.paper().delta_value == pytest.approx(
        2.43, abs=5e-3)
    assert ControllerGains.damped().delta_value == pytest.approx(
        1.19, abs=5e-3)
    distinct = ControllerGains(k_c=[250.0, 300.0, 350.0, 300.0])
    assert gap_star(distinct) == pytest.approx(21.98, abs=5e-3)
    wide = ControllerGains(theta_bar=math.pi / 4)
    assert gap_star(wide) == pytest.approx(27.7, abs=5e-2)
    k = 300.0
    tb = math.pi / 10
    assert gap_star(ControllerGains()) == pytest.approx(
        4 * k / 3 * math.sin(tb / 2) ** 2 - 50.0 * tb**2, rel=1e-12)


@pytest.mark.parametrize("gamma", [100.0, 150.0])
def test_gap_star_equal_gains_by_sampling(gamma):
    """K1 = kI: every rotation by pi is critical; 20 000 sampled axes."""
    gains = ControllerGains(gamma=gamma)
    u = random_axes(np.random.default_rng(5), 20000)
    R = expm_b(math.pi * u)
    assert np.max(np.abs(phi_b(300.0 * R))) < 1e-9  # all critical
    dec = best_decrease(gains, R)
    gap = gap_star(gains)
    assert dec.min() >= gap - 1e-9
    assert dec.min() <= gap + 0.2
    worst = best_decrease(gains, expm_b(math.pi * AXIS_111[None]))
    assert worst[0] == pytest.approx(gap, abs=1e-9)
    # the distinct-k formula would claim 2k(1 - cos) - s: far too large
    s = 0.5 * gamma * gains.theta_bar**2
    assert dec.min() < 600.0 * (1 - math.cos(gains.theta_bar)) - s - 10.0


@pytest.mark.parametrize("k_c, worst_axis, tol", [
    ([250.0, 300.0, 350.0], [0, 0, 1], 1e-9),  # distinct: Re(pi, e3)
    ([350.0, 250.0, 300.0], [1, 0, 0], 1e-9),  # unsorted distinct
    ([300.0, 300.0, 400.0], [1, 1, 0], 0.1),   # two equal, k_s < 2 k_r
    ([250.0, 300.0, 300.0], [0, 1, 1], 0.1),   # two equal, k_s < k_r
    ([300.0, 300.0, 700.0], [0, 0, 1], 1e-9),  # two equal, k_s > 2 k_r
    ([300.0, 300.0, 300.0], [1, 1, 1], 0.3),   # all equal (a sphere)
])
@pytest.mark.slow
def test_gap_star_by_sampling_critical_points(k_c, worst_axis, tol):
    """Critical points found by Gauss-Newton from 2000 random pi-rotation
    axes; the closed form is the minimum decrease over them (exactly when
    the worst critical point is isolated, to within the sampling density
    on a circle or sphere of critical points) and is attained at the
    predicted worst critical point."""
    gains = ControllerGains(k_c=k_c + [300.0])
    K1 = np.diag(k_c)
    R0 = expm_b(math.pi * random_axes(np.random.default_rng(6), 2000))
    R, residual = critical_points(K1, R0)
    assert np.all(residual < 1e-9 * max(k_c))
    angle = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2,
                              -1, 1))
    undesired = angle > 0.1
    assert undesired.sum() > 1000
    dec = best_decrease(gains, R[undesired])
    gap = gap_star(gains)
    assert dec.min() >= gap - 1e-9
    assert dec.min() <= gap + tol
    axis = np.asarray(worst_axis, dtype=float)
    R_w = expm_b(math.pi * axis[None] / np.linalg.norm(axis))
    assert np.linalg.norm(phi_b(K1 @ R_w)) < 1e-9
    assert best_decrease(gains, R_w)[0] == pytest.approx(gap, abs=1e-9)
    if len(set(k_c)) == 3:
        # the distinct case's critical set is just Re(pi, e_i)
        assert np.allclose(np.abs(R[undesired]),
                           np.round(np.abs(R[undesired])), atol=1e-8)


def test_distinct_formula_is_wrong_when_gains_repeat():
    """docs/math.md section 3.5's distinct-k formula (k1 + k2)(1 - cos) - s
    overestimates gap* when two (or three) k's are equal and k_s < 2 k_r;
    the actual worst critical point lowers Phi by less."""
    for k_c, axis in (([300.0, 300.0, 400.0], [1, 1, 0]),
                      ([250.0, 300.0, 300.0], [0, 1, 1]),
                      ([300.0, 300.0, 300.0], [1, 1, 1])):
        gains = ControllerGains(k_c=k_c + [300.0])
        k1, k2, _ = sorted(k_c)
        c = 1 - math.cos(gains.theta_bar)
        naive = (k1 + k2) * c - 0.5 * gains.gamma * gains.theta_bar**2
        axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        R = expm_b(math.pi * axis[None])
        assert np.linalg.norm(phi_b(np.diag(k_c) @ R)) < 1e-9
        actual = best_decrease(gains, R)[0]
        assert actual < naive - 5.0
        assert actual == pytest.approx(gap_star(gains), abs=1e-9)


# --------------------------------------------------------------------------
# simulator: consistency with the numpy law


def test_simulator_follows_the_numpy_law():
    """Finite differences of a fine simulation reproduce zdot_cmd,
    thetadot and ydot = -g - K_d y (E13 feed-forward), and the recorded
    V equals lyapunov()."""
    gains = ControllerGains.paper()

    def z_d(t):
        return np.array([0.3 * math.sin(t), 0.2, 0.4 + 0.1 * t, 0.15,
                         0.1 * math.cos(2 * t), 0.05])

    def zdot_d(t):
        return np.array([0.3 * math.cos(t), 0.0, 0.1, 0.0,
                         -0.2 * math.sin(2 * t), 0.0])

    X_e0 = lie.psi(lie.rodrigues(0.7, [1, 2, 3]), [0.3, -0.5, 0.2])
    z0 = np.array([0.5, -1.0, 0.3, 0.2, 0.1, -0.4])
    dt = 1e-4
    r = simulate_rigid_body(X_e0, z0, z_d, zdot_d, gains, 0.05, dt=dt,
                     theta0=0.05, j0=2)
    assert np.all(r["jump_times"] == 0.0)  # FD below never straddles one
    for k in (1, 150, 400):
        X_e = lie.psi(r["R_e"][k], r["p_e"][k])
        t = r["t"][k]
        theta, j = r["theta"][k], int(r["j"][k])
        zdot_fd = (r["z"][k + 1] - r["z"][k - 1]) / (2 * dt)
        cmd = reference.commanded_twist_rate(X_e, r["z"][k], z_d(t), zdot_d(t),
                                       theta, j, gains)
        np.testing.assert_allclose(zdot_fd, cmd, rtol=1e-5, atol=1e-4)
        theta_fd = (r["theta"][k + 1] - r["theta"][k - 1]) / (2 * dt)
        assert theta_fd == pytest.approx(
            reference.theta_rate(X_e, theta, j, gains), rel=1e-5, abs=1e-6)

        def y_at(m):
            X = lie.psi(r["R_e"][m], r["p_e"][m])
            return reference.twist_error(X, r["z"][m], z_d(r["t"][m]))[1]

        y = y_at(k)
        ydot_fd = (y_at(k + 1) - y_at(k - 1)) / (2 * dt)
        np.testing.assert_allclose(
            ydot_fd, -reference.gradient(X_e, theta, j, gains) - gains.k_d * y,
            rtol=1e-5, atol=1e-4)
        assert r["V"][k] == pytest.approx(
            reference.lyapunov(X_e, r["z"][k], z_d(t), theta, j, gains),
            rel=1e-12)


def test_simulator_paper_variant_follows_eq37():
    X_e0 = lie.psi(lie.rodrigues(0.9, [1, -1, 2]), [0.3, -0.5, 0.2])
    z0 = np.array([0.5, -1.0, 0.3, 0.2, 0.1, -0.4])
    dt = 1e-4
    # k_c = 300 I4: U >= 0 = U(theta_h = 0), so the jump at t = 0 goes to
    # theta_h = 0, i.e. K_c = 0 (E8)
    gains = ControllerGains.paper()
    r = simulate_rigid_body(X_e0, z0, Z_D, None, gains, 0.01, dt=dt,
                     variant="paper_literal", theta0=0.25, j0=3)
    np.testing.assert_array_equal(r["jump_times"], [0.0])
    assert np.all(r["theta"] == 0.0) and np.all(r["Phi"] == 0.0)
    # distinct k_c: the exact argmin over Xi is interior or an end point;
    # the simulator's jump must agree with paper_literal_jump_target
    gains = ControllerGains(k_c=[150.0, 300.0, 600.0, 300.0])
    for X0, theta0, j0 in ((X_e0, 0.25, 3), (start(AXIS_111), 0.0, 1),
                           (start([1, 2, 0], 2.0), -0.3, 2)):
        margin, best = paper_literal_jump_target(X0, theta0, j0, gains)
        r = simulate_rigid_body(X0, z0, Z_D, None, gains, 0.002, dt=dt,
                         variant="paper_literal", theta0=theta0,
                         j0=j0)
        if margin >= gains.delta_value:
            np.testing.assert_array_equal(r["jump_times"], [0.0])
            assert r["theta"][0] == pytest.approx(best[0], abs=1e-9)
            assert r["j"][0] == best[1]
        else:
            assert len(r["jump_times"]) == 0
    # flows with h held (hybrid=False) follow eq. 37 with K_c != 0
    r = simulate_rigid_body(X_e0, z0, Z_D, None, gains, 0.03, dt=dt,
                     hybrid=False, variant="paper_literal",
                     theta0=0.25, j0=3)
    assert np.all(r["theta"] == 0.25) and np.all(r["j"] == 3)
    for k in (1, 200):
        X_e = lie.psi(r["R_e"][k], r["p_e"][k])
        zdot_fd = (r["z"][k + 1] - r["z"][k - 1]) / (2 * dt)
        ref = paper_literal_twist_rate(X_e, r["z"][k], Z_D, 0.25, 3,
                             gains)
        np.testing.assert_allclose(zdot_fd, ref, rtol=1e-5, atol=1e-4)
        assert r["V"][k] == pytest.approx(paper_literal_lyapunov(
X_e, r["z"][k], Z_D, 0.25, 3, gains), rel=1e-12)


def test_simulator_is_fourth_order_and_kinematically_consistent():
    gains = ControllerGains.paper()
    X_e0 = lie.psi(lie.rodrigues(0.4, [1, 2, 3]), [0.3, -0.5, 0.2])
    z0 = np.array([0.5, -1.0, 0.3, 0.2, 0.1, -0.4])

    def z_d(t):
        return np.array([0.3 * math.sin(t), 0.2, 0.4, 0.15, 0.0, 0.05])

    def zdot_d(t):
        return np.array([0.3 * math.cos(t), 0, 0, 0, 0, 0])

    runs = {dt: simulate_rigid_body(X_e0, z0, z_d, zdot_d, gains, 0.4,
                             dt=dt, X_d0=X_D0)
            for dt in (4e-3, 2e-3, 1e-3, 2.5e-4)}
    ref = runs[2.5e-4]

    def err(r):
        return (np.abs(r["X"][-1] - ref["X"][-1]).max()
                + np.abs(r["z"][-1] - ref["z"][-1]).max()
                + abs(r["theta"][-1] - ref["theta"][-1]))

    e = [err(runs[dt]) for dt in (4e-3, 2e-3, 1e-3)]
    assert e[0] / e[1] > 12.0 and e[1] / e[2] > 12.0
    # X and X_d obey X^-1 dX/dt = wedge(z), X_d^-1 dX_d/dt = wedge(z_d)
    r, dt = runs[2.5e-4], 2.5e-4
    X, X_d = r["X"], r["X_d"]
    for k in (1, 800, 1500):
        zfd = lie.vee(np.linalg.inv(X[k]) @ (X[k + 1] - X[k - 1]) / (2 * dt))
        np.testing.assert_allclose(zfd, r["z"][k], atol=5e-5)
        zdfd = lie.vee(np.linalg.inv(X_d[k])
                       @ (X_d[k + 1] - X_d[k - 1]) / (2 * dt))
        np.testing.assert_allclose(zdfd, z_d(r["t"][k]), atol=1e-8)
    np.testing.assert_allclose((np.linalg.inv(X_d[-1]) @ X[-1])[:3, :3],
                               r["R_e"][-1], atol=1e-12)


# --------------------------------------------------------------------------
# closed loop (docs/math.md sections 3.4, 3.5, 6.2)

# docs/math.md section 6.2, corrected hybrid, K_d = 5: (t_att, t_pos, jumps)
REFERENCE_62 = {
    "e1": ([1.0, 0.0, 0.0], 0.86, 1.88, 3),
    "111": (AXIS_111, 1.73, 1.83, 3),
    "random": (AXIS_RANDOM, 1.53, 1.85, 4),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(REFERENCE_62))
def test_hybrid_law_converges_from_180_degrees(case):
    axis, t_att_ref, t_pos_ref, jumps_ref = REFERENCE_62[case]
    gains = ControllerGains.paper()
    X_e0 = start(axis)
    r = simulate_rigid_body(X_e0, np.zeros(6), Z_D, None, gains, 6.0,
                     X_d0=X_D0)
    t_att = settle_time(r["t"], r["att_deg"], 1.0)
    t_pos = settle_time(r["t"], r["pos_m"], 0.01)
    assert t_att < 5.0 and t_pos < 5.0
    assert r["att_deg"][-1] < 1e-3 and r["pos_m"][-1] < 1e-6
    np.testing.assert_allclose(r["X"][0], X_D0 @ X_e0, atol=1e-15)
    np.testing.assert_allclose(r["X"][-1], r["X_d"][-1], atol=1e-6)
    # jumps: one at t = 0, each lowering Phi by >= delta
    assert len(r["jump_times"]) >= 1 and r["jump_times"][0] == 0.0
    assert np.all(r["jump_drop"] >= r["delta"])
    phi_after = reference.potential(X_e0, r["theta"][0], r["j"][0], gains)
    assert reference.potential(X_e0, 0.0, 1, gains) - phi_after >= r["delta"]
    assert phi_after == pytest.approx(r["Phi"][0], rel=1e-12)
    for t_jump in r["jump_times"][1:]:
        k = int(round(t_jump / 1e-3))
        # V is non-increasing on the flow step, then drops by >= delta
        assert r["V"][k - 1] - r["V"][k] >= r["delta"]
    assert r["delta"] == pytest.approx(2.427, abs=1e-3)
    # V never rises on flows (docs/math.md: <= 2e-12 per step)
    assert r["dV_flow"].max() <= 1e-9
    # docs/math.md section 6.2 numbers, roughly
    assert t_att == pytest.approx(t_att_ref, abs=0.1)
    assert t_pos == pytest.approx(t_pos_ref, abs=0.1)
    assert abs(len(r["jump_times"]) - jumps_ref) <= 1


@pytest.mark.parametrize("axis", [[1.0, 0.0, 0.0], AXIS_111])
def test_damped_gain_set_converges_faster_in_position(axis):
    gains = ControllerGains.damped()
    r = simulate_rigid_body(start(axis), np.zeros(6), Z_D, None, gains,
                     3.0)
    assert r["dV_flow"].max() <= 1e-9
    assert np.all(r["jump_drop"] >= r["delta"])
    assert r["jump_times"][0] == 0.0
    # docs/math.md: 1.45 / 1.42 s attitude, 0.47 / 0.52 s position, 1 jump
    assert settle_time(r["t"], r["att_deg"], 1.0) == pytest.approx(
        1.44, abs=0.1)
    assert settle_time(r["t"], r["pos_m"], 0.01) < 0.6


@pytest.mark.slow
def test_smooth_law_lingers_at_180_degrees_hybrid_does_not():
    gains = ControllerGains.paper()
    dt = 1e-3
    # (a) about e1 with z(0) = 0: y(0) is tangent to the pi-sphere
    X0 = start([1.0, 0.0, 0.0])
    smooth = simulate_rigid_body(X0, np.zeros(6), Z_D, None, gains, 4.0,
                          hybrid=False)
    hybrid = simulate_rigid_body(X0, np.zeros(6), Z_D, None, gains, 1.0)
    assert np.sum(smooth["att_deg"] > 179.0) * dt > 0.5
    assert len(smooth["jump_times"]) == 0
    assert np.all(smooth["theta"] == 0.0)
    assert np.sum(hybrid["att_deg"] > 179.0) * dt <= 0.05
    # (b) about (1,1,1)/sqrt(3) with y(0) = 0 and a 1e-12 rad perturbation
    # (the pi-sphere is invariant for the smooth law; it escapes at the
    # unstable rate ~22 1/s)
    R0 = lie.rodrigues(math.pi, AXIS_111) @ lie.so3_exp([1e-12, 0, 0])
    X0 = lie.psi(R0, P_E0)
    z0 = reference.twist_error(X0, np.zeros(6), Z_D)[0]
    smooth = simulate_rigid_body(X0, z0, Z_D, None, gains, 4.0,
                          hybrid=False)
    hybrid = simulate_rigid_body(X0, z0, Z_D, None, gains, 1.0)
    assert np.sum(smooth["att_deg"] > 179.0) * dt > 0.5
    assert np.sum(hybrid["att_deg"] > 179.0) * dt <= 0.05


@pytest.mark.slow
def test_monte_carlo_random_initial_errors_converge():
    """docs/math.md section 6.2: 30 runs, uniform attitude, p_e in [-1, 1]^3,
    z(0) = 0, K_d = 5 set; all converge, V non-increasing on flows."""
    gains = ControllerGains.paper()
    rng = np.random.default_rng(7)
    jumped = 0
    for _ in range(30):
        R0 = quaternion_rotation(rng.normal(size=4))
        X0 = lie.psi(R0, rng.uniform(-1.0, 1.0, size=3))
        r = simulate_rigid_body(X0, np.zeros(6), Z_D, None, gains, 3.5)
        assert settle_time(r["t"], r["att_deg"], 1.0) < 3.0
        assert settle_time(r["t"], r["pos_m"], 0.01) < 3.0
        assert r["att_deg"][-1] < 0.05 and r["pos_m"][-1] < 1e-3
        assert r["dV_flow"].max() <= 1e-9
        assert np.all(r["jump_drop"] >= r["delta"])
        jumped += len(r["jump_times"]) > 0
    assert jumped >= 15


@pytest.mark.parametrize("angle, axis, att_ref", [
    (math.pi, AXIS_111, 177.4),
    (math.pi / 3, AXIS_111, 57.5),
    (math.pi, [1.0, 0.0, 0.0], 180.0),
])
@pytest.mark.slow
def test_paper_literal_law_does_not_converge(angle, axis, att_ref):
    """E8: from (180 deg, 1.375 m) docs/math.md reports 177.4 deg / 1.313 m
    after 10 s and from 60 deg 57.5 deg / 1.313 m; the corrected law
    converges from the same state."""
    gains = ControllerGains.paper()
    X0 = start(axis, angle)
    for theta0 in (0.0, gains.theta_bar):
        paper = simulate_rigid_body(X0, np.zeros(6), Z_D, None, gains,
                             10.0, variant="paper_literal",
                             theta0=theta0)
        assert paper["att_deg"][-1] == pytest.approx(att_ref, abs=0.3)
        assert paper["pos_m"][-1] == pytest.approx(1.313, abs=2e-3)
        assert paper["att_deg"][-1] > 45.0 and paper["pos_m"][-1] > 1.0
    corrected = simulate_rigid_body(X0, np.zeros(6), Z_D, None, gains,
                             10.0)
    assert corrected["att_deg"][-1] < 1e-3
    assert corrected["pos_m"][-1] < 1e-6


# --------------------------------------------------------------------------
# validation


@pytest.mark.parametrize("field_name, value", [
    ("k_c", [300.0, -1.0, 300.0, 300.0]),
    ("k_c", [300.0, 0.0, 300.0, 300.0]),
    ("k_c", [300.0, 300.0, 300.0]),
    ("k_c", [300.0, math.nan, 300.0, 300.0]),
    ("k_d", -1.0),
    ("k_d", math.inf),
    ("theta_bar", 0.0),
    ("theta_bar", 4.0),
    ("gamma", -1.0),
    ("gamma", 1e4),  # gap* <= 0
    ("k_theta", 0.0),
    ("k_theta", math.nan),
    ("delta", 0.0),
    ("delta", 4.86),  # above gap* = 4.854
    ("delta", -1.0),
    ("delta", math.nan),
])
def test_bad_gains_raise_naming_the_field(field_name, value):
    gains = ControllerGains(**{field_name: value})
    with pytest.raises(ValueError, match=rf"^controller\.{field_name}\b"):
        gains.validate()
    with pytest.raises(ValueError, match=rf"^ctl\.{field_name}\b"):
        gains.validate(prefix="ctl")
    with pytest.raises(ValueError, match=field_name):
        simulate_rigid_body(np.eye(4), np.zeros(6), Z_D, None, gains,
                     0.01)


def test_good_gains_validate():
    for gains in (ControllerGains(), ControllerGains.paper(),
                  ControllerGains.damped(),
                  ControllerGains(delta=4.85)):
        assert gains.validate() is gains
    assert ControllerGains(k_d=0.0).validate().k_d == 0.0


def test_the_paper_set_is_the_defaults_of_section_3_5():
    paper = ControllerGains.paper()
    assert (paper.k_c, paper.k_d, paper.gamma, paper.k_theta) == (
        [300.0] * 4, 5.0, 100.0, 0.1)
    assert paper.theta_bar == pytest.approx(np.pi / 10)
    assert paper.delta is None
