"""Fuzzing the scenario loader and the diagram build: random subsets of
the schema's fields with random types, extreme and non-finite values and
random nesting. Each case loads (and builds), or raises ScenarioError with
one line that names a real field; any other exception fails."""

import dataclasses
import math
import time
import typing

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_vio.diagram import build_closed_loop
from drake_vio.scenario import (
    MAX_YAML_VALUES,
    Scenario,
    load_scenario,
    schema_fields,
)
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
           {"a": 1},
           # issue 32: every bound's far side, huge and tiny numbers, long
           # text
           1e308, -1e308, 5e-324, 1e-310, 10**400, "9" * 400, "x" * 20_000]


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
                                "proprioceptive", "projected", "rendered",
                                "proprioceptive_compensated",
                                "zhu_piedboeuf", "tanh",
                                "return_line", "cavitation_floor",
                                "point", "tag", "bogus", ""])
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


def _loads_or_fails_in_one_line(text, build):
    try:
        scenario = load_scenario(text=text)
        if build:
            scenario.duration = min(scenario.duration, 0.05)  # build only
            build_closed_loop(scenario, log=False)
    except ScenarioError as e:
        message = str(e)
        assert "\n" not in message.strip(), message
        assert len(message) < 1200, len(message)  # cut: one readable line
        assert _names_a_field(message), message


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(scenario_texts())
@pytest.mark.slow
def test_scenarios_load_or_fail_in_one_line(text):
    _loads_or_fails_in_one_line(text, build=True)


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(scenario_texts())
def test_scenarios_load_or_fail_in_one_line_quick(text):
    """The quick suite's share of the fuzz: loading only (the slow test
    above builds each loop too)."""
    _loads_or_fails_in_one_line(text, build=False)


@st.composite
def alias_texts(draw):
    """Scenario YAML whose value is a tower of aliases, ``depth`` levels
    of ``width`` uses each (issue 32: an alias bomb), at a random field."""
    depth, width = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    lines = [f"x0: &a0 [{', '.join(['1.0'] * width)}]"]
    for k in range(1, depth):
        lines.append(f"x{k}: &a{k} [{', '.join([f'*a{k - 1}'] * width)}]")
    field = draw(st.sampled_from(["landmarks", "controller.k_c",
                                  "observer.initial_position", "bogus"]))
    head, _, last = field.rpartition(".")
    body = f"{last}: *a{depth - 1}"
    if head:
        body = f"{head}: {{{body}}}"
    return "\n".join(lines) + "\n" + body + "\n", width ** depth


@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(alias_texts())
def test_aliases_expand_within_a_budget(case):
    text, values = case
    started = time.perf_counter()
    with pytest.raises(ScenarioError) as error:
        load_scenario(text=text)  # the x0… keys are not fields anyway
    message = str(error.value)
    assert "\n" not in message and len(message) < 1200, len(message)
    if values > MAX_YAML_VALUES:
        assert "expands to more than" in message, message
    assert time.perf_counter() - started < 5.0


def test_the_fuzz_walks_the_loop_section_and_the_old_spellings():
    """The loop's wiring switches and calibration errors are drawn, in
    their new and their old spellings."""
    for name in ("loop.estimator", "loop.observer_form",
                 "loop.controller_law", "loop.feedback",
                 "loop.controller_form", "loop.calibration.model_errors",
                 "loop.calibration.model_errors.joint_offset_deg",
                 "loop.calibration.extrinsic_error.position_m",
                 "loop.calibration.landmark_map_error_m",
                 "controller.feedback", "observer.kind", "stereo.model",
                 "stereo.tag_size_m", "stereo.image_noise.grey_sigma",
                 "stereo.image_noise.blur_px"):
        assert name in NAMES, name
    for gone in ("controller.law", "controller.feedback",
                 "controller.model_errors", "observer.kind",
                 "observer.extrinsic_error", "observer.landmark_map_error_m"):
        assert gone not in _field_tree(Scenario), gone


def test_the_fuzz_walks_the_friction_and_valve_circuit_fields():
    for name in ("actuation.friction.model", "actuation.friction.bristle_m",
                 "actuation.friction.fade_s_per_m",
                 "actuation.friction.viscous_gain",
                 "actuation.friction.fade_filter_rad_s",
                 "actuation.valve.deadband",
                 "actuation.valve.pressure_compensated",
                 "actuation.valve.compensator_margin_bar",
                 "actuation.valve.counterbalance",
                 "actuation.valve.counterbalance_setting_bar",
                 "actuation.valve.counterbalance_pilot_ratio",
                 "actuation.valve.counterbalance_span_bar",
                 "actuation.valve.pump_flow_l_min", "actuation.makeup",
                 "actuation.makeup_cracking_bar"):
        assert name in NAMES, name


def test_the_fuzz_walks_the_payload_and_the_compensation():
    for name in ("arm.payload", "arm.payload.mass_kg", "arm.payload.com_m",
                 "arm.payload.inertia", "loop.calibration.payload_known",
                 "loop.calibration.payload_weighed",
                 "loop.calibration.jib_compliance_error"):
        assert name in NAMES, name


_PAYLOADS = st.fixed_dictionaries({}, optional={
    "mass_kg": st.one_of(st.floats(-10, 1e4), st.sampled_from(EXTREME)),
    "com_m": st.one_of(st.lists(st.floats(-3, 3), min_size=3, max_size=3),
                       st.sampled_from(EXTREME)),
    "inertia": st.one_of(st.lists(st.floats(-1, 1e4), min_size=3,
                                  max_size=3), st.sampled_from(EXTREME)),
})


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(payload=_PAYLOADS, flexible=st.booleans(),
       compensated=st.booleans(), known=st.booleans(),
       weighed=st.booleans(),
       error=st.one_of(st.floats(-2, 12), st.sampled_from(EXTREME)))
@pytest.mark.slow
def test_payloads_build_or_fail_in_one_line(payload, flexible, compensated,
                                            known, weighed, error):
    """A payload on the hydraulic arm, rigid or flexible, with or without
    the compensated encoders: it builds (mass >= 0, within what the
    cylinders hold at the start pose, a sag the lumped jib holds), or
    fails in one line naming the field."""
    tree = {"arm": {"payload": payload},
            "loop": {"calibration": {"payload_known": known,
                                     "payload_weighed": weighed,
                                     "jib_compliance_error": error}}}
    if flexible:
        tree["arm"]["flexibility"] = {"mode_hz": 4.0, "damping_ratio": 0.02}
    if compensated:
        tree["loop"]["feedback"] = "proprioceptive_compensated"
    try:
        scenario = load_scenario(name="hydraulic", text=yaml.safe_dump(tree))
        scenario.duration = 0.05
        build_closed_loop(scenario, log=False)
    except ScenarioError as e:
        message = str(e)
        assert "\n" not in message.strip(), message
        assert any(name in message for name in (
            "arm.payload", "arm.flexibility", "jib_compliance_error",
            "payload_weighed", "scenario field", "--scenario-text")), message


def test_the_paper_defaults_form_a_scenario():
    """A file with only a duration is the paper scenario, shortened."""
    scenario = load_scenario(text="{duration: 3.5}")
    assert scenario.imu.ideal and scenario.encoders.ideal
    assert math.isclose(scenario.controller.engage_residual_m, 0.002)
    build_closed_loop(scenario, log=False)
