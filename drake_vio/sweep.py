"""``drake-vio sweep``: many closed loops from one spec, one table
(docs/sweep.md).

A spec (YAML) names a scenario, overrides merged over it, a number of
samples, a seed and the fields to vary with their distributions; sample i
is a pure function of (seed, i). Each sample runs the closed loop
(``simulate``) and becomes one row: its status, whether it met the spec's
``success`` bounds, the varied values and the metrics flattened with dots.

Executors: a local process pool (``--jobs``) or a Dask cluster
(``--scheduler local`` starts a ``distributed.LocalCluster``, an address
connects to a running one). Each worker keeps its imports and its built
diagrams: samples that differ only in what the context sets (initial
estimate, seed, start configuration) reuse one diagram.

Each finished row is saved in DIR/rows/ at once, so rerunning an
interrupted sweep with the same arguments continues where it stopped; the
table (runs.csv, summary.json, summary.png, samples/) is written at the
end, each file replaced whole.

A sweep folder owns its state (docs/sweep.md, "Resuming"): DIR/rows/
state.json records what decides a row (the spec in its order of draws,
the scenario file's content, the code's version) and a resume refuses any
difference, naming it; DIR/.drake-vio.lock (``fcntl.flock``, released by
the kernel when the process ends, even by ``kill -9``) keeps a second
sweep out while one runs. An interruption ends the workers at once
(``stop_pool``); a worker whose parent died exits by itself.
"""

import contextlib
import copy
import csv
import difflib
import fcntl
import functools
import hashlib
import io
import json
import math
import os
import signal
import socket
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import yaml

from drake_vio.report.output import (
    LOCK_NAME,
    json_ready,
    strict_dumps,
    write_atomic,
)
from drake_vio.scenario import (
    RUNTIME,
    SCENARIO_DIR,
    check_fields,
    dump_scenario,
    load_scenario,
    load_yaml,
    read_text_file,
    schema_fields,
)
from drake_vio.validation import one_line

DISTRIBUTIONS = ("uniform_so3", "uniform_box", "integers", "uniform",
                 "choice", "random_signs")
BOUNDS = ("max", "min")
# Fields a built diagram takes from the context: samples that differ only
# here share one diagram in a worker.
CONTEXT_FIELDS = ("seed", "observer.initial_rpy_deg",
                  "observer.initial_position", "observer.initial_velocity",
                  "arm.initial_joint_offset_deg")


# Bounds (docs/sweep.md, "Bounds").
MAX_SAMPLES = 100_000      # more with --many-samples (allow_many)
MAX_LIST = 1000            # choice lists, uniform_box and random_signs sizes
INT64 = (-2**63, 2**63 - 1)  # numpy's integers()
OVERSUBSCRIBE = 8          # --oversubscribe: at most this many x the cores
# The metrics a row holds (metrics.json flattened with dots), by type: a
# ``success`` bound may name the numeric ones only. tests/test_sweep.py
# checks these against a real run's metrics.
TEXT_METRICS = ("status", "reason", "warnings")
NUMERIC_METRICS = (
    "status_time_s", "scenario_duration_s", "wall_time_s", "realtime_factor",
    "observer.jumps", "observer.attitude_converged_s",
    "observer.position_converged_s", "observer.rms_position_error_m",
    "observer.rms_attitude_error_deg", "observer.rms_velocity_error_m_s",
    "observer.max_orthonormality_error",
    "observer.initial_attitude_error_deg",
    "observer.initial_position_error_m", "observer.min_landmarks_in_use",
    "observer.settled_gain_at_s", "observer.settled_gain_fraction",
    "tracking.rms_position_error_m", "tracking.max_position_error_m",
    "tracking.rms_attitude_error_deg", "tracking.max_attitude_error_deg",
    "tracking.controller_jumps", "tracking.engaged_at_s",
    "tracking.engaged_estimation_error_deg",
    "tracking.engaged_estimation_error_m", "tracking.fallbacks",
    "tracking.min_sigma_J", "torque.peak_demand_fraction",
    "torque.saturated_fraction", "joints.peak_speed_fraction",
    "stereo.frames", "stereo.landmarks_seen_mean",
    "stereo.landmarks_seen_min", "stereo.latency_s")
# With actuation.kind: hydraulic only (docs/hydraulics.md §8).
HYDRAULIC_METRICS = (
    "hydraulics.peak_pressure_bar", "hydraulics.min_pressure_bar",
    "hydraulics.spool_saturated_fraction", "hydraulics.force_tracking_rms_n",
    "hydraulics.min_stroke_margin_m", "hydraulics.relief_open_fraction",
    # Per cylinder, lift then tilt (docs/hydraulics.md §10).
    *(f"hydraulics.{name}.{i}" for name in (
        "peak_force_demand_fraction", "force_demand_beyond_capacity_fraction",
        "force_capacity_extend_n", "force_capacity_retract_n")
      for i in range(2)))
# With arm.flexibility on only (docs/arm.md §5).
FLEXIBILITY_METRICS = (
    "arm.peak_deflection_mm", "arm.rms_deflection_mm",
    "arm.vibration_rms_mm", "arm.start_deflection_mm",
    "arm.peak_deflection_deg", "arm.mode_hz", "arm.damping_ratio",
    "arm.stiffness_nm_per_rad", "arm.damping_nms_per_rad",
    "arm.effective_inertia_kgm2", "arm.position_m")
# Fixed-length lists, flattened to name.0, name.1, ...
LIST_METRICS = {"tracking.window_s": 2, "torque.peak_abs_nm": 6,
                "torque.effort_limit_nm": 6}


class SpecError(ValueError):
    """A bad sweep spec or argument: one line naming the field."""


def numeric_metrics():
    """Every numeric column of a row's metrics, list entries included."""
    return (list(NUMERIC_METRICS) + list(HYDRAULIC_METRICS)
            + list(FLEXIBILITY_METRICS)) + [
        f"{name}.{i}" for name, n in LIST_METRICS.items() for i in range(n)]


