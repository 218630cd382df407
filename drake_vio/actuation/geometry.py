"""The lift and tilt cylinders' closed kinematic loops (docs/hydraulics.md
§1).

Each cylinder closes a triangle with the joint it drives: two fixed sides
a, b from the joint axis to the cylinder's mounts, and the cylinder itself,
of length x + x_0 (x the stroke from fully retracted). With the loop angle
φ = q + φ_0 (q this project's joint angle, φ_0 the loop's offset),

    x(q)     = sqrt(a² + b² + 2ab·cos φ) − x_0,
    ∂x/∂q    = −ab·sin φ / (x + x_0),

and by virtual work a cylinder force F gives the joint torque τ = F·∂x/∂q.
``loop_offset`` composes the offsets of Petrović & Mattila's loop angle
(their q1 = Θ1 − 2.0735, q2 = Θ2 − 0.4116) with the map from their joint
angles Θ to this project's (docs/hydraulics.md §1, "Joint angles").
"""

import math

# Petrović & Mattila's supplementary repository
# (petrovicrgoran/HydraulicManipulatorVDC), initializeConstantGeometricData.m
# [S]: the loop sides and the CAD angles β1..β4 that relate their Θ to the
# loop angles, and the boom / jib normal offsets of their forward
# kinematics (the velocity Jacobian of their model: the tilt pivot at
# (1.59687, 0.1) m in the boom frame, the retracted jib's tool point at
# (1.99949, 0.152638) m in the jib frame).
LIFT_SIDES_M = (1.0071227324212, 0.37610632101293)
TILT_SIDES_M = (1.132185817991, 0.30901132665325)
_BETA1 = math.atan2(374.261, 935.0)
_BETA2 = math.atan2(45.757, 373.313)
_BETA3 = math.atan2(139.50, 1132.19)
_BETA4 = math.atan2(88.061, 296.198)
_BOOM_OFFSET = math.atan2(0.1, 1.59687)
_JIB_OFFSET = math.atan2(0.152638, 1.99949)


def theta_of_joints(q_lift, q_tilt):
    """(Θ1, Θ2), Petrović & Mattila's lift and tilt angles, of this
    project's lift and tilt angles [D].

    This project's boom runs straight from the lift axis to the tilt axis
    and its jib straight from the tilt axis to the wrist; theirs carry the
    pivots 0.1 m and 0.153 m off their frames' x-axes. The map keeps the
    directions of those pivot-to-pivot lines: q_lift = Θ1 + atan(0.1 /
    1.597), q_lift + q_tilt = Θ1 + Θ2 + atan(0.153 / 1.999)."""
    theta1 = q_lift - _BOOM_OFFSET
    return theta1, q_tilt - (_JIB_OFFSET - _BOOM_OFFSET)


def loop_offset(joint):
    """φ_0 of ``joint`` ("lift" or "tilt"): the loop angle is q + φ_0 [D].

    Their loop angles are q1 = Θ1 − π/2 − β1 − β2 and q2 = Θ2 − β3 − β4
    (the Simulink model's q1Angle / q2Angle; the supplementary notes'
    eq. (4) prints q1 = −2.0736 − Θ1, whose sign of Θ1 disagrees with the
    model and gives a negative stroke at their own start, Θ1 = 45°)."""
    zero_lift, zero_tilt = theta_of_joints(0.0, 0.0)
    if joint == "lift":
        return zero_lift - math.pi / 2 - _BETA1 - _BETA2
    if joint == "tilt":
        return zero_tilt - _BETA3 - _BETA4
    raise ValueError(f"loop_offset: no cylinder on joint {joint!r}")


def stroke(q, a, b, x0, offset):
    """x(q): the stroke [m] at joint angle ``q`` [rad] (module docstring);
    negative or past the stroke where the loop puts the piston outside
    the cylinder."""
    return math.sqrt(a * a + b * b + 2.0 * a * b * math.cos(q + offset)) - x0


def stroke_and_lever(q, a, b, x0, offset):
    """(x(q), ∂x/∂q) in one pass (``stroke``, ``lever_arm``)."""
    phi = q + offset
    length = math.sqrt(a * a + b * b + 2.0 * a * b * math.cos(phi))
    return length - x0, -a * b * math.sin(phi) / length


def lever_arm(q, a, b, x0, offset):
    """∂x/∂q [m/rad] at joint angle ``q``: the cylinder force's lever arm
    (τ = F·∂x/∂q)."""
    return stroke_and_lever(q, a, b, x0, offset)[1]


def joint_angle_at_stroke(x, a, b, x0, offset):
    """The joint angle at which the stroke is ``x`` (the inverse of
    ``stroke`` on the branch with φ in (−π, 0), on which the lever arm is
    positive: both cylinders work on it, docs/hydraulics.md §1). Raises
    ValueError when the loop cannot reach ``x``."""
    c = ((x + x0) ** 2 - a * a - b * b) / (2.0 * a * b)
    if not -1.0 <= c <= 1.0:
        raise ValueError(f"the loop (sides {a:g}, {b:g} m) cannot make a "
                         f"stroke of {x:g} m")
    return -math.acos(c) - offset


def mounts(joint, q, a, b, offset):
    """The cylinder's two mounts ((x, z) of the parent-side one, (x, z) of
    the child-side one) [m] in the joint's frame on its parent link, in
    the arm's vertical plane (x forward along the parent link, z up): a
    layout with the loop's sides and angle (the distance between them is
    x(q) + x_0), for drawing the cylinder [A]. Lift: the short side b on
    the column, the long side a along the boom; tilt: a back along the
    boom, b on the jib."""
    if joint == "lift":
        psi = -math.pi - offset
        return ((b * math.cos(psi), b * math.sin(psi)),
                (a * math.cos(q), a * math.sin(q)))
    if joint == "tilt":
        return ((-a, 0.0), (b * math.cos(q + offset),
                            b * math.sin(q + offset)))
    raise ValueError(f"mounts: no cylinder on joint {joint!r}")
