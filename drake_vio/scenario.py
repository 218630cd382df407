"""Scenarios: the dataclass schema, YAML loading and validation.

A scenario is loaded with Drake's ``yaml_load_typed`` into ``Scenario``
(which nests Drake's own ``SimulatorConfig``), layered like Drake's
hardware_sim: the built-in defaults, then a file, then ``--scenario-text``
YAML merged over it. Before Drake parses the YAML, ``check_fields`` walks it
against the schema so that an unknown field or a wrong type is reported
with its full name (``controller.k_d``) in one line.

Fields that moved are still read under their old spelling
(``MOVED_FIELDS``: the wiring switches and calibration errors that moved
from the blocks' sections to ``loop``, drake_vio/loop.py), checked and
named in messages as they were written (docs/reliability.md, "Bounds").
"""

import dataclasses
import os
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from drake_vio.actuation.config import ActuationConfig
from drake_vio.arm import MODELS_DIR, PayloadConfig
from drake_vio.controller.system import ControllerConfig
from drake_vio.jib import FlexibilityConfig
from drake_vio.landmarks import DEFAULT_LANDMARKS_W, validate_landmarks
from drake_vio.loop import LoopConfig
from drake_vio.observer.system import ObserverConfig
from drake_vio.run_status import FailureConfig, LimitsConfig
from drake_vio.sensors.encoders import EncoderConfig
from drake_vio.sensors.imu import ImuConfig
from drake_vio.sensors.rendered import (
    require_detectable,
    require_tag_ids,
    scene_range_m,
)
from drake_vio.sensors.stereo import StereoConfig
from drake_vio.trajectory import SquareConfig, square_corners
from drake_vio.validation import (
    require_finite,
    require_positive,
    require_shape,
    scenario_errors,
)

SCENARIO_DIR = MODELS_DIR / "scenarios"
# Bounds that keep a run from hanging (docs/reliability.md).
MAX_RATE_HZ = 10_000.0
MIN_PERIOD_S = 1e-4
MAX_DURATION_S = 3600.0
# The log period's upper bound: the monitor's and the metrics' resolution
# (a settle time, a lost-landmark span) is the log's [A].
MAX_LOG_PERIOD_S = 0.1
# simulator.target_realtime_rate: 0 (as fast as it goes) or within these;
# the slowest stays 5x above the watchdog's default rate (1 %) [A].
REALTIME_RATE_RANGE = (0.05, 1000.0)


@dataclass
class ArmScenario:
    """The arm's start: ``initial_joint_offset_deg`` (6 numbers) is added
    to the IK solution of the path's first pose (zeros = start on the
    path). ``flexibility``: the jib's compliant joint (docs/arm.md §5),
    off by default. ``payload``: a load at the tool (docs/arm.md §6), none
    by default."""

    initial_joint_offset_deg: list[float] = field(
        default_factory=lambda: [0.0] * 6)
    flexibility: FlexibilityConfig = field(default_factory=FlexibilityConfig)
    payload: PayloadConfig = field(default_factory=PayloadConfig)