@functools.lru_cache(maxsize=1)
def code_version():
    """A hash of what decides a row besides the spec and the scenario: the
    package's Python source, the arm model and the built-in scenarios, and
    Drake's version (a resume under other code is refused)."""
    from importlib import metadata

    from drake_vio.arm import MODELS_DIR
    package = Path(__file__).resolve().parent
    files = sorted(package.rglob("*.py")) + sorted(
        p for pattern in ("*.urdf", "*.xml", "scenarios/*.yaml")
        for p in Path(MODELS_DIR).glob(pattern))
    digest = hashlib.sha256()
    for path in files:
        if "__pycache__" in path.parts:
            continue
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    try:
        drake = metadata.version("drake")
    except metadata.PackageNotFoundError:
        drake = "?"
    digest.update(drake.encode())
    return digest.hexdigest()[:16]


def _sha(text):
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class SpecCommon:
    """The fields a sweep spec and an experiment share, as written in
    their YAML (the schema ``check_fields`` reads; a null mapping is
    its default)."""

    scenario: str = "paper"
    overrides: dict | None = field(default_factory=dict)
    seed: int = 0
    success: dict | None = field(default_factory=dict)


def typed_fields(data, kind, source, what, path="", whole=None):
    """The YAML mapping ``data`` checked against the schema ``kind``
    (unknown fields and wrong types, ``check_fields``; ``what`` names a
    field: "sweep field"), as keyword arguments of ``kind``: a null value
    is left to the default. ``whole`` ("a sweep spec"): ``data`` must be
    a mapping (else null reads as no fields)."""
    if whole and not isinstance(data, dict):
        raise SpecError(f"{source}: {whole} must be a mapping of "
                        f"{', '.join(schema_fields(kind))}")
    try:
        check_fields(data, kind, path, what)
    except ValueError as e:
        raise SpecError(f"{source}: {e}") from None
    return {key: value for key, value in (data or {}).items()
            if value is not None}


@dataclass
class SweepSpec(SpecCommon):
    """A parsed, checked sweep spec (module docstring)."""

    samples: int = 100
    vary: dict | None = field(default_factory=dict)
    source: str = field(default="", metadata=RUNTIME)
    # The scenario file (a built-in one's too) and a hash of its content,
    # read once when the spec is checked; every sample checks that the
    # file still holds that content.
    scenario_file: str = field(default="", metadata=RUNTIME)
    scenario_sha: str = field(default="", metadata=RUNTIME)
    # --long: durations over 1 h
    allow_long: bool = field(default=False, metadata=RUNTIME)
    # code_version() of the process that checked the spec
    code: str = field(default="", metadata=RUNTIME)

    def state(self):
        """What decides a row, part by part: ``spec`` (the draws in their
        order, the overrides, the seed, the success bounds), ``scenario``
        (the content of the scenario file, not its path) and ``code``
        (``code_version``). The number of samples is not in it: a resume
        may ask for more or fewer."""
        draws = json.dumps({
            "vary": [[name, d] for name, d in self.vary.items()],
            "overrides": self.overrides, "seed": self.seed,
            "success": self.success}, sort_keys=True)
        return {"spec": _sha(draws), "scenario": self.scenario_sha,
                "code": self.code or code_version()}

    def digest(self):
        """Identifies the spec's samples (for resuming): a hash of
        ``state``."""
        return _sha(json.dumps(self.state(), sort_keys=True))


SPEC_FIELDS = tuple(schema_fields(SweepSpec))


# --------------------------------------------------------------------------
# the spec


def read_yaml_file(path, what):
    """(text, data) of the YAML file ``path`` (duplicate keys rejected);
    SpecError naming the file and ``what`` it should be otherwise."""
    path = Path(path)
    try:
        text = read_text_file(path, what)
        return text, load_yaml(text, str(path))
    except ValueError as e:
        raise SpecError(str(e)) from None


def load_spec(path, samples=None, allow_many=False, allow_long=False):
    """Reads and checks the spec file; ``samples`` overrides its count
    (``--samples``); ``allow_many``: more than MAX_SAMPLES samples;
    ``allow_long``: durations over 1 h (``--long``).

    Raises:
        SpecError: one line naming the file and the field at fault.
    """
    _, data = read_yaml_file(path, "sweep spec")
    return parse_spec(data, str(path), samples, base=Path(path).parent,
                      allow_many=allow_many, allow_long=allow_long)


def _number(value, name, whole=False):
    """``value`` as a number the way the scenario loader reads one (YAML
    text such as ``1e-3`` is a float); SpecError naming ``name`` else."""
    if isinstance(value, str) and not whole:
        try:
            value = float(value)
        except ValueError:
            pass
    if whole and (isinstance(value, bool) or not isinstance(value, int)):
        raise SpecError(f"{name} must be a whole number, got {value!r}")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f"{name} must be a number, got {value!r}")
    if whole and not isinstance(value, int):
        raise SpecError(f"{name} must be a whole number, got {value!r}")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an int beyond any float
        raise SpecError(f"{name} must be a finite number, got "
                        f"{one_line(repr(value), 40)}") from None
    if not finite:
        raise SpecError(f"{name} must be finite, got {value!r}")
    return value


def _count(value, name, allow_many, flag):
    """A number of samples: a whole number in [1, MAX_SAMPLES] (more with
    ``flag``)."""
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise SpecError(f"{name} must be a whole number > 0, got {value!r}")
    if value > MAX_SAMPLES and not allow_many:
        raise SpecError(f"{name}: {value} is more than {MAX_SAMPLES} (every "
                        f"row is held in memory until the table is "
                        f"written); pass {flag} to allow it")
    return value


