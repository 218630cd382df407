"""The hybrid observer's per-step formulas on plain floats: what it runs.

The same formulas as ``reference`` (docs/math.md §2), for the observer's
hot path: the integrator calls them several times per step, and numpy's
per-call cost dominates at 3×3 (docs/performance.md, "Kernels").
Matrices are row-major 9-tuples, vectors 3-tuples, quaternions
(w, x, y, z) 4-tuples. tests/test_observer_law.py checks each against its
numpy form.

The observer's state (20 numbers) keeps the attitudes as quaternions:
x = [q̂ (4), v̂, p̂, Δq (4), Δv, Δp], R̂ = R(q̂/|q̂|), ΔR = R(Δq/|Δq|).
Whatever an integrator does to q̂ within a step, the R̂ that the flow,
the witness, the residual and the outputs see is a rotation
(docs/observer.md, "The estimate lives on SO(3)").
"""

import math
from operator import mul

from drake_vio.lie_floats import ZERO3, cross, mat_mul, mat_vec, transpose

STATE_SIZE = 20
Q_HAT, V_HAT, P_HAT = slice(0, 4), slice(4, 7), slice(7, 10)
DELTA_Q, DELTA_V, DELTA_P = slice(10, 14), slice(14, 17), slice(17, 20)


def rotation(q):
    """R(q/|q|) as a row-major 9-tuple (``lie.quaternion_to_rotation``)."""
    w, x, y, z = q
    s = 2.0 / (w * w + x * x + y * y + z * z)
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz = s * x * y, s * x * z, s * y * z
    wx, wy, wz = s * w * x, s * w * y, s * w * z
    return (1.0 - yy - zz, xy - wz, xz + wy,
            xy + wz, 1.0 - xx - zz, yz - wx,
            xz - wy, yz + wx, 1.0 - xx - yy)


def unpack(x):
    """(R̂, v̂, p̂, ΔR, Δv, Δp) of the state list x, as float tuples."""
    return (rotation(x[0:4]), tuple(x[4:7]), tuple(x[7:10]),
            rotation(x[10:14]), tuple(x[14:17]), tuple(x[17:20]))


def _quaternion_rate(q, w, d):
    """dq/dt = ½ (0, d) ⊗ q + ½ q ⊗ (0, w): the quaternion of
    dR/dt = hat(d) R + R hat(w) (world rate d, body rate w)."""
    q0, q1, q2, q3 = q
    w0, w1, w2 = w
    d0, d1, d2 = d
    # ½ q ⊗ w
    a0 = -0.5 * (q1 * w0 + q2 * w1 + q3 * w2)
    a1 = 0.5 * (q0 * w0 + q2 * w2 - q3 * w1)
    a2 = 0.5 * (q0 * w1 + q3 * w0 - q1 * w2)
    a3 = 0.5 * (q0 * w2 + q1 * w1 - q2 * w0)
    # ½ d ⊗ q
    b0 = -0.5 * (d0 * q1 + d1 * q2 + d2 * q3)
    b1 = 0.5 * (q0 * d0 + d1 * q3 - d2 * q2)
    b2 = 0.5 * (q0 * d1 + d2 * q1 - d0 * q3)
    b3 = 0.5 * (q0 * d2 + d0 * q2 - d1 * q1)
    return [a0 + b0, a1 + b1, a2 + b2, a3 + b3]


