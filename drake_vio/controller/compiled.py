"""The controller's sample on compiled kernels (numba; docs/performance.md,
"Issue 31").

The same formulas as the float ``kernel`` (the corrected law of
docs/math.md §3.2-§3.5, which tests/test_controller_kernel.py checks
against the numpy ``reference``), on numpy arrays, compiled by numba:

* ``tool_error``: X_e = X_WTd⁻¹ X_WS X_ST (§3.1) as (R_e row-major (9),
  p_e (3)), from X_WTd as a 12-vector (the trajectory's Drake blocks);
* ``split_pose``: the same from X_e composed by Drake (an abstract
  ``desired_pose`` input);
* ``flow``: (ż_cmd, θ̇) of §3.4, the law's command;
* ``theta_rate``: θ̇ alone;
* ``jump_test``: the jump test of §3.5 (margin, θ⁺, j⁺);
* ``inverse_6x6``: J_E⁻¹ by Gauss-Jordan elimination with partial
  pivoting (np.linalg.inv's wrapping costs more than the arithmetic);
* ``task_acceleration``: v̇_des = J_E⁻¹ (ż_cmd − J̇q̇);
* ``friction``: F̂(q̇) = F_C tanh(q̇/ε_c) + b q̇.

``CompiledLaw`` puts the first four behind the float law's interface, so
the controller calls either. tests/test_controller_compiled.py checks
every kernel against the float ``kernel`` and numpy. With
``NUMBA_DISABLE_JIT=1`` the kernels run as the plain Python they are
(slowly), so the suite can run without compiling.
"""

import math

import numpy as np
from numba import njit
from numba.types import Tuple, boolean, float64, int64

from drake_vio.controller.kernel import CorrectedLaw

# Compiled when the module is imported (explicit signatures), not at the
# first call: a first call inside a run would stall it for seconds. numba
# caches the machine code beside the module.
_FAST = dict(cache=True, nogil=True)
_V = float64[:]
_M = float64[:, :]
_VV = Tuple((float64[::1], float64[::1]))


@njit(_VV(_M), **_FAST)
def split_pose(X):
    """(R (9, row-major), p (3)) of a 3×4 pose matrix [R | p].

    The controller composes X_e = X_WTd⁻¹ X_WS X_ST with Drake's
    ``RigidTransform`` (two calls) and splits it here: Drake's products
    round differently from plain arithmetic (they fuse multiply-adds),
    and exact ties of the jump test (an error of exactly 180°, whose two
    candidates ±θ̄ are equal) are decided by that round-off.
    """
    R = np.empty(9)
    p = np.empty(3)
    for r in range(3):
        for c in range(3):
            R[3 * r + c] = X[r, c]
        p[r] = X[r, 3]
    return R, p


@njit(_VV(_V, _M, _M), **_FAST)
def tool_error(y_WTd, X_WS, X_ST):
    """(R_e (9, row-major), p_e (3)) of X_e = X_WTd⁻¹ X_WS X_ST for X_WTd
    as [R row-major (9); p (3)] and 3×4 pose matrices [R | p] of X_WS,
    X_ST."""
    R_WT = np.empty((3, 3))
    p_WT = np.empty(3)
    for r in range(3):
        for c in range(3):
            R_WT[r, c] = (X_WS[r, 0] * X_ST[0, c] + X_WS[r, 1] * X_ST[1, c]
                          + X_WS[r, 2] * X_ST[2, c])
        p_WT[r] = X_WS[r, 3] + (X_WS[r, 0] * X_ST[0, 3]
                                + X_WS[r, 1] * X_ST[1, 3]
                                + X_WS[r, 2] * X_ST[2, 3])
    R_e = np.empty(9)
    p_e = np.empty(3)
    d0 = p_WT[0] - y_WTd[9]
    d1 = p_WT[1] - y_WTd[10]
    d2 = p_WT[2] - y_WTd[11]
    for r in range(3):
        for c in range(3):
            R_e[3 * r + c] = (y_WTd[r] * R_WT[0, c] + y_WTd[3 + r] * R_WT[1, c]
                              + y_WTd[6 + r] * R_WT[2, c])
        p_e[r] = y_WTd[r] * d0 + y_WTd[3 + r] * d1 + y_WTd[6 + r] * d2
    return R_e, p_e


