"""Scenario files, layering and one-line errors."""

import pytest

from drake_vio.controller.system import ControllerConfig
from drake_vio.landmarks import DEFAULT_LANDMARKS_W
from drake_vio.observer.system import ObserverConfig
from drake_vio.scenario import SCENARIO_DIR, Scenario, load_scenario
from drake_vio.trajectory import SquareConfig


def test_builtin_scenarios_load_and_differ_where_documented():
    paper = load_scenario(name="paper")
    realistic = load_scenario(name="realistic")
    assert paper.imu.ideal and paper.stereo.ideal and paper.encoders.ideal
    assert paper.observer.initial_position == [3.6, 0.0, 1.0]
    assert paper.controller.k_d == 5.0 and paper.controller.k_c == [300.0] * 4
    assert not realistic.stereo.ideal and realistic.stereo.rate_hz == 30.0
    assert realistic.controller.rate_hz == 1000.0
    assert realistic.controller.model_errors.mass_error == 0.05
    assert realistic.controller.model_errors.friction_error == 0.05
    assert realistic.encoders.position_noise_rad == 1e-4
    assert {p.stem for p in SCENARIO_DIR.glob("*.yaml")} >= {
        "paper", "realistic"}


def test_text_is_merged_over_the_file():
    s = load_scenario(name="realistic",
                      text="controller: {hybrid: false}\nseed: 3")
    assert s.controller.hybrid is False and s.seed == 3
    assert s.controller.k_d == 50.0  # from the file, untouched


