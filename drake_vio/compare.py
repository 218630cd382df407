"""``drake-vio compare``: a grid of methods × conditions × seeds through
the sweep engine, and the tables and report that compare them
(docs/compare.md).

An experiment (YAML) names a scenario and overrides, like a sweep spec,
then ``methods`` (name → scenario fields merged over it: what a user would
pick) and ``conditions`` (name → ``group``, ``level``, and fixed
``overrides`` and/or sweep-style ``vary`` distributions: the calibration
errors; optionally ``methods``, the methods the condition enters).
Every cell (method, condition) is one sweep of ``seeds`` samples in
DIR/cells/<method>__<condition>/; sample i of every cell draws the same
seed and the same condition values (the cells share the sweep seed), so
the methods are compared on the same noise and the same errors. A
condition that names its ``methods`` has no cell for the others (an error
in the VI scheme's extrinsics changes nothing in a loop without the
camera): the table lists those as not run.
"""

import contextlib
import csv
import io
import json
import math
import re
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import yaml

from drake_vio.arm import MODELS_DIR
from drake_vio.report import comparison
from drake_vio.report.output import write_files
from drake_vio.scenario import RUNTIME, schema_fields
from drake_vio.sweep import (
    MAX_SAMPLES,
    FolderLock,
    SpecCommon,
    SpecError,
    kept_rows,
    merged,
    parse_spec,
    process_pool,
    read_yaml_file,
    run_sweep,
    sample_scenario,
    typed_fields,
    worker_count,
)

# What the table reports per cell: (column, metric, scale, unit).
MEASURES = (
    ("tracking_position", "tracking.rms_position_error_m", 1e3, "mm"),
    ("tracking_attitude", "tracking.rms_attitude_error_deg", 1.0, "°"),
    ("estimate_position", "observer.rms_position_error_m", 1e3, "mm"),
    ("peak_demand", "torque.peak_demand_fraction", 1.0, ""),
    ("attitude_converged", "observer.attitude_converged_s", 1.0, "s"),
    ("position_converged", "observer.position_converged_s", 1.0, "s"),
)


# What a headline may claim: a table column, or the success rate.
HEADLINE_METRICS = [column for column, *_ in MEASURES] + ["success_rate"]


_NEVER = 1e300
# A method or condition name is a folder name (cells/<method>__<condition>):
# letters, digits, '_', '.', '-', not starting with '.' or '-', without
# '__' (the separator), at most 100 characters.
NAME_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}")


@dataclass
class Condition:
    """One condition as written in the experiment (its schema)."""

    group: str | list[str] | None = None  # parsed: a list (its name)
    level: float = 0.0
    overrides: dict | None = field(default_factory=dict)
    vary: dict | None = field(default_factory=dict)
    scenario: str | None = None  # None = the experiment's
    # A non-empty list of method names; None = every method (checked by
    # _condition_methods, which names it as "conditions.<name>.methods").
    methods: typing.Any = None

    def enters(self, method):
        """Whether this condition has a cell for ``method``."""
        return self.methods is None or method in self.methods


@dataclass
class Headline:
    """What the report's headline claims (docs/compare.md, "The
    headline"): ``method``'s ``statistic`` of ``metric`` (a table column)
    on each condition, beside each method of ``against``; without
    ``against``, its range over the conditions."""

    method: str = ""
    metric: str = "tracking_position"
    statistic: str = "median"
    against: str | list[str] | None = None  # parsed: a list
    conditions: list[str] | None = None  # None: every condition


class Cell(NamedTuple):
    method: str
    condition: str