@njit(**_FAST)
def _axis_rotation(theta, axis):
    """ℜ(θ, e_axis) (9, row-major), ``axis`` 0, 1 or 2."""
    c, s = math.cos(theta), math.sin(theta)
    R = np.zeros(9)
    if axis == 0:
        R[0], R[4], R[5], R[7], R[8] = 1.0, c, -s, s, c
    elif axis == 1:
        R[0], R[2], R[4], R[6], R[8] = c, s, 1.0, -s, c
    else:
        R[0], R[1], R[3], R[4], R[8] = c, -s, s, c, 1.0
    return R


@njit(**_FAST)
def _mat_t_vec(A, x0, x1, x2):
    """Aᵀ x for a row-major 3×3 A (9)."""
    return (A[0] * x0 + A[3] * x1 + A[6] * x2,
            A[1] * x0 + A[4] * x1 + A[7] * x2,
            A[2] * x0 + A[5] * x1 + A[8] * x2)


@njit(Tuple((float64[::1], float64))(
    _V, _V, _V, float64, int64, _V, _V, _V, float64, _V, float64, float64,
    boolean, boolean), **_FAST)
def flow(R_e, p_e, z, theta, j, z_d, zdot_d, k, k4, k_d6, gamma, k_theta,
         hybrid, feedforward):
    """(ż_cmd (6), θ̇) of ``kernel.CorrectedLaw.flow`` (docs/math.md §3.4):
    ż_cmd = Ad_{X_e⁻¹} ż_d + ad_a y − g − K_d y, θ̇ = −k_θ ∂Φ/∂θ."""
    # a = Ad_{X_e⁻¹} z_d, y = z − a.
    w0, w1, w2 = z_d[0], z_d[1], z_d[2]
    c0 = w1 * p_e[2] - w2 * p_e[1]
    c1 = w2 * p_e[0] - w0 * p_e[2]
    c2 = w0 * p_e[1] - w1 * p_e[0]
    a = np.empty(6)
    a[0], a[1], a[2] = _mat_t_vec(R_e, w0, w1, w2)
    a[3], a[4], a[5] = _mat_t_vec(R_e, z_d[3] + c0, z_d[4] + c1,
                                  z_d[5] + c2)
    y = np.empty(6)
    for i in range(6):
        y[i] = z[i] - a[i]
    # f = φ(K1 R_e R_θ), g_w = R_θ f, g_v = R_eᵀ p_e.
    R_theta = _axis_rotation(theta, j - 1)
    KR = np.empty(9)
    for r in range(3):
        for c in range(3):
            KR[3 * r + c] = k[r] * (R_e[3 * r] * R_theta[c]
                                    + R_e[3 * r + 1] * R_theta[3 + c]
                                    + R_e[3 * r + 2] * R_theta[6 + c])
    f0 = 0.5 * (KR[7] - KR[5])
    f1 = 0.5 * (KR[2] - KR[6])
    f2 = 0.5 * (KR[3] - KR[1])
    g = np.empty(6)
    g[0] = R_theta[0] * f0 + R_theta[1] * f1 + R_theta[2] * f2
    g[1] = R_theta[3] * f0 + R_theta[4] * f1 + R_theta[5] * f2
    g[2] = R_theta[6] * f0 + R_theta[7] * f1 + R_theta[8] * f2
    g[3], g[4], g[5] = _mat_t_vec(R_e, p_e[0], p_e[1], p_e[2])
    zdot = np.empty(6)
    for i in range(3):
        zdot[i] = -2.0 * g[i] - k_d6[i] * y[i]
        zdot[3 + i] = -k4 * g[3 + i] - k_d6[3 + i] * y[3 + i]
    if feedforward:
        # ad_a y = [a_w × y_w; a_v × y_w + a_w × y_v].
        b = np.empty(6)
        b[0] = a[1] * y[2] - a[2] * y[1]
        b[1] = a[2] * y[0] - a[0] * y[2]
        b[2] = a[0] * y[1] - a[1] * y[0]
        b[3] = (a[4] * y[2] - a[5] * y[1]) + (a[1] * y[5] - a[2] * y[4])
        b[4] = (a[5] * y[0] - a[3] * y[2]) + (a[2] * y[3] - a[0] * y[5])
        b[5] = (a[3] * y[1] - a[4] * y[0]) + (a[0] * y[4] - a[1] * y[3])
        e0, e1, e2 = zdot_d[0], zdot_d[1], zdot_d[2]
        d0 = e1 * p_e[2] - e2 * p_e[1]
        d1 = e2 * p_e[0] - e0 * p_e[2]
        d2 = e0 * p_e[1] - e1 * p_e[0]
        al = _mat_t_vec(R_e, e0, e1, e2)
        li = _mat_t_vec(R_e, zdot_d[3] + d0, zdot_d[4] + d1, zdot_d[5] + d2)
        for i in range(3):
            zdot[i] = zdot[i] + (b[i] + al[i])
            zdot[3 + i] = zdot[3 + i] + (b[3 + i] + li[i])
    thetadot = 0.0
    if hybrid:
        phi_j = (f0, f1, f2)[j - 1]
        thetadot = -k_theta * (2.0 * phi_j + gamma * theta)
    return zdot, thetadot


