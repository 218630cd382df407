"""Hybrid task-space control law on SE(3), pure numpy (no Drake).

Section numbers refer to docs/math.md; equation numbers
are the paper's (Hashemi & Mattila 2023, ``\\label{eqN}``).

Conventions (docs/math.md section 1):

* twists are ``z = [omega; v]`` (angular first), ``wedge``/``vee`` and
  ``Ad``/``ad`` as in ``drake_vio.lie``;
* ``X_e = X_d^-1 X = Psi(R_e, p_e)`` is the tracking error, ``z`` the
  end-effector body twist, ``z_d`` the desired body twist (section 3.1);
* the hybrid state is ``h = (theta, j)`` with ``theta`` a real angle and
  ``j`` in {1, 2, 3} the index of the rotation axis ``e_j`` (1-based, as
  in docs/math.md); ``R_theta = Re(theta, e_j)``, ``X_theta = Psi(R_theta, 0)``.

Two laws are implemented:

* the corrected law of docs/math.md sections 3.2-3.5 (constant positive
  definite ``K_c = diag(k_c)``, auxiliary angle ``theta`` that flows,
  finite candidate set, ``0 < delta < gap*``);
* the paper's literal law (``paper_literal_*``, eqs. 26-29 and 37), kept
  only to reproduce errata E8-E10 and E14; it does not converge.

``simulate_rigid_body`` integrates the fully actuated rigid body
``zdot = zdot_cmd`` in closed loop with either law (docs/math.md section 6.2).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from drake_vio.lie import (
    ad,
    adjoint,
    hat,
    phi,
    phi_bar,
    psi,
    psi_inv,
    wedge,
)

_AXES = np.eye(3)
_I3 = np.eye(3)
_AXIS_HATS = tuple((hat(e), hat(e) @ hat(e)) for e in _AXES)
_VARIANTS = ("corrected", "paper_literal")


# --------------------------------------------------------------------------
# gains


@dataclass
class ControllerGains:
    """Gains of the hybrid controller (docs/math.md sections 3.2, 3.5, 3.6).

    Attributes:
        k_c: The four diagonal entries of ``K_c = diag(k_c1..k_c4)``;
            ``K1 = diag(k_c1..k_c3)`` weighs attitude, ``k4 = k_c4``
            position. All > 0 (section 3.2; paper: 300 I4).
        k_d: Twist damping ``K_d >= 0`` (section 3.4; paper: 5).
        theta_bar: Jump angle of the candidates ``(+-theta_bar, j)``,
            in (0, pi] (section 3.5; paper's Xi bound pi/10).
        gamma: Weight of ``gamma theta^2 / 2`` in the potential, > 0.
        k_theta: Gain of the theta flow ``thetadot = -k_theta dPhi/dtheta``,
            > 0 (section 3.4).
        delta: Jump threshold, in (0, gap*) (section 3.5); ``None`` means
            ``gap_star(gains) / 2`` (the recommended value).
    """

    k_c: list[float] = field(default_factory=lambda: [300.0] * 4)
    k_d: float = 5.0
    theta_bar: float = math.pi / 10
    gamma: float = 100.0
    k_theta: float = 0.1
    delta: float | None = None

    @classmethod
    def paper(cls) -> "ControllerGains":
        """The K_d = 5 set of sections 3.5/3.6: gamma = 100, k_theta = 0.1
        (delta = gap*/2 = 2.43)."""
        return cls(k_d=5.0, gamma=100.0, k_theta=0.1)

    @classmethod
    def damped(cls) -> "ControllerGains":
        """The K_d = 35 (zeta ~ 0.7 / 1.0) set of sections 3.5/3.6:
        gamma = 150, k_theta = 0.5 (delta = gap*/2 = 1.19)."""
        return cls(k_d=35.0, gamma=150.0, k_theta=0.5)

    @property
    def K1(self) -> np.ndarray:
        """The 3x3 attitude weight diag(k_c1, k_c2, k_c3)."""
        return np.diag(np.asarray(self.k_c, dtype=float)[:3])

    @property
    def k4(self) -> float:
        """The position weight k_c4."""
        return float(self.k_c[3])

    @property
    def delta_value(self) -> float:
        """delta, with ``None`` resolved to gap*/2 (section 3.5)."""
        if self.delta is None:
            return 0.5 * gap_star(self)
        return float(self.delta)

    def validate(self, prefix: str = "controller") -> "ControllerGains":
        """Checks every field; returns ``self``.

        Raises:
            ValueError: A one-line message naming the first bad field as
                ``{prefix}.{field}``.
        """
        k_c = _finite_array(f"{prefix}.k_c", self.k_c)
        if k_c.shape != (4,) or np.any(k_c <= 0.0):
            raise ValueError(
                f"{prefix}.k_c must be 4 positive numbers (the diagonal of "
                f"K_c), got {self.k_c!r}")
        k_d = _finite_scalar(f"{prefix}.k_d", self.k_d)
        if k_d < 0.0:
            raise ValueError(f"{prefix}.k_d must be >= 0, got {self.k_d!r}")
        theta_bar = _finite_scalar(f"{prefix}.theta_bar", self.theta_bar)
        if not 0.0 < theta_bar <= math.pi:
            raise ValueError(
                f"{prefix}.theta_bar must be in (0, pi], got "
                f"{self.theta_bar!r}")
        for name in ("gamma", "k_theta"):
            value = _finite_scalar(f"{prefix}.{name}", getattr(self, name))
            if value <= 0.0:
                raise ValueError(
                    f"{prefix}.{name} must be > 0, got "
                    f"{getattr(self, name)!r}")
        gap = gap_star(self)
        if gap <= 0.0:
            raise ValueError(
                f"{prefix}.gamma: gap* = {gap:.4g} <= 0 for these k_c, "
                f"theta_bar, gamma, so no jump threshold delta in (0, gap*) "
                f"exists; lower gamma or raise theta_bar")
        if self.delta is not None:
            delta = _finite_scalar(f"{prefix}.delta", self.delta)
            if not 0.0 < delta < gap:
                raise ValueError(
                    f"{prefix}.delta must be in (0, gap*) = (0, {gap:.4g}), "
                    f"got {self.delta!r}")
        return self


def _finite_array(name, value):
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {value!r}") from None
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return array


def _finite_scalar(name, value):
    array = _finite_array(name, value)
    if array.shape != ():
        raise ValueError(f"{name} must be a single number, got {value!r}")
    return float(array)


def gap_star(gains: ControllerGains) -> float:
    """Worst-case decrease ``gap*`` of Phi offered by the best candidate at
    the undesired critical points (docs/math.md section 3.5); a valid jump
    threshold needs ``0 < delta < gap*``.

    With ``c = 1 - cos(theta_bar)``, ``s = gamma theta_bar^2 / 2`` and
    ``k1 <= k2 <= k3`` the sorted ``k_c1..k_c3``:

    * all equal (K1 = kI; every rotation by pi is critical):
      ``gap* = (2k/3) c - s = (4k/3) sin^2(theta_bar/2) - s``
      (section 3.5; worst axis (1,1,1)/sqrt(3));
    * distinct (critical points Re(pi, e_i)):
      ``gap* = (k1 + k2) c - s`` (section 3.5; worst point Re(pi, e_3));
    * exactly two equal, ``k_r`` twice and ``k_s`` once (not in docs/math.md;
      derived here, critical set Re(pi, e_s) plus the circle of
      Re(pi, u), u in the plane of the repeated eigenvalue):
      ``gap* = min(2 k_r, k_s) c - s``.

    The distinct-case formula evaluated at k1 = k2 = k3 = k gives
    ``2 k c - s``, three times the true attitude term: the decrease is
    not continuous in K1 because the critical set changes (a circle or a
    sphere of critical points appears), so the cases are told apart by
    exact equality. The tests check all three cases by sampling critical
    points.
    """
    k1, k2, k3 = sorted(float(k) for k in gains.k_c[:3])
    theta_bar = float(gains.theta_bar)
    c = 1.0 - math.cos(theta_bar)
    s = 0.5 * float(gains.gamma) * theta_bar**2
    if k1 == k2 == k3:
        return 2.0 * k1 / 3.0 * c - s
    if k1 == k2:
        return min(2.0 * k1, k3) * c - s
    if k2 == k3:
        return min(2.0 * k2, k1) * c - s
    return (k1 + k2) * c - s


# --------------------------------------------------------------------------
# corrected law (docs/math.md sections 3.1-3.5)


def _axis(j):
    if j not in (1, 2, 3):
        raise ValueError(f"axis index j must be 1, 2 or 3 (got {j!r})")
    return _AXES[j - 1]


def rotation_theta(theta, j) -> np.ndarray:
    """R_theta = Re(theta, e_j) (docs/math.md section 3.2, j in {1, 2, 3}):
    I + sin(theta) hat(e_j) + (1 - cos(theta)) hat(e_j)^2, with the two
    constant matrices precomputed (this is on the integrator's hot path)."""
    _axis(j)
    H, H2 = _AXIS_HATS[j - 1]
    return _I3 + math.sin(theta) * H + (1.0 - math.cos(theta)) * H2


def _split(X_e):
    X_e = np.asarray(X_e, dtype=float)
    if X_e.shape != (4, 4):
        raise ValueError(f"X_e must have shape (4, 4) (got {X_e.shape})")
    return X_e[:3, :3], X_e[:3, 3]


def potential(X_e, theta, j, gains: ControllerGains) -> float:
    """Phi(X_e, theta, j) = tr(K1 (I - R_e R_theta)) + k4 |p_e|^2 / 2
    + gamma theta^2 / 2 (docs/math.md section 3.2; equals
    tr((I - X_e X_theta) K_c (I - X_e X_theta)^T) / 2 + gamma theta^2 / 2)."""
    R_e, p_e = _split(X_e)
    K1 = gains.K1
    R = R_e @ rotation_theta(theta, j)
    return float(np.trace(K1 @ (np.eye(3) - R)) + 0.5 * gains.k4 * p_e @ p_e
                 + 0.5 * gains.gamma * theta**2)


def gradient(X_e, theta, j, gains: ControllerGains) -> np.ndarray:
    """g = [2 phi(R_theta K1 R_e); k4 R_e^T p_e] (docs/math.md section 3.3), so
    that dPhi/dt = g^T y at constant theta when dX_e/dt = X_e wedge(y).
    At theta = 0 this is 2 phi_bar((I - X_e^-1) K_c) (erratum E10: twice
    the paper's eq. 27)."""
    R_e, p_e = _split(X_e)
    R_theta = rotation_theta(theta, j)
    return np.concatenate([2.0 * phi(R_theta @ gains.K1 @ R_e),
                           gains.k4 * R_e.T @ p_e])


def dpotential_dtheta(X_e, theta, j, gains: ControllerGains) -> float:
    """dPhi/dtheta = 2 e_j^T phi(K1 R_e R_theta) + gamma theta (docs/math.md
    section 3.3)."""
    R_e, _ = _split(X_e)
    M = gains.K1 @ R_e @ rotation_theta(theta, j)
    return float(2.0 * phi(M)[j - 1] + gains.gamma * theta)


def candidates(gains: ControllerGains) -> list[tuple[float, int]]:
    """The 7 jump candidates {(0, .)} U {(+-theta_bar, j): j = 1, 2, 3}
    (docs/math.md section 3.5). theta = 0 is listed once, as (0.0, 1): Phi does
    not depend on j there."""
    theta_bar = float(gains.theta_bar)
    out = [(0.0, 1)]
    for j in (1, 2, 3):
        out += [(theta_bar, j), (-theta_bar, j)]
    return out


def jump_target(X_e, theta, j, gains: ControllerGains):
    """Jump test of docs/math.md section 3.5 (paper eq. 29 with a finite Xi).

    Returns:
        ``(margin, (theta_plus, j_plus))`` with ``margin = Phi(X_e, theta,
        j) - min_c Phi(X_e, c)`` over ``candidates(gains)`` and the first
        minimising candidate. The jump set is ``margin >= delta``. When the
        minimiser is theta = 0 the current axis j is kept (Phi does not
        depend on it there; it only orients the next theta flow).
    """
    current = potential(X_e, theta, j, gains)
    best, best_value = None, math.inf
    for c in candidates(gains):
        value = potential(X_e, c[0], c[1], gains)
        if value < best_value:
            best, best_value = c, value
    if best[0] == 0.0:
        best = (0.0, j)
    return current - best_value, best


def in_jump_set(X_e, theta, j, gains: ControllerGains) -> bool:
    """True on D': Phi - min_c Phi(c) >= delta (docs/math.md section 3.5)."""
    return jump_target(X_e, theta, j, gains)[0] >= gains.delta_value


def twist_error(X_e, z, z_d):
    """(a, y) with a = Ad_{X_e^-1} z_d and y = z - a (docs/math.md section 3.1);
    dX_e/dt = X_e wedge(y)."""
    a = adjoint(psi_inv(X_e)) @ np.asarray(z_d, dtype=float)
    return a, np.asarray(z, dtype=float) - a


def commanded_twist_rate(X_e, z, z_d, zdot_d, theta, j,
                         gains: ControllerGains,
                         feedforward: bool = True) -> np.ndarray:
    """zdot_cmd = Ad_{X_e^-1} zdot_d + ad_a y - g - K_d y (docs/math.md section
    3.4), which makes ydot = -g - K_d y (section 3.1, erratum E13).
    ``feedforward=False`` drops the first two terms (the law then has no
    Lyapunov guarantee for nonzero z_d)."""
    a, y = twist_error(X_e, z, z_d)
    out = -gradient(X_e, theta, j, gains) - gains.k_d * y
    if feedforward:
        out = out + ad(a) @ y
        if zdot_d is not None:
            out = out + adjoint(psi_inv(X_e)) @ np.asarray(zdot_d, float)
    return out


def theta_rate(X_e, theta, j, gains: ControllerGains) -> float:
    """thetadot = -k_theta dPhi/dtheta on flows (docs/math.md section 3.4)."""
    return -gains.k_theta * dpotential_dtheta(X_e, theta, j, gains)


def lyapunov(X_e, z, z_d, theta, j, gains: ControllerGains) -> float:
    """V = Phi + |y|^2 / 2 (docs/math.md section 3.4): dV/dt = -K_d |y|^2
    - k_theta (dPhi/dtheta)^2 on flows, V drops by >= delta at jumps."""
    _, y = twist_error(X_e, z, z_d)
    return potential(X_e, theta, j, gains) + 0.5 * float(y @ y)


# --------------------------------------------------------------------------
# the paper's literal law (eqs. 26, 27, 29, 37), for errata E8-E10, E14
#
# How the paper is read where it is ambiguous:
# * eq. 26 "K_c = k_c (I - X_h)": k_c = diag(k_c1..k_c4) multiplies
#   (I - X_h) from the left, so K_c = [[K1 (I - R_h), 0], [0, 0]] (X_h has
#   p = 0, so the 4th row and column of I - X_h vanish).
# * eq. 27 is used as written: the "gradient" is
#   phi_bar((I - X_e^-1) K_c), a 6-vector [omega; v] part.
# * eq. 37 is the closed loop: zdot = -phi_bar(X_e^-1 grad U + K_d Y)
#   = -phi_bar((I - X_e^-1) K_c) - K_d phi_bar(Y) with Y = wedge(y) of
#   eq. 31 (phi_bar(Y) = [omega_y; v_y / 2]); no feed-forward and no
#   zdot_d term (the paper assumes constant W_d).
# * eq. 29: h = (theta_h, j_h) is constant on flows; the jump set is
#   U(X_e, h) - min_{h' in Xi} U(X_e, h') >= delta with Xi the continuum
#   |theta_h| <= pi/10 times the 3 coordinate axes; the minimum over Xi is
#   exact (U is a + b cos(theta_h) + c sin(theta_h) on each axis). delta
#   is not given in the paper; gains.delta_value is used.
# * the initial h is not given; simulate_rigid_body uses theta_h = 0,
#   j_h = 1 by default (docs/math.md section 3.5's initialisation), which
#   gives K_c = 0.
# Consequences (tested): the translational part of eq. 27 is zero for every
# h (4th column of K_c is 0), so position is never corrected; for
# k_c = k I4, U >= 0 = U(X_e, theta_h = 0), so any jump lands on
# theta_h = 0 and the law degenerates to pure damping -K_d phi_bar(Y).
# * the Lyapunov function is eq. 32 without V_o:
#   U + phi_bar(Y)^T phi_bar(Y) / 2.


def paper_literal_weight(theta_h, j_h, gains: ControllerGains) -> np.ndarray:
    """K_c = k_c (I - X_h), X_h = Psi(Re(theta_h, e_j), 0) (paper eq. 26).
    Nonsymmetric; its symmetric part is k (1 - cos theta_h)(I - e_j e_j^T)
    + 0 for k_c = k I4 (rank 2, zero (4, 4) entry: erratum E8)."""
    X_h = psi(rotation_theta(theta_h, j_h), np.zeros(3))
    return np.diag(np.asarray(gains.k_c, dtype=float)) @ (np.eye(4) - X_h)


def paper_literal_potential(X_e, theta_h, j_h,
                            gains: ControllerGains) -> float:
    """U(X_e, h) = tr((I - X_e) K_c (I - X_e)^T) / 2 (paper eq. 26)."""
    X_e = np.asarray(X_e, dtype=float)
    E = np.eye(4) - X_e
    return float(0.5 * np.trace(E @ paper_literal_weight(theta_h, j_h, gains)
                                @ E.T))


def paper_literal_gradient(X_e, theta_h, j_h,
                           gains: ControllerGains) -> np.ndarray:
    """phi_bar(X_e^-1 grad U) = phi_bar((I - X_e^-1) K_c) (paper eq. 27).
    Not the gradient of U (erratum E10): for a symmetric weight the
    gradient vector is twice this, and for the nonsymmetric K_c of eq. 26
    it is 2 phi_bar((I - X_e^-1) sym(K_c))."""
    K_c = paper_literal_weight(theta_h, j_h, gains)
    return phi_bar((np.eye(4) - psi_inv(X_e)) @ K_c)


def paper_literal_twist_rate(X_e, z, z_d, theta_h, j_h,
                             gains: ControllerGains) -> np.ndarray:
    """zdot = -phi_bar(X_e^-1 grad U) - K_d phi_bar(Y) (paper eqs. 37/38,
    closed loop of eq. 28), Y = wedge(y), y = z - Ad_{X_e^-1} z_d."""
    _, y = twist_error(X_e, z, z_d)
    return (-paper_literal_gradient(X_e, theta_h, j_h, gains)
            - gains.k_d * phi_bar(wedge(y)))


def paper_literal_jump_target(X_e, theta_h, j_h, gains: ControllerGains):
    """Jump test of paper eq. 29 over the continuum Xi = {|theta| <=
    theta_bar} x {e1, e2, e3}.

    On each axis U(theta) = a + b cos(theta) + c sin(theta) (K_c is affine
    in cos, sin); a, b, c are read off U at theta = 0, pi/2, pi and the
    minimum over [-theta_bar, theta_bar] is taken among the end points
    and the interior stationary point.

    Returns:
        ``(margin, (theta_plus, j_plus))``, margin = U(X_e, h) - min_Xi U.
    """
    theta_bar = float(gains.theta_bar)
    current = paper_literal_potential(X_e, theta_h, j_h, gains)
    best, best_value = (float(theta_h), j_h), current
    for j in (j_h,) + tuple(k for k in (1, 2, 3) if k != j_h):
        u0, u1, u2 = (paper_literal_potential(X_e, t, j, gains)
                      for t in (0.0, 0.5 * math.pi, math.pi))
        a = 0.5 * (u0 + u2)
        b, c = 0.5 * (u0 - u2), u1 - a
        trial = [-theta_bar, theta_bar]
        stationary = math.remainder(math.atan2(c, b) + math.pi, 2 * math.pi)
        if abs(stationary) <= theta_bar:
            trial.append(stationary)
        for t in trial:
            value = a + b * math.cos(t) + c * math.sin(t)
            if value < best_value - 1e-12 * max(1.0, abs(best_value)):
                best, best_value = (t, j), value
    return current - best_value, best


def paper_literal_lyapunov(X_e, z, z_d, theta_h, j_h,
                           gains: ControllerGains) -> float:
    """V = U + phi_bar(Y)^T phi_bar(Y) / 2 (paper eq. 32 without V_o)."""
    _, y = twist_error(X_e, z, z_d)
    b = phi_bar(wedge(y))
    return paper_literal_potential(X_e, theta_h, j_h, gains) + 0.5 * b @ b


# --------------------------------------------------------------------------
# rigid-body closed-loop simulator (docs/math.md section 6.2)
#
# The closed loop only depends on X_e: dX_e/dt = X_e wedge(y) holds for any
# z_d(t) (section 3.1). X_e is advanced by Runge-Kutta-Munthe-Kaas of
# order 4: within a step X_e(t) = X_e(t_k) exp(wedge(xi(t))) and
# xidot = dexp^-1_{-xi}(y) = y + [xi, y]/2 + [xi, [xi, y]]/12 (truncation
# enough for order 4), integrated by classical RK4 together with z and
# theta; the pose update is the exact exponential. Small 3-vectors and
# 3x3 matrices (row-major 9-tuples) use plain floats: numpy's per-call
# overhead would dominate at this size.


def _mm(A, B):
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    return (a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7,
            a0 * b2 + a1 * b5 + a2 * b8, a3 * b0 + a4 * b3 + a5 * b6,
            a3 * b1 + a4 * b4 + a5 * b7, a3 * b2 + a4 * b5 + a5 * b8,
            a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7,
            a6 * b2 + a7 * b5 + a8 * b8)


def _mv(A, x):
    return (A[0] * x[0] + A[1] * x[1] + A[2] * x[2],
            A[3] * x[0] + A[4] * x[1] + A[5] * x[2],
            A[6] * x[0] + A[7] * x[1] + A[8] * x[2])


def _mtv(A, x):
    return (A[0] * x[0] + A[3] * x[1] + A[6] * x[2],
            A[1] * x[0] + A[4] * x[1] + A[7] * x[2],
            A[2] * x[0] + A[5] * x[1] + A[8] * x[2])


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0])