def resolve_scenario(scenario, base, source, field_name="scenario"):
    """(scenario as the spec runs it, the file it reads, its content's
    hash): a built-in name stays a name; a file is resolved once, beside
    the spec (``base``) or, without one, against the working directory."""
    if not isinstance(scenario, str) or not scenario:
        raise SpecError(f"{source}: {field_name} must be a scenario name or "
                        f"a file, got {scenario!r}")
    if scenario.endswith((".yaml", ".yml")):
        path = Path(scenario)
        if not path.is_absolute():
            path = Path(base or Path.cwd()) / path
        path = path.resolve()
        scenario = str(path)
    else:
        known = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
        if scenario not in known:
            raise SpecError(f"{source}: {field_name}: no built-in scenario "
                            f"{scenario!r}; choose one of {', '.join(known)} "
                            f"or name a .yaml file")
        path = SCENARIO_DIR / f"{scenario}.yaml"
    try:
        content = path.read_bytes()
    except OSError as e:
        raise SpecError(f"{source}: {field_name}: cannot read {path} "
                        f"({e.strerror})") from None
    return scenario, str(path), hashlib.sha256(content).hexdigest()[:16]


def parse_spec(data, source="spec", samples=None, base=None,
               allow_many=False, allow_long=False):
    """The SweepSpec of a YAML mapping (see ``load_spec``); every field is
    checked before any run."""
    spec = SweepSpec(**typed_fields(data, SweepSpec, source, "sweep field",
                                  whole="a sweep spec"),
                     source=source, allow_long=allow_long,
                     code=code_version())
    spec.scenario, spec.scenario_file, spec.scenario_sha = resolve_scenario(
        spec.scenario, base, source)
    spec.samples = _count(spec.samples if samples is None else samples,
                          f"{source}: samples" if samples is None
                          else "--samples", allow_many, "--many-samples")
    if spec.seed < 0:
        raise SpecError(f"{source}: seed must be a whole number >= 0, got "
                        f"{spec.seed!r}")
    vary = spec.vary
    spec.vary = {}
    for name, distribution in vary.items():
        if not isinstance(name, str) or not name:
            raise SpecError(f"{source}: vary: a field name must be text, "
                            f"got {name!r}")
        for other in spec.vary:
            if overlapping(name, other):
                raise SpecError(
                    f"{source}: vary.{other} and vary.{name} overlap (one "
                    f"is inside the other, and a draw of one would "
                    f"overwrite the other's): vary each field once")
        spec.vary[name] = _check_distribution(
            f"{source}: vary.{name}", copy.deepcopy(distribution))
    spec.success = _check_success(spec.success, source)
    # Every varied field must be a scenario field that takes the values:
    # the first sample is loaded now, then every choice and the ends of
    # every range, so that a typo fails before any run.
    try:
        sample_scenario(spec, 0)
    except ValueError as e:
        raise SpecError(f"{source}: sample 0: {e}") from None
    _check_draws(spec, source)
    return spec


def overlapping(a, b):
    """Whether the dotted field names ``a`` and ``b`` are the same field
    or one holds the other (``controller`` and ``controller.k_d``)."""
    a, b = a.split("."), b.split(".")
    n = min(len(a), len(b))
    return a[:n] == b[:n]


def _check_success(success, source):
    """``success``: metric → {max, min}, each metric a numeric column of
    the metrics; the bounds as floats."""
    numeric = numeric_metrics()
    out = {}
    for name, bound in success.items():
        if name in TEXT_METRICS:
            raise SpecError(f"{source}: success.{name}: {name} is text, not "
                            f"a number; bounds apply to the numeric "
                            f"metrics (docs/sweep.md)")
        if name not in numeric:
            close = difflib.get_close_matches(str(name), numeric, n=1)
            hint = f"; did you mean {close[0]}?" if close else ""
            raise SpecError(f"{source}: success.{name} is not a metric"
                            f"{hint} (the numeric metrics: docs/sweep.md)")
        if (not isinstance(bound, dict) or not bound
                or any(k not in BOUNDS for k in bound)):
            raise SpecError(f"{source}: success.{name} must be a mapping "
                            f"with max and/or min, got {bound!r}")
        out[name] = {key: float(_number(value, f"{source}: success.{name}."
                                               f"{key}"))
                     for key, value in bound.items()}
        if out[name].get("min", -math.inf) > out[name].get("max", math.inf):
            raise SpecError(f"{source}: success.{name}: min must be <= max, "
                            f"got {bound!r}")
    return out


