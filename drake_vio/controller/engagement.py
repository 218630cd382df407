"""Start-up of the task-space law: when to engage, when to fall back, and
the transition from where the tool is to the path (docs/controller.md,
"Start-up").

Engagement rule (``consistency``). The controller holds the joints until
the observer's estimate has been *consistent* for ``dwell_s``, at every
check of the dwell, with at least ``min_landmarks`` landmarks in use:
the landmark residual (the RMS of p_i − p̂ − R̂ y_i) below
``engage_residual_m``, or the normalized residual r² (the residual per
degree of freedom in units of the measurement noise, the observer's
``normalized_residual``) at most ``engage_normalized_residual``. After
engagement it falls back to a joint-space hold at the current joint
positions when the estimate stops being consistent: fewer landmarks than
``min_landmarks`` for longer than ``lost_s``, or a residual above
``fallback_residual_m`` that the noise does not explain (r² above
``fallback_normalized_residual``). It re-engages by the same rule.

Transition. At engagement the desired pose becomes

    X_b(t) = X_d(t) · exp(c(t) ξ₀),   ξ₀ = log(X_d(t_e)⁻¹ X̂(t_e)),

with c(t) = 1 − s((t − t_e)/T) and s the quintic rest-to-rest scaling, so
X_b(t_e) = X̂(t_e) (no error at engagement) and X_b = X_d after T. Because
exp(c ξ₀) has body velocity ċ ξ₀, its body twist and twist rate are exact:

    z_b = Ad_{E⁻¹} z_d + ċ ξ₀,
    ż_b = Ad_{E⁻¹} ż_d − ċ ad_{ξ₀}(Ad_{E⁻¹} z_d) + c̈ ξ₀,   E = exp(c ξ₀).

T comes from the joint velocity limits: the joints must travel about
Δq = J_E⁻¹ ξ₀, and the quintic's peak rate is 15/8 of the mean, so
T = max(T_min, max_i 15/8 |Δq_i| / (f · q̇max_i)) with f the fraction of the
limit the transition may use.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from drake_vio.lie import ad, adjoint, se3_exp, se3_log
from drake_vio.trajectory import rest_to_rest

# Peak of ds/dτ for the quintic rest-to-rest scaling s(τ).
QUINTIC_PEAK_RATE = 15.0 / 8.0


@dataclass(frozen=True)
class Blend:
    """The transition from the tool pose at engagement to the path.

    Attributes:
        start_s: engagement time t_e.
        duration_s: T.
        xi: ξ₀ = log(X_d(t_e)⁻¹ X̂(t_e)) as [ω; v] (6 floats).
    """

    start_s: float
    duration_s: float
    xi: tuple


def consistency(residual, normalized, config):
    """(consistent, inconsistent) of the rule in the module docstring for
    the landmark ``residual`` [m] and the normalized residual r²
    (``normalized``; None = not known: the absolute rule alone), with
    ``config``'s thresholds (a ControllerConfig). A pure function: no
    Drake.

    With noise-free sensors r² = RMS²/(3σ₀²) for the observer's floor σ₀,
    so r² ≤ c means RMS ≤ σ₀√(3c) (0.52 mm for σ₀ = 0.1 mm, c = 9):
    below ``engage_residual_m``, and the absolute rule decides alone."""
    consistent = residual < config.engage_residual_m
    bound = config.engage_normalized_residual
    if normalized is not None and bound is not None:
        consistent = consistent or normalized <= bound
    inconsistent = not residual <= config.fallback_residual_m
    if normalized is not None:
        inconsistent = inconsistent and not (
            normalized <= config.fallback_normalized_residual)
    return bool(consistent), bool(inconsistent)


# What ``start_up_rule`` asks of the block.
HOLD, ENGAGE, FALL_BACK = "hold", "engage", "fall_back"


def start_up_rule(mode, t, config, health, q_now, settled=True):
    """The engagement and fallback rule on plain values (module docstring),
    one check at time t of an observed estimate: ``(action, changes)``.
    (Without an estimate to watch, ``startup: none`` or proprioceptive
    feedback, the block engages at once and never falls back.)

    Args:
        mode: the controller's mode (``engaged``, ``consistent_since``,
            ``lost_since``, ``fallbacks``; any object with those fields).
        t: the check's time.
        config: the controller's config (``engage_dwell_s``,
            ``fallback_lost_s``).
        health: (consistent, inconsistent, enough landmarks) of the
            observer's outputs (``consistency``).
        q_now: the encoders' joint angles as a tuple, or None before their
            first sample.
        settled: whether the observer's gain schedule has settled (True
            without a schedule). The dwell counts apart from it: the rule
            engages at the first check at which both the dwell is complete
            and the schedule has settled (docs/controller.md, "Engaging on
            a settled estimate").

    Returns:
        action: ``HOLD`` (no change of engagement), ``ENGAGE`` (engage now:
            ``changes`` holds ``consistent_since``; the caller adds the
            engagement time and the transition) or ``FALL_BACK``
            (``changes`` is the whole fallback: the hold at ``q_now``).
        changes: the mode's fields to change (a dict; empty = none).
    """
    consistent, inconsistent, enough = health
    if not mode.engaged:
        consistent = enough and consistent
        since = mode.consistent_since
        if not consistent:
            return HOLD, ({} if math.isnan(since) else
                          {"consistent_since": math.nan})
        if math.isnan(since):
            since = t
        if t - since < config.engage_dwell_s or not settled:
            return HOLD, {"consistent_since": since}
        return ENGAGE, {"consistent_since": since}
    lost_since = mode.lost_since
    if enough:
        lost_since = math.nan
    elif math.isnan(lost_since):
        lost_since = t
    lost = not math.isnan(lost_since) and (
        t - lost_since >= config.fallback_lost_s)
    if lost or inconsistent and enough:
        if q_now is None:
            return HOLD, {}
        return FALL_BACK, {
            "engaged": False, "q_hold": q_now,
            "fallbacks": mode.fallbacks + 1, "consistent_since": math.nan,
            "lost_since": math.nan, "blend": None, "j": 1}
    unchanged = lost_since == mode.lost_since or (
        math.isnan(lost_since) and math.isnan(mode.lost_since))
    return HOLD, ({} if unchanged else {"lost_since": lost_since})


def start_blend(t, X_WTd, X_WT_hat, J_E, velocity_limits, fraction,
                minimum_s):
    """The Blend that starts at t from the estimated tool pose X_WT_hat
    (RigidTransforms), with T from the joint velocity limits (module
    docstring)."""
    xi = se3_log(X_WTd.InvertAndCompose(X_WT_hat).GetAsMatrix4())
    try:
        dq = np.linalg.solve(J_E, xi)
    except np.linalg.LinAlgError:
        dq = np.linalg.lstsq(J_E, xi, rcond=None)[0]
    travel = np.max(np.abs(dq) / np.asarray(velocity_limits, dtype=float))
    duration = max(float(minimum_s),
                   QUINTIC_PEAK_RATE * float(travel) / float(fraction))
    return Blend(float(t), duration, tuple(float(x) for x in xi))


def _active(blend, t):
    return blend is not None and t < blend.start_s + blend.duration_s


# The last (blend, t) and its terms: the pose and the twists of the same
# instant (two cache entries of the controller) share one evaluation.
_last_terms = [None, None]


def _blend_terms(blend, t):
    """(ξ₀, E = exp(cξ₀), ċ, c̈) at t."""
    key = (blend, t)
    if _last_terms[0] == key:
        return _last_terms[1]
    T = blend.duration_s
    s, ds, dds = rest_to_rest((t - blend.start_s) / T)
    xi = np.array(blend.xi)
    terms = xi, se3_exp((1.0 - s) * xi), -ds / T, -dds / (T * T)
    _last_terms[0], _last_terms[1] = key, terms
    return terms


def blended_pose(blend, t, X_WTd):
    """X_b = X_d exp(c ξ₀) at t (module docstring); X_d itself outside
    the transition."""
    if not _active(blend, t):
        return X_WTd
    _, E, _, _ = _blend_terms(blend, t)
    return X_WTd.multiply(RigidTransform(E))


def blended_twists(blend, t, z_d, zdot_d):
    """(z_b, ż_b) at t (module docstring); (z_d, ż_d) outside the
    transition."""
    if not _active(blend, t):
        return z_d, zdot_d
    xi, E, c_dot, c_ddot = _blend_terms(blend, t)
    Ad_inv = adjoint(np.linalg.inv(E))
    z_in_b = Ad_inv @ np.asarray(z_d, dtype=float)
    z_b = z_in_b + c_dot * xi
    zdot_b = (Ad_inv @ np.asarray(zdot_d, dtype=float)
              - c_dot * (ad(xi) @ z_in_b) + c_ddot * xi)
    return tuple(z_b.tolist()), tuple(zdot_b.tolist())