def _phi9(M):
    return (0.5 * (M[7] - M[5]), 0.5 * (M[2] - M[6]), 0.5 * (M[3] - M[1]))


def _ad6(x, y):
    """vee([wedge(x), wedge(y)]) = ad_x y."""
    w, v = x[:3], x[3:]
    wy, vy = y[:3], y[3:]
    c1 = _cross(w, wy)
    c2 = _cross(v, wy)
    c3 = _cross(w, vy)
    return (c1[0], c1[1], c1[2],
            c2[0] + c3[0], c2[1] + c3[1], c2[2] + c3[2])


def _dexpinv(xi, y):
    """y + ad_xi y / 2 + ad_xi^2 y / 12 (right-trivialised, see above)."""
    b1 = _ad6(xi, y)
    b2 = _ad6(xi, b1)
    return tuple(y[i] + 0.5 * b1[i] + b2[i] / 12.0 for i in range(6))


def _exp_step(xi):
    """(R, J v) of se3_exp(xi) for xi = [w; v] as tuples."""
    w, v = xi[:3], xi[3:]
    wx, wy, wz = w
    t2 = wx * wx + wy * wy + wz * wz
    if t2 < 4e-4:
        A = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0))
        B = 0.5 - t2 / 24.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0))
        C = (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0))) / 6.0
    else:
        t = math.sqrt(t2)
        s = math.sin(t)
        A = s / t
        B = 2.0 * (math.sin(0.5 * t) / t) ** 2
        C = (t - s) / (t2 * t)
    R = (1.0 + B * (wx * wx - t2), -A * wz + B * wx * wy,
         A * wy + B * wx * wz,
         A * wz + B * wx * wy, 1.0 + B * (wy * wy - t2),
         -A * wx + B * wy * wz,
         -A * wy + B * wx * wz, A * wx + B * wy * wz,
         1.0 + B * (wz * wz - t2))
    u1 = _cross(w, v)
    u2 = _cross(w, u1)
    Jv = tuple(v[i] + B * u1[i] + C * u2[i] for i in range(3))
    return R, Jv