@njit(float64(_V, float64, int64, _V, float64, float64), **_FAST)
def theta_rate(R_e, theta, j, k, gamma, k_theta):
    """θ̇ alone (``kernel.CorrectedLaw.theta_rate``)."""
    R_theta = _axis_rotation(theta, j - 1)
    if j == 1:
        r, c = 2, 1
    elif j == 2:
        r, c = 0, 2
    else:
        r, c = 1, 0
    upper = k[c] * (R_e[3 * c] * R_theta[r] + R_e[3 * c + 1] * R_theta[3 + r]
                    + R_e[3 * c + 2] * R_theta[6 + r])
    lower = k[r] * (R_e[3 * r] * R_theta[c] + R_e[3 * r + 1] * R_theta[3 + c]
                    + R_e[3 * r + 2] * R_theta[6 + c])
    return -k_theta * (2.0 * (0.5 * (lower - upper)) + gamma * theta)


@njit(Tuple((float64, float64, int64))(
    _V, float64, int64, _V, float64, float64, float64, float64), **_FAST)
def jump_test(R_e, theta, j, k, gamma, theta_bar, cos_bar, sin_bar):
    """(margin, θ⁺, j⁺) of ``kernel.CorrectedLaw.jump_test`` (§3.5): the
    candidates θ = 0, then (±θ̄, j) for j = 1, 2, 3, ties to the first."""
    k0, k1, k2 = k[0], k[1], k[2]
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = (R_e[0], R_e[1], R_e[2], R_e[3],
                                          R_e[4], R_e[5], R_e[6], R_e[7],
                                          R_e[8])
    terms = np.empty((3, 3))
    terms[0, 0], terms[0, 1], terms[0, 2] = (k0 * r0, k1 * r4 + k2 * r8,
                                             k1 * r5 - k2 * r7)
    terms[1, 0], terms[1, 1], terms[1, 2] = (k1 * r4, k0 * r0 + k2 * r8,
                                             k2 * r6 - k0 * r2)
    terms[2, 0], terms[2, 1], terms[2, 2] = (k2 * r8, k0 * r0 + k1 * r4,
                                             k0 * r1 - k1 * r3)
    a, b, c = terms[j - 1, 0], terms[j - 1, 1], terms[j - 1, 2]
    trace_now = a + b * math.cos(theta) + c * math.sin(theta)
    best_theta, best_j = 0.0, j
    best_value = -(terms[0, 0] + terms[0, 1])
    s = 0.5 * gamma * theta_bar * theta_bar
    for axis in range(3):
        a, b, c = terms[axis, 0], terms[axis, 1], terms[axis, 2]
        for sign in (1.0, -1.0):
            value = s - (a + b * cos_bar + sign * c * sin_bar)
            if value < best_value:
                best_theta, best_j, best_value = (sign * theta_bar,
                                                  axis + 1, value)
    margin = 0.5 * gamma * theta * theta - trace_now - best_value
    return margin, best_theta, best_j


