"""Lie-group helpers for SO(3), SE(3) and SE_2(3) in the paper's notation.

numpy, and pydrake's RollPitchYaw for ``rotation_from_rpy_deg`` (the
one conversion of the configs' roll-pitch-yaw angles in degrees). Section
numbers refer to docs/math.md; equation numbers are the paper's (Hashemi
& Mattila 2023).

Conventions (docs/math.md section 1):

* se(3) twists are ``z = [omega; v]`` (angular first, like Drake), and
  ``wedge(z) = [[hat(omega), v], [0, 0]]``.
* SE_2(3) elements are 5x5 ``psi_bar(R, v, p)`` with column 3 = v and
  column 4 = p (0-based); se_2(3) vectors are ``xi = [omega; a; b]`` with
  ``a`` in column 3 and ``b`` in column 4.

Every function accepts array-likes and returns float numpy arrays (or a
float for scalars).
"""

import math

import numpy as np
from pydrake.math import RollPitchYaw

# Below this angle the trigonometric coefficients are evaluated by their
# Taylor series (8 terms: truncation error below 1e-19 there).
_SERIES_ANGLE = 0.5


def _vector(y, n, name):
    y = np.asarray(y, dtype=float)
    if y.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) (got {y.shape})")
    return y


def _matrix(A, n, name):
    A = np.asarray(A, dtype=float)
    if A.shape != (n, n):
        raise ValueError(f"{name} must have shape ({n}, {n}) (got {A.shape})")
    return A


# --------------------------------------------------------------------------
# section 1: hat, vee, skew, phi


def hat(y):
    """Gamma(y) (docs/math.md section 1): the 3x3 skew matrix with
    ``hat(y) @ b == cross(y, b)``."""
    y = _vector(y, 3, "y")
    return np.array([[0.0, -y[2], y[1]],
                     [y[2], 0.0, -y[0]],
                     [-y[1], y[0], 0.0]])


def vee3(S):
    """Inverse of ``hat`` for a skew 3x3 matrix (reads the entries below
    the diagonal; use ``phi`` for a general matrix)."""
    S = _matrix(S, 3, "S")
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def skew(A):
    """skew(A) = (A - A^T)/2 (docs/math.md section 1), any square matrix."""
    A = np.asarray(A, dtype=float)
    return 0.5 * (A - A.T)


def phi(A):
    """phi(A) = vex(skew(A)) = 1/2 [A32-A23, A13-A31, A21-A12]
    (paper eq. 2, docs/math.md section 1)."""
    A = _matrix(A, 3, "A")
    return 0.5 * np.array([A[2, 1] - A[1, 2],
                           A[0, 2] - A[2, 0],
                           A[1, 0] - A[0, 1]])


def phi_bar(B):
    """phi_bar(B) = [phi(B[:3, :3]); B[:3, 3]/2] for any 4x4 B (docs/math.md
    section 1). Note phi_bar(wedge(z)) = [omega; v/2] != z (erratum E12),
    and <B, W>_F = 2 vee(W)^T phi_bar(B) for W in se(3) (erratum E11)."""
    B = _matrix(B, 4, "B")
    return np.concatenate([phi(B[:3, :3]), 0.5 * B[:3, 3]])


# --------------------------------------------------------------------------
# section 1: Psi, Psi_bar, Upsilon, Rodrigues


def psi(R, p):
    """Psi(R, p) = [[R, p], [0, 1]] in SE(3) (docs/math.md section 1)."""
    X = np.eye(4)
    X[:3, :3] = _matrix(R, 3, "R")
    X[:3, 3] = _vector(p, 3, "p")
    return X


def psi_inv(X):
    """Psi(R, p)^-1 = Psi(R^T, -R^T p) (docs/math.md section 1)."""
    X = _matrix(X, 4, "X")
    R, p = X[:3, :3], X[:3, 3]
    return psi(R.T, -R.T @ p)


def psi_bar(R, v, p):
    """Psi_bar(R, v, p) = [[R, v, p], [0, 1, 0], [0, 0, 1]] in SE_2(3)
    (docs/math.md section 1; column 3 = v, column 4 = p)."""
    X = np.eye(5)
    X[:3, :3] = _matrix(R, 3, "R")
    X[:3, 3] = _vector(v, 3, "v")
    X[:3, 4] = _vector(p, 3, "p")
    return X


def psi_bar_inv(X):
    """Psi_bar(R, v, p)^-1 = Psi_bar(R^T, -R^T v, -R^T p) (docs/math.md
    section 1)."""
    X = _matrix(X, 5, "X")
    R = X[:3, :3]
    return psi_bar(R.T, -R.T @ X[:3, 3], -R.T @ X[:3, 4])


