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

import base64
import contextlib
import csv
import html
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


class Cell(NamedTuple):
    method: str
    condition: str


@dataclass
class Experiment(SpecCommon):
    seeds: int = 20
    methods: dict[str, dict | None] | None = field(default_factory=dict)
    conditions: dict | None = field(default_factory=dict)  # of Condition
    source: str = field(default="", metadata=RUNTIME)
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
    path = experiment_file(path)
    text, data = read_yaml_file(path, "experiment")
    experiment = parse_experiment(
        data, str(path), base=path.parent, allow_many=allow_many,
        allow_long=allow_long,
        max_duration=QUICK_DURATION_S if quick else None)
    experiment.text = text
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
                     allow_long=False, max_duration=None):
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
    # Every cell is a valid sweep: checked (its draws loaded) now.
    for cell in experiment.cells():
        cell_spec(experiment, cell.method, cell.condition)
    return experiment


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
        if never is not None:  # every run's time, for the ECDF figure
            row[f"{column}_values"] = values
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


def _fmt(value, digits=3):
    if value is None:
        return "—"
    if value == math.inf:
        return "never"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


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


def _png(fig, filename):
    """``fig`` as PNG bytes, also written to ``filename`` unless None."""
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    if filename is not None:
        Path(filename).write_bytes(buffer.getvalue())
    return buffer.getvalue()


def compare_figure(table, filename=None):
    """Median tracking RMS against the error level, one panel per group of
    conditions and one line per method, log scale; PNG bytes."""
    from matplotlib.figure import Figure
    groups = list(dict.fromkeys(g for r in table for g in r["groups"]))
    fig = Figure(figsize=(5 * len(groups), 4))
    axes = fig.subplots(1, len(groups), squeeze=False)[0]
    for ax, group in zip(axes, groups, strict=True):
        methods = list(dict.fromkeys(r["method"] for r in table))
        for k, method in enumerate(methods):
            points = sorted((r["level"], r["tracking_position_median"])
                            for r in table
                            if group in r["groups"] and r["method"] == method
                            and r["tracking_position_median"] is not None)
            if points:
                x, y = np.array(points).T
                # Distinct markers and dashes: methods that coincide (the
                # two proprioceptive schemes) stay visible.
                ax.plot(x, y, marker="os^Dv<>"[k % 7], linestyle=(
                    "-", "--", ":", "-.")[k % 4], markersize=9 - 1.5 * (
                        k % 3), label=method)
        ax.set_yscale("log")
        ax.set_xlabel(f"{group}: error level")
        ax.set_ylabel("tracking RMS position error, median [mm]")
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    return _png(fig, filename)


def convergence_figure(table, filename=None):
    """The ECDF of the attitude and position convergence times over the
    seeds, one panel per condition and measure, one line per method (a run
    that never converged keeps its curve below 1); PNG bytes, or None when
    no row has convergence times."""
    from matplotlib.figure import Figure
    measures = [c for c, m, *_ in MEASURES if m.endswith("_converged_s")
                and any(r.get(f"{c}_values") for r in table)]
    if not measures:
        return None
    conditions = list(dict.fromkeys(r["condition"] for r in table))
    methods = list(dict.fromkeys(r["method"] for r in table))
    fig = Figure(figsize=(5 * len(conditions), 3.6 * len(measures)))
    axes = fig.subplots(len(measures), len(conditions), squeeze=False)
    for i, measure in enumerate(measures):
        for j, condition in enumerate(conditions):
            ax = axes[i][j]
            for k, method in enumerate(methods):
                values = [r.get(f"{measure}_values") for r in table
                          if r["method"] == method
                          and r["condition"] == condition]
                if not values or not values[0]:
                    continue
                times = np.sort(np.asarray(values[0], dtype=float))
                fraction = np.arange(1, times.size + 1) / times.size
                finite = np.isfinite(times)
                ax.step(np.concatenate([[0.0], times[finite]]),
                        np.concatenate([[0.0], fraction[finite]]),
                        where="post", linestyle=("-", "--", ":", "-.")[
                            k % 4], label=method)
            ax.set_ylim(0.0, 1.02)
            ax.set_xlabel(f"{measure.replace('_', ' ')} [s]")
            ax.set_ylabel("fraction of runs")
            ax.set_title(condition, fontsize=10)
            ax.grid(True, alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7)
    return _png(fig, filename)


def report_html(experiment, table, png, convergence_png=None):
    """One self-contained page: the figures (embedded), the table and the
    experiment as given."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in _columns())
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_fmt(r[c]))}</td>"
                         for c in _columns()) + "</tr>" for r in table)
    image = base64.b64encode(png).decode("ascii")
    ecdf = "" if convergence_png is None else (
        '<h2>Convergence times</h2><img alt="convergence ECDF" '
        'src="data:image/png;base64,'
        + base64.b64encode(convergence_png).decode("ascii") + '">')
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>drake-vio compare</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:
collapse}}td,th{{border:1px solid #999;padding:2px 6px;font-size:12px}}
</style></head><body>
<h1>drake-vio compare: {html.escape(experiment.source)}</h1>
<p>{len(experiment.methods)} methods × {len(experiment.conditions)}
conditions ({len(experiment.cells())} cells) × {experiment.seeds} seeds on
<code>{html.escape(experiment.scenario)}</code>. Lengths in mm, angles in
degrees; median and 90th percentile over the seeds.</p>
<img alt="tracking against error level" src="data:image/png;base64,{image}">
{ecdf}
<h2>Table</h2><table><tr>{head}</tr>{body}</table>
<p>{html.escape(skipped_note(experiment))}</p>
<h2>Experiment</h2><pre>{html.escape(experiment.text)}</pre>
</body></html>
"""


def write_outputs(experiment, table, out):
    out.mkdir(parents=True, exist_ok=True)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=_columns(),
                            extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in table:
        writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
    (out / "table.csv").write_text(buffer.getvalue(), encoding="utf-8")
    (out / "table.md").write_text(
        table_markdown(table, skipped_note(experiment)), encoding="utf-8")
    png = compare_figure(table, out / "tracking.png")
    convergence = convergence_figure(table, out / "convergence.png")
    (out / "report.html").write_text(
        report_html(experiment, table, png, convergence), encoding="utf-8")
    (out / "experiment.yaml").write_text(experiment.text, encoding="utf-8")
