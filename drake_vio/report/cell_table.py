"""A per-cell table of a ``drake-vio compare`` folder, for experiments
whose question is one cell at a time (the sensor envelope,
docs/evidence.md): success, engagement and its true error against the
observer's convergence, estimate and tracking RMS, peak joint speed and
torque demand; worst cases over the cell's seeds, medians where marked.

The observer's convergence is given twice: of its attitude alone (within
1° from then on) and of its pose, the later of that and its position
within 1 cm from then on (a run whose position never stays within 1 cm
counts by its attitude; a negative "engaged − pose converged" is an
engagement before the position's 1 cm, which noise above 1 px delays).

    python3 -m drake_vio.report.cell_table DIR [DIR ...]

With several folders (runs of the same experiment on other seeds) each
cell's rows are pooled.
"""

import csv
import sys
from pathlib import Path

import numpy as np


def _values(rows, key):
    out = []
    for row in rows:
        try:
            out.append(float(row.get(key, "")))
        except ValueError:
            out.append(np.nan)
    return np.array(out)


def cell_rows(*folders):
    """(cell name, rows of its runs.csv) for every cell of the compare
    ``folders`` (rows of a cell pooled over them), in name order."""
    pooled = {}
    for folder in folders:
        for path in sorted(Path(folder, "cells").glob("*/runs.csv")):
            with open(path, newline="", encoding="utf-8") as f:
                pooled.setdefault(path.parent.name, []).extend(
                    csv.DictReader(f))
    yield from sorted(pooled.items())


def _largest(values):
    """The largest of ``values``, NaN ignored; None when none is finite."""
    return float(np.nanmax(values)) if np.isfinite(values).any() else None


def summary(rows):
    """The table's entries of one cell's rows (module docstring)."""
    ok = [r.get("status") == "ok" for r in rows]
    engaged = _values(rows, "tracking.engaged_at_s")
    converged = _values(rows, "observer.attitude_converged_s")
    pose = np.fmax(converged,
                   _values(rows, "observer.position_converged_s"))

    def worst(key, scale=1.0):
        return _largest(_values(rows, key) * scale)

    def median(key, scale=1.0):
        v = _values(rows, key) * scale
        return float(np.nanmedian(v)) if np.isfinite(v).any() else None

    return {
        "ok": sum(ok), "n": len(rows),
        "statuses": sorted({r.get("status") for r in rows} - {"ok"}),
        "engaged_s": worst("tracking.engaged_at_s"),
        "attitude_converged_s": _largest(converged),
        "engaged_after_convergence_s": _largest(engaged - converged),
        "pose_converged_s": _largest(pose),
        "engaged_after_pose_s": _largest(engaged - pose),
        "engaged_error_deg": worst("tracking.engaged_estimation_error_deg"),
        "engaged_error_mm": worst("tracking.engaged_estimation_error_m",
                                  1e3),
        "estimate_rms_mm": median("observer.rms_position_error_m", 1e3),
        "tracking_rms_mm": median("tracking.rms_position_error_m", 1e3),
        "tracking_rms_deg": median("tracking.rms_attitude_error_deg"),
        "peak_speed": worst("joints.peak_speed_fraction"),
        "peak_demand": worst("torque.peak_demand_fraction"),
    }


def _fmt(value, digits=2):
    return "—" if value is None else f"{value:.{digits}f}"


def markdown(*folders):
    """The table as Markdown."""
    lines = [
        "| cell | ok | engaged by [s] | attitude converged by [s] | "
        "engaged − converged, worst [s] | pose converged by [s] | "
        "engaged − pose converged, worst [s] | true error at engagement, "
        "worst | estimate RMS, median | tracking RMS, median | peak speed "
        "/ demand |",
        "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, rows in cell_rows(*folders):
        s = summary(rows)
        failures = f" ({', '.join(s['statuses'])})" if s["statuses"] else ""
        lines.append(
            f"| {name.split('__', 1)[-1]} | {s['ok']}/{s['n']}{failures} | "
            f"{_fmt(s['engaged_s'])} | {_fmt(s['attitude_converged_s'])} | "
            f"{_fmt(s['engaged_after_convergence_s'])} | "
            f"{_fmt(s['pose_converged_s'])} | "
            f"{_fmt(s['engaged_after_pose_s'])} | "
            f"{_fmt(s['engaged_error_deg'])}° / "
            f"{_fmt(s['engaged_error_mm'], 1)} mm | "
            f"{_fmt(s['estimate_rms_mm'], 1)} mm | "
            f"{_fmt(s['tracking_rms_mm'], 1)} mm / "
            f"{_fmt(s['tracking_rms_deg'])}° | "
            f"{_fmt(s['peak_speed'])} / {_fmt(s['peak_demand'])} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown(*sys.argv[1:]))
