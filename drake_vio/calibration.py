"""Calibration errors of the visual-inertial scheme (docs/controller.md,
"Model errors and feedback"; the scenario's ``loop.calibration``,
drake_vio/loop.py): what the observer and the controller believe about
the sensors' placement and the landmark map, against the truth the plant
and the sensors use."""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform

from drake_vio.lie import rotation_from_rpy_deg
from drake_vio.validation import require_nonnegative, require_shape

# Tags the landmark-map error's random stream apart from the run's others.
_MAP_ERROR_STREAM = 0x6D6170  # "map"


@dataclass
class ExtrinsicError:
    """An error X_err in the extrinsic calibration: the camera-to-IMU
    transform the measurements are expressed with is X_SC X_err, and the
    IMU-to-tool transform the controller uses is X_ST X_err (each error
    expressed in the frame it moves: C, T).

    Attributes:
        position_m: the translation of X_err [m].
        rpy_deg: its rotation as roll-pitch-yaw [deg].
    """

    position_m: list[float] = field(default_factory=lambda: [0.0] * 3)
    rpy_deg: list[float] = field(default_factory=lambda: [0.0] * 3)

    def transform(self):
        """X_err as a RigidTransform."""
        return RigidTransform(rotation_from_rpy_deg(self.rpy_deg),
                              np.asarray(self.position_m, dtype=float))

    def is_zero(self):
        return not (np.any(self.position_m) or np.any(self.rpy_deg))

    def validate(self, prefix="loop.calibration.extrinsic_error"):
        require_shape(f"{prefix}.position_m", self.position_m, (3,))
        require_shape(f"{prefix}.rpy_deg", self.rpy_deg, (3,))
        return self


def perturbed_landmarks(landmarks_W, rms_m, seed):
    """The landmark map with a seeded error of RMS ``rms_m`` on each
    landmark's position (3-D Gaussian, σ = rms/√3 per axis), drawn from
    its own stream of ``seed``; the map itself for rms 0."""
    landmarks = np.asarray(landmarks_W, dtype=float)
    name = "loop.calibration.landmark_map_error_m"
    rms = float(require_nonnegative(name, require_shape(name, rms_m, ())))
    if rms == 0.0:
        return landmarks
    rng = np.random.default_rng([int(seed), _MAP_ERROR_STREAM])
    return landmarks + rng.normal(scale=rms / math.sqrt(3.0),
                                  size=landmarks.shape)
