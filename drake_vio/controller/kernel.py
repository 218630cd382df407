"""The hybrid task-space law on plain floats: what the controller runs.

The same formulas as ``reference`` (the corrected law, docs/math.md §3)
and ``paper_literal`` (the paper's eqs. 26-29 and 37), written for the
integrator's hot path: R_e is a row-major 9-tuple, p_e a 3-tuple, twists
6-tuples [ω; v] (``drake_vio.lie_floats``), and the axis index j is 1, 2
or 3 as in ``reference``. tests/test_controller_kernel.py checks every
method against its numpy form over random inputs, the jump sets included.
Why plain floats and not numpy, numba or a compiled extension:
docs/performance.md, "Kernels".

A law object holds constants derived from the gains only; every call is a
pure function of its arguments, so one object serves any number of
contexts.
"""

import math

from drake_vio.controller.gains import VARIANTS, ControllerGains, candidates
from drake_vio.lie_floats import (
    IDENTITY,
    ad,
    axis_rotation,
    cross,
    mat_mul,
    mat_t_vec,
    mat_vec,
    phi,
    transpose,
)


class CorrectedLaw:
    """The corrected law of docs/math.md §3.2-§3.5 on floats.

    Args:
        gains: ControllerGains (not validated here).
        hybrid: False = the smooth law: θ does not flow (no jumps either;
            the caller decides when to apply ``jump_test``).
        feedforward: keep Ad_{X_e⁻¹} ż_d + ad_a y (§3.4).
    """

    paper = False

    def __init__(self, gains: ControllerGains, hybrid=True,
                 feedforward=True):
        self.k = tuple(float(x) for x in gains.k_c[:3])
        self.k_sum = sum(self.k)
        self.k4 = float(gains.k_c[3])
        self.k_d = float(gains.k_d)
        # The diagonal of K_d (k_d everywhere unless k_d_twist).
        self.k_d6 = tuple(float(x) for x in gains.K_d_diagonal)
        self.gamma = float(gains.gamma)
        self.k_theta = float(gains.k_theta)
        self.theta_bar = float(gains.theta_bar)
        self.hybrid = hybrid
        self.feedforward = feedforward
        # jump_test walks the candidates of gains.candidates in its order
        # (ties go to the first): θ = 0, then (θ̄, j), (−θ̄, j), j = 1, 2, 3.
        bar = self.theta_bar
        if candidates(gains) != [(0.0, 1)] + [
                (sign * bar, j) for j in (1, 2, 3) for sign in (1.0, -1.0)]:
            raise AssertionError("gains.candidates changed its order")
        self._half_gamma_bar_sq = 0.5 * self.gamma * bar * bar
        self._cos_bar, self._sin_bar = math.cos(bar), math.sin(bar)

    def twist_error(self, R_e, p_e, z, z_d):
        """(a, y): a = Ad_{X_e⁻¹} z_d = [R_eᵀω_d; R_eᵀ(v_d + ω_d × p_e)]
        and y = z − a (§3.1; dX_e/dt = X_e ŷ)."""
        w_d = z_d[:3]
        c = cross(w_d, p_e)
        a = mat_t_vec(R_e, w_d) + mat_t_vec(
            R_e, (z_d[3] + c[0], z_d[4] + c[1], z_d[5] + c[2]))
        return a, tuple(z[i] - a[i] for i in range(6))

    def _theta_rate(self, phi_j, theta):
        """θ̇ = −k_θ ∂Φ/∂θ = −k_θ (2 φ(K1 R_e R_θ)_j + γθ) (§3.3-§3.4)."""
        return -self.k_theta * (2.0 * phi_j + self.gamma * theta)

    def flow(self, R_e, p_e, z, theta, j, z_d, zdot_d=None):
        """(ż_cmd, θ̇, y) on flows (§3.4): ż_cmd = Ad_{X_e⁻¹} ż_d + ad_a y
        − g − K_d y with g = [2 R_θ φ(K1 R_e R_θ); k4 R_eᵀ p_e] (§3.3);
        ``zdot_d`` None = 0."""
        a, y = self.twist_error(R_e, p_e, z, z_d)
        k0, k1, k2 = self.k
        KR = (k0 * R_e[0], k0 * R_e[1], k0 * R_e[2], k1 * R_e[3],
              k1 * R_e[4], k1 * R_e[5], k2 * R_e[6], k2 * R_e[7],
              k2 * R_e[8])
        R_theta = axis_rotation(theta, j - 1)
        f = phi(mat_mul(KR, R_theta))
        g_w = mat_vec(R_theta, f)
        g_v = mat_t_vec(R_e, p_e)
        k4 = self.k4
        d0, d1, d2, d3, d4, d5 = self.k_d6
        zdot = [-2.0 * g_w[0] - d0 * y[0], -2.0 * g_w[1] - d1 * y[1],
                -2.0 * g_w[2] - d2 * y[2], -k4 * g_v[0] - d3 * y[3],
                -k4 * g_v[1] - d4 * y[4], -k4 * g_v[2] - d5 * y[5]]
        if self.feedforward:
            b = ad(a, y)
            if zdot_d is not None:
                alpha = mat_t_vec(R_e, zdot_d[:3])
                c = cross(zdot_d[:3], p_e)
                lin = mat_t_vec(R_e, (zdot_d[3] + c[0], zdot_d[4] + c[1],
                                      zdot_d[5] + c[2]))
                b = tuple(b[i] + x for i, x in enumerate(alpha + lin))
            zdot = [zdot[i] + b[i] for i in range(6)]
        thetadot = (self._theta_rate(f[j - 1], theta) if self.hybrid
                    else 0.0)
        return tuple(zdot), thetadot, y

    def theta_rate(self, R_e, theta, j):
        """θ̇ alone (``flow``'s θ̇, from the two entries of K1 R_e R_θ that
        φ_j needs)."""
        R_theta = axis_rotation(theta, j - 1)
        k = self.k
        r, c = ((2, 1), (0, 2), (1, 0))[j - 1]
        upper = k[c] * sum(R_e[3 * c + m] * R_theta[3 * m + r]
                           for m in range(3))
        lower = k[r] * sum(R_e[3 * r + m] * R_theta[3 * m + c]
                           for m in range(3))
        return self._theta_rate(0.5 * (lower - upper), theta)

    @staticmethod
    def _trace_terms(R_e, k):
        """(a_j, b_j, c_j), j = 1, 2, 3, with tr(K1 R_e ℜ(θ, e_j)) =
        a_j + b_j cos θ + c_j sin θ."""
        k0, k1, k2 = k
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = R_e
        return ((k0 * r0, k1 * r4 + k2 * r8, k1 * r5 - k2 * r7),
                (k1 * r4, k0 * r0 + k2 * r8, k2 * r6 - k0 * r2),
                (k2 * r8, k0 * r0 + k1 * r4, k0 * r1 - k1 * r3))

    def potential(self, R_e, p_e, theta, j):
        """Φ = tr(K1 (I − R_e R_θ)) + ½k4‖p_e‖² + ½γθ² (§3.2)."""
        a, b, c = self._trace_terms(R_e, self.k)[j - 1]
        return (self.k_sum - (a + b * math.cos(theta) + c * math.sin(theta))
                + 0.5 * self.k4 * (p_e[0] ** 2 + p_e[1] ** 2 + p_e[2] ** 2)
                + 0.5 * self.gamma * theta * theta)

    def jump_test(self, R_e, p_e, theta, j):
        """(margin, (θ⁺, j⁺)) of §3.5: margin = Φ(X_e, θ, j) − min_c Φ(X_e,
        c) over ``gains.candidates`` and the first minimiser; the jump set
        is margin ≥ δ. At θ⁺ = 0 the current j is kept (Φ does not depend
        on it there). The ½k4‖p_e‖² terms cancel; ``p_e`` is unused."""
        terms = self._trace_terms(R_e, self.k)
        a, b, c = terms[j - 1]
        trace_now = a + b * math.cos(theta) + c * math.sin(theta)
        best, best_value = (0.0, j), -sum(terms[0][:2])  # θ = 0
        cos_bar, sin_bar, s = (self._cos_bar, self._sin_bar,
                               self._half_gamma_bar_sq)
        for axis, (a, b, c) in enumerate(terms, start=1):
            for sign in (1.0, -1.0):
                value = s - (a + b * cos_bar + sign * c * sin_bar)
                if value < best_value:
                    best, best_value = (sign * self.theta_bar, axis), value
        margin = 0.5 * self.gamma * theta * theta - trace_now - best_value
        return margin, best

    def lyapunov(self, R_e, p_e, z, z_d, theta, j):
        """(Φ, V = Φ + ½‖y‖²) (§3.4)."""
        _, y = self.twist_error(R_e, p_e, z, z_d)
        value = self.potential(R_e, p_e, theta, j)
        return value, value + 0.5 * sum(x * x for x in y)


