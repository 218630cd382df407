"""A fully actuated rigid body under the hybrid law (docs/math.md §6.2):
the closed loop the controller's tests run the law in (beside
rigid_body_truth.py, the observer's prescribed motion).

The closed loop ż = ż_cmd depends on X_e only: dX_e/dt = X_e ŷ holds for
any z_d(t) (§3.1). X_e is advanced by Runge-Kutta-Munthe-Kaas of order 4:
within a step X_e(t) = X_e(t_k) exp(ξ̂(t)) with ξ̇ = dexp⁻¹_ξ(y), integrated
by classical RK4 together with z and θ, and the pose update is the exact
exponential. The jump test runs at every sample time before the flow step.

It runs either form of the law (``implementation``): the float ``kernel``
the controller system runs, or the numpy ``reference`` (and
``paper_literal``), so that a closed loop of the kernel can be checked
against one of the specification (tests/test_controller_kernel.py).
"""

import math

import numpy as np

from drake_vio.controller import paper_literal, reference
from drake_vio.controller.gains import VARIANTS, ControllerGains, gap_star
from drake_vio.controller.kernel import make_law
from drake_vio.lie import psi
from drake_vio.lie_floats import (
    ZERO6,
    dexp_inv,
    mat_mul,
    mat_vec,
    rotation_angle_deg,
    se3_exp,
)

IMPLEMENTATIONS = ("kernel", "reference")


class ReferenceLaw:
    """The numpy law (``reference`` or ``paper_literal``) behind the
    kernel's interface (``kernel.CorrectedLaw``): slow, for checks."""

    def __init__(self, gains, variant="corrected", hybrid=True,
                 feedforward=True):
        self.gains, self.hybrid, self.feedforward = gains, hybrid, feedforward
        self.paper = variant == "paper_literal"

    @staticmethod
    def _pose(R_e, p_e):
        return psi(np.reshape(R_e, (3, 3)), np.asarray(p_e, dtype=float))

    def flow(self, R_e, p_e, z, theta, j, z_d, zdot_d=None):
        X_e, g = self._pose(R_e, p_e), self.gains
        _, y = reference.twist_error(X_e, z, z_d)
        if self.paper:
            zdot = paper_literal.paper_literal_twist_rate(X_e, z, z_d, theta,
                                                          j, g)
            thetadot = 0.0
        else:
            zdot = reference.commanded_twist_rate(
                X_e, z, z_d, zdot_d, theta, j, g, self.feedforward)
            thetadot = (reference.theta_rate(X_e, theta, j, g)
                        if self.hybrid else 0.0)
        return tuple(zdot.tolist()), thetadot, tuple(y.tolist())

    def jump_test(self, R_e, p_e, theta, j):
        X_e = self._pose(R_e, p_e)
        if self.paper:
            return paper_literal.paper_literal_jump_target(X_e, theta, j,
                                                           self.gains)
        return reference.jump_target(X_e, theta, j, self.gains)

    def lyapunov(self, R_e, p_e, z, z_d, theta, j):
        X_e, g = self._pose(R_e, p_e), self.gains
        if self.paper:
            return (paper_literal.paper_literal_potential(X_e, theta, j, g),
                    paper_literal.paper_literal_lyapunov(X_e, z, z_d, theta,
                                                         j, g))
        return (reference.potential(X_e, theta, j, g),
                reference.lyapunov(X_e, z, z_d, theta, j, g))


