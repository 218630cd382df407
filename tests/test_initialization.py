"""observer.initialization: kabsch sets (R̂, p̂) in closed form from the
first frame; the closed-form solve recovers a pose exactly from exact
measurements, whatever the attitude."""

import numpy as np
import pytest

from drake_vio.landmarks import DEFAULT_LANDMARKS_W
from drake_vio.lie import rodrigues, rotation_angle
from drake_vio.observer.reference import kabsch
from drake_vio.observer.system import ObserverConfig
from drake_vio.scenario import load_scenario
from drake_vio.simulate import metrics, series, simulate

# Five of the default layout's six points.
LANDMARKS = DEFAULT_LANDMARKS_W[:5]


@pytest.mark.parametrize("angle", [0.0, 1.0, 2.5, np.pi])
def test_kabsch_recovers_the_pose_from_exact_measurements(angle):
    rng = np.random.default_rng(int(10 * angle))
    R = rodrigues(angle, rng.normal(size=3))
    p = rng.normal(size=3)
    y = (LANDMARKS - p) @ R  # y_i = Rᵀ (p_i − p)
    weights = rng.uniform(0.5, 2.0, len(LANDMARKS))
    R_hat, p_hat = kabsch(LANDMARKS, y, weights)
    assert rotation_angle(R_hat.T @ R) < 1e-9
    np.testing.assert_allclose(p_hat, p, atol=1e-9)
    assert np.linalg.det(R_hat) == pytest.approx(1.0)


def test_kabsch_keeps_a_rotation_for_coplanar_points():
    """Four coplanar landmarks: the SVD's sign correction keeps det = +1
    and the answer exact."""
    R = rodrigues(2.0, [0.3, 1.0, -0.2])
    p = np.array([3.3, 0.1, 1.0])
    planar = LANDMARKS[:4]
    y = (planar - p) @ R
    R_hat, p_hat = kabsch(planar, y, np.ones(4))
    assert np.linalg.det(R_hat) == pytest.approx(1.0)
    assert rotation_angle(R_hat.T @ R) < 1e-9


def test_the_initialization_is_checked():
    with pytest.raises(ValueError, match="observer.initialization"):
        ObserverConfig(initialization="svd").validate()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper", "realistic"])
def test_a_kabsch_start_is_converged_from_the_first_frame(name):
    """From 180° and 0.8 m off, the Kabsch start puts the estimate on the
    truth at the first frame: converged (1°, 1 cm) by 0.05 s, no jump."""
    scenario = load_scenario(name=name, text=(
        "duration: 1.0\nobserver: {initialization: kabsch, "
        "initial_rpy_deg: [180.0, 0.0, 0.0], "
        "initial_position: [4.0, 0.5, 1.6]}"))
    handles, data, wall, status = simulate(scenario, progress=False)
    s = series(scenario, handles, data)
    m = metrics(scenario, handles, data, wall, s, status)
    assert m["observer"]["initial_attitude_error_deg"] > 170
    assert m["observer"]["attitude_converged_s"] <= 0.05
    assert m["observer"]["position_converged_s"] <= 0.05
    assert m["observer"]["jumps"] == 0