class PaperLiteralLaw(CorrectedLaw):
    """The paper's literal law (``paper_literal``; eqs. 26-29, 37) on
    floats: K_c = k_c (I − X_h), the "gradient" of eq. 27, no feed-forward,
    h = (θ_h, j_h) constant on flows and the jump test over the continuum
    Ξ = [−θ̄, θ̄] × {e1, e2, e3} of eq. 29."""

    paper = True

    def _weight(self, theta, j):
        """K1 (I − R_h) as a 9-tuple (the nonzero block of eq. 26's K_c)."""
        R = axis_rotation(theta, j - 1)
        return tuple(self.k[i // 3] * (IDENTITY[i] - R[i]) for i in range(9))

    def flow(self, R_e, p_e, z, theta, j, z_d, zdot_d=None):
        """(ż, 0, y) of eq. 37: ż = −φ̄((I − X_e⁻¹)K_c) − K_d φ̄(ŷ), whose
        rotational part is φ(B − R_eᵀB), B = K1 (I − R_h), and whose
        translational part has no potential term (erratum E10)."""
        _, y = self.twist_error(R_e, p_e, z, z_d)
        B = self._weight(theta, j)
        f = phi(tuple(B[i] - x
                      for i, x in enumerate(mat_mul(transpose(R_e), B))))
        k_d = self.k_d
        return ((-f[0] - k_d * y[0], -f[1] - k_d * y[1], -f[2] - k_d * y[2],
                 -0.5 * k_d * y[3], -0.5 * k_d * y[4], -0.5 * k_d * y[5]),
                0.0, y)

    def theta_rate(self, R_e, theta, j):
        """0: h does not flow in the paper's law."""
        return 0.0

    @staticmethod
    def _sym(R_e):
        """S = 2I − R_e − R_eᵀ = (I − R_e)(I − R_e)ᵀ for a rotation."""
        return tuple((2.0 if i in (0, 4, 8) else 0.0) - R_e[i]
                     - R_e[3 * (i % 3) + i // 3] for i in range(9))

    def potential(self, R_e, p_e, theta, j):
        """U = ½ tr((I − X_e) K_c (I − X_e)ᵀ) = ½⟨B, S⟩ (eq. 26)."""
        B = self._weight(theta, j)
        return 0.5 * sum(b * s for b, s in zip(B, self._sym(R_e),
                                                 strict=True))

    def jump_test(self, R_e, p_e, theta, j):
        """(margin, (θ⁺, j⁺)) of eq. 29: on each axis U(θ') = ½((1 − cos θ')P
        − sin θ' Q) with P ≥ 0, minimised in closed form on [−θ̄, θ̄]; the
        current axis is tried first and a candidate must improve by more
        than 1e-12 (relative) to win."""
        S = self._sym(R_e)
        U = self.potential(R_e, p_e, theta, j)
        k = self.k
        alpha = k[0] * S[0] + k[1] * S[4] + k[2] * S[8]
        PQ = ((alpha - k[0] * S[0], (k[2] - k[1]) * S[5]),
              (alpha - k[1] * S[4], (k[0] - k[2]) * S[2]),
              (alpha - k[2] * S[8], (k[1] - k[0]) * S[1]))
        best, best_value = (theta, j), U
        for axis in [j] + [m for m in (1, 2, 3) if m != j]:
            P, Q = PQ[axis - 1]
            t = min(max(math.atan2(Q, P), -self.theta_bar), self.theta_bar)
            value = 0.5 * ((1.0 - math.cos(t)) * P - math.sin(t) * Q)
            if value < best_value - 1e-12 * max(1.0, abs(best_value)):
                best, best_value = (t, axis), value
        return U - best_value, best

    def lyapunov(self, R_e, p_e, z, z_d, theta, j):
        """(U, V = U + ½‖φ̄(ŷ)‖²) (eq. 32 without V_o; φ̄(ŷ) = [ω_y; v_y/2])."""
        _, y = self.twist_error(R_e, p_e, z, z_d)
        value = self.potential(R_e, p_e, theta, j)
        return value, value + 0.5 * (
            y[0] ** 2 + y[1] ** 2 + y[2] ** 2
            + 0.25 * (y[3] ** 2 + y[4] ** 2 + y[5] ** 2))


def make_law(gains: ControllerGains, variant="corrected", hybrid=True,
             feedforward=True):
    """The law of ``variant`` (``gains.VARIANTS``) on floats."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)} "
                         f"(got {variant!r})")
    if variant == "paper_literal":
        return PaperLiteralLaw(gains, hybrid, feedforward=False)
    return CorrectedLaw(gains, hybrid, feedforward)