def _attitude_innovation(R, C, h):
    """(x01, x02, x12) of Δ_R = ½k_R((R̂C)ᵀ − R̂C) = [[0, x01, x02],
    [−x01, 0, x12], [−x02, −x12, 0]], h = ½k_R (row-major R and C)."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = C
    return (h * ((r3 * c0 + r4 * c3 + r5 * c6)
                 - (r0 * c1 + r1 * c4 + r2 * c7)),
            h * ((r6 * c0 + r7 * c3 + r8 * c6)
                 - (r0 * c2 + r1 * c5 + r2 * c8)),
            h * ((r6 * c1 + r7 * c4 + r8 * c7)
                 - (r3 * c2 + r4 * c5 + r5 * c8)))


def flow(x, gyro, accel, C, s, k_c, p_c, k_R, k_v2, k_p, gravity,
         age=0.0):
    """The observer's 20 state derivatives: ``reference.flow`` (§2.3) for
    X̂ = (q̂, v̂, p̂) with the statistics (C, s) now, then the IMU
    increments (Δq, Δv, Δp) of ``reference.predict_measurements``:
    dΔR/dt = ΔR hat(ω), dΔv/dt = ΔR a, dΔp/dt = Δv.

    dR̂/dt = R̂ hat(ω) + Δ_R R̂ with Δ_R = k_R skew(M3 − R̂C)
    = ½k_R((R̂C)ᵀ − R̂C) = hat(δ) (M3 is symmetric); the quaternion
    follows dq̂/dt = ½ (0, δ) ⊗ q̂ + ½ q̂ ⊗ (0, ω).
    ``C`` None = IMU-only propagation (no valid landmark geometry).
    ``age`` > 0: the frame was captured that long ago and its innovation
    is applied at its capture time, carried to now (``carried_innovation``;
    docs/math.md §2.7), which adds −age δ×g to dv̂/dt and
    age k_v2 ē − ½age² δ×g to dp̂/dt.

    Returns:
        list of 20 floats.
    """
    R, (v0, v1, v2), (p0, p1, p2), D, dv, _ = unpack(x)
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    a0, a1, a2 = accel
    out_v = [r0 * a0 + r1 * a1 + r2 * a2 + gravity[0],
             r3 * a0 + r4 * a1 + r5 * a2 + gravity[1],
             r6 * a0 + r7 * a1 + r8 * a2 + gravity[2]]
    out_p = [v0, v1, v2]
    delta = ZERO3
    if C is not None:
        x01, x02, x12 = _attitude_innovation(R, C, 0.5 * k_R)
        s0, s1, s2 = s
        e0 = k_c * (p_c[0] - p0) - (r0 * s0 + r1 * s1 + r2 * s2)
        e1 = k_c * (p_c[1] - p1) - (r3 * s0 + r4 * s1 + r5 * s2)
        e2 = k_c * (p_c[2] - p2) - (r6 * s0 + r7 * s1 + r8 * s2)
        o0, o1, o2 = p0 - p_c[0], p1 - p_c[1], p2 - p_c[2]
        out_v[0] += x01 * v1 + x02 * v2 + k_v2 * e0
        out_v[1] += x12 * v2 - x01 * v0 + k_v2 * e1
        out_v[2] += k_v2 * e2 - x02 * v0 - x12 * v1
        out_p[0] += x01 * o1 + x02 * o2 + k_p * e0
        out_p[1] += x12 * o2 - x01 * o0 + k_p * e1
        out_p[2] += k_p * e2 - x02 * o0 - x12 * o1
        delta = (-x12, x02, -x01)
        if age:
            turn = cross(delta, gravity)
            half = 0.5 * age * age
            for i, e in enumerate((e0, e1, e2)):
                out_v[i] -= age * turn[i]
                out_p[i] += age * k_v2 * e - half * turn[i]
    d0, d1, d2, d3, d4, d5, d6, d7, d8 = D
    return (_quaternion_rate(x[0:4], gyro, delta) + out_v + out_p
            + _quaternion_rate(x[10:14], gyro, ZERO3)
            + [d0 * a0 + d1 * a1 + d2 * a2, d3 * a0 + d4 * a1 + d5 * a2,
               d6 * a0 + d7 * a1 + d8 * a2]
            + list(dv))


def predict_statistics(C, s, tau, R, v, D, dv, dp, gravity, k_c):
    """``reference.predict_statistics`` on floats: (C(t), s(t)) from the
    statistics at capture, the estimate (R̂, v̂) and the increments (ΔR,
    Δv, Δp)."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    v0, v1, v2 = v
    d0, d1, d2, d3, d4, d5, d6, d7, d8 = D
    u0, u1, u2 = dv
    q0, q1, q2 = dp
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = C
    # b = τΔv − Δp and c = τv̂ − ½τ²g; w = ΔRᵀ b − R̂ᵀ c.
    b0, b1, b2 = tau * u0 - q0, tau * u1 - q1, tau * u2 - q2
    half = 0.5 * tau * tau
    e0 = tau * v0 - half * gravity[0]
    e1 = tau * v1 - half * gravity[1]
    e2 = tau * v2 - half * gravity[2]
    t0, t1, t2 = s[0] + k_c * b0, s[1] + k_c * b1, s[2] + k_c * b2
    return ((d0 * c0 + d3 * c3 + d6 * c6, d0 * c1 + d3 * c4 + d6 * c7,
             d0 * c2 + d3 * c5 + d6 * c8, d1 * c0 + d4 * c3 + d7 * c6,
             d1 * c1 + d4 * c4 + d7 * c7, d1 * c2 + d4 * c5 + d7 * c8,
             d2 * c0 + d5 * c3 + d8 * c6, d2 * c1 + d5 * c4 + d8 * c7,
             d2 * c2 + d5 * c5 + d8 * c8),
            (d0 * t0 + d3 * t1 + d6 * t2
             - k_c * (r0 * e0 + r3 * e1 + r6 * e2),
             d1 * t0 + d4 * t1 + d7 * t2
             - k_c * (r1 * e0 + r4 * e1 + r7 * e2),
             d2 * t0 + d5 * t1 + d8 * t2
             - k_c * (r2 * e0 + r5 * e1 + r8 * e2)))


