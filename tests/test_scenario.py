"""Scenario files, layering and one-line errors."""

import copy
import re

import pytest
import yaml

from drake_vio.controller.system import ControllerConfig
from drake_vio.landmarks import DEFAULT_LANDMARKS_W, TAG_LANDMARKS_W
from drake_vio.observer.system import ObserverConfig
from drake_vio.scenario import (
    MOVED_FIELDS,
    SCENARIO_DIR,
    Scenario,
    dump_scenario,
    load_scenario,
)
from drake_vio.trajectory import SquareConfig
from drake_vio.validation import ScenarioError


def test_builtin_scenarios_load_and_differ_where_documented():
    paper = load_scenario(name="paper")
    realistic = load_scenario(name="realistic")
    assert paper.imu.ideal and paper.stereo.ideal and paper.encoders.ideal
    assert paper.observer.initial_position == [3.6, 0.0, 1.0]
    assert paper.controller.k_d == 5.0 and paper.controller.k_c == [300.0] * 4
    assert not realistic.stereo.ideal and realistic.stereo.rate_hz == 30.0
    assert realistic.controller.rate_hz == 1000.0
    errors = realistic.loop.calibration.model_errors
    assert errors.mass_error == 0.05 and errors.friction_error == 0.05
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


@pytest.mark.parametrize("name, layout", [
    ("paper", DEFAULT_LANDMARKS_W), ("realistic", TAG_LANDMARKS_W),
    ("hydraulic", TAG_LANDMARKS_W)])
def test_the_scenario_files_state_their_landmarks(name, layout):
    """The built-in scenarios list their landmarks in full (their files'
    content is part of a shipped sweep's state, test_sweep_state.py):
    ``paper`` the scenario default ``landmarks.DEFAULT_LANDMARKS_W``, the
    two with ``visibility: tag`` the tag layout ``TAG_LANDMARKS_W``."""
    scenario = load_scenario(name=name)
    assert scenario.landmarks == layout.tolist()
    assert scenario.stereo.visibility == (
        "point" if name == "paper" else "tag")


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
    assert old.loop.calibration.model_errors.mass_error == 0.03
    assert old.loop.calibration.model_errors.friction_error == 0.02
    with pytest.raises(ValueError, match="not both"):
        load_scenario(text="controller: {mass_error: 0.03, model_errors: "
                           "{mass_error: 0.01}}")


def test_observer_hybrid_false_still_reads_as_flow_only():
    assert load_scenario(text="observer: {hybrid: false}").loop.estimator \
        == "flow_only"
    assert load_scenario(text="observer: {hybrid: true}").loop.estimator \
        == "hybrid"
    assert load_scenario().loop.estimator == "hybrid"
    with pytest.raises(ValueError, match="not both"):
        load_scenario(text="observer: {hybrid: false, kind: hybrid}")
    with pytest.raises(ValueError, match="observer.kind must be one of"):
        load_scenario(text="observer: {kind: ukf}")
    with pytest.raises(ValueError, match="loop.estimator must be one of"):
        load_scenario(text="loop: {estimator: ukf}")
    ekf = load_scenario(text="observer: {kind: invariant_ekf, ekf: "
                             "{bias_states: true, rate_hz: 500}}")
    assert ekf.loop.estimator == "invariant_ekf"
    assert ekf.observer.ekf.bias_states and ekf.observer.ekf.rate_hz == 500
    with pytest.raises(ValueError, match="observer.ekf.rate_hz"):
        load_scenario(text="observer: {ekf: {rate_hz: -1}}")
    with pytest.raises(ValueError, match="imu.sampling"):
        load_scenario(text="imu: {sampling: instant}")


# --------------------------------------------------------------------------
# the loop section (drake_vio/loop.py) and the old spellings of its fields

