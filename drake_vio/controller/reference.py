"""The hybrid task-space law on SE(3) in plain numpy: the specification.

Each function reads like its equation in docs/math.md §3 (section numbers
below are that file's). Tests and analysis use these; the controller
system runs ``kernel``, the same formulas on plain floats, and
tests/test_controller_kernel.py checks the two against each other.

Conventions (docs/math.md §1):

* twists are ``z = [omega; v]`` (angular first), ``wedge``/``vee`` and
  ``Ad``/``ad`` as in ``drake_vio.lie``;
* ``X_e = X_d^-1 X = Psi(R_e, p_e)`` is the tracking error, ``z`` the
  end-effector body twist, ``z_d`` the desired body twist (§3.1);
* the hybrid state is ``h = (theta, j)`` with ``theta`` a real angle and
  ``j`` in {1, 2, 3} the index of the rotation axis ``e_j`` (1-based, as
  in docs/math.md); ``R_theta = Re(theta, e_j)``, ``X_theta = Psi(R_theta, 0)``.

The corrected law has a constant positive definite ``K_c = diag(k_c)``,
an auxiliary angle ``theta`` that flows, a finite candidate set and
``0 < delta < gap*`` (§3.2-§3.5). The paper's literal law is in
``paper_literal``.
"""

import math

import numpy as np

from drake_vio.controller.gains import ControllerGains, candidates
from drake_vio.lie import ad, adjoint, hat, phi, psi_inv

_AXES = np.eye(3)
_I3 = np.eye(3)
_AXIS_HATS = tuple((hat(e), hat(e) @ hat(e)) for e in _AXES)


def _axis(j):
    if j not in (1, 2, 3):
        raise ValueError(f"axis index j must be 1, 2 or 3 (got {j!r})")
    return _AXES[j - 1]


def rotation_theta(theta, j) -> np.ndarray:
    """R_theta = Re(theta, e_j) (docs/math.md §3.2, j in {1, 2, 3}):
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
    + gamma theta^2 / 2 (docs/math.md §3.2; equals
    tr((I - X_e X_theta) K_c (I - X_e X_theta)^T) / 2 + gamma theta^2 / 2)."""
    R_e, p_e = _split(X_e)
    K1 = gains.K1
    R = R_e @ rotation_theta(theta, j)
    return float(np.trace(K1 @ (np.eye(3) - R)) + 0.5 * gains.k4 * p_e @ p_e
                 + 0.5 * gains.gamma * theta**2)


def gradient(X_e, theta, j, gains: ControllerGains) -> np.ndarray:
    """g = [2 phi(R_theta K1 R_e); k4 R_e^T p_e] (docs/math.md §3.3), so
    that dPhi/dt = g^T y at constant theta when dX_e/dt = X_e wedge(y).
    At theta = 0 this is 2 phi_bar((I - X_e^-1) K_c) (erratum E10: twice
    the paper's eq. 27)."""
    R_e, p_e = _split(X_e)
    R_theta = rotation_theta(theta, j)
    return np.concatenate([2.0 * phi(R_theta @ gains.K1 @ R_e),
                           gains.k4 * R_e.T @ p_e])


def dpotential_dtheta(X_e, theta, j, gains: ControllerGains) -> float:
    """dPhi/dtheta = 2 e_j^T phi(K1 R_e R_theta) + gamma theta (docs/math.md
    §3.3)."""
    R_e, _ = _split(X_e)
    M = gains.K1 @ R_e @ rotation_theta(theta, j)
    return float(2.0 * phi(M)[j - 1] + gains.gamma * theta)



def jump_target(X_e, theta, j, gains: ControllerGains):
    """Jump test of docs/math.md §3.5 (paper eq. 29 with a finite Xi).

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
    """True on D': Phi - min_c Phi(c) >= delta (docs/math.md §3.5)."""
    return jump_target(X_e, theta, j, gains)[0] >= gains.delta_value


def twist_error(X_e, z, z_d):
    """(a, y) with a = Ad_{X_e^-1} z_d and y = z - a (docs/math.md §3.1);
    dX_e/dt = X_e wedge(y)."""
    a = adjoint(psi_inv(X_e)) @ np.asarray(z_d, dtype=float)
    return a, np.asarray(z, dtype=float) - a


def commanded_twist_rate(X_e, z, z_d, zdot_d, theta, j,
                         gains: ControllerGains,
                         feedforward: bool = True) -> np.ndarray:
    """zdot_cmd = Ad_{X_e^-1} zdot_d + ad_a y - g - K_d y (docs/math.md section
    3.4), which makes ydot = -g - K_d y (§3.1, erratum E13).
    ``feedforward=False`` drops the first two terms (the law then has no
    Lyapunov guarantee for nonzero z_d)."""
    a, y = twist_error(X_e, z, z_d)
    out = -gradient(X_e, theta, j, gains) - gains.K_d_diagonal * y
    if feedforward:
        out = out + ad(a) @ y
        if zdot_d is not None:
            out = out + adjoint(psi_inv(X_e)) @ np.asarray(zdot_d, float)
    return out


def theta_rate(X_e, theta, j, gains: ControllerGains) -> float:
    """thetadot = -k_theta dPhi/dtheta on flows (docs/math.md §3.4)."""
    return -gains.k_theta * dpotential_dtheta(X_e, theta, j, gains)


def lyapunov(X_e, z, z_d, theta, j, gains: ControllerGains) -> float:
    """V = Phi + |y|^2 / 2 (docs/math.md §3.4): dV/dt = -K_d |y|^2
    - k_theta (dPhi/dtheta)^2 on flows, V drops by >= delta at jumps."""
    _, y = twist_error(X_e, z, z_d)
    return potential(X_e, theta, j, gains) + 0.5 * float(y @ y)


# --------------------------------------------------------------------------
# the paper's literal law (eqs. 26, 27, 29, 37), for errata E8-E10, E14
#


__all__ = [
    "commanded_twist_rate",
    "dpotential_dtheta",
    "gradient",
    "in_jump_set",
    "jump_target",
    "lyapunov",
    "potential",
    "rotation_theta",
    "theta_rate",
    "twist_error",
]