@dataclass
class Scenario:
    """Everything one closed-loop run needs."""

    duration: float = 24.0
    seed: int = 0
    log_period_s: float = 0.01
    landmarks: list[list[float]] = field(
        default_factory=lambda: DEFAULT_LANDMARKS_W.tolist())
    trajectory: SquareConfig = field(default_factory=SquareConfig)
    # The defaults are the paper scenario's (models/scenarios/paper.yaml):
    # ideal, continuous sensors, so that a file with only a few fields is
    # a consistent scenario.
    imu: ImuConfig = field(default_factory=lambda: ImuConfig(ideal=True))
    stereo: StereoConfig = field(
        default_factory=lambda: StereoConfig(ideal=True, rate_hz=0.0))
    encoders: EncoderConfig = field(
        default_factory=lambda: EncoderConfig(ideal=True))
    # The blocks' own configs, as they are (their defaults are the paper
    # scenario's too).
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    arm: ArmScenario = field(default_factory=ArmScenario)
    # How the torque demand reaches the joints (docs/hydraulics.md):
    # ideal torque (the default) or valves and cylinders.
    actuation: ActuationConfig = field(default_factory=ActuationConfig)
    failure: FailureConfig = field(default_factory=FailureConfig)
    # When a run that reached its end still fails: joint speed or torque
    # demand beyond its limit (run_status.LimitsConfig).
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    # The loop's wiring: which estimator and controller, the feedback, the
    # forms of the hybrid blocks, the calibration errors (drake_vio.loop).
    loop: LoopConfig = field(default_factory=LoopConfig)
    simulator: SimulatorConfig = field(
        default_factory=lambda: SimulatorConfig(
            integration_scheme="runge_kutta2", max_step_size=0.01,
            use_error_control=False, accuracy=1e-4))

    def validate(self, allow_long=False):
        """Raises ValueError naming the first bad field (docs/reliability.md
        lists the bounds)."""
        require_positive("duration", self.duration)
        if self.duration > MAX_DURATION_S and not allow_long:
            raise ValueError(
                f"duration must be <= {MAX_DURATION_S:g} s (got "
                f"{self.duration:g}); pass --long for a longer run")
        if (isinstance(self.seed, bool) or not isinstance(self.seed, int)
                or not 0 <= self.seed < 2**32):
            raise ValueError(f"seed must be a whole number in [0, 2^32) "
                             f"(Drake's RandomGenerator), got {self.seed!r}")
        require_positive("log_period_s", self.log_period_s)
        if not MIN_PERIOD_S <= self.log_period_s <= MAX_LOG_PERIOD_S:
            raise ValueError(f"log_period_s must be in [{MIN_PERIOD_S:g}, "
                             f"{MAX_LOG_PERIOD_S:g}] s (got "
                             f"{self.log_period_s:.6g})")
        for name, rate in (("imu.rate_hz", self.imu.rate_hz),
                           ("stereo.rate_hz", self.stereo.rate_hz),
                           ("encoders.rate_hz", self.encoders.rate_hz),
                           ("controller.rate_hz", self.controller.rate_hz),
                           ("controller.startup_check_hz",
                            self.controller.startup_check_hz)):
            if isinstance(rate, (int, float)) and rate > MAX_RATE_HZ:
                raise ValueError(f"{name} must be <= {MAX_RATE_HZ:g} Hz (got "
                                 f"{rate:g})")
        if self.simulator.start_time != 0.0:
            raise ValueError(f"simulator.start_time must be 0 (runs start "
                             f"at t = 0; got {self.simulator.start_time:g})")
        if not self.encoders.ideal and not self.controller.rate_hz > 0:
            raise ValueError(
                "encoders.ideal: false (sampled encoders) needs a sampled "
                "controller: set controller.rate_hz > 0 (e.g. the encoders' "
                "rate) or encoders: {ideal: true}")
        self.actuation.validate()
        self.loop.validate()
        if self.loop.sampled_controller and not self.controller.rate_hz > 0:
            raise ValueError(
                "loop.controller_form: sampled needs a control rate: set "
                "controller.rate_hz > 0, e.g. 1000")
        if self.loop.sampled_observer and (self.imu.ideal
                                           or not self.imu.rate_hz > 0):
            raise ValueError(
                "loop.observer_form: sampled steps at the IMU's rate: it "
                "needs a sampled IMU (imu: {ideal: false, rate_hz: > 0})")
        if (self.loop.calibration.payload_weighed
                and not self.actuation.hydraulic):
            raise ValueError(
                "loop.calibration.payload_weighed weighs the load from the "
                "lift and tilt cylinders' pressures: set actuation.kind: "
                "hydraulic")
        if self.actuation.hydraulic and not self.controller.rate_hz > 0:
            raise ValueError(
                "actuation.kind: hydraulic needs a sampled controller (its "
                "force loop runs at the control rate): set "
                "controller.rate_hz > 0, e.g. 1000")
        validate_landmarks(self.landmarks)
        self.trajectory.validate("trajectory")
        self.imu.validate()
        self.stereo.validate()
        if self.stereo.model == "rendered":
            require_tag_ids(self.landmarks)
            t = self.trajectory
            require_detectable(self.stereo, scene_range_m(
                self.landmarks, square_corners(t.center, t.side, t.plane)))
        self.encoders.validate()
        self.observer.validate("observer")
        self.controller.validate("controller")
        require_shape("arm.initial_joint_offset_deg",
                      self.arm.initial_joint_offset_deg, (6,))
        self.arm.flexibility.validate("arm.flexibility")
        self.arm.payload.validate("arm.payload")
        self.failure.validate()
        self.limits.validate()
        rate = float(require_finite("simulator.target_realtime_rate",
                                    self.simulator.target_realtime_rate))
        low, high = REALTIME_RATE_RANGE
        if rate != 0.0 and not low <= rate <= high:
            raise ValueError(
                f"simulator.target_realtime_rate must be 0 (as fast as it "
                f"goes) or in [{low:g}, {high:g}] (got {rate:.6g})")
        require_positive("simulator.accuracy", self.simulator.accuracy)
        require_positive("simulator.max_step_size",
                         self.simulator.max_step_size)
        return self