def upsilon(B):
    """Upsilon(B), the Frobenius-orthogonal projection of a 5x5 matrix
    onto se_2(3): [[skew(B[:3, :3]), B[:3, 3:5]], [0_{2x3}, 0_{2x2}]]
    (paper eq. 2 with the zero block corrected to 2x3, erratum E18)."""
    B = _matrix(B, 5, "B")
    out = np.zeros((5, 5))
    out[:3, :3] = skew(B[:3, :3])
    out[:3, 3:5] = B[:3, 3:5]
    return out


def rodrigues(theta, axis):
    """Re(theta, u) = I + sin(theta) hat(u) + (1 - cos(theta)) hat(u)^2
    (paper eq. 5, docs/math.md section 1). The axis is normalised; a zero axis
    raises ValueError."""
    axis = _vector(axis, 3, "axis")
    norm = np.linalg.norm(axis)
    if not np.isfinite(norm) or norm == 0.0:
        raise ValueError(f"rotation axis must be a nonzero vector "
                         f"(got {axis!r})")
    theta = float(theta)
    U = hat(axis / norm)
    return np.eye(3) + np.sin(theta) * U + (1.0 - np.cos(theta)) * U @ U


# --------------------------------------------------------------------------
# section 1: se(3), Ad, ad


def wedge(z):
    """z = [omega; v] -> W = [[hat(omega), v], [0, 0]] in se(3)
    (docs/math.md section 1, angular part first like Drake)."""
    z = _vector(z, 6, "z")
    W = np.zeros((4, 4))
    W[:3, :3] = hat(z[:3])
    W[:3, 3] = z[3:]
    return W


def vee(W):
    """Inverse of ``wedge``: returns z = [omega; v] (docs/math.md section 1)."""
    W = _matrix(W, 4, "W")
    return np.concatenate([vee3(W[:3, :3]), W[:3, 3]])


