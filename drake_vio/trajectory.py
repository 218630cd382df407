"""Desired paths for the tool (docs/arm.md §3)."""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.polynomial import Polynomial
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    Demultiplexer,
    MatrixGain,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from drake_vio.arm import solve_tool_pose_ik
from drake_vio.lie import rotation_from_rpy_deg
from drake_vio.validation import (
    require_nonnegative,
    require_positive,
    require_shape,
)

_PLANES = {"xz": (0, 2), "xy": (0, 1), "yz": (1, 2)}


def square_corners(center, side, plane):
    """A square of side ``side`` centred on ``center`` in ``plane`` ("xz",
    "xy" or "yz"; ``SquareConfig``'s fields).

    Returns:
        4×3 array starting at (−h, −h) in the plane's two axes, then
        (+h, −h), (+h, +h), (−h, +h): (3.0, 0.75), (3.5, 0.75), (3.5, 1.25),
        (3.0, 1.25) m in x–z for the paper's square (``SquareConfig()``).
    """
    if plane not in _PLANES:
        raise ValueError(
            f"trajectory.plane must be one of {sorted(_PLANES)} (got "
            f"{plane!r})")
    a, b = _PLANES[plane]
    c = np.asarray(center, dtype=float)
    h = 0.5 * side
    corners = np.tile(c, (4, 1))
    for k, (sa, sb) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
        corners[k, a] += sa * h
        corners[k, b] += sb * h
    return corners


