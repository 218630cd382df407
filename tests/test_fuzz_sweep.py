"""Fuzzing sweep specs and compare experiments (issue 22): random subsets
of their fields with random types, extreme and non-finite values, random
distributions over random scenario fields, random success bounds and
method/condition names. Each spec is refused with one line naming a real
field, or it is accepted and its first sample runs (a few are run: a
build each; the rest are checked only)."""

import copy
import dataclasses
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_vio import compare, sweep
from drake_vio.run_status import STATUSES
from drake_vio.scenario import Scenario, schema_fields
from drake_vio.validation import ScenarioError

REPO = Path(__file__).resolve().parents[1]


def _field_names(kind, prefix=""):
    out = []
    for name, sub in schema_fields(kind).items():
        out.append(prefix + name)
        if isinstance(sub, type) and (dataclasses.is_dataclass(sub)
                                      or hasattr(sub, "__fields__")):
            out += _field_names(sub, prefix + name + ".")
    return out


SCENARIO_FIELDS = sorted(_field_names(Scenario))
EXTREME = [0, -1, 1, 0.5, 1e-12, 1e300, -1e300, 1e308, float("nan"),
           float("inf"), 2**40, 2**63, 10**23, True, None, "", "text",
           "1e-3", "3e0", [], [1.0], [0.0, 0.0, 0.0], {}, {"a": 1},
           # issue 32: the far side of every bound, long text
           -1e308, 5e-324, 10**400, "x" * 20_000]
NUMBER = st.one_of(st.integers(-10, 10), st.floats(-10, 10),
                   st.sampled_from(EXTREME))
METRICS = (sweep.numeric_metrics() + list(sweep.TEXT_METRICS)
           + ["observer.attitude_convergd_s", "bogus", "tracking"])


def _distribution():
    lists = st.lists(NUMBER, min_size=0, max_size=4)
    return st.one_of(
        st.just({"uniform_so3": {}}),
        st.builds(lambda c, h: {"uniform_box": {"center": c,
                                                "half_width": h}},
                  lists, lists),
        st.builds(lambda a, b: {"integers": [a, b]}, NUMBER, NUMBER),
        st.builds(lambda a, b: {"uniform": [a, b]}, NUMBER, NUMBER),
        st.builds(lambda v: {"choice": v}, st.lists(
            st.one_of(NUMBER, st.sampled_from(
                ["corrected", "paper_literal", "corected", "hybrid"])),
            min_size=0, max_size=4)),
        st.builds(lambda m, n: {"random_signs": {"magnitude": m,
                                                 "size": n}},
                  NUMBER, st.one_of(st.integers(-1, 8),
                                    st.sampled_from(EXTREME))),
        st.sampled_from(EXTREME))


def _bound():
    return st.one_of(
        st.dictionaries(st.sampled_from(["max", "min", "below"]), NUMBER,
                        min_size=0, max_size=2),
        st.sampled_from(EXTREME))


def _spec_fields():
    return {
        "scenario": st.sampled_from(["paper", "realistic", "nonexistent",
                                     "missing.yaml", 3, ""]),
        "overrides": st.one_of(
            st.just({"duration": 0.05}),
            st.dictionaries(st.sampled_from(SCENARIO_FIELDS), NUMBER,
                            max_size=2),
            st.sampled_from(EXTREME)),
        "samples": st.one_of(st.integers(-2, 5), st.sampled_from(EXTREME)),
        "seed": st.one_of(st.integers(-2, 2**70), st.sampled_from(EXTREME)),
        "vary": st.one_of(
            st.dictionaries(st.sampled_from(SCENARIO_FIELDS + ["bogus.x"]),
                            _distribution(), max_size=3),
            st.sampled_from(EXTREME)),
        "success": st.one_of(
            st.dictionaries(st.sampled_from(METRICS), _bound(), max_size=2),
            st.sampled_from(EXTREME)),
        "colour": st.just(1),
    }


@st.composite
def specs(draw):
    fields = _spec_fields()
    chosen = draw(st.lists(st.sampled_from(sorted(fields)), max_size=6,
                           unique=True))
    return {name: draw(fields[name]) for name in chosen}


WORDS = (set(sweep.SPEC_FIELDS) | set(compare.EXPERIMENT_FIELDS)
         | set(SCENARIO_FIELDS) | set(METRICS)
         | {"--samples", "method name", "condition name", "conditions.",
            "methods.", "vary.", "success.", "headline"})


def _one_line_naming_a_field(error):
    message = str(error)
    assert "\n" not in message.strip(), message
    assert any(word in message for word in WORDS), message


_RUNS = []  # accepted specs whose first sample was run (a few)


@settings(max_examples=120, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(specs())
def test_sweep_specs_run_or_fail_in_one_line(data):
    try:
        spec = sweep.parse_spec(yaml.safe_load(yaml.safe_dump(data)))
    except (sweep.SpecError, ScenarioError) as e:
        _one_line_naming_a_field(e)
        return
    if len(_RUNS) >= 3 or "duration" in spec.vary:
        return
    spec.overrides = sweep.merged(spec.overrides, {"duration": 0.05})
    spec.success = {}
    row = sweep.run_sample(spec, 0, reuse=False)
    _RUNS.append(row)
    assert row["status"] in STATUSES, row
    # The first sample runs; what only a build can refuse (a start
    # outside a joint's range) is an error row naming the field.
    if row["status"] == "error":
        _one_line_naming_a_field(row["reason"])


# Field names one inside the other (issue 32: overlapping vary paths).
NESTED = [(outer, inner) for outer in SCENARIO_FIELDS
          for inner in SCENARIO_FIELDS if inner.startswith(outer + ".")]


@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(NESTED), st.booleans(), _distribution(),
       _distribution())