@dataclass
class Experiment(SpecCommon):
    seeds: int = 20
    methods: dict[str, dict | None] | None = field(default_factory=dict)
    conditions: dict | None = field(default_factory=dict)  # of Condition
    headline: Headline | None = None
    source: str = field(default="", metadata=RUNTIME)
    # The experiment as the user named it (a path as given, or a shipped
    # name), for the report's title.
    given: str = field(default="", metadata=RUNTIME)
    text: str = field(default="", metadata=RUNTIME)
    # Relative scenario files are resolved beside the experiment file
    # (None: the working directory), when checked and when run alike.
    base: str | None = field(default=None, metadata=RUNTIME)
    # --many-samples: seeds over MAX_SAMPLES
    allow_many: bool = field(default=False, metadata=RUNTIME)
    # --long: durations over 1 h
    allow_long: bool = field(default=False, metadata=RUNTIME)
    # --quick: runs of at most this
    max_duration: float | None = field(default=None, metadata=RUNTIME)

    def display_name(self):
        """The experiment's name for a reader: as given, a shipped one by
        its name and place in the package, never an absolute path of the
        machine that ran it."""
        given = self.given or Path(self.source).name or "experiment"
        shipped = EXPERIMENT_DIR / Path(given).name
        path = Path(given)
        if path.parent == Path(".") and not path.exists() and (
                shipped.is_file() or shipped.with_suffix(".yaml").is_file()):
            return f"{path.stem} (models/experiments/{path.stem}.yaml)"
        if path.is_absolute():
            try:
                return str(path.relative_to(Path.cwd()))
            except ValueError:
                return path.name
        return given

    def cells(self):
        """The (method, condition) cells that run, method by method."""
        return [Cell(m, c) for m in self.methods
                for c, condition in self.conditions.items()
                if condition.enters(m)]

    def skipped(self):
        """The cells a condition's ``methods`` leaves out."""
        return [Cell(m, c) for m in self.methods
                for c, condition in self.conditions.items()
                if not condition.enters(m)]


EXPERIMENT_FIELDS = tuple(schema_fields(Experiment))


# --quick: the longest run (engagement, then the first side of the square).
QUICK_DURATION_S = 8.0


EXPERIMENT_DIR = MODELS_DIR / "experiments"


def experiment_file(path):
    """``path`` as given, or, when no such file exists and it is a bare
    name (``calibration``, ``calibration.yaml``), the shipped experiment
    of that name in models/experiments/ (package data, so an installed
    drake-vio finds it)."""
    path = Path(path)
    if path.exists() or path.parent != Path("."):
        return path
    shipped = EXPERIMENT_DIR / (path.name if path.suffix == ".yaml"
                                else f"{path.name}.yaml")
    return shipped if shipped.is_file() else path


def load_experiment(path, quick=False, allow_many=False, allow_long=False):
    """Reads and checks an experiment; ``quick`` keeps 2 seeds per cell
    and runs of at most ``QUICK_DURATION_S`` (a smoke run: each cell's
    duration, as its scenario resolves it, is capped).

    Raises:
        SpecError: one line naming the file and the field at fault.
    """
    given = str(path)
    path = experiment_file(path)
    text, data = read_yaml_file(path, "experiment")
    experiment = parse_experiment(
        data, str(path), base=path.parent, allow_many=allow_many,
        allow_long=allow_long,
        max_duration=QUICK_DURATION_S if quick else None)
    experiment.text = text
    experiment.given = given
    if quick:
        experiment.seeds = min(experiment.seeds, 2)
    return experiment


def _check_name(name, kind, source, seen):
    """A method or condition name as a safe folder name (NAME_PATTERN),
    unique regardless of case."""
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name) \
            or "__" in name:
        raise SpecError(
            f"{source}: {kind} name {name!r} must be 1-100 letters, digits, "
            f"'_', '.' or '-', not start with '.' or '-', and not contain "
            f"'__' (it names the folder cells/<method>__<condition>)")
    if name.casefold() in seen:
        raise SpecError(f"{source}: {kind} names {seen[name.casefold()]!r} "
                        f"and {name!r} differ only in case (one folder on "
                        f"some file systems)")
    seen[name.casefold()] = name
    return name