def rest_to_rest(tau):
    """Quintic time scaling s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1] (clipped):
    zero velocity and acceleration at both ends. Returns (s, ds/dτ,
    d²s/dτ²), on floats (the trajectory evaluates it at every step)."""
    tau = min(max(float(tau), 0.0), 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    ds = 30.0 * tau * tau * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


def square_position(t, center, side, seconds_per_side, plane):
    """Tool position on the square lap at time t ≥ 0 (rest-to-rest on each
    side, starting and ending at the first corner; held after one lap;
    ``SquareConfig``'s fields): the reference ``SquareTrajectory.motion``
    is tested against.

    Returns:
        (p, v, a): position, velocity and acceleration in world.
    """
    corners = square_corners(center, side, plane)
    lap = 4 * seconds_per_side
    t = float(np.clip(t, 0.0, lap))
    k = min(int(t // seconds_per_side), 3)
    tau = (t - k * seconds_per_side) / seconds_per_side
    start, end = corners[k], corners[(k + 1) % 4]
    s, ds, dds = rest_to_rest(tau)
    delta = end - start
    return (start + s * delta, ds / seconds_per_side * delta,
            dds / seconds_per_side**2 * delta)


# Bounds (docs/reliability.md): a side's time that the time scaling's
# divisions survive (its peak acceleration 5.77 side / T² stays below
# 600 m/s² for a 1 m side: far beyond the arm, which ends limits_exceeded,
# but finite) [D], and times within the longest run (1 h, --long aside).
MIN_SECONDS_PER_SIDE = 0.1
MAX_TIME_S = 3600.0


@dataclass
class SquareConfig:
    """The desired square: the scenario's ``trajectory`` section. The
    defaults are the paper scenario's (docs/arm.md §3: a 50 cm square in
    the x-z plane, 5 s per side, the tool pointing down).

    Attributes:
        center, side, plane: the square (``square_corners``).
        seconds_per_side: duration of each side [s].
        start_s: rest at the first corner before the lap [s].
        rpy_deg: R_WTd as roll-pitch-yaw in degrees; [0, 90, 0] points the
            tool x-axis to world −z.
    """

    center: list[float] = field(default_factory=lambda: [3.25, 0.0, 1.0])
    side: float = 0.5
    plane: str = "xz"
    seconds_per_side: float = 5.0
    start_s: float = 3.0
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 90.0, 0.0])

    def validate(self, prefix="trajectory"):
        """Raises ValueError naming the first bad field; returns ``self``."""
        require_shape(f"{prefix}.center", self.center, (3,))
        require_shape(f"{prefix}.rpy_deg", self.rpy_deg, (3,))
        require_positive(f"{prefix}.side", self.side)
        seconds = require_positive(f"{prefix}.seconds_per_side",
                                   self.seconds_per_side)
        if not MIN_SECONDS_PER_SIDE <= seconds <= MAX_TIME_S:
            raise ValueError(
                f"{prefix}.seconds_per_side must be in "
                f"[{MIN_SECONDS_PER_SIDE:g}, {MAX_TIME_S:g}] s (got "
                f"{seconds:.6g})")
        start = require_nonnegative(f"{prefix}.start_s", require_shape(
            f"{prefix}.start_s", self.start_s, ()))
        if not float(start) <= MAX_TIME_S:
            raise ValueError(f"{prefix}.start_s must be <= {MAX_TIME_S:g} s "
                             f"(got {float(start):.6g})")
        if self.plane not in _PLANES:
            raise ValueError(f"{prefix}.plane must be one of "
                             f"{', '.join(_PLANES)} (got {self.plane!r})")
        return self


def square_path(config: SquareConfig) -> PiecewisePolynomial:
    """The desired pose of ``SquareTrajectory`` as a piecewise polynomial
    y(t) = [R_WTd row-major (9); p_WTd (3)]: constant at the first corner
    until ``start_s``, on side k the quintic p = c_k + s((t − t_k)/T) δ_k
    (``rest_to_rest``: exactly degree 5), then constant again (a last
    one-second segment, which a piecewise polynomial extends for ever)."""
    R = rotation_from_rpy_deg(config.rpy_deg).matrix().ravel()
    corners = square_corners(config.center, config.side, config.plane)
    T = float(config.seconds_per_side)

    def constant(p):
        return np.array([[Polynomial(float(x))]
                         for x in np.concatenate((R, p))])

    pieces, breaks = [], [0.0]
    if config.start_s > 0:
        pieces.append(constant(corners[0]))
        breaks.append(float(config.start_s))
    for k in range(4):
        start, delta = corners[k], corners[(k + 1) % 4] - corners[k]
        pieces.append(np.array(
            [[Polynomial(float(x))] for x in R]
            + [[Polynomial(np.array([start[i], 0.0, 0.0, 10.0 * delta[i]
                                     / T**3, -15.0 * delta[i] / T**4,
                                     6.0 * delta[i] / T**5]))]
               for i in range(3)]))
        breaks.append(breaks[-1] + T)
    pieces.append(constant(corners[0]))
    breaks.append(breaks[-1] + 1.0)
    return PiecewisePolynomial(pieces, breaks)


class PoseFromVector(LeafSystem):
    """[R row-major (9); p (3)] (input ``pose_vector``) as a RigidTransform
    (output ``pose``), for the readers of ``SquareTrajectory``'s
    ``desired_pose`` that want the abstract pose (the run monitor, the
    integral action)."""

    def __init__(self):
        super().__init__()
        self._vector = self.DeclareVectorInputPort("pose_vector", 12)
        self.DeclareAbstractOutputPort(
            "pose", lambda: AbstractValue.Make(RigidTransform()),
            self._calc_pose)

    def _calc_pose(self, context, output):
        y = self._vector.Eval(context)
        output.set_value(RigidTransform(
            RotationMatrix(np.reshape(y[:9], (3, 3))), y[9:]))


class SquareTrajectory(Diagram):
    """The desired tool motion (paper §V; docs/arm.md §3): rest at
    the first corner for ``start_s``, one lap of the square with
    rest-to-rest time scaling on each side, then rest.

    Drake's C++ blocks (docs/performance.md, "Issue 31"): a
    ``TrajectorySource`` of ``square_path`` with its first two
    derivatives, and a ``MatrixGain`` that turns them into the twists.

    Output ports (functions of time only): ``desired_pose_vector`` (12:
    [R_WTd row-major; p_WTd]), ``desired_pose`` (RigidTransform X_WTd, the
    same pose through ``PoseFromVector``), ``desired_twist`` (6: body
    twist z_d = [ω; v] of T_d expressed in T_d, docs/math.md §3.1),
    ``desired_twist_rate`` (6: ż_d). The orientation is constant, so
    ω_d = 0, v_d = R_dᵀ ṗ_d and ż_d = [0; R_dᵀ p̈_d]. ``motion`` is the same
    motion in closed form (tests/test_trajectory.py checks the ports
    against it).

    Args:
        config: SquareConfig (None = the paper's square).
    """

    def __init__(self, config: SquareConfig | None = None):
        super().__init__()
        config = (SquareConfig() if config is None else config).validate()
        self._T = float(config.seconds_per_side)
        self._start = float(config.start_s)
        self._R = rotation_from_rpy_deg(config.rpy_deg)
        corners = square_corners(config.center, config.side, config.plane)
        deltas = np.roll(corners, -1, axis=0) - corners
        # v_d = R_dᵀ ṗ_d: each side's direction in T_d.
        self._deltas_T = [tuple(d) for d in
                          (deltas @ self._R.matrix()).tolist()]
        self._corner_list = [tuple(c) for c in corners.tolist()]
        self._delta_list = [tuple(d) for d in deltas.tolist()]

        builder = DiagramBuilder()
        source = builder.AddNamedSystem("path", TrajectorySource(
            square_path(config), output_derivative_order=2))
        # [y; ẏ; ÿ] (36) -> [y (12); z_d (6); ż_d (6)].
        D = np.zeros((24, 36))
        D[:12, :12] = np.eye(12)
        R_T = self._R.matrix().T
        D[15:18, 21:24] = R_T
        D[21:24, 33:36] = R_T
        gain = builder.AddNamedSystem("twists", MatrixGain(D))
        split = builder.AddNamedSystem("split", Demultiplexer([12, 6, 6]))
        pose = builder.AddNamedSystem("pose", PoseFromVector())
        builder.Connect(source.get_output_port(), gain.get_input_port())
        builder.Connect(gain.get_output_port(), split.get_input_port())
        builder.Connect(split.get_output_port(0), pose.get_input_port())
        builder.ExportOutput(split.get_output_port(0), "desired_pose_vector")
        builder.ExportOutput(pose.get_output_port(), "desired_pose")
        builder.ExportOutput(split.get_output_port(1), "desired_twist")
        builder.ExportOutput(split.get_output_port(2), "desired_twist_rate")
        builder.BuildInto(self)

    @property
    def lap_s(self):
        return 4 * self._T

    @property
    def start_s(self):
        return self._start

    def motion(self, t):
        """(X_WTd, z_d, ż_d) at time t (``square_position`` on the stored
        corners)."""
        tau_lap = min(max(t - self._start, 0.0), 4 * self._T)
        k = min(int(tau_lap // self._T), 3)
        s, ds, dds = rest_to_rest((tau_lap - k * self._T) / self._T)
        ds /= self._T
        dds /= self._T**2
        start, (dx, dy, dz) = self._corner_list[k], self._delta_list[k]
        p = (start[0] + s * dx, start[1] + s * dy, start[2] + s * dz)
        v = self._deltas_T[k]
        return (RigidTransform(self._R, p),
                np.array([0.0, 0.0, 0.0, ds * v[0], ds * v[1], ds * v[2]]),
                np.array([0.0, 0.0, 0.0, dds * v[0], dds * v[1],
                          dds * v[2]]))


def square_joint_path(plant, arm, config: SquareConfig | None = None,
                      samples_per_side=10, q_guess=None):
    """A joint path whose tool follows ``SquareTrajectory(config)``:
    Drake's InverseKinematics (``arm.solve_tool_pose_ik``) at
    ``samples_per_side`` times per side (on the rest-to-rest time scaling),
    joined by a cubic spline with continuous second derivatives and zero
    end velocities; it rests at the first corner until ``start_s`` and for
    max(``start_s``, 1 s) after the lap. ``plant`` may be a model with
    errors: the path is then what that model believes follows the square.
    """
    square = SquareTrajectory(config)
    lap = square.lap_s
    start = square.start_s
    lap_times = start + np.linspace(0.0, lap, 4 * samples_per_side + 1)
    q = (np.zeros(plant.num_positions()) if q_guess is None
         else np.asarray(q_guess, dtype=float))
    knots = []
    for t in lap_times:
        q = solve_tool_pose_ik(plant, arm, square.motion(t)[0], q)
        knots.append(q)
    times = list(lap_times)
    if start > 0:
        times.insert(0, 0.0)
        knots.insert(0, knots[0])
    times.append(lap_times[-1] + max(start, 1.0))
    knots.append(knots[-1])
    zero = np.zeros(plant.num_positions())
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        np.array(times), np.array(knots).T, zero, zero)