def _check_distribution(name, distribution):
    """The distribution, checked, with its numbers as the loader reads
    them (YAML text like ``1e-3`` as floats)."""
    if not isinstance(distribution, dict) or len(distribution) != 1:
        raise SpecError(f"{name} must be one distribution of "
                        f"{', '.join(DISTRIBUTIONS)}, got {distribution!r}")
    (kind, args), = distribution.items()
    if kind not in DISTRIBUTIONS:
        raise SpecError(f"{name}: unknown distribution '{kind}'; choose one "
                        f"of {', '.join(DISTRIBUTIONS)}")
    where = f"{name}.{kind}"
    if kind == "uniform_so3":
        if args not in (None, {}):
            raise SpecError(f"{name}: uniform_so3 takes no arguments ({{}})")
        return {kind: {}}
    if kind == "uniform_box":
        if not isinstance(args, dict) or set(args) != {"center",
                                                      "half_width"}:
            raise SpecError(f"{name}: uniform_box needs center and "
                            f"half_width")
        lists = {}
        for key in ("center", "half_width"):
            value = args[key]
            if not isinstance(value, list) or not 0 < len(value) <= MAX_LIST:
                raise SpecError(f"{where}.{key} must be a list of 1 to "
                                f"{MAX_LIST} numbers, got {value!r}")
            lists[key] = [float(_number(v, f"{where}.{key}[{i}]"))
                          for i, v in enumerate(value)]
        center, half = lists["center"], lists["half_width"]
        if len(center) != len(half) or any(h < 0 for h in half):
            raise SpecError(f"{name}: center and half_width must be lists "
                            f"of the same length, half_width >= 0")
        for c, h in zip(center, half, strict=True):
            if not (math.isfinite(c - h) and math.isfinite(c + h)):
                raise SpecError(f"{where}: center ± half_width overflows a "
                                f"float ({c!r} ± {h!r})")
        return {kind: lists}
    if kind in ("integers", "uniform"):
        if not isinstance(args, list) or len(args) != 2:
            raise SpecError(f"{name}: {kind} needs [low, high]")
        whole = kind == "integers"
        low, high = (_number(a, f"{where}[{i}]", whole=whole)
                     for i, a in enumerate(args))
        if not low <= high:
            raise SpecError(f"{name}: needs low <= high")
        if whole and not (INT64[0] <= low and high <= INT64[1]):
            raise SpecError(f"{where}: [low, high] must lie within "
                            f"[-2^63, 2^63 - 1], got {args!r}")
        if not whole:
            low, high = float(low), float(high)
            if not math.isfinite(high - low):
                raise SpecError(f"{where}: high - low overflows a float "
                                f"(got {args!r})")
        return {kind: [low, high]}
    if kind == "choice":
        if not isinstance(args, list) or not 0 < len(args) <= MAX_LIST:
            raise SpecError(f"{name}: choice needs a non-empty list of at "
                            f"most {MAX_LIST} values")
        return {kind: args}
    # random_signs
    if not isinstance(args, dict) or set(args) != {"magnitude", "size"}:
        raise SpecError(f"{name}: random_signs needs magnitude and size")
    magnitude = float(_number(args["magnitude"], f"{where}.magnitude"))
    size = args["size"]
    if isinstance(size, bool) or not isinstance(size, int) or \
            not 0 < size <= MAX_LIST:
        raise SpecError(f"{name}: random_signs: size must be a whole "
                        f"number in [1, {MAX_LIST}], got {size!r}")
    return {kind: {"magnitude": magnitude, "size": size}}


def _ends(distribution):
    """The values of a distribution at its ends: both ends of a range,
    every corner-free end of a box (all low, all high), both signs, every
    choice (a uniform rotation has none: sample 0 is one)."""
    (kind, args), = distribution.items()
    if kind in ("integers", "uniform"):
        return list(args)
    if kind == "uniform_box":
        c, h = args["center"], args["half_width"]
        return [[a - b for a, b in zip(c, h, strict=True)],
                [a + b for a, b in zip(c, h, strict=True)]]
    if kind == "random_signs":
        return [[s * args["magnitude"]] * args["size"] for s in (-1.0, 1.0)]
    if kind == "choice":
        distinct = {}
        for value in args:
            distinct.setdefault(json.dumps(value, sort_keys=True,
                                           default=str), value)
        return list(distinct.values())
    return []


def _check_draws(spec, source):
    """Loads the scenario with every varied field at its low ends, then at
    its high ends, then each choice alone (the other fields at sample 0's
    values): a value the scenario refuses is named before any run."""
    first = sample_values(spec, 0)
    ends = {name: _ends(d) for name, d in spec.vary.items()}
    ranged = {name: e for name, e in ends.items()
              if e and not next(iter(spec.vary[name])) == "choice"}
    for k in (0, 1):
        values = {**first, **{name: e[k] for name, e in ranged.items()}}
        try:
            _load_values(spec, values)
        except ValueError:  # which field: each alone at this end
            for name, e in ranged.items():
                _check_value(spec, source, first, name, e[k])
            raise
    for name, e in ends.items():
        if next(iter(spec.vary[name])) == "choice":
            for value in e:
                _check_value(spec, source, first, name, value)


def _check_value(spec, source, first, name, value):
    try:
        _load_values(spec, {**first, name: value})
    except ValueError as e:
        raise SpecError(f"{source}: vary.{name} can draw {value!r}, which "
                        f"the scenario refuses: {e}") from None


def _draw(rng, distribution):
    (kind, args), = distribution.items()
    if kind == "uniform_so3":
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        from pydrake.common.eigen_geometry import Quaternion
        from pydrake.math import RollPitchYaw
        rpy = RollPitchYaw(Quaternion(q)).vector()
        return [float(x) for x in np.degrees(rpy)]
    if kind == "uniform_box":
        center = np.asarray(args["center"], float)
        half = np.asarray(args["half_width"], float)
        return [float(x) for x in center + rng.uniform(-1, 1,
                                                       center.shape) * half]
    if kind == "integers":
        return int(rng.integers(args[0], args[1], endpoint=True))
    if kind == "uniform":
        return float(rng.uniform(args[0], args[1]))
    if kind == "random_signs":  # ±magnitude, each sign a fair coin
        signs = rng.choice([-1.0, 1.0], size=args["size"])
        return [float(args["magnitude"]) * float(x) for x in signs]
    return copy.deepcopy(args[int(rng.integers(len(args)))])


def sample_values(spec, index):
    """The varied values of sample ``index``: field → value, drawn from a
    generator seeded by (seed, index) alone."""
    rng = np.random.default_rng([spec.seed, index])
    return {name: _draw(rng, distribution)
            for name, distribution in spec.vary.items()}


def _set_dotted(tree, dotted, value):
    keys = dotted.split(".")
    node = tree
    for key in keys[:-1]:
        child = node.get(key)
        if not isinstance(child, dict):
            child = node[key] = {}
        node = child
    node[keys[-1]] = value