def parse_experiment(data, source="experiment", base=None, allow_many=False,
                     allow_long=False, max_duration=None, check_cells=True):
    """An experiment from its YAML mapping, every field checked;
    ``check_cells``: each cell's sweep spec too (its scenario loaded).

    Raises:
        SpecError: one line naming the field at fault.
    """
    experiment = Experiment(
        **typed_fields(data, Experiment, source, "experiment field",
                       whole="an experiment"),
        source=source, text=yaml.safe_dump(data, sort_keys=False),
        base=None if base is None else str(base), allow_many=allow_many,
        allow_long=allow_long, max_duration=max_duration)
    seeds = experiment.seeds
    if seeds <= 0:
        raise SpecError(f"{source}: seeds must be a whole number > 0, got "
                        f"{seeds!r}")
    if seeds > MAX_SAMPLES and not allow_many:
        raise SpecError(f"{source}: seeds: {seeds} is more than "
                        f"{MAX_SAMPLES}; pass --many-samples to allow it")
    methods, conditions = experiment.methods, experiment.conditions
    if not methods or not conditions:
        raise SpecError(f"{source}: methods, conditions: give at least "
                        f"one method and one condition")
    seen = {}
    for name, fields in methods.items():
        _check_name(name, "method", source, seen)
        methods[name] = fields or {}
    seen, experiment.conditions = {}, {}
    for name, fields in conditions.items():
        _check_name(name, "condition", source, seen)
        c = Condition(**typed_fields(fields, Condition, source, "field",
                                     path=f"conditions.{name}."))
        c.level = float(c.level)
        if not math.isfinite(c.level):
            raise SpecError(f"{source}: conditions.{name}.level must be a "
                            f"finite number, got {c.level!r}")
        if not isinstance(c.group, list):
            c.group = [str(name) if c.group is None else c.group]
        if not c.group:
            raise SpecError(f"{source}: conditions.{name}.group must be a "
                            f"name or a list of names, got []")
        _condition_methods(c, name, methods, source)
        experiment.conditions[name] = c
    experiment.headline = _headline(experiment, source)
    # Every cell is a valid sweep: checked (its draws loaded) now.
    for cell in experiment.cells() if check_cells else ():
        cell_spec(experiment, cell.method, cell.condition)
    return experiment


def _names(value, field_name, source):
    """A name or a non-empty list of names (``headline.against``,
    ``headline.conditions``) as a list."""
    names = [value] if isinstance(value, str) else value
    if not isinstance(names, list) or not names or not all(
            isinstance(n, str) for n in names):
        raise SpecError(f"{source}: {field_name} must be a name or a "
                        f"non-empty list of names, got {value!r}")
    return names


def _headline(experiment, source):
    """The ``headline:`` section checked against the experiment's methods,
    conditions and the table's columns (None when absent)."""
    data = experiment.headline
    if data is None:
        return None
    headline = Headline(**typed_fields(data, Headline, source, "field",
                                       path="headline.",
                                       whole="headline"))
    methods, conditions = experiment.methods, experiment.conditions

    def known(name, field_name, kind, choices):
        if name not in choices:
            raise SpecError(f"{source}: {field_name} names {name!r}, which "
                            f"is not a {kind}; known {kind}s: "
                            f"{', '.join(map(str, choices))}")
    if not headline.method:
        raise SpecError(f"{source}: headline.method: name the method the "
                        f"headline is about (one of {', '.join(methods)})")
    known(headline.method, "headline.method", "method", list(methods))
    known(headline.metric, "headline.metric", "metric", HEADLINE_METRICS)
    known(headline.statistic, "headline.statistic", "statistic",
          ["median", "p90"])
    against = [] if headline.against is None else _names(
        headline.against, "headline.against", source)
    for name in against:
        known(name, "headline.against", "method", list(methods))
        if name == headline.method:
            raise SpecError(f"{source}: headline.against names "
                            f"{name!r}, the headline's own method")
    headline.against = list(dict.fromkeys(against))
    chosen = None if headline.conditions is None else _names(
        headline.conditions, "headline.conditions", source)
    for name in chosen or ():
        known(name, "headline.conditions", "condition", list(conditions))
        c = conditions[name]
        missing = [m for m in [headline.method, *headline.against]
                   if not c.enters(m)]
        if missing:
            raise SpecError(
                f"{source}: headline.conditions names {name!r}, which has "
                f"no cell of {', '.join(missing)} (conditions.{name}."
                f"methods)")
    headline.conditions = None if chosen is None else list(
        dict.fromkeys(chosen))
    both = [name for name, c in conditions.items()
            if c.enters(headline.method) and (
                not headline.against
                or any(c.enters(m) for m in headline.against))]
    if not both:
        raise SpecError(f"{source}: headline.against: no condition has a "
                        f"cell of {headline.method} beside one of "
                        f"{', '.join(headline.against)}")
    return headline