def adjoint(X):
    """Ad_X = [[R, 0], [hat(p) R, R]] for X = Psi(R, p), so that
    vee(X W X^-1) = Ad_X vee(W) (docs/math.md section 1, [omega; v] order)."""
    X = _matrix(X, 4, "X")
    R, p = X[:3, :3], X[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[3:, :3] = hat(p) @ R
    Ad[3:, 3:] = R
    return Ad


def ad(z):
    """ad_a = [[hat(omega), 0], [hat(v), hat(omega)]] for a = [omega; v],
    so that vee([A, Y]) = ad_a vee(Y) (docs/math.md section 1)."""
    z = _vector(z, 6, "z")
    out = np.zeros((6, 6))
    out[:3, :3] = hat(z[:3])
    out[3:, :3] = hat(z[3:])
    out[3:, 3:] = hat(z[:3])
    return out


# --------------------------------------------------------------------------
# exponentials and logarithms


def _so3_coefficients(theta):
    """(sin t / t, (1 - cos t)/t^2, (t - sin t)/t^3,
    (t^2/2 + cos t - 1)/t^4), i.e. f_m(t) = sum_k (-1)^k t^2k / (2k + m)!
    for m = 1..4. Below _SERIES_ANGLE the series is used (the closed forms
    of the last two lose digits to cancellation there)."""
    if theta < _SERIES_ANGLE:
        t2 = theta * theta
        return tuple(_series(t2, m) for m in (1, 2, 3, 4))
    s, c = np.sin(theta), np.cos(theta)
    return (s / theta,
            2.0 * (np.sin(0.5 * theta) / theta) ** 2,
            (theta - s) / theta**3,
            (0.5 * theta**2 + c - 1.0) / theta**4)


def _series(t2, m, terms=8):
    """sum_{k < terms} (-1)^k t2^k / (2k + m)!, by Horner's rule."""
    out = 0.0
    for k in reversed(range(terms)):
        out = 1.0 / math.factorial(2 * k + m) - t2 * out
    return out


def so3_exp(w):
    """exp(hat(w)) = Re(|w|, w/|w|) (Rodrigues, paper eq. 5); identity
    for w = 0."""
    w = _vector(w, 3, "w")
    A, B, _, _ = _so3_coefficients(np.linalg.norm(w))
    W = hat(w)
    return np.eye(3) + A * W + B * W @ W


def so3_left_jacobian(w):
    """J(w) = sum_k hat(w)^k/(k+1)! = I + (1 - cos t)/t^2 hat(w)
    + (t - sin t)/t^3 hat(w)^2 with t = |w| (the translational factor of
    the SE(3) / SE_2(3) exponentials)."""
    w = _vector(w, 3, "w")
    _, B, C, _ = _so3_coefficients(np.linalg.norm(w))
    W = hat(w)
    return np.eye(3) + B * W + C * W @ W


def so3_log(R):
    """Principal logarithm: w with so3_exp(w) = R and |w| in [0, pi].

    The angle is atan2(|phi(R)|, (tr R - 1)/2), accurate over [0, pi].
    For angles above pi/2 the axis comes from the symmetric part,
    (R + R^T)/2 - cos(t) I = (1 - cos t) u u^T, with the sign of u taken
    from phi(R) = sin(t) u (docs/math.md section 1), so it stays accurate near
    pi where sin(t) -> 0."""
    R = _matrix(R, 3, "R")
    s_u = phi(R)
    c = 0.5 * (np.trace(R) - 1.0)
    theta = float(np.arctan2(np.linalg.norm(s_u), c))
    if theta < 0.5 * np.pi:
        A = _so3_coefficients(theta)[0]
        return s_u / A
    S = 0.5 * (R + R.T) - c * np.eye(3)
    k = int(np.argmax(np.diag(S)))
    u = S[:, k] / np.linalg.norm(S[:, k])
    if u @ s_u < 0.0:
        u = -u
    return theta * u


def se3_exp(z):
    """exp(wedge(z)) = Psi(exp(hat(omega)), J(omega) v) for z = [omega; v]
    (closed form with the left Jacobian J)."""
    z = _vector(z, 6, "z")
    return psi(so3_exp(z[:3]), so3_left_jacobian(z[:3]) @ z[3:])


def se3_log(X):
    """Inverse of ``se3_exp`` on its principal branch (|omega| <= pi):
    omega = so3_log(R), v = J(omega)^-1 p."""
    X = _matrix(X, 4, "X")
    w = so3_log(X[:3, :3])
    v = np.linalg.solve(so3_left_jacobian(w), X[:3, 3])
    return np.concatenate([w, v])


def wedge_se23(xi):
    """xi = [omega; a; b] -> [[hat(omega), a, b], [0_{2x3}, 0_{2x2}]] in
    se_2(3) (docs/math.md section 1 layout: column 3 pairs with v, 4 with p)."""
    xi = _vector(xi, 9, "xi")
    W = np.zeros((5, 5))
    W[:3, :3] = hat(xi[:3])
    W[:3, 3] = xi[3:6]
    W[:3, 4] = xi[6:9]
    return W


def se23_exp(xi):
    """exp(wedge_se23(xi)) = Psi_bar(exp(hat(omega)), J a, J b) for
    xi = [omega; a; b], J = so3_left_jacobian(omega)."""
    xi = _vector(xi, 9, "xi")
    J = so3_left_jacobian(xi[:3])
    return psi_bar(so3_exp(xi[:3]), J @ xi[3:6], J @ xi[6:9])


def expm_se23(W, tol=1e-9):
    """Closed-form matrix exponential of a 5x5 matrix of the form
    [[hat(omega), a, b], [0, 0, c], [0, 0, 0]].

    For c = 0 this is se_2(3) (e.g. the innovation Delta); c != 0 also
    covers the non-se_2(3) matrices of the observer's discrete update
    (docs/math.md sections 2.1 and 2.5: U has c = 1, G + Delta has c = -1):

        exp(W) = [[R, J a, J b + c N a], [0, 1, c], [0, 0, 1]]

    with R = exp(hat(omega)), J = so3_left_jacobian(omega) and
    N = int_0^1 (1 - s) exp(s hat(omega)) ds
      = I/2 + (t - sin t)/t^3 hat(omega) + (t^2/2 + cos t - 1)/t^4
        hat(omega)^2.
    Raises ValueError if W is not of that form (to within ``tol``, scaled
    by the size of W)."""
    W = _matrix(W, 5, "W")
    w = phi(W[:3, :3])
    scale = tol * max(1.0, float(np.max(np.abs(W))))
    residual = np.copy(W)
    residual[:3, :3] -= hat(w)
    residual[:3, 3:5] = 0.0
    residual[3, 4] = 0.0
    if np.max(np.abs(residual)) > scale:
        raise ValueError("W must have the form [[hat(omega), a, b], "
                         "[0, 0, c], [0, 0, 0]]")
    a, b, c = W[:3, 3], W[:3, 4], W[3, 4]
    _, B, C, D = _so3_coefficients(np.linalg.norm(w))
    Om = hat(w)
    J = np.eye(3) + B * Om + C * Om @ Om
    N = 0.5 * np.eye(3) + C * Om + D * Om @ Om
    out = psi_bar(so3_exp(w), J @ a, J @ b + c * (N @ a))
    out[3, 4] = c
    return out


# --------------------------------------------------------------------------
# rotation utilities


def project_to_so3(R):
    """Nearest rotation in the Frobenius norm: U diag(1, 1, det(U V^T)) V^T
    from the SVD R = U S V^T (re-orthonormalisation, docs/math.md section 7)."""
    R = _matrix(R, 3, "R")
    U, _, Vt = np.linalg.svd(R)
    d = 1.0 if np.linalg.det(U @ Vt) >= 0.0 else -1.0
    return U @ np.diag([1.0, 1.0, d]) @ Vt


def quaternion_to_rotation(q):
    """R(q/|q|) for a quaternion q = (w, x, y, z) (Hamilton, body to
    world, like Drake's); any nonzero q gives an exact rotation, which is
    why the observer keeps its attitude as a quaternion (docs/observer.md,
    "The estimate lives on SO(3)")."""
    w, x, y, z = _vector(q, 4, "q")
    s = 2.0 / (w * w + x * x + y * y + z * z)
    return np.array([
        [1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
        [s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)],
        [s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)],
    ])