def _is_dataclass_type(kind):
    return isinstance(kind, type) and (
        dataclasses.is_dataclass(kind) or hasattr(kind, "__fields__"))


# A dataclass field with this metadata is set by the code, not read from
# YAML: schema_fields (and so check_fields) leaves it out.
RUNTIME = {"yaml": False}


def schema_fields(kind):
    """name → type of a dataclass (its YAML fields: not the RUNTIME ones)
    or a Drake serializable class."""
    if dataclasses.is_dataclass(kind):
        return {f.name: f.type for f in dataclasses.fields(kind)
                if f.metadata.get("yaml", True)}
    return {f.name: f.type for f in kind.__fields__}


def check_fields(data, kind=Scenario, path="", what="scenario field"):
    """Raises ValueError for the first unknown field or wrongly typed value
    of the YAML mapping ``data`` against the schema ``kind``; ``what``
    names a field in the message (``unknown {what} 'a.b'``)."""
    if data is None:
        return
    if not isinstance(data, dict):
        raise ValueError(f"{path.rstrip('.') or 'scenario'} must be a "
                         f"mapping of fields (got {type(data).__name__})")
    fields = schema_fields(kind)
    for key, value in data.items():
        name = f"{path}{key}"
        if key not in fields:
            raise ValueError(
                f"unknown {what} '{name}'; known fields here: "
                f"{', '.join(sorted(fields))}")
        _check_value(value, fields[key], name, what)