def _condition_methods(condition, name, methods, source):
    """A condition's ``methods``: None (all), or a non-empty list of
    known method names."""
    chosen = condition.methods
    if chosen is None:
        return
    if (not isinstance(chosen, list) or not chosen
            or not all(isinstance(m, str) for m in chosen)):
        raise SpecError(f"{source}: conditions.{name}.methods must be a "
                        f"non-empty list of method names, got {chosen!r}")
    for method in chosen:
        if method not in methods:
            raise SpecError(f"{source}: conditions.{name}.methods names "
                            f"'{method}', which is not a method; known "
                            f"methods: {', '.join(methods)}")


def cell_spec(experiment, method, condition, base=None):
    """The sweep spec of one cell; relative scenario files resolve beside
    the experiment file (``experiment.base``, or ``base`` when given)."""
    c = experiment.conditions[condition]
    overrides = merged(merged(experiment.overrides,
                              experiment.methods[method]), c.overrides)
    data = {"scenario": c.scenario or experiment.scenario,
            "overrides": overrides,
            "samples": experiment.seeds, "seed": experiment.seed,
            "vary": {"seed": {"integers": [0, 2**31 - 1]}, **c.vary},
            "success": experiment.success}
    base = base if base is not None else experiment.base
    source = f"{experiment.source}: {method} × {condition}"

    def parse():
        return parse_spec(data, source, base=base,
                          allow_many=experiment.allow_many,
                          allow_long=experiment.allow_long)
    spec = parse()
    cap = experiment.max_duration
    if cap is not None and sample_scenario(spec, 0).duration > cap:
        # --quick: the duration the cell's scenario resolves to, capped
        # (numbers read as the full run reads them: `3e0` is 3 s).
        data["overrides"] = merged(overrides, {"duration": cap})
        spec = parse()
    return spec


def _quantile(values, q):
    """The q-quantile of the values that are not None (∞ counts: a run
    that never converged)."""
    values = [v for v in values if v is not None and not math.isnan(v)]
    if not values:
        return None
    # ∞ as a huge number: numpy's interpolation would make ∞ − ∞ a NaN.
    value = float(np.quantile(np.minimum(values, _NEVER), q))
    return math.inf if value >= 0.5 * _NEVER else value


def cell_rows(summary_rows, method, condition, experiment):
    """One table row of a cell from its sweep rows."""
    c = experiment.conditions[condition]
    row = {"method": method, "condition": condition,
           "group": "; ".join(c.group), "groups": c.group,
           "level": c.level, "samples": len(summary_rows),
           "success_rate": sum(bool(r["success"]) for r in summary_rows)
           / len(summary_rows)}
    for column, metric, scale, _ in MEASURES:
        values = [r.get(metric) for r in summary_rows]
        # A convergence time that never came is ∞, not left out.
        never = math.inf if metric.endswith("_converged_s") else None
        values = [never if v is None else scale * float(v) for v in values]
        row[f"{column}_median"] = _quantile(values, 0.5)
        row[f"{column}_p90"] = _quantile(values, 0.9)
        row[f"{column}_values"] = values  # every seed's, for the figures
    return row