@njit(Tuple((float64[:, ::1], boolean))(_M), **_FAST)
def inverse_6x6(J):
    """(J⁻¹, True), or (anything, False) when a pivot vanishes: Gauss-
    Jordan elimination with partial pivoting."""
    n = J.shape[0]
    A = J.copy()
    inv = np.eye(n)
    for col in range(n):
        pivot = col
        big = abs(A[col, col])
        for r in range(col + 1, n):
            if abs(A[r, col]) > big:
                pivot, big = r, abs(A[r, col])
        if big == 0.0:
            return inv, False
        if pivot != col:
            for c in range(n):
                A[col, c], A[pivot, c] = A[pivot, c], A[col, c]
                inv[col, c], inv[pivot, c] = inv[pivot, c], inv[col, c]
        scale = 1.0 / A[col, col]
        for c in range(n):
            A[col, c] *= scale
            inv[col, c] *= scale
        for r in range(n):
            if r != col:
                factor = A[r, col]
                if factor != 0.0:
                    for c in range(n):
                        A[r, c] -= factor * A[col, c]
                        inv[r, c] -= factor * inv[col, c]
    return inv, True


@njit(float64(_M), **_FAST)
def frobenius_sq(A):
    """‖A‖_F²."""
    total = 0.0
    for r in range(A.shape[0]):
        for c in range(A.shape[1]):
            total += A[r, c] * A[r, c]
    return total


@njit(float64[::1](_M, _V, _V), **_FAST)
def task_acceleration(J_inv, zdot_cmd, bias):
    """v̇_des = J_E⁻¹ (ż_cmd − J̇q̇)."""
    n = J_inv.shape[0]
    out = np.empty(n)
    for r in range(n):
        total = 0.0
        for c in range(n):
            total += J_inv[r, c] * (zdot_cmd[c] - bias[c])
        out[r] = total
    return out


@njit(float64[::1](_V, _V, _V, float64), **_FAST)
def friction(v, coulomb, viscous, epsilon):
    """F̂(q̇) = F_C tanh(q̇/ε_c) + b q̇ (``friction.friction_torque``)."""
    out = np.empty(v.shape[0])
    for i in range(v.shape[0]):
        out[i] = coulomb[i] * math.tanh(v[i] / epsilon) + viscous[i] * v[i]
    return out


class CompiledLaw:
    """The corrected law (``kernel.CorrectedLaw``'s interface) on the
    compiled kernels: ``flow``, ``theta_rate`` and ``jump_test`` take and
    give arrays; ``potential`` and ``lyapunov`` (diagnostic outputs) are
    the float law's.

    Args: as ``kernel.CorrectedLaw``'s.
    """

    paper = False

    def __init__(self, gains, hybrid=True, feedforward=True):
        self._floats = law = CorrectedLaw(gains, hybrid, feedforward)
        self.hybrid, self.feedforward = law.hybrid, law.feedforward
        self._k = np.array(law.k)
        self._k_d6 = np.array(law.k_d6)
        self._constants = (law.k4, law.gamma, law.k_theta)
        self._bar = (law.theta_bar, law._cos_bar, law._sin_bar)

    def flow(self, R_e, p_e, z, theta, j, z_d, zdot_d=None):
        """(ż_cmd (6), θ̇, None): ``kernel.CorrectedLaw.flow`` without y
        (nothing in the controller reads it)."""
        k4, gamma, k_theta = self._constants
        zdot, thetadot = flow(
            R_e, p_e, z, theta, j, z_d,
            _ZERO6 if zdot_d is None else zdot_d, self._k, k4, self._k_d6,
            gamma, k_theta, self.hybrid, self.feedforward)
        return zdot, thetadot, None

    def theta_rate(self, R_e, theta, j):
        _, gamma, k_theta = self._constants
        return theta_rate(R_e, theta, j, self._k, gamma, k_theta)

    def jump_test(self, R_e, p_e, theta, j):
        margin, theta_plus, j_plus = jump_test(
            R_e, theta, j, self._k, self._constants[1], *self._bar)
        return margin, (theta_plus, int(j_plus))

    def potential(self, R_e, p_e, theta, j):
        return self._floats.potential(R_e, p_e, theta, j)

    def lyapunov(self, R_e, p_e, z, z_d, theta, j):
        return self._floats.lyapunov(R_e, p_e, z, z_d, theta, j)


_ZERO6 = np.zeros(6)

__all__ = ["CompiledLaw", "flow", "friction", "frobenius_sq",
           "inverse_6x6", "jump_test", "task_acceleration", "split_pose",
           "theta_rate", "tool_error"]
