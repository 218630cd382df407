"""The paper's literal control law (eqs. 26, 27, 29, 37), in plain numpy.

Kept only to reproduce errata E8-E10 and E14 (docs/errata.md): it does not
converge. ``reference`` is the corrected law; ``kernel.PaperLiteralLaw``
is this law on plain floats, as the controller system runs it with
``variant: paper_literal``.

How the paper is read where it is ambiguous:

* eq. 26 "K_c = k_c (I - X_h)": k_c = diag(k_c1..k_c4) multiplies
  (I - X_h) from the left, so K_c = [[K1 (I - R_h), 0], [0, 0]] (X_h has
  p = 0, so the 4th row and column of I - X_h vanish).
* eq. 27 is used as written: the "gradient" is
  phi_bar((I - X_e^-1) K_c), a 6-vector [omega; v] part.
* eq. 37 is the closed loop: zdot = -phi_bar(X_e^-1 grad U + K_d Y)
  = -phi_bar((I - X_e^-1) K_c) - K_d phi_bar(Y) with Y = wedge(y) of
  eq. 31 (phi_bar(Y) = [omega_y; v_y / 2]); no feed-forward and no
  zdot_d term (the paper assumes constant W_d).
* eq. 29: h = (theta_h, j_h) is constant on flows; the jump set is
  U(X_e, h) - min_{h' in Xi} U(X_e, h') >= delta with Xi the continuum
  |theta_h| <= pi/10 times the 3 coordinate axes; the minimum over Xi is
  exact (U is a + b cos(theta_h) + c sin(theta_h) on each axis). delta
  is not given in the paper; gains.delta_value is used.
* the initial h is not given; the tests' rigid-body loop uses theta_h = 0,
  j_h = 1 by default (docs/math.md §3.5's initialisation), which
  gives K_c = 0.
* the Lyapunov function is eq. 32 without V_o:
  U + phi_bar(Y)^T phi_bar(Y) / 2.

Consequences (tested): the translational part of eq. 27 is zero for every
h (4th column of K_c is 0), so position is never corrected; for
k_c = k I4, U >= 0 = U(X_e, theta_h = 0), so any jump lands on
theta_h = 0 and the law degenerates to pure damping -K_d phi_bar(Y).
"""

import math

import numpy as np

from drake_vio.controller.gains import ControllerGains
from drake_vio.controller.reference import rotation_theta, twist_error
from drake_vio.lie import phi_bar, psi, psi_inv, wedge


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


__all__ = [
    "paper_literal_gradient",
    "paper_literal_jump_target",
    "paper_literal_lyapunov",
    "paper_literal_potential",
    "paper_literal_twist_rate",
    "paper_literal_weight",
]