def run_compare(experiment, out, jobs=None, scheduler=None, progress=True):
    """Runs every cell (resuming what is done) and writes table.csv,
    table.md, report.html and the experiment; returns the table rows.
    ``out`` is locked while it runs (``sweep.FolderLock``)."""
    out = Path(out)
    jobs = max(1, min(worker_count(jobs), experiment.seeds))
    table = []
    with FolderLock(out, "compare"):
        cells = out / "cells"
        try:
            # One pool for every cell (local runs): its workers start,
            # import and build each diagram once, not once per cell.
            with (process_pool(jobs) if scheduler is None
                  else contextlib.nullcontext()) as pool:
                for method, condition in experiment.cells():
                    spec = cell_spec(experiment, method, condition)
                    cell = cells / f"{method}__{condition}"
                    if progress:
                        print(f"compare: {method} × {condition} "
                              f"({experiment.seeds} seeds)", flush=True)
                    run_sweep(spec, cell, jobs=jobs, scheduler=scheduler,
                              progress=progress, pool=pool)
                    rows = _read_rows(cell / "rows", experiment.seeds)
                    table.append(cell_rows(rows, method, condition,
                                           experiment))
        finally:
            with contextlib.suppress(OSError):
                cells.rmdir()  # only when no cell kept anything
        write_outputs(experiment, table, out)
    return table


def kept_cells(out):
    """How many finished rows the cells of ``out`` (compare's --out)
    keep."""
    return sum(kept_rows(cell) for cell in (Path(out) / "cells").glob("*")
               if cell.is_dir())


def _row_count(folder):
    """How many rows 0.json, 1.json, … ``folder`` holds in a row."""
    count = 0
    while (Path(folder) / f"{count}.json").is_file():
        count += 1
    return count


def _read_rows(folder, count):
    rows = [json.loads((folder / f"{i}.json").read_text())
            for i in range(count)]
    return rows


def _columns():
    names = ["method", "condition", "group", "level", "samples",
             "success_rate"]
    for column, *_ in MEASURES:
        names += [f"{column}_median", f"{column}_p90"]
    return names


_fmt = comparison.fmt


def skipped_note(experiment):
    """One line naming the cells not run, or "" when every cell ran."""
    skipped = experiment.skipped()
    if not skipped:
        return ""
    return ("Not run (their condition names the methods it enters): "
            + ", ".join(f"{m} × {c}" for m, c in skipped) + ".")