def merged(base, extra):
    """``extra`` merged over ``base`` (nested mappings merged, the rest
    replaced), both copied."""
    out = copy.deepcopy(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def sample_scenario(spec, index):
    """The Scenario of sample ``index`` (raises ValueError naming a bad
    field, or saying that the scenario file changed since the spec was
    checked)."""
    return _load_values(spec, sample_values(spec, index))


class InputChangedError(ValueError):
    """The scenario file cannot be read or no longer holds the content the
    spec was checked with: the row is an error now, and is run again by a
    resume once the file is back (docs/sweep.md, "Resuming")."""


def _load_values(spec, values):
    """The scenario with the varied ``values`` set over the overrides
    (copied: loading never writes into the spec's own values)."""
    if spec.scenario_file:
        try:
            content = Path(spec.scenario_file).read_bytes()
        except OSError as e:
            raise InputChangedError(
                f"scenario: cannot read {spec.scenario_file} "
                f"({e.strerror})") from None
        if hashlib.sha256(content).hexdigest()[:16] != spec.scenario_sha:
            raise InputChangedError(
                f"scenario: {spec.scenario_file} changed since the sweep "
                f"was checked; rerun the sweep")
    tree = {}
    for name, value in values.items():
        _set_dotted(tree, name, copy.deepcopy(value))
    text = yaml.safe_dump(merged(spec.overrides, tree))
    key = (spec.scenario, spec.scenario_sha, text, spec.allow_long)
    scenario = _LOADED.get(key)
    if scenario is None:
        if spec.scenario.endswith((".yaml", ".yml")):
            scenario = load_scenario(filename=spec.scenario, text=text,
                                     allow_long=spec.allow_long)
        else:
            scenario = load_scenario(name=spec.scenario, text=text,
                                     allow_long=spec.allow_long)
        if spec.scenario_sha:  # the file's content is part of the key
            if len(_LOADED) >= 256:
                _LOADED.pop(next(iter(_LOADED)))
            _LOADED[key] = scenario
    return copy.deepcopy(scenario)


# (scenario, its content's hash, the YAML over it, allow_long) -> Scenario:
# the checks of a spec (and of an experiment's cells) load the same
# scenarios again; the loader parses the scenario file each time.
_LOADED = {}


# --------------------------------------------------------------------------
# one sample (runs in a worker)

_DIAGRAMS = {}  # worker-local: diagram key -> ClosedLoop
_MAX_DIAGRAMS = 4


def _diagram_key(scenario):
    """What a built diagram depends on: the scenario without the
    CONTEXT_FIELDS, except the seed when the build draws from it
    (``diagram.build_draws_from_seed``)."""
    from pydrake.common.yaml import yaml_dump_typed

    from drake_vio.diagram import build_draws_from_seed
    neutral = copy.deepcopy(scenario)
    if not build_draws_from_seed(scenario):
        neutral.seed = 0
    for name in CONTEXT_FIELDS:
        if name != "seed":
            section, field = name.split(".")
            part = getattr(neutral, section)
            setattr(part, field, [0.0] * len(getattr(part, field)))
    return yaml_dump_typed(neutral)


def _handles_for(scenario):
    """A built ClosedLoop for ``scenario``, its diagram reused across
    samples that differ only in CONTEXT_FIELDS (``simulate`` sets those in
    the context; ``q0``, which ``arm.initial_joint_offset_deg`` moves, is
    the scenario's own: a copy of the cached loop with it)."""
    from drake_vio.diagram import build_closed_loop, start_configuration
    key = _diagram_key(scenario)
    handles = _DIAGRAMS.get(key)
    if handles is None:
        if len(_DIAGRAMS) >= _MAX_DIAGRAMS:
            _DIAGRAMS.pop(next(iter(_DIAGRAMS)))
        handles = _DIAGRAMS[key] = build_closed_loop(scenario)
    return replace(handles, q0=start_configuration(
        scenario, handles.plant, handles.arm, handles.trajectory))


def flatten(tree, prefix=""):
    """Nested metrics → {dotted name: scalar}; fixed lists of numbers get
    .0, .1, … and variable-length lists (jump times, the modes, warnings)
    are left out, except warnings, joined."""
    out = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        elif key == "warnings":
            out[name] = "; ".join(value)
        elif isinstance(value, list):
            if (key.endswith("_times_s") or key == "engagement_times_s"
                    or key == "modes_hz"):  # as many as the free joints
                continue
            for i, item in enumerate(value):
                if isinstance(item, (int, float)) or item is None:
                    out[f"{name}.{i}"] = item
        else:
            out[name] = value
    return out


def succeeded(row, success):
    """Status ok and every bound met (a null value fails its bound)."""
    if row.get("status") != "ok":
        return False
    for name, bound in success.items():
        value = row.get(name)
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return False
        if "max" in bound and not value <= bound["max"]:
            return False
        if "min" in bound and not value >= bound["min"]:
            return False
    return True


def run_sample(spec, index, reuse=True):
    """The row of sample ``index``; never raises (an exception becomes a
    row with status ``error``)."""
    start = time.perf_counter()
    row = {"index": index}
    values = sample_values(spec, index)
    for name, value in values.items():
        if isinstance(value, list):
            for i, item in enumerate(value):
                row[f"{name}.{i}"] = item
        else:
            row[name] = value
    try:
        from drake_vio.simulate import measure, simulate
        if spec.code and spec.code != code_version():
            raise RuntimeError(f"this worker runs other drake-vio code "
                               f"({code_version()}) than the sweep's "
                               f"({spec.code})")
        scenario = sample_scenario(spec, index)
        handles = _handles_for(scenario) if reuse else None
        handles, data, wall, status = simulate(
            scenario, progress=False, handles=handles)
        result = measure(scenario, handles, data, wall, status)[1]
        row.update(flatten(result))
        row["status"], row["reason"] = result["status"], result["reason"]
        if result.get("non_finite"):  # null in the row, and why
            row["non_finite"] = "; ".join(result["non_finite"])
    # A failure is a row, never a crash: pydrake raises Drake's
    # assertions as SystemExit, which is not an Exception.
    except (Exception, SystemExit) as error:
        row["status"] = "error"
        row["reason"] = f"{type(error).__name__}: {one_line(error)}"
        if isinstance(error, (SystemExit, ArithmeticError,
                              np.linalg.LinAlgError)):  # numerical
            from drake_vio.run_status import status_of_exception
            status = status_of_exception(error, None)
            row["status"], row["reason"] = status.status, status.reason
        if isinstance(error, InputChangedError):
            row["input_changed"] = True  # rerun once the input is back
    row, names = json_ready(row)
    if names:
        row["non_finite"] = "; ".join(
            [row["non_finite"]] * ("non_finite" in row) + names)
    row["success"] = succeeded(row, spec.success)
    row["sample_wall_s"] = time.perf_counter() - start
    return row


def _worker_run(spec_data, index):
    spec = SweepSpec(**spec_data)
    return run_sample(spec, index)


# --------------------------------------------------------------------------
# executors


def worker_count(jobs):
    """``jobs``, or the machine's cores when it is None (or 0)."""
    return jobs or os.cpu_count() or 1


def check_jobs(jobs, oversubscribe=False, name="--jobs"):
    """``jobs`` checked against the cores: at most ``os.cpu_count()``, or
    ``OVERSUBSCRIBE`` times that with ``oversubscribe`` (each worker is a
    process of about 180 MB)."""
    cores = os.cpu_count() or 1
    limit = cores * (OVERSUBSCRIBE if oversubscribe else 1)
    if jobs is not None and jobs > limit:
        if oversubscribe:
            raise SpecError(f"{name}: {jobs} is more than {OVERSUBSCRIBE} "
                            f"workers per core ({limit} on {cores} cores)")
        raise SpecError(f"{name}: {jobs} workers on {cores} cores (each a "
                        f"process of ~180 MB; more than the cores only "
                        f"share them); pass --oversubscribe to allow up to "
                        f"{limit * OVERSUBSCRIBE}")
    return worker_count(jobs)


@contextlib.contextmanager
def signals_deferred():
    """SIGINT, SIGTERM and SIGHUP are noted, not raised, inside: a second
    Ctrl-C cannot interrupt the clean-up of the first (main thread only;
    elsewhere a no-op)."""
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            previous[signum] = signal.signal(signum,
                                             lambda *_: None)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _watch_parent(parent):
    """Exits this worker when its parent process is gone (``kill -9`` of
    the sweep: it is then reparented)."""
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _worker_init(parent):
    """A pool worker: Ctrl-C in a terminal reaches every process of the
    group, but the parent ends the workers (``stop_pool``), so a worker
    ignores SIGINT; and it exits when the parent dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True,
                     name="drake-vio-parent-watch").start()


def process_pool(jobs=None):
    """The local executor: ``worker_count(jobs)`` spawned worker processes
    (each keeps its imports and built diagrams while the pool lives; each
    ignores Ctrl-C and exits when this process dies)."""
    return ProcessPoolExecutor(max_workers=worker_count(jobs),
                               mp_context=get_context("spawn"),
                               initializer=_worker_init,
                               initargs=(os.getpid(),))


def stop_pool(pool, grace_s=2.0):
    """Ends the workers of ``pool`` now, whatever they run: the queued
    samples are cancelled, each worker gets SIGTERM, then SIGKILL after
    ``grace_s``. Signals are deferred meanwhile."""
    with signals_deferred():
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            with contextlib.suppress(OSError, ValueError):
                process.terminate()
        deadline = time.monotonic() + grace_s
        for process in processes:
            with contextlib.suppress(OSError, ValueError, AssertionError):
                process.join(max(0.0, deadline - time.monotonic()))
        for process in processes:
            with contextlib.suppress(OSError, ValueError, AssertionError):
                if process.is_alive():
                    process.kill()
                    process.join(1.0)


def _local_rows(spec, indices, jobs, pool=None):
    """The rows of ``indices`` from ``pool``, or from a pool of ``jobs``
    workers made for this sweep alone. At most 2 × jobs samples are queued
    at a time (a huge sweep does not queue every sample up front). On an
    interruption (or when the caller closes this generator early) the
    workers are ended at once."""
    own = pool is None
    pool = process_pool(jobs) if own else pool
    data = spec.__dict__
    indices = iter(indices)
    pending = set()
    try:
        while True:
            while len(pending) < 2 * jobs:
                index = next(indices, None)
                if index is None:
                    break
                pending.add(pool.submit(_worker_run, data, index))
            if not pending:
                break
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield future.result()
    except BaseException:
        stop_pool(pool)
        raise
    if own:
        pool.shutdown()


def _dask_rows(spec, indices, jobs, scheduler):
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SpecError("--scheduler needs Dask: pip install -e "
                        "'.[cluster]'") from None
    cluster = client = None
    data = spec.__dict__
    indices = iter(indices)
    try:
        if scheduler == "local":
            # The workers start with SIGINT ignored (it survives exec):
            # a Ctrl-C in the terminal reaches them too, and this process
            # ends them.
            import logging
            with _sigint_ignored():
                cluster = LocalCluster(n_workers=jobs, threads_per_worker=1,
                                       processes=True,
                                       dashboard_address=None,
                                       silence_logs=logging.ERROR)
            client = Client(cluster)
        else:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as e:
                raise SpecError(f"--scheduler: cannot reach the Dask "
                                f"scheduler at {scheduler} ({e})") from None
        window = 2 * max(jobs, len(client.scheduler_info()["workers"]))
        first = [client.submit(_worker_run, data, i, pure=False)
                 for i in _take(indices, window)]
        stream = as_completed(first)
        for future in stream:
            yield future.result()
            for i in _take(indices, 1):
                stream.add(client.submit(_worker_run, data, i, pure=False))
    except BaseException:
        with signals_deferred():
            _quiet_dask()
            _kill_dask_workers(cluster)
            _close_dask(client, cluster)
        raise
    _close_dask(client, cluster)


def _take(iterator, count):
    for _ in range(count):
        item = next(iterator, None)
        if item is None:
            return
        yield item


@contextlib.contextmanager
def _sigint_ignored():
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _quiet_dask():
    """Dask logs every closed connection of an interrupted cluster with
    its traceback: after an interruption, only critical messages."""
    import logging
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def _kill_dask_workers(cluster):
    """Ends the worker processes of a LocalCluster now (its own close
    waits for the running samples)."""
    for nanny in list(getattr(cluster, "workers", {}).values()):
        pid = getattr(nanny, "pid", None)
        if pid:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def _close_dask(client, cluster):
    for thing in (client, cluster):
        if thing is not None:
            with contextlib.suppress(Exception):
                thing.close()


# --------------------------------------------------------------------------
# the table


def wilson_interval(successes, n, z=1.959963984540054):
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return [0.0, 1.0]
    p = successes / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    # The interval holds p; rounding can put an end a few ulp past it
    # (at p = 1, centre + half < 1 for some n).
    return [min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half))]


_WORST_BY = ("observer.attitude_converged_s", "observer.position_converged_s",
             "torque.peak_demand_fraction", "joints.peak_speed_fraction",
             "tracking.rms_position_error_m",
             "tracking.engaged_estimation_error_deg",
             "tracking.engaged_estimation_error_m")


def summarize(spec, rows, wall_s, jobs, executor):
    """summary.json's content."""
    n = len(rows)
    ok = sum(bool(r["success"]) for r in rows)
    numeric = sorted({k for r in rows for k, v in r.items()
                      if isinstance(v, (int, float))
                      and not isinstance(v, bool) and k != "index"})
    quantiles = {}
    for key in numeric:
        values = np.array([r[key] for r in rows
                           if isinstance(r.get(key), (int, float))
                           and r.get(key) is not None], dtype=float)
        values = values[np.isfinite(values)]
        if values.size:
            quantiles[key] = dict(zip(
                ("0", "0.5", "0.9", "0.99", "1"),
                (float(x) for x in np.quantile(values, [0, .5, .9, .99, 1])),
                strict=True))
    failed = [r["index"] for r in rows if not r["success"]]
    worst_by = {}
    for key in _WORST_BY:
        ranked = sorted(
            (r for r in rows if r.get(key) is not None),
            key=lambda r, key=key: -float(r[key]))
        never = [r["index"] for r in rows
                 if r.get(key) is None and r["status"] == "ok"
                 and key.endswith("_s")]
        worst_by[key] = (never + [r["index"] for r in ranked])[:5]
    statuses = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    simulated = sum(r.get("wall_time_s") or 0.0 for r in rows)
    per_sample = sum(r["sample_wall_s"] for r in rows)
    return {
        "spec": spec.source,
        "scenario": spec.scenario,
        "samples": n,
        "succeeded": ok,
        "success_rate": ok / n if n else 0.0,
        "success_rate_wilson95": wilson_interval(ok, n),
        "statuses": statuses,
        "errors": statuses.get("error", 0),
        "failed_indices": failed,
        "worst_indices": (failed + worst_by[
            "tracking.rms_position_error_m"])[:10],
        "worst_by": worst_by,
        "quantiles": quantiles,
        "executor": executor,
        "jobs": jobs,
        "wall_time_s": wall_s,
        "samples_per_s": n / wall_s if wall_s > 0 else None,
        "per_sample_overhead_fraction": (1.0 - simulated / per_sample
                                         if per_sample > 0 else None),
    }


def _columns(spec, rows):
    varied = [k for k in rows[0] if any(k == name or k.startswith(name + ".")
                                        for name in spec.vary)]
    first = ["index", "status", "reason", "success"] + varied + [
        "observer.initial_attitude_error_deg", "wall_time_s",
        "sample_wall_s"]
    rest = sorted({k for r in rows for k in r} - set(first))
    return first + rest


def write_table(spec, rows, out, summary):
    """runs.csv, summary.json, summary.png and samples/<i>.yaml of the
    failed samples, each file replaced whole."""
    rows = sorted(rows, key=lambda r: r["index"])
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=_columns(spec, rows),
                            extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
    samples = out / "samples"
    samples.mkdir(exist_ok=True)
    for r in rows:
        if not r["success"]:
            try:
                text = dump_scenario(sample_scenario(spec, r["index"]))
            except ValueError as e:
                text = f"# sample {r['index']} does not load: {e}\n"
            write_atomic(samples / f"{r['index']}.yaml", text)
    from drake_vio.report.figures import sweep_figure
    temporary = out / f".summary.png.tmp-{os.getpid()}.png"
    sweep_figure(rows, summary, temporary)
    os.replace(temporary, out / "summary.png")
    write_atomic(out / "summary.json", strict_dumps(summary, indent=2))
    write_atomic(out / "runs.csv", buffer.getvalue())


def _progress(done, total, failed, started, file=sys.stderr):
    elapsed = time.perf_counter() - started
    eta = elapsed / done * (total - done) if done else float("nan")
    eta_text = ("?" if math.isnan(eta)
                else f"{int(eta // 60)}m{int(eta % 60):02d}s")
    print(f"  sweep: {done}/{total} done, {failed} failed, ETA {eta_text}",
          file=file, flush=True)


class FolderLock:
    """An exclusive lock on ``folder`` (``folder/.drake-vio.lock``, held
    with ``fcntl.flock``: the kernel releases it when the process ends,
    even by ``kill -9``). The file records the holder (pid, host, start
    time) for the refusal's one line. ``folder`` is made if missing; on
    release the lock file goes, and the folder too when this lock made it
    and it is left empty (an interruption before any row)."""

    def __init__(self, folder, what="sweep"):
        self.folder = Path(folder)
        self.what = what
        self.path = self.folder / LOCK_NAME
        self._fd = None
        self._made = False

    def __enter__(self):
        self._made = not self.folder.exists()
        self.folder.mkdir(parents=True, exist_ok=True)
        for _ in range(20):
            try:  # never through a symbolic link (it would clobber its
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT  # target)
                             | os.O_NOFOLLOW, 0o644)
            except OSError as e:
                if self.path.is_symlink():
                    raise SpecError(
                        f"--out: {self.path} is a symbolic link; remove it "
                        f"(a lock is never opened through one)") from None
                raise SpecError(f"--out: cannot open {self.path} "
                                f"({e.strerror})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 4096).decode("utf-8", "replace")
                os.close(fd)
                raise SpecError(self._refusal(holder)) from None
            try:  # the file may have been removed by its last holder
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        else:
            raise SpecError(f"--out: cannot lock {self.path}")
        self._fd = fd
        holder = {"pid": os.getpid(), "host": socket.gethostname(),
                  "started": time.strftime("%Y-%m-%d %H:%M:%S"),
                  "what": self.what}
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(holder).encode())
        return self

    def _refusal(self, text):
        try:
            holder = json.loads(text)
            who = (f"{holder['what']}, pid {holder['pid']} on "
                   f"{holder['host']}, started {holder['started']}")
        except (ValueError, KeyError, TypeError):
            who = "a process that is starting"
        return (f"--out: {self.folder} is in use by another drake-vio "
                f"{who}; wait for it to end or choose another folder")

    def __exit__(self, *exc):
        with signals_deferred():
            with contextlib.suppress(OSError):
                os.unlink(self.path)
            os.close(self._fd)
            self._fd = None
            if self._made:
                with contextlib.suppress(OSError):
                    self.folder.rmdir()  # only when empty
        return False


