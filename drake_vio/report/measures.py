"""Measurements on a finished run's logs: poses and velocities of plant
frames, pose errors, settling and jump times, use of the actuator limits.

Shared by the main job (``simulate``) and the demos.
"""

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable

from drake_vio.lie import project_to_so3, rotation_angle


def frame_poses(plant, frame, states):
    """X_WF for each logged arm state [q; v]."""
    context = plant.CreateDefaultContext()
    poses = []
    for x in states:
        plant.SetPositions(context, x[:plant.num_positions()])
        poses.append(plant.CalcRelativeTransform(
            context, plant.world_frame(), frame))
    return poses


def frame_velocities(plant, frame, states):
    """v_WF (velocity of F's origin in world) for each logged state."""
    context = plant.CreateDefaultContext()
    velocities = []
    for x in states:
        plant.SetPositionsAndVelocities(context, x)
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, frame, np.zeros(3),
            plant.world_frame(), plant.world_frame())
        velocities.append(J @ x[plant.num_positions():])
    return np.array(velocities)


def limit_metrics(plant, arm, states, torques, effort=None):
    """Peak torque demand and joint speed against the limits (``effort``:
    the law's torque bounds, per actuator; None = the plant's effort
    limits), with warnings when a limit is exceeded or the state is not
    finite."""
    own = np.array([plant.get_joint_actuator(i).effort_limit()
                    for i in plant.GetJointActuatorIndices(
                        arm.model_instance)])
    effort = own if effort is None else np.asarray(effort, dtype=float)
    # With hydraulic actuation the plant's lift and tilt limits are lifted
    # (docs/hydraulics.md §10): it clamps only where they are the law's.
    clamps = ("" if np.array_equal(own, effort)
              else " where its own limits are these")
    v = states[:, len(arm.joints):]  # the logged joints' [q; v]
    speed_limit = np.array([j.velocity_upper_limits()[0]
                            for j in arm.joints])
    peak = np.abs(torques).max(axis=0)
    demand = float((peak / effort).max())
    speed = float((np.abs(v).max(axis=0) / speed_limit).max())
    warnings = []
    if demand > 1.0:
        warnings.append(f"torque demand reached {demand:.2f}× the effort "
                        f"limit (the plant clamps it{clamps})")
    if speed > 1.0:
        warnings.append(f"joint speed reached {speed:.2f}× the velocity "
                        f"limit (the plant does not enforce it)")
    if not np.all(np.isfinite(states)):
        warnings.append("the joint state became NaN or infinite")
    return warnings, {
        "torque": {"peak_abs_nm": peak.tolist(),
                   "effort_limit_nm": effort.tolist(),
                   "peak_demand_fraction": demand},
        "joints": {"peak_speed_fraction": speed},
    }


def estimated_poses(estimate):
    """X̂_WS for each row [R̂ row-major, v̂, p̂] of the observer's logged
    ``estimate``."""
    return [RigidTransform(RotationMatrix(project_to_so3(
        e[:9].reshape(3, 3))), e[12:15]) for e in estimate]


def pose_errors(X_ref, X):
    """Attitude [°] and position [m] errors between two pose sequences."""
    att = np.array([np.degrees(rotation_angle(
        a.rotation().matrix().T @ b.rotation().matrix()))
        for a, b in zip(X_ref, X, strict=True)])
    pos = np.array([np.linalg.norm(a.translation() - b.translation())
                    for a, b in zip(X_ref, X, strict=True)])
    return att, pos


def settle_time(t, error, threshold):
    """First time after which ``error`` stays below ``threshold`` (None if
    it ends above; NaN counts as above)."""
    above = np.flatnonzero(~(error < threshold))
    if above.size == 0:
        return float(t[0])
    if above[-1] == len(t) - 1:
        return None
    return float(t[above[-1] + 1])


def rise_times(times, counts):
    """Times at which a logged counter (e.g. a jump count) rose."""
    rises = np.flatnonzero(np.diff(counts) > 0) + 1
    out = times[rises]
    if counts[0] > 0:
        out = np.concatenate([[times[0]], out])
    return out