def _rot_axis(theta, j):
    """Re(theta, e_{j+1}) as a 9-tuple (j 0-based)."""
    c, s = math.cos(theta), math.sin(theta)
    if j == 0:
        return (1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
    if j == 1:
        return (c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


def _as_signal(value, name):
    """A callable t -> 6-tuple, and whether it is constant."""
    if value is None:
        return (lambda t, c=(0.0,) * 6: c), True, True
    if callable(value):
        return (lambda t: tuple(float(x) for x in value(t))), False, False
    array = np.asarray(value, dtype=float)
    if array.shape != (6,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be a callable or 6 finite numbers")
    const = tuple(float(x) for x in array)
    return (lambda t: const), True, not any(const)


class _Core:
    """Flow map and jump test of one variant on float tuples."""

    def __init__(self, gains, variant, hybrid, feedforward, z_d, zdot_d):
        self.k = tuple(float(x) for x in gains.k_c[:3])
        self.ksum = sum(self.k)
        self.k4 = float(gains.k_c[3])
        self.kd = float(gains.k_d)
        self.gamma = float(gains.gamma)
        self.k_theta = float(gains.k_theta)
        self.theta_bar = float(gains.theta_bar)
        self.paper = variant == "paper_literal"
        self.hybrid = hybrid
        self.feedforward = feedforward
        self.z_d, _, _ = _as_signal(z_d, "z_d_fn")
        self.zdot_d, _, self.zdot_zero = _as_signal(zdot_d, "zdot_d_fn")
        # corrected: candidates as weights W_c with tr(K1 R_e R_c) =
        # <R_e, W_c>, W_c[i, k] = k_i R_c[k, i]
        self.cands = []
        for theta, j in candidates(gains):
            Rc = _rot_axis(theta, j - 1)
            W = tuple(self.k[i] * Rc[3 * m + i]
                      for i in range(3) for m in range(3))
            self.cands.append((theta, j - 1, W,
                               0.5 * self.gamma * theta * theta))
        self._B_key = None

    def _paper_B(self, theta, j):
        """K1 (I - R_h) as a 9-tuple (cached per h)."""
        if self._B_key != (theta, j):
            R = _rot_axis(theta, j)
            eye = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
            self._B = tuple(self.k[i // 3] * (eye[i] - R[i])
                            for i in range(9))
            self._B_key = (theta, j)
        return self._B

    def twist_error(self, Re, pe, z, t):
        zd = self.z_d(t)
        wd, vd = zd[:3], zd[3:]
        wa = _mtv(Re, wd)
        cr = _cross(wd, pe)
        va = _mtv(Re, (vd[0] + cr[0], vd[1] + cr[1], vd[2] + cr[2]))
        a = wa + va
        return a, tuple(z[i] - a[i] for i in range(6))

    def flow(self, Re0, pe0, xi, z, theta, j, t):
        """(xidot, zdot, thetadot) at X_e = X_e0 exp(wedge(xi))."""
        if any(xi):
            R, Jv = _exp_step(xi)
            Re = _mm(Re0, R)
            d = _mv(Re0, Jv)
            pe = (pe0[0] + d[0], pe0[1] + d[1], pe0[2] + d[2])
        else:
            Re, pe = Re0, pe0
        a, y = self.twist_error(Re, pe, z, t)
        kd = self.kd
        if self.paper:
            B = self._paper_B(theta, j)
            N = tuple(B[i] - x for i, x in enumerate(_mm(_transpose(Re), B)))
            f = _phi9(N)
            zdot = (-f[0] - kd * y[0], -f[1] - kd * y[1], -f[2] - kd * y[2],
                    -0.5 * kd * y[3], -0.5 * kd * y[4], -0.5 * kd * y[5])
            return (_dexpinv(xi, y) if any(xi) else y), zdot, 0.0
        k0, k1, k2 = self.k
        KRe = (k0 * Re[0], k0 * Re[1], k0 * Re[2], k1 * Re[3], k1 * Re[4],
               k1 * Re[5], k2 * Re[6], k2 * Re[7], k2 * Re[8])
        Rt = _rot_axis(theta, j)
        f = _phi9(_mm(KRe, Rt))
        g_w = _mv(Rt, f)
        g_v = _mtv(Re, pe)
        k4 = self.k4
        zdot = [-2.0 * g_w[0] - kd * y[0], -2.0 * g_w[1] - kd * y[1],
                -2.0 * g_w[2] - kd * y[2], -k4 * g_v[0] - kd * y[3],
                -k4 * g_v[1] - kd * y[4], -k4 * g_v[2] - kd * y[5]]
        if self.feedforward:
            b = _ad6(a, y)
            if not self.zdot_zero:
                zdd = self.zdot_d(t)
                alpha = _mtv(Re, zdd[:3])
                cr = _cross(zdd[:3], pe)
                lin = _mtv(Re, (zdd[3] + cr[0], zdd[4] + cr[1],
                                zdd[5] + cr[2]))
                b = tuple(b[i] + x for i, x in enumerate(alpha + lin))
            zdot = [zdot[i] + b[i] for i in range(6)]
        if self.hybrid:
            thetadot = -self.k_theta * (2.0 * f[j] + self.gamma * theta)
        else:
            thetadot = 0.0
        # dexp⁻¹ at ξ = 0 is the identity.
        return (_dexpinv(xi, y) if any(xi) else y), zdot, thetadot

    def theta_rate(self, Re, theta, j):
        """θ̇ = −k_θ (2 φ(K1 R_e R_θ)_j + γθ) alone (docs/math.md §3.4; the
        corrected law), j 0-based."""
        Rt = _rot_axis(theta, j)
        k = self.k
        # φ(K1 R_e R_θ)_j from the two entries of K1 R_e R_θ it needs.
        r, c = ((2, 1), (0, 2), (1, 0))[j]
        upper = k[c] * sum(Re[3 * c + m] * Rt[3 * m + r] for m in range(3))
        lower = k[r] * sum(Re[3 * r + m] * Rt[3 * m + c] for m in range(3))
        return -self.k_theta * ((lower - upper) + self.gamma * theta)

    def measure(self, Re, pe, z, theta, j, t):
        """(Phi, V, margin, best, min Phi) at the current state; best is
        the minimising (theta, j) with j 0-based."""
        _, y = self.twist_error(Re, pe, z, t)
        if self.paper:
            return self._measure_paper(Re, y, theta, j)
        Rt = _rot_axis(theta, j)
        # tr(K1 R_e R_theta)
        tr = sum(self.k[i] * (Re[3 * i] * Rt[i] + Re[3 * i + 1] * Rt[3 + i]
                              + Re[3 * i + 2] * Rt[6 + i]) for i in range(3))
        base = 0.5 * self.k4 * (pe[0] ** 2 + pe[1] ** 2 + pe[2] ** 2)
        phi_now = self.ksum - tr + base + 0.5 * self.gamma * theta * theta
        best, best_value = None, math.inf
        for theta_c, j_c, W, s in self.cands:
            tr_c = sum(r * w for r, w in zip(Re, W, strict=True))
            value = self.ksum - tr_c + base + s
            if value < best_value:
                best, best_value = (theta_c, j_c), value
        if best[0] == 0.0:
            best = (0.0, j)
        V = phi_now + 0.5 * sum(x * x for x in y)
        return phi_now, V, phi_now - best_value, best, best_value

    def _measure_paper(self, Re, y, theta, j):
        S = tuple((2.0 if i in (0, 4, 8) else 0.0) - Re[i] - Re[3 * (i % 3)
                                                              + i // 3]
                  for i in range(9))
        B = self._paper_B(theta, j)
        U = 0.5 * sum(b * s for b, s in zip(B, S, strict=True))
        k = self.k
        alpha = k[0] * S[0] + k[1] * S[4] + k[2] * S[8]
        # U(theta', j') = ((1 - cos) P - sin Q) / 2, P >= 0
        PQ = ((alpha - k[0] * S[0], (k[2] - k[1]) * S[5]),
              (alpha - k[1] * S[4], (k[0] - k[2]) * S[2]),
              (alpha - k[2] * S[8], (k[1] - k[0]) * S[1]))
        best, best_value = (theta, j), U
        for jj in [j] + [m for m in range(3) if m != j]:
            P, Q = PQ[jj]
            t = min(max(math.atan2(Q, P), -self.theta_bar), self.theta_bar)
            value = 0.5 * ((1.0 - math.cos(t)) * P - math.sin(t) * Q)
            if value < best_value - 1e-12 * max(1.0, abs(best_value)):
                best, best_value = (t, jj), value
        V = U + 0.5 * (y[0] ** 2 + y[1] ** 2 + y[2] ** 2
                       + 0.25 * (y[3] ** 2 + y[4] ** 2 + y[5] ** 2))
        return U, V, U - best_value, best, best_value


def _transpose(A):
    return (A[0], A[3], A[6], A[1], A[4], A[7], A[2], A[5], A[8])


def _rk4_combine(x, k1, k2, k3, k4, h):
    return tuple(x[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
                 for i in range(len(x)))


def _axpy(x, k, h):
    return tuple(x[i] + h * k[i] for i in range(len(x)))


def simulate_rigid_body(X_e0, z0, z_d_fn, zdot_d_fn, gains: ControllerGains,
                        duration, dt=1e-3, hybrid=True, variant="corrected",
                        *, theta0=0.0, j0=1, feedforward=True, X_d0=None):
    """Closed loop of a fully actuated rigid body, zdot = zdot_cmd (docs/math.md
    section 6.2).

    Args:
        X_e0: Initial tracking error X_d(0)^-1 X(0), 4x4.
        z0: Initial body twist [omega; v].
        z_d_fn: Desired body twist, a callable t -> 6-vector or a constant
            6-vector.
        zdot_d_fn: Its derivative, callable, constant, or None (zero).
        gains: ControllerGains (validated here).
        duration: Simulated time [s]; steps = round(duration / dt).
        dt: Step [s]: RK4 (Munthe-Kaas on X_e, exact exponential update).
        hybrid: With False no jumps happen and theta is held at theta0
            (the smooth law of section 6.2 for theta0 = 0).
        variant: "corrected" (docs/math.md section 3) or "paper_literal"
            (paper eqs. 26-29, 37; h held on flows, Xi continuum).
        theta0, j0: Initial hybrid state (theta_h, j_h for the paper).
        feedforward: Corrected law only: keep Ad zdot_d + ad_a y.
        X_d0: Optional initial desired pose; then X_d (integrated from
            z_d the same way) and X = X_d X_e are returned too.

    The jump test runs at every sample time before the flow step (also at
    t = 0), so a jump and the following flow share the same instant.

    Returns:
        dict of numpy arrays, samples k = 0..n at t_k = k dt, state after
        any jump at t_k: "t", "att_deg" (geodesic angle of R_e), "pos_m"
        (|p_e|), "V" (Phi + |y|^2/2; eq. 32's U + |phi_bar(Y)|^2/2 for the
        paper), "Phi" (U for the paper), "theta", "j", "R_e" (n+1, 3, 3),
        "p_e", "z"; "dV_flow" (n,): V before any jump at t_{k+1} minus V
        after the jump test at t_k; "jump_times", "jump_drop" (Phi before
        minus after) and the scalars "delta", "gap_star".
    """
    gains.validate()
    if variant not in _VARIANTS:
        raise ValueError(f"variant must be one of {_VARIANTS} "
                         f"(got {variant!r})")
    if j0 not in (1, 2, 3):
        raise ValueError(f"j0 must be 1, 2 or 3 (got {j0!r})")
    dt = float(dt)
    if not dt > 0.0 or not math.isfinite(dt):
        raise ValueError(f"dt must be a positive number (got {dt!r})")
    n = int(round(float(duration) / dt))
    delta = gains.delta_value
    core = _Core(gains, variant, hybrid, feedforward, z_d_fn, zdot_d_fn)
    X_e0 = np.asarray(X_e0, dtype=float)
    Re = tuple(float(x) for x in X_e0[:3, :3].reshape(9))
    pe = tuple(float(x) for x in X_e0[:3, 3])
    z = tuple(float(x) for x in np.asarray(z0, dtype=float).reshape(6))
    theta, j = float(theta0), int(j0) - 1
    track_d = X_d0 is not None
    if track_d:
        X_d0 = np.asarray(X_d0, dtype=float)
        Rd = tuple(float(x) for x in X_d0[:3, :3].reshape(9))
        pd = tuple(float(x) for x in X_d0[:3, 3])
        Rd_log, pd_log = [], []

    rec = {name: [] for name in ("att", "pos", "V", "Phi", "theta", "j")}
    Re_log, pe_log, z_log = [], [], []
    dV, jump_times, jump_drop = [], [], []
    zero6 = (0.0,) * 6
    h = 0.5 * dt
    V_prev = None
    for k in range(n + 1):
        t = k * dt
        phi_now, V, margin, best, best_value = core.measure(
            Re, pe, z, theta, j, t)
        if V_prev is not None:
            dV.append(V - V_prev)
        if hybrid and margin >= delta:
            jump_times.append(t)
            jump_drop.append(margin)
            theta, j = best
            V -= margin
            phi_now = best_value
        V_prev = V
        rec["att"].append(_angle_deg(Re))
        rec["pos"].append(math.sqrt(pe[0] ** 2 + pe[1] ** 2 + pe[2] ** 2))
        rec["V"].append(V)
        rec["Phi"].append(phi_now)
        rec["theta"].append(theta)
        rec["j"].append(j + 1)
        Re_log.append(Re)
        pe_log.append(pe)
        z_log.append(z)
        if track_d:
            Rd_log.append(Rd)
            pd_log.append(pd)
        if k == n:
            break
        x1, v1, s1 = core.flow(Re, pe, zero6, z, theta, j, t)
        x2, v2, s2 = core.flow(Re, pe, _axpy(zero6, x1, h), _axpy(z, v1, h),
                               theta + h * s1, j, t + h)
        x3, v3, s3 = core.flow(Re, pe, _axpy(zero6, x2, h), _axpy(z, v2, h),
                               theta + h * s2, j, t + h)
        x4, v4, s4 = core.flow(Re, pe, _axpy(zero6, x3, dt),
                               _axpy(z, v3, dt), theta + dt * s3, j, t + dt)
        xi = _rk4_combine(zero6, x1, x2, x3, x4, dt)
        z = _rk4_combine(z, v1, v2, v3, v4, dt)
        theta += dt / 6.0 * (s1 + 2.0 * (s2 + s3) + s4)
        R, Jv = _exp_step(xi)
        d = _mv(Re, Jv)
        pe = (pe[0] + d[0], pe[1] + d[1], pe[2] + d[2])
        Re = _mm(Re, R)
        if track_d:
            Rd, pd = _step_desired(core.z_d, Rd, pd, t, dt)

    out = {
        "t": dt * np.arange(n + 1),
        "att_deg": np.array(rec["att"]),
        "pos_m": np.array(rec["pos"]),
        "V": np.array(rec["V"]),
        "Phi": np.array(rec["Phi"]),
        "theta": np.array(rec["theta"]),
        "j": np.array(rec["j"], dtype=int),
        "R_e": np.array(Re_log).reshape(-1, 3, 3),
        "p_e": np.array(pe_log),
        "z": np.array(z_log),
        "dV_flow": np.array(dV),
        "jump_times": np.array(jump_times),
        "jump_drop": np.array(jump_drop),
        "delta": delta,
        "gap_star": gap_star(gains),
    }
    if track_d:
        X_d = np.zeros((n + 1, 4, 4))
        X_d[:, :3, :3] = np.array(Rd_log).reshape(-1, 3, 3)
        X_d[:, :3, 3] = np.array(pd_log)
        X_d[:, 3, 3] = 1.0
        X_e = np.zeros_like(X_d)
        X_e[:, :3, :3] = out["R_e"]
        X_e[:, :3, 3] = out["p_e"]
        X_e[:, 3, 3] = 1.0
        out["X_d"] = X_d
        out["X"] = X_d @ X_e
    return out


def _step_desired(z_d, Rd, pd, t, dt):
    """One RKMK4 step of dX_d/dt = X_d wedge(z_d(t))."""
    zero6 = (0.0,) * 6
    h = 0.5 * dt
    k1 = _dexpinv(zero6, z_d(t))
    k2 = _dexpinv(_axpy(zero6, k1, h), z_d(t + h))
    k3 = _dexpinv(_axpy(zero6, k2, h), z_d(t + h))
    k4 = _dexpinv(_axpy(zero6, k3, dt), z_d(t + dt))
    R, Jv = _exp_step(_rk4_combine(zero6, k1, k2, k3, k4, dt))
    d = _mv(Rd, Jv)
    return _mm(Rd, R), (pd[0] + d[0], pd[1] + d[1], pd[2] + d[2])


def _angle_deg(R):
    """rotation_angle of a 9-tuple, in degrees."""
    s = _phi9(R)
    c = min(max(0.5 * (R[0] + R[4] + R[8] - 1.0), -1.0), 1.0)
    return math.degrees(math.atan2(math.sqrt(s[0] ** 2 + s[1] ** 2
                                             + s[2] ** 2), c))


__all__ = [
    "ControllerGains",
    "candidates",
    "commanded_twist_rate",
    "dpotential_dtheta",
    "gap_star",
    "gradient",
    "in_jump_set",
    "jump_target",
    "lyapunov",
    "paper_literal_gradient",
    "paper_literal_jump_target",
    "paper_literal_lyapunov",
    "paper_literal_potential",
    "paper_literal_twist_rate",
    "paper_literal_weight",
    "potential",
    "rotation_theta",
    "simulate_rigid_body",
    "theta_rate",
    "twist_error",
]