def quaternion_from_rotation(R):
    """A unit quaternion (w, x, y, z) of the rotation nearest to R
    (Shepperd's method on ``project_to_so3(R)``: the largest of the four
    squared components is taken by its square root, the others from it)."""
    R = project_to_so3(R)
    t = np.trace(R)
    squares = (1.0 + t, 1.0 + 2 * R[0, 0] - t, 1.0 + 2 * R[1, 1] - t,
               1.0 + 2 * R[2, 2] - t)
    k = int(np.argmax(squares))
    r = 0.5 * math.sqrt(squares[k])
    f = 0.25 / r
    if k == 0:
        q = (r, f * (R[2, 1] - R[1, 2]), f * (R[0, 2] - R[2, 0]),
             f * (R[1, 0] - R[0, 1]))
    elif k == 1:
        q = (f * (R[2, 1] - R[1, 2]), r, f * (R[0, 1] + R[1, 0]),
             f * (R[0, 2] + R[2, 0]))
    elif k == 2:
        q = (f * (R[0, 2] - R[2, 0]), f * (R[0, 1] + R[1, 0]), r,
             f * (R[1, 2] + R[2, 1]))
    else:
        q = (f * (R[1, 0] - R[0, 1]), f * (R[0, 2] + R[2, 0]),
             f * (R[1, 2] + R[2, 1]), r)
    q = np.array(q)
    return q if q[0] >= 0.0 else -q


def quaternion_exp(w):
    """The unit quaternion of so3_exp(w): (cos(t/2), sin(t/2) w/t),
    t = |w|."""
    w = _vector(w, 3, "w")
    t = float(np.linalg.norm(w))
    half = 0.5 * t
    # sin(t/2)/t by its series below 1e-4 (error < 1e-17)
    k = (math.sin(half) / t) if t > 1e-4 else 0.5 - t * t / 48.0
    return np.concatenate([[math.cos(half)], k * w])


def rotation_from_rpy_deg(rpy_deg):
    """The RotationMatrix of roll-pitch-yaw angles in degrees (Drake's
    ``RollPitchYaw``: R = Rz(yaw) Ry(pitch) Rx(roll)), as the configs
    state attitudes (``observer.initial_rpy_deg``, ``trajectory.rpy_deg``,
    the extrinsic error's ``rpy_deg``)."""
    return RollPitchYaw(np.radians(rpy_deg)).ToRotationMatrix()


def orthonormality_error(R):
    """max |RᵀR − I|, the distance from O(3), of a 3×3 matrix or the
    largest over a stack of them (n×3×3, n ≥ 1): metrics.json's
    ``observer.max_orthonormality_error`` over the logged estimate."""
    R = np.asarray(R, dtype=float)
    if R.ndim not in (2, 3) or R.shape[-2:] != (3, 3) or R.size == 0:
        raise ValueError(f"R must have shape (3, 3) or (n, 3, 3) with "
                         f"n >= 1 (got {R.shape})")
    # einsum, as metrics.json's value has been computed: a stacked R.T @ R
    # differs from it in the last bit on some matrices.
    return float(np.abs(np.einsum("...ji,...jk->...ik", R, R)
                        - np.eye(3)).max())


def rotation_angle(R):
    """Geodesic angle of R from the identity, in [0, pi]: the clipped
    arccos((tr R - 1)/2), evaluated as atan2(|phi(R)|, (tr R - 1)/2),
    which equals it on SO(3) but keeps full accuracy near 0 and pi."""
    R = _matrix(R, 3, "R")
    c = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    return float(np.arctan2(np.linalg.norm(phi(R)), c))
