"""Fuzzing the scenario loader and the diagram build: random subsets of
the schema's fields with random types, extreme and non-finite values and
random nesting. Each case loads (and builds), or raises ScenarioError with
one line that names a real field; any other exception fails."""

import dataclasses
import math
import typing

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_vio.diagram import build_closed_loop
from drake_vio.scenario import Scenario, load_scenario, schema_fields
from drake_vio.validation import ScenarioError


def _field_tree(kind, prefix=""):
    """dotted name → type for every field of the schema."""
    out = {}
    for name, sub in schema_fields(kind).items():
        dotted = prefix + name
        out[dotted] = sub
        if dataclasses.is_dataclass(sub) or hasattr(sub, "__fields__"):
            if isinstance(sub, type):
                out.update(_field_tree(sub, dotted + "."))
    return out


FIELDS = _field_tree(Scenario)
# The old spellings the loader still reads (docs/reliability.md), with the
# type of the field each now is: the fuzz mixes them with the new ones.
OLD_SPELLINGS = {
    "controller.law": "loop.controller_law",
    "controller.feedback": "loop.feedback",
    "controller.model_errors": "loop.calibration.model_errors",
    "controller.model_errors.joint_offset_deg":
        "loop.calibration.model_errors.joint_offset_deg",
    "controller.mass_error": "loop.calibration.model_errors.mass_error",
    "controller.friction_error":
        "loop.calibration.model_errors.friction_error",
    "observer.kind": "loop.estimator",
    "observer.hybrid": None,  # true | false
    "observer.extrinsic_error": "loop.calibration.extrinsic_error",
    "observer.extrinsic_error.rpy_deg":
        "loop.calibration.extrinsic_error.rpy_deg",
    "observer.landmark_map_error_m": "loop.calibration.landmark_map_error_m",
}
FIELDS.update({old: bool if new is None else FIELDS[new]
               for old, new in OLD_SPELLINGS.items()})
NAMES = sorted(FIELDS)
EXTREME = [0, -1, 1, 0.5, -0.5, 1e-12, 1e300, -1e300, float("nan"),
           float("inf"), -float("inf"), 2**40, 2**32, True, False, None, "",
           "text", "1e-3", [], [1.0], [0.0, 0.0, 0.0], [[1, 2, 3]], {},
           {"a": 1}]


def _plausible(kind):
    """Values of roughly the right type for ``kind``."""
    origin = typing.get_origin(kind)
    if origin is typing.Union:
        kind = next(k for k in typing.get_args(kind) if k is not type(None))
        origin = typing.get_origin(kind)
    if kind is bool:
        return st.booleans()
    if kind is int:
        return st.integers(-5, 2**33)
    if kind is float:
        return st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                         st.floats(-10, 10), st.sampled_from(EXTREME))
    if kind is str:
        return st.sampled_from(["xz", "xy", "corrected", "paper_literal",
                                "none", "runge_kutta2", "continuous",
                                "sampled", "hybrid", "flow_only",
                                "invariant_ekf", "hybrid_task_space",
                                "joint_space_ik", "visual_inertial",
                                "proprioceptive", "point", "tag", "bogus",
                                ""])
    if origin is list:
        (item,) = typing.get_args(kind)
        if typing.get_origin(item) is list:  # landmarks
            point = st.lists(st.floats(-5, 5), min_size=2, max_size=4)
            return st.lists(point, min_size=0, max_size=7)
        return st.lists(st.one_of(st.floats(-400, 400),
                                  st.sampled_from(EXTREME[:12])),
                        min_size=0, max_size=7)
    return st.sampled_from(EXTREME)


def _value(name):
    return st.one_of(_plausible(FIELDS[name]), st.sampled_from(EXTREME))


@st.composite
def scenario_texts(draw):
    tree = {}
    for name in draw(st.lists(st.sampled_from(NAMES), min_size=1,
                              max_size=6, unique=True)):
        node = tree
        keys = name.split(".")
        for key in keys[:-1]:
            child = node.get(key)
            if not isinstance(child, dict):
                child = node[key] = {}
            node = child
        node[keys[-1]] = draw(_value(name))
    if draw(st.booleans()):  # a wrong nesting somewhere
        tree[draw(st.sampled_from(["observer", "controller", "imu",
                                   "duration", "bogus"]))] = draw(
            st.sampled_from([{"nested": {"deep": 1}}, [1, 2], "x", 3.0]))
    return yaml.safe_dump(tree)


def _names_a_field(message):
    return any(name in message for name in NAMES) or any(
        word in message for word in ("--scenario", "scenario field",
                                     "scenario must"))


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(scenario_texts())
@pytest.mark.slow
def test_scenarios_load_or_fail_in_one_line(text):
    try:
        scenario = load_scenario(text=text)
        scenario.duration = min(scenario.duration, 0.05)  # build only
        build_closed_loop(scenario, log=False)
    except ScenarioError as e:
        message = str(e)
        assert "\n" not in message.strip(), message
        assert _names_a_field(message), message


def test_the_fuzz_walks_the_loop_section_and_the_old_spellings():
    """The loop's wiring switches and calibration errors are drawn, in
    their new and their old spellings."""
    for name in ("loop.estimator", "loop.observer_form",
                 "loop.controller_law", "loop.feedback",
                 "loop.controller_form", "loop.calibration.model_errors",
                 "loop.calibration.model_errors.joint_offset_deg",
                 "loop.calibration.extrinsic_error.position_m",
                 "loop.calibration.landmark_map_error_m",
                 "controller.feedback", "observer.kind"):
        assert name in NAMES, name
    for gone in ("controller.law", "controller.feedback",
                 "controller.model_errors", "observer.kind",
                 "observer.extrinsic_error", "observer.landmark_map_error_m"):
        assert gone not in _field_tree(Scenario), gone


def test_the_paper_defaults_form_a_scenario():
    """A file with only a duration is the paper scenario, shortened."""
    scenario = load_scenario(text="{duration: 3.5}")
    assert scenario.imu.ideal and scenario.encoders.ideal
    assert math.isclose(scenario.controller.engage_residual_m, 0.002)
    build_closed_loop(scenario, log=False)