def _check_value(value, kind, name, what="scenario field"):
    origin = typing.get_origin(kind)
    if kind is typing.Any:
        return
    if origin in (typing.Union, types.UnionType):  # Optional[...], X | None
        if value is None:
            return
        kinds = [k for k in typing.get_args(kind) if k is not type(None)]
        for other in kinds[1:]:  # str | list[str]: the first that fits
            try:
                return _check_value(value, other, name, what)
            except ValueError:
                pass
        kind = kinds[0]
        origin = typing.get_origin(kind)
    elif value is None:
        raise ValueError(f"{what} '{name}' must not be null; give a "
                         f"value or leave the field out")
    if _is_dataclass_type(kind):
        check_fields(value, kind, name + ".", what)
    elif kind is dict or origin is dict:
        if not isinstance(value, dict):
            raise ValueError(f"{what} '{name}' must be a mapping (got "
                             f"{value!r})")
        entry_kind = (typing.get_args(kind) or (str, typing.Any))[1]
        for key, entry in value.items():  # dict[str, X]: each X
            _check_value(entry, entry_kind, f"{name}.{key}", what)
    elif origin is list:
        if not isinstance(value, list):
            raise ValueError(f"{what} '{name}' must be a list (got "
                             f"{value!r})")
        (item,) = typing.get_args(kind)
        for i, entry in enumerate(value):
            _check_value(entry, item, f"{name}[{i}]", what)
    elif kind is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{what} '{name}' must be true or false "
                             f"(got {value!r})")
    elif kind in (float, int):
        if isinstance(value, str):  # YAML 1.1 reads 1e-6 as text
            if kind is int:
                raise ValueError(f"{what} '{name}' must be a whole "
                                 f"number, digits only (got {value!r})")
            try:
                value = float(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{what} '{name}' must be a number (got "
                             f"{value!r})")
        if kind is int and not isinstance(value, int):
            raise ValueError(f"{what} '{name}' must be a whole "
                             f"number (got {value!r})")
    elif kind is str and not isinstance(value, str):
        raise ValueError(f"{what} '{name}' must be text (got "
                         f"{value!r})")


# Size limits of YAML input (docs/reliability.md, "Size limits") [A]: far
# above any scenario or spec (the largest shipped is ~4 kB, ~300 values).
MAX_YAML_BYTES = 1_000_000
MAX_YAML_VALUES = 100_000
"""Values a document may expand to, every alias counted as often as it is
used (an alias bomb of a few hundred bytes expands to billions)."""
MAX_TEXT_CHARS = 10_000
"""The longest text value (a name, a path)."""


def _check_size(node):
    """Raises ValueError when the composed YAML ``node`` expands to more
    than MAX_YAML_VALUES values or holds a text longer than MAX_TEXT_CHARS
    (aliases walked, within the budget, without building anything)."""
    budget = MAX_YAML_VALUES
    stack = [node]
    while stack:
        item = stack.pop()
        budget -= 1
        if budget < 0:
            raise ValueError(
                f"the YAML expands to more than {MAX_YAML_VALUES} values "
                f"(YAML aliases count each time they are used); write it "
                f"out plainly")
        if isinstance(item, yaml.ScalarNode):
            if len(item.value) > MAX_TEXT_CHARS:
                raise ValueError(
                    f"a value of {len(item.value)} characters at "
                    f"line {item.start_mark.line + 1} (at most "
                    f"{MAX_TEXT_CHARS})")
        elif isinstance(item, yaml.SequenceNode):
            stack.extend(item.value)
        elif isinstance(item, yaml.MappingNode):
            for key, value in item.value:
                stack.extend((key, value))


class _UniqueKeyLoader(yaml.SafeLoader):
    """A SafeLoader that rejects a key given twice in one mapping (plain
    YAML keeps the last one silently); merge keys (``<<: *base``) merge
    as YAML says, the mapping's own keys winning."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise ValueError(
                    f"the key '{key}' is given twice (line "
                    f"{key_node.start_mark.line + 1}); keep one")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def load_yaml(text, source):
    """``text`` parsed as YAML (duplicate keys rejected, the size limits
    checked before anything is built); ValueError with one line naming
    ``source`` otherwise."""
    if len(text) > MAX_YAML_BYTES:
        raise ValueError(f"{source}: {len(text)} characters of YAML (at "
                         f"most {MAX_YAML_BYTES})")
    loader = _UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_size(node)
        return loader.construct_document(node)
    except ValueError as e:
        raise ValueError(f"{source}: {e}") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ValueError(f"{source} is not valid YAML{where}: "
                         f"{getattr(e, 'problem', e)}") from None
    except RecursionError:
        raise ValueError(f"{source}: nested too deeply") from None
    finally:
        loader.dispose()


def read_text_file(path, name="--scenario"):
    """The UTF-8 text of the regular file ``path`` (a FIFO, a device or
    a folder is refused before reading; at most MAX_YAML_BYTES)."""
    import stat
    try:
        mode = os.stat(path).st_mode
    except OSError as e:
        raise ValueError(f"{name}: cannot read {path}: {e.strerror}") from None
    if not stat.S_ISREG(mode):
        raise ValueError(f"{name}: {path} is not a regular file")
    try:
        with open(path, "rb") as f:
            content = f.read(MAX_YAML_BYTES + 1)
    except OSError as e:
        raise ValueError(f"{name}: cannot read {path}: {e.strerror}") from None
    if len(content) > MAX_YAML_BYTES:
        raise ValueError(f"{name}: {path} is larger than {MAX_YAML_BYTES} "
                         f"bytes")
    try:
        return content.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{name}: {path} is not a text (UTF-8) YAML "
                         f"file") from None


# Fields that moved, by their old spelling (a path in the YAML) → their
# place now, in the order they are moved. They are still read wherever a
# scenario's YAML is (a scenario file, --scenario-text, and the overrides,
# methods and draws of sweep specs and experiments, which reach the loader
# as YAML text); giving a field in both spellings is an error. The wiring
# switches and the calibration errors moved from the blocks' sections to
# ``loop`` (drake_vio/loop.py); ``observer.hybrid`` (older than
# ``observer.kind``) is read by ``_translate_observer_hybrid``.
MOVED_FIELDS = {
    ("controller", "model_errors"): ("loop", "calibration", "model_errors"),
    ("controller", "mass_error"): ("loop", "calibration", "model_errors",
                                   "mass_error"),
    ("controller", "friction_error"): ("loop", "calibration",
                                       "model_errors", "friction_error"),
    ("controller", "law"): ("loop", "controller_law"),
    ("controller", "feedback"): ("loop", "feedback"),
    ("observer", "kind"): ("loop", "estimator"),
    ("observer", "extrinsic_error"): ("loop", "calibration",
                                      "extrinsic_error"),
    ("observer", "landmark_map_error_m"): ("loop", "calibration",
                                           "landmark_map_error_m"),
}


def field_type(path, kind=None):
    """The schema type of the field at ``path`` (names from the scenario
    down: ``("loop", "calibration")``)."""
    kind = Scenario if kind is None else kind
    for name in path:
        kind = schema_fields(kind)[name]
    return kind


def _spelling(written, path):
    """How the field at ``path`` was written: its old spelling when it (or
    a mapping around it) moved (``written``: new dotted name → old)."""
    for i in range(len(path), 0, -1):
        name = ".".join(path[:i])
        if name in written:
            return ".".join([written[name], *path[i:]])
    return ".".join(path)


def _put(node, path, depth, value, old, written, source):
    """Puts ``value`` (written at the dotted ``old``) at ``path[depth:]``
    below ``node``: into a mapping given there in the new spelling, field
    by field; a field given in both spellings is an error."""
    key = path[depth]
    name = ".".join(path[:depth + 1])
    if depth < len(path) - 1:
        child = node.setdefault(key, {})
        if child is None:
            child = node[key] = {}
        if not isinstance(child, dict):
            raise ValueError(f"{source}: {_spelling(written, path[:depth + 1])}"
                             f" must be a mapping of fields")
        return _put(child, path, depth + 1, value, old, written, source)
    if key not in node:
        node[key] = value
        written[name] = old
        return
    if isinstance(node[key], dict) and isinstance(value, dict):
        for sub, entry in value.items():
            _put(node[key], (*path, sub), depth + 1, entry, f"{old}.{sub}",
                 written, source)
        return
    raise ValueError(f"{source}: give {_spelling(written, path)} or its old "
                     f"spelling {old}, not both")


def _move_old_fields(data, source, written):
    """Moves the old spellings of ``MOVED_FIELDS`` in the parsed YAML
    ``data`` to their new place, each checked against its new field's
    type under the name it was written as; records in ``written`` (new
    dotted name → old) what moved."""
    if not isinstance(data, dict):
        return
    for old, new in MOVED_FIELDS.items():
        node = data.get(old[0])
        if not isinstance(node, dict) or old[1] not in node:
            continue
        value = node.pop(old[1])
        name = ".".join(old)
        _check_value(value, field_type(new), name)
        _put(data, new, 0, value, name, written, source)


def _translate_observer_hybrid(data, source, written):
    """The old spelling ``observer.hybrid: true | false`` reads as
    ``loop.estimator: hybrid | flow_only``."""
    node = data.get("observer") if isinstance(data, dict) else None
    if not isinstance(node, dict) or "hybrid" not in node:
        return
    if "kind" in node:
        raise ValueError(f"{source}: give observer.kind or its old spelling "
                         f"observer.hybrid, not both")
    value = node.pop("hybrid")
    if not isinstance(value, bool):
        raise ValueError(f"{source}: 'observer.hybrid' must be true or false "
                         f"(got {value!r}); it is now loop.estimator: hybrid "
                         f"| flow_only | invariant_ekf")
    _put(data, ("loop", "estimator"), 0, "hybrid" if value else "flow_only",
         "observer.hybrid", written, source)


def _check_moved(data, written):
    """The values that moved, checked by the loop section's own rules
    (``LoopConfig.validate``, whose messages start with the field's name)
    under the names they were written as."""
    loop = yaml_load_typed(schema=LoopConfig, data=yaml.safe_dump(
        data["loop"]), defaults=LoopConfig())
    try:
        loop.validate()
    except ValueError as e:
        name, _, rest = str(e).partition(" ")
        raise ValueError(f"{_spelling(written, tuple(name.split('.')))} "
                         f"{rest}") from None


def _parse(text, source):
    """(the YAML text for Drake's loader, the parsed data): checked field by
    field, with old spellings moved to their new place."""
    data = load_yaml(text, source)
    written = {}
    _translate_observer_hybrid(data, source, written)
    _move_old_fields(data, source, written)
    if written:
        text = yaml.safe_dump(data, sort_keys=False)
    check_fields(data)
    _check_huge_integers(data)
    if written:
        _check_moved(data, written)
    return text, data


def _check_huge_integers(node, path=""):
    """Raises ValueError naming the first integer too large for a float
    (10**400 is an int to YAML; Drake's loader overflows converting it)."""
    if isinstance(node, dict):
        for key, value in node.items():
            _check_huge_integers(value, f"{path}{key}.")
    elif isinstance(node, list):
        for i, value in enumerate(node):
            _check_huge_integers(value, f"{path}{i}.")
    elif (isinstance(node, int) and not isinstance(node, bool)
          and abs(node) > 1.7e308):
        raise ValueError(f"{path.rstrip('.')} is too large (an integer of "
                         f"{len(str(abs(node)))} digits)")


def scenario_file(name):
    """The built-in scenario file of ``name`` (paper, realistic, …): only
    the names listed in models/scenarios/."""
    known = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
    path = SCENARIO_DIR / f"{name}.yaml"
    if name not in known:
        raise ValueError(f"--scenario-name: no built-in scenario {name!r}; "
                         f"choose one of {', '.join(known)}")
    return path


def load_scenario(filename=None, name=None, text=None, allow_long=False):
    """Loads the defaults, then ``filename`` (or the built-in scenario
    ``name``; ``paper`` if neither), then ``text`` merged over it
    (``allow_long``: a duration over the 1 h bound is allowed).

    Raises:
        ScenarioError: one line naming the file, field or value at fault.
    """
    with scenario_errors():
        return _load_scenario(filename, name, text, allow_long)


def _load_scenario(filename, name, text, allow_long):
    if filename is not None and name is not None:
        raise ValueError("give either --scenario or --scenario-name, not "
                         "both")
    path = Path(filename) if filename is not None else scenario_file(
        name or "paper")
    content = read_text_file(path)
    if "\x00" in content:
        raise ValueError(f"--scenario: {path} is not a text YAML file")
    scenario = Scenario()
    for source, data in ((str(path), content),
                         ("--scenario-text", text)):
        if data is None:
            continue
        data, parsed = _parse(data, source)
        if parsed is None:
            continue
        try:
            scenario = yaml_load_typed(schema=Scenario, data=data,
                                       defaults=scenario)
        except (RuntimeError, ValueError, TypeError, OverflowError) as e:
            # (OverflowError: an integer too large for a float field)
            raise ValueError(f"{source}: {str(e).splitlines()[0]}") from None
    return scenario.validate(allow_long=allow_long)


def dump_scenario(scenario):
    """The full scenario as YAML that ``load_scenario`` reads back to the
    same scenario (Drake's ``yaml_dump_typed``, with the null optional
    fields written out: left out, they would take their defaults)."""
    data = yaml.safe_load(yaml_dump_typed(scenario))

    def fill(obj, node):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if value is None:
                node[f.name] = None
            elif dataclasses.is_dataclass(value):
                fill(value, node.setdefault(f.name, {}))
    fill(scenario, data)
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