# (an old spelling, the same in the new one, the names a message giving
# both must name), written out here.
SPELLINGS = [
    ("controller: {law: joint_space_ik}",
     "loop: {controller_law: joint_space_ik}",
     ("loop.controller_law", "controller.law")),
    ("controller: {feedback: proprioceptive}",
     "loop: {feedback: proprioceptive}",
     ("loop.feedback", "controller.feedback")),
    ("observer: {kind: invariant_ekf}",
     "loop: {estimator: invariant_ekf}",
     ("loop.estimator", "observer.kind")),
    ("observer: {hybrid: false}",
     "loop: {estimator: flow_only}",
     ("loop.estimator", "observer.hybrid")),
    ("controller: {model_errors: {mass_error: 0.1, "
     "joint_offset_deg: [1, 2, 3, 4, 5, 6]}}",
     "loop: {calibration: {model_errors: {mass_error: 0.1, "
     "joint_offset_deg: [1, 2, 3, 4, 5, 6]}}}",
     ("loop.calibration.model_errors", "controller.model_errors")),
    ("controller: {mass_error: 0.1}",
     "loop: {calibration: {model_errors: {mass_error: 0.1}}}",
     ("loop.calibration.model_errors.mass_error", "controller.mass_error")),
    ("controller: {friction_error: 0.2}",
     "loop: {calibration: {model_errors: {friction_error: 0.2}}}",
     ("loop.calibration.model_errors.friction_error",
      "controller.friction_error")),
    ("observer: {extrinsic_error: {position_m: [0.001, 0, 0]}}",
     "loop: {calibration: {extrinsic_error: {position_m: [0.001, 0, 0]}}}",
     ("loop.calibration.extrinsic_error.position_m",
      "observer.extrinsic_error.position_m")),
    ("observer: {landmark_map_error_m: 0.002}",
     "loop: {calibration: {landmark_map_error_m: 0.002}}",
     ("loop.calibration.landmark_map_error_m",
      "observer.landmark_map_error_m")),
]


@pytest.mark.parametrize("old, new, names", SPELLINGS)
def test_an_old_spelling_loads_to_the_same_scenario(old, new, names):
    loaded = dump_scenario(load_scenario(name="realistic", text=old))
    assert loaded == dump_scenario(load_scenario(name="realistic", text=new))
    assert loaded != dump_scenario(load_scenario(name="realistic"))


def test_every_moved_field_has_its_old_spelling_tested():
    written = " ".join(old for old, _, _ in SPELLINGS)
    for section, key in [*MOVED_FIELDS, ("observer", "hybrid")]:
        assert f"{section}: {{{key}:" in written, (section, key)


@pytest.mark.parametrize("old, new, names", SPELLINGS)
def test_both_spellings_of_a_field_are_a_one_line_error(old, new, names):
    both = {**yaml.safe_load(old), **yaml.safe_load(new)}
    with pytest.raises(ScenarioError, match="not both") as info:
        load_scenario(text=yaml.safe_dump(both))
    message = str(info.value)
    assert "\n" not in message
    for name in names:
        assert name in message, (name, message)


def test_old_and_new_spellings_of_different_fields_merge():
    """A sweep's overrides and draws reach the loader as one text: an old
    spelling of one model error beside a new one of another is read."""
    scenario = load_scenario(text=(
        "controller: {model_errors: {mass_error: 0.1}}\n"
        "loop: {calibration: {model_errors: {friction_error: 0.2}}}"))
    errors = scenario.loop.calibration.model_errors
    assert (errors.mass_error, errors.friction_error) == (0.1, 0.2)