def read_state(rows_dir):
    """The state.json of a rows folder, {} when there is none."""
    try:
        return json.loads((Path(rows_dir) / "state.json").read_text())
    except (OSError, ValueError):
        return {}


_STATE_WORDS = {
    "spec": "the spec differs (its draws in their order, overrides, seed "
            "or success bounds)",
    "scenario": "the scenario's content differs (the file was edited, or "
                "another one is named)",
    "code": "the code differs (drake-vio or Drake changed since those rows "
            "were run)",
}


def check_state(spec, rows_dir):
    """Refuses (SpecError, one line) a rows folder of another sweep,
    saying which part of the state differs."""
    rows_dir = Path(rows_dir)
    marker = rows_dir / "spec.txt"
    if not marker.exists():
        return
    state = read_state(rows_dir)
    if not state:
        raise SpecError(f"--out: {rows_dir.parent} holds rows of another "
                        f"sweep spec (without a recorded state: an older "
                        f"drake-vio); choose another folder or remove "
                        f"{rows_dir}")
    ours = spec.state()
    differ = [part for part in ("spec", "scenario", "code")
              if state.get(part) != ours[part]]
    if differ:
        raise SpecError(f"--out: {rows_dir.parent} holds rows of another "
                        f"sweep spec: "
                        f"{'; '.join(_STATE_WORDS[d] for d in differ)}; "
                        f"choose another folder or remove {rows_dir}")


