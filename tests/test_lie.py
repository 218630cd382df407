"""Property tests for drake_vio.lie against docs/math.md section 1 and against
independent references (np.cross, np.linalg.inv, a power-series matrix
exponential, quaternion-built rotations)."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from drake_vio import lie

# Per-test settings (not a global profile, so other test files keep theirs).
SETTINGS = settings(max_examples=50, deadline=None)


def floats(bound):
    return st.floats(-bound, bound, allow_nan=False, allow_infinity=False,
                     allow_subnormal=False)


def vectors(n, bound=2.0):
    return arrays(np.float64, n, elements=floats(bound))


def matrices(n, bound=2.0):
    return arrays(np.float64, (n, n), elements=floats(bound))


@st.composite
def unit_vectors(draw):
    u = draw(vectors(3, 1.0))
    assume(np.linalg.norm(u) > 0.1)
    return u / np.linalg.norm(u)


@st.composite
def rotations(draw):
    """Rotation from a unit quaternion (independent of lie.py)."""
    q = draw(vectors(4, 1.0))
    assume(np.linalg.norm(q) > 0.1)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def series_expm(A, terms=30):
    """Truncated power series sum_k A^k / k! (only for small-norm A)."""
    A = np.asarray(A, dtype=float)
    out = np.eye(len(A))
    term = np.eye(len(A))
    for k in range(1, terms):
        term = term @ A / k
        out = out + term
    return out


def frobenius(A, B):
    return float(np.trace(np.asarray(A).T @ np.asarray(B)))


def close(a, b, atol=1e-10):
    np.testing.assert_allclose(a, b, rtol=0.0, atol=atol)


# ---------------------------------------------------------------- hat/phi


@SETTINGS
@given(vectors(3), vectors(3))
def test_hat_is_cross_product_and_vee3_inverts(a, b):
    close(lie.hat(a) @ b, np.cross(a, b))
    close(lie.vee3(lie.hat(a)), a)
    close(lie.hat(a), -lie.hat(a).T)


@SETTINGS
@given(matrices(3))
def test_skew_and_phi_definitions(A):
    close(lie.skew(A), 0.5 * (A - A.T))
    close(lie.hat(lie.phi(A)), lie.skew(A))


@SETTINGS
@given(matrices(3, 5.0), vectors(3, 5.0))
def test_trace_identity(B, w):
    # tr(B hat(w)) = -2 w^T phi(B)
    close(np.trace(B @ lie.hat(w)), -2.0 * w @ lie.phi(B), atol=1e-9)


@SETTINGS
@given(matrices(3), rotations())
def test_phi_equivariance(B, Q):
    close(lie.phi(Q @ B @ Q.T), Q @ lie.phi(B))


@SETTINGS
@given(matrices(3))
def test_phi_of_transpose(B):
    close(lie.phi(B.T), -lie.phi(B))


@SETTINGS
@given(floats(2 * np.pi), unit_vectors())
def test_phi_of_rodrigues(theta, u):
    close(lie.phi(lie.rodrigues(theta, u)), np.sin(theta) * u)


@SETTINGS
@given(matrices(4, 3.0), vectors(6, 3.0))
def test_corrected_pairing_identity(B, z):
    # <B, W>_F = tr(B^T W) = 2 vee(W)^T phi_bar(B), W in se(3)
    W = lie.wedge(z)
    close(frobenius(B, W), 2.0 * lie.vee(W) @ lie.phi_bar(B), atol=1e-9)


def test_paper_appendix_c_pairing_is_wrong():
    # Erratum E11: the paper's 2 phi_bar(W)^T phi_bar(B) differs from
    # <B, W>_F in general. Search random draws for a counterexample.
    rng = np.random.default_rng(0)
    for _ in range(100):
        B = rng.normal(size=(4, 4))
        W = lie.wedge(rng.normal(size=6))
        true = frobenius(B, W)
        paper = 2.0 * lie.phi_bar(W) @ lie.phi_bar(B)
        if abs(true - paper) > 1e-3 * max(1.0, abs(true)):
            break
    else:
        pytest.fail("no counterexample to the paper's pairing found")
    assert abs(true - 2.0 * lie.vee(W) @ lie.phi_bar(B)) < 1e-12
    # Erratum E12: phi_bar(W) is [omega; v/2], not vee(W).
    assert not np.allclose(lie.phi_bar(W), lie.vee(W))


# --------------------------------------------------------- Psi, Upsilon


@SETTINGS
@given(rotations(), vectors(3, 5.0))
def test_psi_inverse(R, p):
    X = lie.psi(R, p)
    close(X @ lie.psi_inv(X), np.eye(4))
    close(lie.psi_inv(X) @ X, np.eye(4))
    close(lie.psi_inv(X), np.linalg.inv(X), atol=1e-9)


@SETTINGS
@given(rotations(), vectors(3, 5.0), vectors(3, 5.0))
def test_psi_bar_inverse(R, v, p):
    X = lie.psi_bar(R, v, p)
    assert X[:3, 3] == pytest.approx(v) and X[:3, 4] == pytest.approx(p)
    close(X @ lie.psi_bar_inv(X), np.eye(5))
    close(lie.psi_bar_inv(X) @ X, np.eye(5))
    close(lie.psi_bar_inv(X), np.linalg.inv(X), atol=1e-9)


def in_se23(W, atol=1e-12):
    return (np.allclose(W[:3, :3], -W[:3, :3].T, atol=atol)
            and np.allclose(W[3:, :], 0.0, atol=atol))


@SETTINGS
@given(matrices(5, 3.0), matrices(5, 3.0), vectors(9, 3.0))
def test_upsilon_is_orthogonal_projection(A, B, xi):
    P = lie.upsilon(A)
    assert in_se23(P)
    close(lie.upsilon(P), P)  # idempotent
    close(frobenius(lie.upsilon(A), B), frobenius(A, lie.upsilon(B)),
          atol=1e-9)  # self-adjoint
    S = lie.wedge_se23(xi)
    close(lie.upsilon(S), S)  # identity on se_2(3)
    close(frobenius(A - P, S), 0.0, atol=1e-9)  # residual is orthogonal


# ------------------------------------------------------------ Ad and ad


@SETTINGS
@given(rotations(), vectors(3, 3.0), vectors(6, 3.0))
def test_adjoint_conjugation(R, p, z):
    X = lie.psi(R, p)
    W = lie.wedge(z)
    close(lie.vee(X @ W @ np.linalg.inv(X)), lie.adjoint(X) @ z, atol=1e-9)


@SETTINGS
@given(rotations(), vectors(3), rotations(), vectors(3))
def test_adjoint_is_homomorphism(R1, p1, R2, p2):
    X, Y = lie.psi(R1, p1), lie.psi(R2, p2)
    close(lie.adjoint(X @ Y), lie.adjoint(X) @ lie.adjoint(Y), atol=1e-9)


@SETTINGS
@given(vectors(6, 3.0), vectors(6, 3.0))
def test_small_adjoint_is_commutator(a, y):
    A, Y = lie.wedge(a), lie.wedge(y)
    close(lie.vee(A @ Y - Y @ A), lie.ad(a) @ y, atol=1e-9)


@SETTINGS
@given(vectors(6, 5.0))
def test_wedge_vee_roundtrip(z):
    W = lie.wedge(z)
    close(lie.vee(W), z)
    assert np.all(W[3] == 0.0)


# ------------------------------------------------ exponentials and logs


@SETTINGS
@given(floats(2.5), unit_vectors())
def test_rodrigues_matches_so3_exp_and_series(theta, u):
    R = lie.rodrigues(theta, u)
    close(R, lie.so3_exp(theta * u))
    close(R, series_expm(theta * lie.hat(u)))


@SETTINGS
@given(floats(2.5), unit_vectors(), st.floats(0.01, 10.0))
def test_rodrigues_normalises_axis(theta, u, scale):
    close(lie.rodrigues(theta, scale * u), lie.rodrigues(theta, u))


def test_rodrigues_zero_axis_raises():
    with pytest.raises(ValueError):
        lie.rodrigues(0.3, [0.0, 0.0, 0.0])


@SETTINGS
@given(vectors(3, 2.5), vectors(3, 2.0))
def test_se3_exp_matches_series(w, v):
    z = np.concatenate([w, v])
    close(lie.se3_exp(z), series_expm(lie.wedge(z)), atol=1e-9)


@SETTINGS
@given(vectors(9, 2.0))
def test_se23_exp_matches_series(xi):
    close(lie.se23_exp(xi), series_expm(lie.wedge_se23(xi)), atol=1e-9)
    close(lie.expm_se23(lie.wedge_se23(xi)), lie.se23_exp(xi), atol=1e-12)


@SETTINGS
@given(vectors(9, 2.0), floats(2.0))
def test_expm_extended_form_matches_series(xi, c):
    # [[hat(w), a, b], [0, 0, c], [0, 0, 0]]: U and G + Delta of 2.5
    W = lie.wedge_se23(xi)
    W[3, 4] = c
    close(lie.expm_se23(W), series_expm(W), atol=1e-9)


@SETTINGS
@given(unit_vectors(), st.floats(0.0, 1.0), vectors(6, 1.0), floats(2.0))
def test_expm_small_and_moderate_angles(u, theta, ab, c):
    # covers the series/closed-form switch of the coefficients tightly
    W = lie.wedge_se23(np.concatenate([theta * u, ab]))
    W[3, 4] = c
    close(lie.expm_se23(W), series_expm(W), atol=1e-12)


def test_expm_se23_rejects_other_matrices():
    W = np.zeros((5, 5))
    W[4, 0] = 1.0
    with pytest.raises(ValueError):
        lie.expm_se23(W)
    W = np.zeros((5, 5))
    W[0, 0] = 1.0  # not skew
    with pytest.raises(ValueError):
        lie.expm_se23(W)


@SETTINGS
@given(unit_vectors(), st.floats(0.0, np.pi - 1e-3))
def test_so3_log_exp_is_identity(u, theta):
    w = theta * u
    close(lie.so3_log(lie.so3_exp(w)), w, atol=1e-9)


@SETTINGS
@given(vectors(3, 1e-6))
def test_so3_log_exp_small(w):
    close(lie.so3_log(lie.so3_exp(w)), w, atol=1e-15)


@SETTINGS
@given(rotations())
def test_so3_exp_log_is_identity(R):
    w = lie.so3_log(R)
    assert np.linalg.norm(w) <= np.pi + 1e-12
    close(lie.so3_exp(w), R, atol=1e-9)


@SETTINGS
@given(unit_vectors(), st.floats(np.pi - 1e-6, np.pi))
def test_so3_log_near_pi(u, theta):
    R = lie.rodrigues(theta, u)
    w = lie.so3_log(R)
    close(lie.so3_exp(w), R, atol=1e-9)
    assert np.linalg.norm(w) == pytest.approx(theta, abs=1e-9)
    # the axis itself is accurate (up to sign, which is free at pi)
    assert abs(abs(w @ u) / np.linalg.norm(w) - 1.0) < 1e-12


@SETTINGS
@given(unit_vectors(), st.floats(0.0, np.pi - 1e-3), vectors(3, 3.0))
def test_se3_log_exp_is_identity(u, theta, v):
    z = np.concatenate([theta * u, v])
    close(lie.se3_log(lie.se3_exp(z)), z, atol=1e-8)


@SETTINGS
@given(rotations(), vectors(3, 3.0))
def test_se3_exp_log_is_identity(R, p):
    X = lie.psi(R, p)
    close(lie.se3_exp(lie.se3_log(X)), X, atol=1e-8)


# ---------------------------------------------------- rotation utilities


@SETTINGS
@given(matrices(3, 3.0))
def test_project_to_so3_gives_rotation(M):
    assume(np.linalg.matrix_rank(M) == 3)
    R = lie.project_to_so3(M)
    close(R.T @ R, np.eye(3))
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-10)


@SETTINGS
@given(rotations())
def test_project_to_so3_identity_on_rotations(R):
    close(lie.project_to_so3(R), R)


@SETTINGS
@given(rotations(), matrices(3, 0.2), rotations())
def test_project_to_so3_is_nearest(R, noise, Q):
    M = R + noise
    P = lie.project_to_so3(M)
    assert np.linalg.norm(P - M) <= np.linalg.norm(Q - M) + 1e-12
    assert np.linalg.norm(P - M) <= np.linalg.norm(R - M) + 1e-12


@SETTINGS
@given(unit_vectors(), st.floats(0.0, np.pi))
def test_rotation_angle(u, theta):
    R = lie.rodrigues(theta, u)
    assert lie.rotation_angle(R) == pytest.approx(theta, abs=1e-9)
    assert lie.rotation_angle(R) == pytest.approx(
        np.linalg.norm(lie.so3_log(R)), abs=1e-12)


@SETTINGS
@given(rotations())
def test_rotation_angle_range(R):
    angle = lie.rotation_angle(R)
    assert 0.0 <= angle <= np.pi
    assert angle == pytest.approx(np.linalg.norm(lie.so3_log(R)), abs=1e-12)


def test_rotation_angle_tiny_and_slightly_non_orthogonal():
    assert lie.rotation_angle(lie.so3_exp([1e-9, 0, 0])) == pytest.approx(
        1e-9, rel=1e-6)
    assert lie.rotation_angle(1.000001 * np.eye(3)) == 0.0
    assert lie.rotation_angle(-np.eye(3) + 2 * np.diag([1, 0, 0])) == (
        pytest.approx(np.pi))


def test_quaternions_round_trip_and_match_drake():
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RotationMatrix
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.normal(size=4)
        R = lie.quaternion_to_rotation(3.7 * q)  # any scale
        unit = q / np.linalg.norm(q)
        drake = RotationMatrix(Quaternion(unit)).matrix()
        np.testing.assert_allclose(R, drake, atol=1e-14)
        assert lie.orthonormality_error(R) < 1e-14
        back = lie.quaternion_from_rotation(R)
        assert abs(abs(back @ unit) - 1.0) < 1e-12
        w = rng.normal(size=3) * rng.choice([1e-6, 1.0, 3.0])
        np.testing.assert_allclose(
            lie.quaternion_to_rotation(lie.quaternion_exp(w)),
            lie.so3_exp(w), atol=1e-14)
    # 180° rotations (the trace-based branch is not enough there).
    for axis in np.eye(3):
        R = lie.rodrigues(np.pi, axis)
        np.testing.assert_allclose(
            lie.quaternion_to_rotation(lie.quaternion_from_rotation(R)), R,
            atol=1e-14)


def test_roll_pitch_yaw_in_degrees_is_z_y_x():
    roll, pitch, yaw = 30.0, -45.0, 120.0
    expected = (lie.rodrigues(np.radians(yaw), [0, 0, 1])
                @ lie.rodrigues(np.radians(pitch), [0, 1, 0])
                @ lie.rodrigues(np.radians(roll), [1, 0, 0]))
    np.testing.assert_allclose(
        lie.rotation_from_rpy_deg([roll, pitch, yaw]).matrix(), expected,
        atol=1e-15)
    np.testing.assert_allclose(
        lie.rotation_from_rpy_deg([0.0, 90.0, 0.0]).matrix(),
        [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-15)


def test_the_orthonormality_error_of_a_stack_is_its_largest():
    R = lie.rodrigues(0.7, [0.2, -0.5, 0.84])
    # (DR)ᵀ(DR) − I = Rᵀ(D² − I)R = ε r₃ r₃ᵀ, r₃ the third row of R.
    stretched = np.diag([1.0, 1.0, 1.0 + 1e-6]) @ R
    error = lie.orthonormality_error(stretched)
    assert error == pytest.approx(
        (2e-6 + 1e-12) * np.abs(np.outer(R[2], R[2])).max(), rel=1e-8)
    assert lie.orthonormality_error(np.stack([R, stretched, R])) == error
    assert lie.orthonormality_error(R[None]) < 1e-15
    for bad in (np.eye(4), np.zeros((0, 3, 3)), np.zeros((2, 2, 3, 3))):
        with pytest.raises(ValueError, match="R must have shape"):
            lie.orthonormality_error(bad)