def test_hand_written_field_names_exist():
    """The documented field names, so scenarios can be written by hand."""
    s = load_scenario(text="""
duration: 5.0
seed: 2
landmarks: [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
trajectory: {center: [3.2, 0.1, 1.1], side: 0.4, seconds_per_side: 3.0}
observer: {initial_position: [3, 0, 1], initial_rpy_deg: [0, 0, 10],
           initial_velocity: [0, 0, 0], hybrid: false}
controller: {hybrid: false, variant: paper_literal}
""")
    assert s.trajectory.side == 0.4 and s.observer.initial_rpy_deg[2] == 10
    assert s.controller.variant == "paper_literal"
    assert s.landmarks == [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    # Fields the file leaves out keep the defaults.
    defaults = Scenario()
    assert s.controller.k_d == defaults.controller.k_d
    assert s.trajectory.plane == defaults.trajectory.plane
    assert s.observer.k_p == defaults.observer.k_p


@pytest.mark.parametrize("text, message", [
    ("controller: {kd: 3}", "unknown scenario field 'controller.kd'"),
    ("bogus: 1", "unknown scenario field 'bogus'"),
    ("controller: {k_d: fast}", "'controller.k_d' must be a number"),
    ("observer: {hybrid: 3}", "'observer.hybrid' must be true or false"),
    ("landmarks: [[0, 0, 0], [1, 1, 1], [2, 2, 2]]", "collinear"),
    ("controller: {variant: literal}", "controller.variant"),
    ("duration: 0", "duration must be a positive"),
    ("stereo: {focal_px: -700}", "stereo.focal_px"),
    ("imu: [1", "not valid YAML"),
    ("loop: {observer_form: discrete}", "loop.observer_form must be one of"),
    ("loop: {controller_form: 1}", "'loop.controller_form' must be"),
    ("loop: {controller_form: sampled}", "loop.controller_form: sampled "
     "needs a control rate"),
    ("loop: {observer_form: sampled}", "loop.observer_form: sampled steps "
     "at the IMU's rate"),
])
def test_bad_scenarios_give_one_line_errors(text, message):
    with pytest.raises(ValueError, match=message) as info:
        load_scenario(text=text)
    assert "\n" not in str(info.value)


def test_unreadable_file_and_unknown_name(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        load_scenario(filename=tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="no built-in scenario"):
        load_scenario(name="nope")
    with pytest.raises(ValueError, match="not both"):
        load_scenario(filename="x.yaml", name="paper")


def test_the_blocks_defaults_are_the_paper_scenario():
    """The scenario's sections are the blocks' own configs, and their code
    defaults are what models/scenarios/paper.yaml states."""
    paper = load_scenario(name="paper")
    assert paper.observer == ObserverConfig()
    assert paper.controller == ControllerConfig()
    assert paper.trajectory == SquareConfig()
    assert Scenario().observer == paper.observer
    assert Scenario().controller == paper.controller


@pytest.mark.parametrize("name", ["paper", "realistic", "hydraulic"])
def test_the_scenario_files_state_the_default_landmarks(name):
    """The built-in scenarios list their landmarks in full (their files'
    content is part of a shipped sweep's state, test_sweep_state.py); the
    layout is ``landmarks.DEFAULT_LANDMARKS_W``, the scenario default."""
    scenario = load_scenario(name=name)
    assert scenario.landmarks == DEFAULT_LANDMARKS_W.tolist()


@pytest.mark.parametrize("text, path, value", [
    ("controller: {k_d: 7.5}", ("controller", "k_d"), 7.5),
    ("controller: {delta: 1.5}", ("controller", "delta"), 1.5),
    ("controller: {friction_compensation_epsilon: 0.03}",
     ("controller", "friction_compensation_epsilon"), 0.03),
    ("controller: {friction: {epsilon: 0.04}}",
     ("controller", "friction", "epsilon"), 0.04),
    ("controller: {hold_kp: [1, 2, 3, 4, 5, 6]}", ("controller", "hold_kp"),
     [1, 2, 3, 4, 5, 6]),
    ("observer: {initial_rpy_deg: [0, 0, 90]}",
     ("observer", "initial_rpy_deg"), [0, 0, 90]),
    ("observer: {k_R: 50.0}", ("observer", "k_R"), 50.0),
    ("observer: {reorthonormalize_hz: 20}",
     ("observer", "reorthonormalize_hz"), 20.0),
    ("stereo: {rate_hz: 20}", ("stereo", "rate_hz"), 20.0),
    ("trajectory: {start_s: 4}", ("trajectory", "start_s"), 4.0),
])
def test_yaml_paths_reach_the_blocks_configs(text, path, value):
    scenario = load_scenario(text=text)
    node = scenario
    for name in path:
        node = getattr(node, name)
    assert node == value


def test_a_bad_nested_field_is_named_in_full():
    with pytest.raises(ValueError,
                       match=r"controller\.friction\.coulomb") as info:
        load_scenario(text="controller: {friction: {coulomb: [1, 2]}}")
    assert "\n" not in str(info.value)


def test_the_old_spelling_of_the_model_errors_is_still_read():
    old = load_scenario(text="controller: {mass_error: 0.03, "
                             "friction_error: 0.02}")
    assert old.controller.model_errors.mass_error == 0.03
    assert old.controller.model_errors.friction_error == 0.02
    with pytest.raises(ValueError, match="not both"):
        load_scenario(text="controller: {mass_error: 0.03, model_errors: "
                           "{mass_error: 0.01}}")


def test_observer_hybrid_false_still_reads_as_flow_only():
    assert load_scenario(text="observer: {hybrid: false}").observer.kind \
        == "flow_only"
    assert load_scenario(text="observer: {hybrid: true}").observer.kind \
        == "hybrid"
    assert load_scenario().observer.kind == "hybrid"
    with pytest.raises(ValueError, match="not both"):
        load_scenario(text="observer: {hybrid: false, kind: hybrid}")
    with pytest.raises(ValueError, match="observer.kind must be one of"):
        load_scenario(text="observer: {kind: ukf}")
    ekf = load_scenario(text="observer: {kind: invariant_ekf, ekf: "
                             "{bias_states: true, rate_hz: 500}}").observer
    assert ekf.ekf.bias_states and ekf.ekf.rate_hz == 500
    with pytest.raises(ValueError, match="observer.ekf.rate_hz"):
        load_scenario(text="observer: {ekf: {rate_hz: -1}}")
    with pytest.raises(ValueError, match="imu.sampling"):
        load_scenario(text="imu: {sampling: instant}")