@pytest.mark.parametrize("text, message", [
    ("controller: {law: ik}", "controller.law must be one of"),
    ("loop: {controller_law: ik}", "loop.controller_law must be one of"),
    ("controller: {feedback: sonar}", "controller.feedback must be one of"),
    ("loop: {feedback: sonar}", "loop.feedback must be one of"),
    ("observer: {kind: ukf}", "observer.kind must be one of"),
    ("controller: {feedback: 3}", "'controller.feedback' must be text"),
    ("loop: {estimator: 3}", "'loop.estimator' must be text"),
    ("controller: {model_errors: {mass_error: -2}}",
     "controller.model_errors.mass_error must be > -1"),
    ("controller: {mass_error: -2}", "controller.mass_error must be > -1"),
    ("loop: {calibration: {model_errors: {mass_error: -2}}}",
     "loop.calibration.model_errors.mass_error must be > -1"),
    ("controller: {model_errors: {link_length_fraction: [0.1, 0.2]}}",
     "controller.model_errors.link_length_fraction must be one number"),
    ("loop: {calibration: {model_errors: {joint_offset_deg: [1]}}}",
     "loop.calibration.model_errors.joint_offset_deg must have shape"),
    ("observer: {extrinsic_error: {rpy_deg: [1]}}",
     "observer.extrinsic_error.rpy_deg must have shape"),
    ("loop: {calibration: {extrinsic_error: {rpy_deg: [1]}}}",
     "loop.calibration.extrinsic_error.rpy_deg must have shape"),
    ("observer: {landmark_map_error_m: -1}",
     "observer.landmark_map_error_m must not be negative"),
    ("loop: {calibration: {landmark_map_error_m: -1}}",
     "loop.calibration.landmark_map_error_m must not be negative"),
    ("controller: {model_errors: {bogus: 1}}",
     "unknown scenario field 'controller.model_errors.bogus'"),
    ("loop: {calibration: {bogus: 1}}",
     "unknown scenario field 'loop.calibration.bogus'"),
    ("observer: {extrinsic_error: 3}",
     "observer.extrinsic_error must be a mapping"),
    ("loop: {rate_hz: 1000}", "unknown scenario field 'loop.rate_hz'"),
])
def test_a_bad_loop_field_is_named_as_written(text, message):
    with pytest.raises(ScenarioError, match=re.escape(message)) as info:
        load_scenario(text=text)
    assert "\n" not in str(info.value)


def test_the_blocks_sections_no_longer_carry_the_wiring():
    for config, gone in ((ControllerConfig(), ("law", "feedback",
                                               "model_errors")),
                         (ObserverConfig(), ("kind", "extrinsic_error",
                                             "landmark_map_error_m"))):
        for name in gone:
            assert not hasattr(config, name), name
    # The control rate is the controller's own (drake_vio/loop.py).
    assert load_scenario(text="controller: {rate_hz: 500}").controller \
        .rate_hz == 500.0


# Where each field of the loop section was before it moved (the inverse of
# the moves, written out here).
_BEFORE = {
    ("loop", "estimator"): ("observer", "kind"),
    ("loop", "controller_law"): ("controller", "law"),
    ("loop", "feedback"): ("controller", "feedback"),
    ("loop", "calibration", "model_errors"): ("controller", "model_errors"),
    ("loop", "calibration", "extrinsic_error"): ("observer",
                                                 "extrinsic_error"),
    ("loop", "calibration", "landmark_map_error_m"): (
        "observer", "landmark_map_error_m"),
}


def _in_the_old_spelling(data):
    """The scenario YAML ``data`` with the loop's moved fields put back in
    the blocks' sections."""
    data = copy.deepcopy(data)
    moved = 0
    for new, old in _BEFORE.items():
        node = data
        for key in new[:-1]:
            node = node.get(key) or {}
        if new[-1] in node:
            data.setdefault(old[0], {})[old[1]] = node.pop(new[-1])
            moved += 1
    loop = data.get("loop", {})
    if loop.get("calibration") == {}:
        del loop["calibration"]
    if loop == {}:
        data.pop("loop", None)
    return data, moved


@pytest.mark.parametrize("path", sorted(SCENARIO_DIR.glob("*.yaml")),
                         ids=lambda p: p.stem)
def test_a_shipped_scenario_in_the_old_spelling_loads_the_same(path,
                                                               tmp_path):
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    old, moved = _in_the_old_spelling(data)
    assert moved and "calibration" not in old.get("loop", {})
    file = tmp_path / path.name
    file.write_text(yaml.safe_dump(old), encoding="utf-8")
    assert dump_scenario(load_scenario(filename=file)) == dump_scenario(
        load_scenario(filename=path))
