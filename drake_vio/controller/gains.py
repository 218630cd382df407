"""The hybrid controller's gains and the constants derived from them.

Section numbers refer to docs/math.md; equation numbers are the paper's
(Hashemi & Mattila 2023). The law itself is in ``reference`` (numpy, the
specification) and ``kernel`` (what the system runs).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from drake_vio.validation import (
    require_nonnegative,
    require_positive,
    require_shape,
)

# The laws a controller can run (docs/controller.md): the corrected law of
# docs/math.md §3, and the paper's literal eqs. 26-29 and 37, kept to
# reproduce errata E8-E10 and E14 (it does not converge).
VARIANTS = ("corrected", "paper_literal")


@dataclass
class ControllerGains:
    """Gains of the hybrid controller (docs/math.md §3.2, §3.5, §3.6); the
    defaults are the paper scenario's.

    Attributes:
        k_c: The four diagonal entries of ``K_c = diag(k_c1..k_c4)``;
            ``K1 = diag(k_c1..k_c3)`` weighs attitude, ``k4 = k_c4``
            position. All > 0 (§3.2; paper: 300 I4).
        k_d: Twist damping ``K_d >= 0`` (§3.4; paper: 5): K_d = k_d I.
        k_d_twist: the diagonal of K_d per twist entry [ω; v] (6 numbers
            >= 0) instead of k_d I; None = k_d I. Any positive diagonal
            keeps dV/dt = −yᵀK_d y − k_θ(∂Φ/∂θ)² ≤ 0 (§3.4); the
            corrected law only (docs/controller.md, "Per-axis damping").
        theta_bar: Jump angle of the candidates ``(±theta_bar, j)``,
            in (0, π] (§3.5; the paper's Ξ bound π/10).
        gamma: Weight of ``γθ²/2`` in the potential, > 0.
        k_theta: Gain of the θ flow ``θ̇ = −k_θ ∂Φ/∂θ``, > 0 (§3.4).
        delta: Jump threshold, in (0, gap*) (§3.5); ``None`` means
            ``gap_star(gains) / 2`` (the recommended value).
    """

    k_c: list[float] = field(default_factory=lambda: [300.0] * 4)
    k_d: float = 5.0
    k_d_twist: list[float] | None = None
    theta_bar: float = math.pi / 10
    gamma: float = 100.0
    k_theta: float = 0.1
    delta: float | None = None

    @classmethod
    def paper(cls) -> "ControllerGains":
        """The K_d = 5 set of §3.5/§3.6, the defaults: γ = 100, k_θ = 0.1
        (δ = gap*/2 = 2.43)."""
        return cls()

    @classmethod
    def damped(cls) -> "ControllerGains":
        """The K_d = 35 (ζ ≈ 0.7 / 1.0) set of §3.5/§3.6: γ = 150,
        k_θ = 0.5 (δ = gap*/2 = 1.19)."""
        return cls(k_d=35.0, gamma=150.0, k_theta=0.5)

    @property
    def K1(self) -> np.ndarray:
        """The 3x3 attitude weight diag(k_c1, k_c2, k_c3)."""
        return np.diag(np.asarray(self.k_c, dtype=float)[:3])

    @property
    def K_d_diagonal(self) -> np.ndarray:
        """The diagonal of K_d (6): ``k_d_twist``, or k_d in every entry."""
        if self.k_d_twist is None:
            return np.full(6, float(self.k_d))
        return np.asarray(self.k_d_twist, dtype=float)

    @property
    def k4(self) -> float:
        """The position weight k_c4."""
        return float(self.k_c[3])

    @property
    def delta_value(self) -> float:
        """δ, with ``None`` resolved to gap*/2 (§3.5)."""
        if self.delta is None:
            return 0.5 * gap_star(self)
        return float(self.delta)

    def validate(self, prefix: str = "controller") -> "ControllerGains":
        """Checks every gain; returns ``self``.

        Raises:
            ValueError: A one-line message naming the first bad field as
                ``{prefix}.{field}``.
        """
        k_c = require_shape(f"{prefix}.k_c", self.k_c, (4,))
        if np.any(k_c <= 0.0):
            raise ValueError(
                f"{prefix}.k_c must be 4 positive numbers (the diagonal of "
                f"K_c), got {self.k_c!r}")
        require_nonnegative(f"{prefix}.k_d", require_shape(
            f"{prefix}.k_d", self.k_d, ()))
        if self.k_d_twist is not None:
            require_nonnegative(f"{prefix}.k_d_twist", require_shape(
                f"{prefix}.k_d_twist", self.k_d_twist, (6,)))
        theta_bar = require_positive(f"{prefix}.theta_bar", self.theta_bar)
        if theta_bar > math.pi:
            raise ValueError(f"{prefix}.theta_bar must be in (0, pi], got "
                             f"{self.theta_bar!r}")
        for name in ("gamma", "k_theta"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        gap = gap_star(self)
        if gap <= 0.0:
            raise ValueError(
                f"{prefix}.gamma: gap* = {gap:.4g} <= 0 for these k_c, "
                f"theta_bar, gamma, so no jump threshold delta in (0, gap*) "
                f"exists; lower gamma or raise theta_bar")
        if self.delta is not None:
            delta = float(require_shape(f"{prefix}.delta", self.delta, ()))
            if not 0.0 < delta < gap:
                raise ValueError(
                    f"{prefix}.delta must be in (0, gap*) = (0, {gap:.4g}), "
                    f"got {self.delta!r}")
        return self


def gap_star(gains: ControllerGains) -> float:
    """Worst-case decrease ``gap*`` of Phi offered by the best candidate at
    the undesired critical points (docs/math.md §3.5); a valid jump
    threshold needs ``0 < delta < gap*``.

    With ``c = 1 - cos(theta_bar)``, ``s = gamma theta_bar^2 / 2`` and
    ``k1 <= k2 <= k3`` the sorted ``k_c1..k_c3``:

    * all equal (K1 = kI; every rotation by pi is critical):
      ``gap* = (2k/3) c - s = (4k/3) sin^2(theta_bar/2) - s``
      (§3.5; worst axis (1,1,1)/sqrt(3));
    * distinct (critical points Re(pi, e_i)):
      ``gap* = (k1 + k2) c - s`` (§3.5; worst point Re(pi, e_3));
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


def candidates(gains: ControllerGains) -> list[tuple[float, int]]:
    """The 7 jump candidates {(0, .)} U {(+-theta_bar, j): j = 1, 2, 3}
    (docs/math.md section 3.5). theta = 0 is listed once, as (0.0, 1): Phi does
    not depend on j there."""
    theta_bar = float(gains.theta_bar)
    out = [(0.0, 1)]
    for j in (1, 2, 3):
        out += [(theta_bar, j), (-theta_bar, j)]
    return out