def _as_signal(value, name):
    """(t → 6-tuple, whether it is identically zero)."""
    if value is None:
        return (lambda t: ZERO6), True
    if callable(value):
        return (lambda t: tuple(float(x) for x in value(t))), False
    array = np.asarray(value, dtype=float)
    if array.shape != (6,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be a callable or 6 finite numbers")
    const = tuple(float(x) for x in array)
    return (lambda t: const), not any(const)


def _axpy(x, k, h):
    return tuple(x[i] + h * k[i] for i in range(len(x)))


def _rk4_combine(x, k1, k2, k3, k4, h):
    return tuple(x[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
                 for i in range(len(x)))


def _flow(law, Re0, pe0, xi, z, theta, j, z_d, zdot_d):
    """(ξ̇, ż, θ̇) at X_e = X_e0 exp(ξ̂)."""
    if any(xi):
        R, Jv = se3_exp(xi)
        Re = mat_mul(Re0, R)
        d = mat_vec(Re0, Jv)
        pe = (pe0[0] + d[0], pe0[1] + d[1], pe0[2] + d[2])
    else:
        Re, pe = Re0, pe0
    zdot, thetadot, y = law.flow(Re, pe, z, theta, j, z_d, zdot_d)
    return (dexp_inv(xi, y) if any(xi) else y), zdot, thetadot


def _step_desired(z_d, Rd, pd, t, dt):
    """One RKMK4 step of dX_d/dt = X_d ẑ_d(t)."""
    h = 0.5 * dt
    k1 = dexp_inv(ZERO6, z_d(t))
    k2 = dexp_inv(_axpy(ZERO6, k1, h), z_d(t + h))
    k3 = dexp_inv(_axpy(ZERO6, k2, h), z_d(t + h))
    k4 = dexp_inv(_axpy(ZERO6, k3, dt), z_d(t + dt))
    R, Jv = se3_exp(_rk4_combine(ZERO6, k1, k2, k3, k4, dt))
    d = mat_vec(Rd, Jv)
    return mat_mul(Rd, R), (pd[0] + d[0], pd[1] + d[1], pd[2] + d[2])


def simulate_rigid_body(X_e0, z0, z_d_fn, zdot_d_fn, gains: ControllerGains,
                        duration, dt=1e-3, hybrid=True, variant="corrected",
                        *, theta0=0.0, j0=1, feedforward=True, X_d0=None,
                        implementation="kernel"):
    """Closed loop of a fully actuated rigid body, zdot = zdot_cmd (docs/math.md
    §6.2).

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
            (the smooth law of §6.2 for theta0 = 0).
        variant: "corrected" (docs/math.md section 3) or "paper_literal"
            (paper eqs. 26-29, 37; h held on flows, Xi continuum).
        theta0, j0: Initial hybrid state (theta_h, j_h for the paper).
        feedforward: Corrected law only: keep Ad zdot_d + ad_a y.
        X_d0: Optional initial desired pose; then X_d (integrated from
            z_d the same way) and X = X_d X_e are returned too.
        implementation: "kernel" (``kernel``, what the controller runs) or
            "reference" (the numpy ``reference`` / ``paper_literal``).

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
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)} "
                         f"(got {variant!r})")
    if implementation not in IMPLEMENTATIONS:
        raise ValueError(f"implementation must be one of "
                         f"{', '.join(IMPLEMENTATIONS)} "
                         f"(got {implementation!r})")
    if j0 not in (1, 2, 3):
        raise ValueError(f"j0 must be 1, 2 or 3 (got {j0!r})")
    dt = float(dt)
    if not dt > 0.0 or not math.isfinite(dt):
        raise ValueError(f"dt must be a positive number (got {dt!r})")
    n = int(round(float(duration) / dt))
    delta = gains.delta_value
    law = (make_law(gains, variant, hybrid, feedforward)
           if implementation == "kernel"
           else ReferenceLaw(gains, variant, hybrid, feedforward))
    z_d_of, _ = _as_signal(z_d_fn, "z_d_fn")
    zdot_d_of, zdot_d_zero = _as_signal(zdot_d_fn, "zdot_d_fn")

    def signals(t):
        return z_d_of(t), (None if zdot_d_zero else zdot_d_of(t))
    X_e0 = np.asarray(X_e0, dtype=float)
    Re = tuple(float(x) for x in X_e0[:3, :3].reshape(9))
    pe = tuple(float(x) for x in X_e0[:3, 3])
    z = tuple(float(x) for x in np.asarray(z0, dtype=float).reshape(6))
    theta, j = float(theta0), int(j0)
    track_d = X_d0 is not None
    if track_d:
        X_d0 = np.asarray(X_d0, dtype=float)
        Rd = tuple(float(x) for x in X_d0[:3, :3].reshape(9))
        pd = tuple(float(x) for x in X_d0[:3, 3])
        Rd_log, pd_log = [], []

    rec = {name: [] for name in ("att", "pos", "V", "Phi", "theta", "j")}
    Re_log, pe_log, z_log = [], [], []
    dV, jump_times, jump_drop = [], [], []
    zero6 = ZERO6
    h = 0.5 * dt
    V_prev = None
    for k in range(n + 1):
        t = k * dt
        z_d, zdot_d = signals(t)
        phi_now, V = law.lyapunov(Re, pe, z, z_d, theta, j)
        margin, best = law.jump_test(Re, pe, theta, j)
        if V_prev is not None:
            dV.append(V - V_prev)
        if hybrid and margin >= delta:
            jump_times.append(t)
            jump_drop.append(margin)
            theta, j = best
            V -= margin
            phi_now -= margin
        V_prev = V
        rec["att"].append(rotation_angle_deg(Re))
        rec["pos"].append(math.sqrt(pe[0] ** 2 + pe[1] ** 2 + pe[2] ** 2))
        rec["V"].append(V)
        rec["Phi"].append(phi_now)
        rec["theta"].append(theta)
        rec["j"].append(j)
        Re_log.append(Re)
        pe_log.append(pe)
        z_log.append(z)
        if track_d:
            Rd_log.append(Rd)
            pd_log.append(pd)
        if k == n:
            break
        mid, end = signals(t + h), signals(t + dt)
        x1, v1, s1 = _flow(law, Re, pe, zero6, z, theta, j, z_d, zdot_d)
        x2, v2, s2 = _flow(law, Re, pe, _axpy(zero6, x1, h), _axpy(z, v1, h),
                           theta + h * s1, j, *mid)
        x3, v3, s3 = _flow(law, Re, pe, _axpy(zero6, x2, h), _axpy(z, v2, h),
                           theta + h * s2, j, *mid)
        x4, v4, s4 = _flow(law, Re, pe, _axpy(zero6, x3, dt),
                           _axpy(z, v3, dt), theta + dt * s3, j, *end)
        xi = _rk4_combine(zero6, x1, x2, x3, x4, dt)
        z = _rk4_combine(z, v1, v2, v3, v4, dt)
        theta += dt / 6.0 * (s1 + 2.0 * (s2 + s3) + s4)
        R, Jv = se3_exp(xi)
        d = mat_vec(Re, Jv)
        pe = (pe[0] + d[0], pe[1] + d[1], pe[2] + d[2])
        Re = mat_mul(Re, R)
        if track_d:
            Rd, pd = _step_desired(z_d_of, Rd, pd, t, dt)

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