def test_overlapping_vary_paths_are_refused(pair, inner_first, a, b):
    """Whatever the distributions, a field varied beside one inside it is
    refused in one line naming both (or the first bad distribution)."""
    outer, inner = pair
    names = [inner, outer] if inner_first else [outer, inner]
    data = {"vary": {names[0]: a, names[1]: b}}
    before = copy.deepcopy(data)
    with pytest.raises((sweep.SpecError, ScenarioError)) as error:
        sweep.parse_spec(yaml.safe_load(yaml.safe_dump(data,
                                                       sort_keys=False)))
    _one_line_naming_a_field(error.value)
    message = str(error.value)
    if f"vary.{names[0]} and vary.{names[1]} overlap" not in message:
        assert f"vary.{names[0]}" in message, message  # a bad first one
    assert data == before


NAMES = st.one_of(st.sampled_from(["vi", "a__b", "../x", ".h", "ok-1",
                                   "A", "a", "x/y", "", "b.c", 3]),
                  st.text(max_size=5))


@st.composite
def experiments(draw):
    condition = st.fixed_dictionaries({}, optional={
        "group": st.one_of(st.text(max_size=3), st.sampled_from(EXTREME)),
        "level": NUMBER,
        "vary": st.dictionaries(st.sampled_from(SCENARIO_FIELDS[:20]),
                                _distribution(), max_size=1),
        "overrides": st.just({"duration": 0.05}),
        "methods": st.lists(NAMES, max_size=2),
        "scenario": st.sampled_from(["paper", "nope"]),
        "lvl": st.just(1)})
    data = {
        "overrides": {"duration": 0.05},
        "seeds": draw(st.one_of(st.integers(-1, 3),
                                st.sampled_from(EXTREME))),
        "methods": draw(st.dictionaries(NAMES, st.one_of(
            st.just({}), st.just({"controller": {"feedback": "sonar"}}),
            st.sampled_from(EXTREME)), max_size=3)),
        "conditions": draw(st.dictionaries(NAMES, condition, max_size=3)),
    }
    if draw(st.booleans()):
        data["success"] = draw(st.dictionaries(st.sampled_from(METRICS),
                                               _bound(), max_size=1))
    if draw(st.booleans()):
        data["headline"] = draw(_headline(list(data["methods"]),
                                          list(data["conditions"])))
    return data


def _headline(methods, conditions):
    """A headline naming the experiment's methods and conditions or
    others, with the table's metrics or others, of any type."""
    method = st.one_of(NAMES, st.sampled_from(methods or ["vi"]))
    condition = st.one_of(NAMES, st.sampled_from(conditions or ["x"]))
    return st.one_of(st.sampled_from(EXTREME), st.fixed_dictionaries(
        {}, optional={
            "method": method,
            "against": st.one_of(method, st.lists(method, max_size=3)),
            "metric": st.one_of(st.sampled_from(
                compare.HEADLINE_METRICS + ["tracking.rms_position_error_m",
                                            "speed"]), NUMBER),
            "statistic": st.sampled_from(["median", "p90", "mean", 3]),
            "conditions": st.one_of(condition, st.lists(condition,
                                                        max_size=3)),
            "colour": st.just("red")}))


@settings(max_examples=80, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(experiments())
def test_experiments_load_or_fail_in_one_line(data):
    try:
        experiment = compare.parse_experiment(data)
    except (sweep.SpecError, ScenarioError) as e:
        _one_line_naming_a_field(e)
        return
    for cell in experiment.cells():  # safe, distinct folder names
        folder = f"{cell.method}__{cell.condition}"
        assert "/" not in folder and not folder.startswith(".")
        assert folder.count("__") == 1
    assert len({f"{m}__{c}".casefold() for m, c in experiment.cells()}) \
        == len(experiment.cells())
    headline = experiment.headline
    if headline is not None:  # it names only what the experiment has
        assert headline.method in experiment.methods
        assert set(headline.against) <= set(experiment.methods)
        assert headline.metric in compare.HEADLINE_METRICS
        assert set(headline.conditions or ()) <= set(experiment.conditions)


@pytest.mark.parametrize("data", [
    {"vary": {"observer.initial_position": {"uniform_box": {
        "center": [0.0, 0.0], "half_width": [1.0, 1.0]}}}},
])
def test_a_field_of_the_wrong_length_is_named(data):
    with pytest.raises((sweep.SpecError, ScenarioError),
                       match="observer.initial_position"):
        sweep.parse_spec(data)


def test_an_accepted_spec_runs_its_first_sample():
    """What the fuzz test above does with each spec it accepts, on a
    shipped spec, so that it runs whichever worker the fuzz test ran on:
    the first sample ends with one of the statuses."""
    spec = sweep.parse_spec(yaml.safe_load(
        (REPO / "models" / "sweeps" / "global_convergence.yaml").read_text(
            encoding="utf-8")))
    spec.overrides = sweep.merged(spec.overrides, {"duration": 0.05})
    spec.success = {}
    row = sweep.run_sample(spec, 0, reuse=False)
    assert row["status"] in STATUSES, row