def table_markdown(table, note=""):
    head = ["method", "condition", "success"] + [
        f"{column.replace('_', ' ')} [{unit or '1'}] median / p90"
        for column, _, _, unit in MEASURES]
    lines = ["| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]
    for r in table:
        cells = [r["method"], r["condition"],
                 f"{100 * r['success_rate']:.0f} %"] + [
            f"{_fmt(r[f'{c}_median'])} / {_fmt(r[f'{c}_p90'])}"
            for c, *_ in MEASURES]
        lines.append("| " + " | ".join(cells) + " |")
    if note:
        lines += ["", note]
    return "\n".join(lines) + "\n"


# The top-level outputs compare writes (and the ones it wrote before, so
# that a rebuilt folder keeps none of an older layout's).
OUTPUTS = ("table.csv", "table.md", "compare.json", "experiment.yaml",
           "tracking.png", "convergence.png",
           *(f"{column}.svg" for column in comparison.CHARTS),
           *(f"{column}_ecdf.svg" for column in comparison.CONVERGENCE),
           "report.html")


def output_files(experiment, table):
    """Every top-level output of a comparison, {name: bytes}, made in
    memory (so a failure to draw writes nothing); report.html last."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=_columns(),
                            extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in table:
        writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
    files = {"table.csv": buffer.getvalue(),
             "table.md": table_markdown(table, skipped_note(experiment)),
             "experiment.yaml": experiment.text}
    charts, convergence = [], []
    for column in comparison.CHARTS:
        fig = comparison.grouped_chart(table, column)
        charts.append((column, comparison.svg_text(fig, column)))
        if column == "tracking_position":
            files["tracking.png"] = comparison.png_bytes(fig)
    for column in comparison.CONVERGENCE:
        fig = comparison.convergence_chart(table, column)
        if fig is not None:
            convergence.append((column, comparison.svg_text(
                fig, f"{column}_ecdf")))
    agree = comparison.agreeing_conditions(table)
    lines = comparison.headlines(experiment.headline, table)
    files.update({f"{column}.svg": svg for column, svg in charts})
    files.update({f"{column}_ecdf.svg": svg for column, svg in convergence})
    files["compare.json"] = json.dumps({
        "experiment": experiment.given or Path(experiment.source).name,
        "seeds": experiment.seeds,
        "max_duration_s": experiment.max_duration,
        "headline": [{"condition": line["condition"], "text": line["text"]}
                     for line in lines]}, indent=2, ensure_ascii=False,
        allow_nan=False) + "\n"
    files["report.html"] = comparison.report_html(
        experiment, table, [column for column, *_ in MEASURES], charts,
        convergence, lines, agree, skipped_note(experiment))
    return {name: (text.encode("utf-8") if isinstance(text, str) else text)
            for name, text in files.items()}


def write_outputs(experiment, table, out):
    """Writes the top-level outputs all at once or not at all
    (``output.write_files``): on a full disk the folder keeps the files
    it had."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_files(out, output_files(experiment, table), stale=OUTPUTS)


def rebuild_report(out, figure=None):
    """Rebuilds the table, figures and report.html of the compare folder
    ``out`` from its experiment.yaml, compare.json and cells, without
    running anything; ``figure``: also write the headline metric's chart
    (tracking position without a headline) to that .svg or .png file.
    Returns the table and the experiment.

    Raises:
        SpecError: one line, when the folder is not a finished comparison.
    """
    out = Path(out)
    if not (out / "experiment.yaml").is_file():
        raise SpecError(f"{out}: no experiment.yaml here; give the --out "
                        f"folder of a finished drake-vio compare")
    if figure is not None:
        figure = Path(figure)
        if figure.suffix not in (".svg", ".png"):
            raise SpecError(f"--figure: {figure} must end in .svg or .png "
                            f"(the format it is written in)")
        if figure.is_symlink() or figure.is_dir():
            raise SpecError(f"--figure: {figure} is a symbolic link or a "
                            f"folder; name a file")
        if not figure.resolve().parent.is_dir():
            raise SpecError(f"--figure: the folder of {figure} does not "
                            f"exist")
    facts = {}
    with contextlib.suppress(OSError, ValueError):
        facts = json.loads((out / "compare.json").read_text("utf-8"))
    facts = facts if isinstance(facts, dict) else {}
    _, data = read_yaml_file(out / "experiment.yaml", "experiment")
    experiment = parse_experiment(data, str(out / "experiment.yaml"),
                                  check_cells=False)
    experiment.text = (out / "experiment.yaml").read_text("utf-8")
    given = facts.get("experiment")
    experiment.given = given if isinstance(given, str) else ""
    seeds = facts.get("seeds")
    if isinstance(seeds, int) and not isinstance(seeds, bool) and seeds > 0:
        experiment.seeds = seeds
    else:  # a folder of an older drake-vio: the rows every cell has
        experiment.seeds = max(1, min(_row_count(
            out / "cells" / f"{m}__{c}" / "rows") for m, c in
            experiment.cells()))
    duration = facts.get("max_duration_s")
    if isinstance(duration, (int, float)) and not isinstance(duration, bool):
        experiment.max_duration = float(duration)
    table = []
    with FolderLock(out, "report"):
        for method, condition in experiment.cells():
            rows = out / "cells" / f"{method}__{condition}" / "rows"
            have = sum((rows / f"{i}.json").is_file()
                       for i in range(experiment.seeds))
            if have < experiment.seeds:
                raise SpecError(
                    f"{out}: cells/{method}__{condition} holds {have} of "
                    f"{experiment.seeds} rows; finish it with drake-vio "
                    f"compare first")
            table.append(cell_rows(_read_rows(rows, experiment.seeds),
                                   method, condition, experiment))
        write_outputs(experiment, table, out)
    if figure is not None:
        column = experiment.headline.metric if experiment.headline else \
            "tracking_position"
        if column not in comparison.CHARTS:
            column = "tracking_position"
        fig = comparison.grouped_chart(table, column)
        data = comparison.svg_text(fig, column).encode("utf-8") \
            if figure.suffix == ".svg" else comparison.png_bytes(fig)
        write_files(figure.resolve().parent, {figure.name: data})
    return table, experiment