def kept_rows(folder):
    """How many finished rows ``folder`` (a sweep's --out) keeps."""
    count = 0
    for path in (Path(folder) / "rows").glob("*.json"):
        if path.name == "state.json":
            continue
        try:
            json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        count += 1
    return count


def run_sweep(spec, out, jobs=None, scheduler=None, progress=True,
              progress_every=None, pool=None):
    """Runs the samples not yet done in ``out``/rows and writes the table;
    returns the summary. ``pool``: a ``process_pool`` to run them on (kept
    open: ``drake-vio compare`` runs all its cells on one, so its workers
    start and import once); None = one made for this sweep (local runs
    only). ``out`` is locked while it runs (``FolderLock``); a folder
    holding rows of another state is refused (``check_state``)."""
    out = Path(out)
    jobs = max(1, min(worker_count(jobs), spec.samples))
    with FolderLock(out, "sweep"):
        return _run_locked(spec, out, jobs, scheduler, progress,
                           progress_every, pool)


def _run_locked(spec, out, jobs, scheduler, progress, progress_every, pool):
    rows_dir = out / "rows"
    marker = rows_dir / "spec.txt"
    digest = spec.digest()
    check_state(spec, rows_dir)
    rows = {}
    for path in rows_dir.glob("*.json"):
        try:
            row = json.loads(path.read_text())
        except (OSError, ValueError):
            continue  # a half-written row from an interruption: rerun it
        if isinstance(row, dict) and isinstance(row.get("index"), int) \
                and 0 <= row["index"] < spec.samples \
                and not row.get("input_changed"):  # else: run it again
            rows[row["index"]] = row
    todo_count = spec.samples - len(rows)
    todo = (i for i in range(spec.samples) if i not in rows)
    started = time.perf_counter()
    executor = "local" if scheduler is None else f"dask:{scheduler}"
    stream = (_local_rows(spec, todo, jobs, pool) if scheduler is None
              else _dask_rows(spec, todo, jobs, scheduler))
    every = progress_every or max(1, spec.samples // 50)
    failed = sum(not r["success"] for r in rows.values())
    done_now = 0
    try:
        for row in stream:
            if not marker.exists():  # the first row: nothing written before
                rows_dir.mkdir(parents=True, exist_ok=True)
                write_atomic(rows_dir / "state.json", strict_dumps(
                    {**spec.state(), "digest": digest,
                     "scenario_file": spec.scenario_file,
                     "spec_source": spec.source}, indent=2))
                write_atomic(marker, digest + "\n")
            write_atomic(rows_dir / f"{row['index']}.json",
                          strict_dumps(row))
            rows[row["index"]] = row
            failed += not row["success"]
            done_now += 1
            if progress and (done_now % every == 0
                             or len(rows) == spec.samples):
                _progress(len(rows), spec.samples, failed, started)
    finally:
        stream.close()  # an interruption ends the workers now
    wall = time.perf_counter() - started
    ordered = [rows[i] for i in range(spec.samples)]
    summary = summarize(spec, ordered, wall, jobs, executor)
    summary["resumed_samples"] = spec.samples - todo_count
    write_table(spec, ordered, out, summary)
    return summary