def held_frame_map(R, p, increments, v, gravity):
    """(A, b) with R̂ y_i(t) + p̂ = A y_i(t_c) + b for the held frame moved
    to the present (``reference.predict_measurements``):
    A = R̂ΔRᵀ, b = p̂ + R̂ΔRᵀ(τΔv − Δp) − (τv̂ − ½τ²g); (R̂, p̂) for
    ``increments`` None (a current frame)."""
    if increments is None:
        return R, p
    tau, D, dv, dp = increments
    A = mat_mul(R, transpose(D))
    w0, w1, w2 = (tau * dv[0] - dp[0], tau * dv[1] - dp[1],
                  tau * dv[2] - dp[2])
    half = 0.5 * tau * tau
    b = [p[i] + A[3 * i] * w0 + A[3 * i + 1] * w1 + A[3 * i + 2] * w2
         - (tau * v[i] - half * gravity[i]) for i in range(3)]
    return A, b


def landmark_residual(A, b, points, weights, y, k_c):
    """``reference.landmark_residual`` on floats:
    √(Σ k_i‖p_i − b − A y_i‖²/k_c), each residual formed and squared
    (A = R̂, b = p̂ for a current frame; ``held_frame_map`` for a held
    one)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2 = b
    total = 0.0
    for (p0, p1, p2), k, (y0, y1, y2) in zip(points, weights, y,
                                             strict=True):
        e0 = p0 - b0 - (a0 * y0 + a1 * y1 + a2 * y2)
        e1 = p1 - b1 - (a3 * y0 + a4 * y1 + a5 * y2)
        e2 = p2 - b2 - (a6 * y0 + a7 * y1 + a8 * y2)
        total += k * (e0 * e0 + e1 * e1 + e2 * e2)
    return math.sqrt(total / k_c)


def jump_margin(R, C, candidates):
    """``reference.jump_margin`` on floats: R and C row-major 9-tuples,
    candidates the three R_q as 9-tuples. Returns (margin, q*)."""
    RC = mat_mul(R, C)
    trace = RC[0] + RC[4] + RC[8]
    best, best_q = -float("inf"), 0
    for q, W in enumerate(candidates):
        value = sum(w * m for w, m in zip(W, RC, strict=True)) - trace
        if value > best:
            best, best_q = value, q
    return best, best_q


def frame_statistics(y, weights, weighted_offsets):
    """``reference.frame_statistics``'s (C, s) on floats: C = Σ k_i y_i o_iᵀ
    (row-major 9-tuple) and s = Σ k_i y_i, for the measurements ``y`` of
    the valid landmarks (3-tuples, in the geometry's order), their weights
    k_i and weighted offsets k_i o_i = k_i (p_i − p_c)."""
    # columns of the n×3 Y and W; C = YᵀW, s = Yᵀk
    Y = tuple(zip(*y, strict=True))
    W = tuple(zip(*weighted_offsets, strict=True))
    C = tuple(sum(map(mul, Y_a, W_b)) for Y_a in Y for W_b in W)
    s = tuple(sum(map(mul, weights, Y_a)) for Y_a in Y)
    return C, s


# ---------------------------------------------------------------------------
# The sampled form's step (docs/math.md §2.5, ``sampled``)


def innovation(R, p, C, s, k_c, p_c, k_R, k_v2, k_p):
    """``reference.innovation`` on floats: (δ, Δ_v, Δ_p) with
    hat(δ) = Δ_R = k_R skew(M3 − R̂C) = ½k_R((R̂C)ᵀ − R̂C),
    ē = k_c (p_c − p̂) − R̂s, Δ_v = k_v2 ē, Δ_p = k_p ē − Δ_R p_c."""
    x01, x02, x12 = _attitude_innovation(R, C, 0.5 * k_R)
    delta = (-x12, x02, -x01)
    Rs = mat_vec(R, s)
    e_bar = [k_c * (p_c[i] - p[i]) - Rs[i] for i in range(3)]
    turn = cross(delta, p_c)
    return (delta, tuple(k_v2 * e for e in e_bar),
            tuple(k_p * e_bar[i] - turn[i] for i in range(3)))


def carried_innovation(delta, gravity, age):
    """The innovation (δ, Δ_v, Δ_p) of a frame captured ``age`` ago,
    applied at its capture time and carried to now by the estimate's flow
    (docs/math.md §2.7): a world-frame correction at t_c moves X̂(t) by
    (δ, Δ_v − age δ×g, Δ_p + age Δ_v − ½age² δ×g), the IMU's part of the
    flow acting on the other side."""
    d_R, d_v, d_p = delta
    turn = cross(d_R, gravity)
    half = 0.5 * age * age
    return (d_R, tuple(d_v[i] - age * turn[i] for i in range(3)),
            tuple(d_p[i] + age * d_v[i] - half * turn[i] for i in range(3)))


def _exp_coefficients(t2):
    """(sin t/t, (1 − cos t)/t², (t − sin t)/t³, (t²/2 + cos t − 1)/t⁴)
    for t² = ‖w‖², by their series for t < 0.02 (where the last two lose
    digits to cancellation; truncation error < 1e-15)."""
    if t2 < 4e-4:
        return (1.0 - t2 / 6.0 * (1.0 - t2 / 20.0),
                0.5 * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0)),
                (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0)) / 6.0,
                (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0)) / 24.0)
    t = math.sqrt(t2)
    sin, cos = math.sin(t), math.cos(t)
    return sin / t, (1.0 - cos) / t2, (t - sin) / (t2 * t), \
        (0.5 * t2 + cos - 1.0) / (t2 * t2)


def expm_se23(w, a, b, c):
    """``lie.expm_se23`` of W = [[hat(w), a, b], [0, 0, c], [0, 0, 0]] on
    floats: (R, J a, J b + c N a) with R = exp(hat(w)),
    J = I + B hat(w) + C hat(w)², N = ½I + C hat(w) + D hat(w)² (the
    coefficients of ``_exp_coefficients``)."""
    A, B, C, D = _exp_coefficients(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    w0, w1, w2 = w
    # R = I + A hat(w) + B hat(w)², hat(w)² = w wᵀ − |w|² I
    t2 = w0 * w0 + w1 * w1 + w2 * w2
    R = (1.0 + B * (w0 * w0 - t2), B * w0 * w1 - A * w2,
         B * w0 * w2 + A * w1,
         B * w0 * w1 + A * w2, 1.0 + B * (w1 * w1 - t2),
         B * w1 * w2 - A * w0,
         B * w0 * w2 - A * w1, B * w1 * w2 + A * w0,
         1.0 + B * (w2 * w2 - t2))
    wa = cross(w, a)
    wwa = cross(w, wa)
    wb = cross(w, b)
    wwb = cross(w, wb)
    return R, tuple(a[i] + B * wa[i] + C * wwa[i] for i in range(3)), \
        tuple(b[i] + B * wb[i] + C * wwb[i]
              + c * (0.5 * a[i] + C * wa[i] + D * wwa[i]) for i in range(3))


def _orthonormalized(R):
    """R (3I − RᵀR)/2: one Newton step towards the polar factor of a
    matrix within rounding of a rotation (``lie.project_to_so3`` to
    second order in RᵀR − I)."""
    E = mat_mul(transpose(R), R)
    H = tuple(0.5 * ((3.0 if i % 4 == 0 else 0.0) - e)
              for i, e in enumerate(E))
    return mat_mul(R, H)


def imu_factor(gyro, accel, dt):
    """expm(dt U) (docs/math.md §2.1) as (R_E, v_E, p_E) =
    (exp(hat(ω dt)), J a dt, N a dt²): the IMU increments of one step."""
    return expm_se23(tuple(w * dt for w in gyro),
                     tuple(x * dt for x in accel), ZERO3, dt)


def exact_step(R, v, p, factor, delta, gravity, dt):
    """``reference.exact_step`` on floats: X̂⁺ = expm(dt (G + Δ)) X̂ E with
    E = expm(dt U) given as ``imu_factor``'s (R_E, v_E, p_E) and Δ as
    ``innovation``'s (δ, Δ_v, Δ_p). With expm(dt (G + Δ)) =
    (R_L, v_L, p_L) and (4, 5) entry −dt:
    R̂⁺ = R_L R̂ R_E, v̂⁺ = R_L (R̂ v_E + v̂) + v_L,
    p̂⁺ = R_L (R̂ p_E + v̂ dt + p̂) + v_L dt + p_L; R̂⁺ re-orthonormalised.
    """
    R_E, v_E, p_E = factor
    d_R, d_v, d_p = delta
    R_L, v_L, p_L = expm_se23(
        tuple(x * dt for x in d_R),
        tuple((gravity[i] + d_v[i]) * dt for i in range(3)),
        tuple(x * dt for x in d_p), -dt)
    Rv, Rp = mat_vec(R, v_E), mat_vec(R, p_E)
    v1 = tuple(Rv[i] + v[i] for i in range(3))
    p1 = tuple(Rp[i] + v[i] * dt + p[i] for i in range(3))
    Lv, Lp = mat_vec(R_L, v1), mat_vec(R_L, p1)
    return (_orthonormalized(mat_mul(R_L, mat_mul(R, R_E))),
            tuple(Lv[i] + v_L[i] for i in range(3)),
            tuple(Lp[i] + v_L[i] * dt + p_L[i] for i in range(3)))


def increment_step(D, dv, dp, factor, dt):
    """``reference.increment_step`` on floats: Γ⁺ = Γ E, i.e.
    ΔR⁺ = ΔR R_E, Δv⁺ = ΔR v_E + Δv, Δp⁺ = ΔR p_E + Δv dt + Δp
    (``imu_factor``); ΔR⁺ re-orthonormalised."""
    R_E, v_E, p_E = factor
    Dv, Dp = mat_vec(D, v_E), mat_vec(D, p_E)
    return (_orthonormalized(mat_mul(D, R_E)),
            tuple(Dv[i] + dv[i] for i in range(3)),
            tuple(Dp[i] + dv[i] * dt + dp[i] for i in range(3)))
