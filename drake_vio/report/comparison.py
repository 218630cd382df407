"""The figures, headline and page of a ``drake-vio compare`` folder
(docs/compare.md, "The report").

Charts are grouped by condition (its name on the axis), one colour and
marker per method, every seed a dot beside its median; linear unless the
values span more than a decade, then log with plain tick labels. They are
SVG with their text kept as text, so a page search (and a test) finds
every name. Every string that reaches matplotlib goes through ``plain``:
a ``$`` in a user's group name is a dollar sign, never mathtext.

Drawn on ``matplotlib.figure.Figure`` objects (docs: report/figures.py),
leaving the user's pyplot backend alone.
"""

import html
import io
import math
import re

import numpy as np

# column → (what it measures, unit, lower is better)
LABELS = {
    "tracking_position": ("tracking RMS position error", "mm", True),
    "tracking_attitude": ("tracking RMS attitude error", "°", True),
    "estimate_position": ("estimate RMS position error", "mm", True),
    "peak_demand": ("peak torque demand", "of the limits", True),
    "attitude_converged": ("attitude converged (1°)", "s", True),
    "position_converged": ("position converged (1 cm)", "s", True),
    "success_rate": ("success rate", "%", False),
}
# The grouped charts: one per metric.
CHARTS = ("tracking_position", "tracking_attitude", "estimate_position")
CONVERGENCE = ("attitude_converged", "position_converged")
STATISTICS = ("median", "p90")
_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd",
            "#8c564b", "#e377c2", "#17becf", "#7f7f7f", "#bcbd22")
_MARKERS = "osD^vP*X<>"


def plain(text):
    """``text`` as matplotlib draws it literally: every ``$`` escaped (no
    mathtext), control characters as spaces."""
    text = re.sub(r"[\x00-\x1f\x7f]", " ", str(text))
    return text.replace("$", r"\$")  # outside math, "\\" is literal


def fmt(value, digits=3):
    """A table number: 3 significant digits, "never" for ∞, "—" for
    none (the page's table and headline both print through this)."""
    if value is None:
        return "—"
    if value == math.inf:
        return "never"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def value_text(column, value):
    """A number of ``column`` with its unit, as the page prints it."""
    if column == "success_rate":
        return "—" if value is None else f"{100 * value:.0f} %"
    unit = LABELS[column][1]
    text = fmt(value)
    if value is None or value == math.inf or unit == "of the limits":
        return text
    return f"{text} {unit}"


def _style(k):
    return _COLOURS[k % len(_COLOURS)], _MARKERS[k % len(_MARKERS)]


def svg_text(fig, name):
    """``fig`` as SVG text, its text kept as <text> (searchable), ids
    salted by ``name`` (two figures on one page never share one) and no
    date (a rebuilt report is the same file)."""
    from matplotlib import rc_context
    buffer = io.StringIO()
    with rc_context({"svg.fonttype": "none", "svg.hashsalt": name}):
        fig.savefig(buffer, format="svg", metadata={
            "Date": None, "Creator": None, "Format": None, "Type": None})
    return buffer.getvalue()


def png_bytes(fig):
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    return buffer.getvalue()


def _log_axis(axis, low, high):
    """A log axis from ``low`` to ``high`` with plain tick labels: at 1,
    2, 5 × 10^k over up to 2.5 decades, at 10^k over up to 6, at every
    n-th decade beyond (never more than about 7 labels)."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter
    decades = math.log10(high / low)
    first, last = math.floor(math.log10(low)), math.ceil(math.log10(high))
    if decades <= 2.5:
        ticks = [m * 10.0**k for k in range(first, last + 1)
                 for m in (1, 2, 5)]
    else:
        stride = max(1, math.ceil(decades / 6))
        ticks = [10.0**k for k in range(first, last + 1)
                 if k % stride == 0]
    ticks = [t for t in ticks if low * (1 - 1e-9) <= t <= high * (1 + 1e-9)]
    axis.set_major_locator(FixedLocator(ticks))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def _step_125(value, direction):
    """The 1, 2, 5 × 10^k at or below (``direction`` -1) or above (+1)
    ``value`` > 0: a log axis ends on a labelled tick."""
    k = math.floor(math.log10(value))
    steps = [m * 10.0**e for e in (k - 1, k, k + 1) for m in (1, 2, 5)]
    if direction < 0:
        return max(s for s in steps if s <= value * (1 + 1e-12))
    return min(s for s in steps if s >= value * (1 - 1e-12))


def _finite(values):
    return [v for v in values or () if v is not None and math.isfinite(v)]


def spans_a_decade(values):
    """Whether the positive values span more than a factor 10 (a log
    axis), the test of ``grouped_chart``."""
    positive = [v for v in _finite(values) if v > 0]
    return bool(positive) and max(positive) > 10 * min(positive)


def conditions_of(table):
    return list(dict.fromkeys(r["condition"] for r in table))


def methods_of(table):
    return list(dict.fromkeys(r["method"] for r in table))


def grouped_chart(table, column):
    """The chart of one metric: a band per condition (its name on the
    axis), a lane per method in every band (so methods that coincide
    stay apart), each seed a dot, the median a bar across the lane and
    its value at the right; a Figure."""
    from matplotlib.figure import Figure
    label, unit, _ = LABELS[column]
    conditions, methods = conditions_of(table), methods_of(table)
    cell = {(r["method"], r["condition"]): r for r in table}
    lanes = len(methods)
    height = 0.8 / lanes
    band = 0.35 + 0.22 * lanes  # inches per condition
    fig = Figure(figsize=(7.2, 1.1 + band * len(conditions)))
    ax = fig.subplots()
    everything = []
    for k, method in enumerate(methods):
        colour, marker = _style(k)
        for j, condition in enumerate(conditions):
            row = cell.get((method, condition))
            if row is None:
                continue
            y = j - 0.4 + height * (k + 0.5)
            seeds = _finite(row.get(f"{column}_values"))
            everything += seeds
            if seeds:
                # a small deterministic spread, so equal seeds show
                spread = np.linspace(-0.25, 0.25, len(seeds)) * height \
                    if len(seeds) > 1 else np.zeros(1)
                ax.scatter(seeds, y + spread, s=14, marker=marker,
                           facecolors="none", edgecolors=colour,
                           linewidths=0.9, alpha=0.8, zorder=3)
            median = row.get(f"{column}_median")
            if median is not None and math.isfinite(median):
                everything.append(median)
                ax.plot([median, median], [y - 0.45 * height,
                                           y + 0.45 * height],
                        color=colour, lw=3, solid_capstyle="butt",
                        zorder=4)
            # seeds without a value (a run that ended before the lap)
            missing = row["samples"] - len(seeds)
            text = fmt(median) + (f" ({missing} of {row['samples']} "
                                  f"without)" if missing > 0 else "")
            ax.annotate(plain(text), (1.01, y),
                        xycoords=("axes fraction", "data"), va="center",
                        fontsize=7.5, color=colour)
        ax.scatter([], [], s=30, marker=marker, facecolors="none",
                   edgecolors=colour, label=plain(method))
    if spans_a_decade(everything):
        ax.set_xscale("log")
        positive = [v for v in everything if v > 0]
        low = _step_125(0.97 * min(positive), -1)
        high = _step_125(1.03 * max(positive), 1)
        ax.set_xlim(low, high)
        _log_axis(ax.xaxis, low, high)
    else:
        top = max(everything, default=1.0)
        ax.set_xlim(0.0, 1.08 * top if top > 0 else 1.0)
    ax.set_yticks(range(len(conditions)),
                  [plain(c) for c in conditions], fontsize=9)
    ax.set_ylim(len(conditions) - 0.5, -0.5)  # first condition on top
    for j in range(1, len(conditions)):
        ax.axhline(j - 0.5, color="0.85", lw=0.8)
    ax.grid(True, axis="x", which="major", alpha=0.3)
    ax.set_xlabel(plain(f"{label} [{unit}]" if unit else label))
    ax.set_title(plain("each seed a dot, the median a bar (its value at "
                       "the right)"), fontsize=8, color="0.3")
    # the methods' key above the axes, a fixed height whatever the
    # number of conditions
    rows = math.ceil(lanes / 4)
    fig.legend(*ax.get_legend_handles_labels(), loc="upper center",
               ncol=min(lanes, 4), fontsize=8.5, frameon=False)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - (0.12 + 0.2 * rows)
                           / fig.get_figheight()))
    return fig


def _ecdf_curve(values):
    times = np.sort(np.asarray(values, dtype=float))
    fraction = np.arange(1, times.size + 1) / times.size
    finite = np.isfinite(times)
    return (np.concatenate([[0.0], times[finite]]),
            np.concatenate([[0.0], fraction[finite]]))


def _same(a, b):
    a, b = np.sort(np.asarray(a, dtype=float)), np.sort(np.asarray(
        b, dtype=float))
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=1e-9,
                                                   atol=1e-12))


def convergence_panels(table, column):
    """What the ECDFs of ``column`` show: (panel title, [(line label,
    times)]) for each condition whose methods' times differ (with one
    method: a panel per group of conditions, unless their times agree,
    a line per condition), and the conditions left out because their
    methods agree."""
    key = f"{column}_values"
    rows = [r for r in table if r.get(key)]
    methods = methods_of(rows)
    if not rows:
        return [], []
    if len(methods) == 1:  # the conditions of a group, where they differ
        groups = {}
        for r in rows:
            groups.setdefault(r["group"], []).append(
                (r["condition"], r[key]))
        return [(group, lines) for group, lines in groups.items()
                if len(lines) == 1 or not all(
                    _same(lines[0][1], t) for _, t in lines[1:])], []
    panels, agree = [], []
    for condition in conditions_of(rows):
        lines = [(r["method"], r[key]) for r in rows
                 if r["condition"] == condition]
        if len(lines) < 2 or all(_same(lines[0][1], times)
                                 for _, times in lines[1:]):
            agree.append(condition)
        else:
            panels.append((condition, lines))
    return panels, agree


def agreeing_conditions(table):
    """The conditions with no ECDF panel: their methods' convergence
    times agree on every measure."""
    left_out = [set(convergence_panels(table, column)[1])
                for column in CONVERGENCE]
    drawn = {title for column in CONVERGENCE
             for title, _ in convergence_panels(table, column)[0]}
    return [c for c in conditions_of(table)
            if c not in drawn and any(c in out for out in left_out)]


def convergence_chart(table, column):
    """ECDFs of one convergence time over the seeds, one panel per
    condition where the methods differ, shared axes; a Figure or None."""
    from matplotlib.figure import Figure
    panels, _ = convergence_panels(table, column)
    if not panels:
        return None
    methods = methods_of(table)
    ncols = min(len(panels), 3)
    nrows = math.ceil(len(panels) / ncols)
    fig = Figure(figsize=(3.4 * ncols + 0.6, 2.5 * nrows + 0.9))
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True,
                        sharey=True)
    top = max((t for _, lines in panels for _, times in lines
               for t in _finite(times)), default=1.0)
    label, unit, _ = LABELS[column]
    for index, ax in enumerate(axes.ravel()):
        if index >= len(panels):
            ax.set_visible(False)
            continue
        title, lines = panels[index]
        for k, (name, times) in enumerate(lines):
            style = methods.index(name) if name in methods else k
            colour, marker = _style(style)
            x, y = _ecdf_curve(times)
            ax.step(x, y, where="post", color=colour, lw=1.4,
                    label=plain(name))
            ax.plot(x[1:], y[1:], marker, color=colour, ms=3.5,
                    fillstyle="none", lw=0)
        ax.set_title(plain(title), fontsize=9)
        ax.set_ylim(0.0, 1.04)
        ax.set_xlim(0.0, 1.05 * top if top > 0 else 1.0)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    for ax in axes[-1]:
        ax.set_xlabel(plain(f"{label} [{unit}]"), fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("fraction of runs", fontsize=8)
    fig.suptitle(plain(f"{label}: fraction of the seeds converged by then "
                       f"(a run that never did keeps its curve below 1)"),
                 fontsize=9)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------
# the headline


def _number(row, column, statistic):
    if row is None:
        return None
    if column == "success_rate":
        return row["success_rate"]
    return row.get(f"{column}_{statistic}")


def _ratio_phrase(column, mine, theirs):
    """"5.8× better than" / "1.2× worse than" / "" (no ratio)."""
    lower_better = LABELS[column][2]
    if column == "success_rate" or mine is None or theirs is None:
        return ""
    if not (math.isfinite(mine) and math.isfinite(theirs)) \
            or mine <= 0 or theirs <= 0:
        return ""
    ratio = theirs / mine if lower_better else mine / theirs
    if abs(ratio - 1.0) < 0.005:
        return "as good as"
    better = ratio >= 1.0
    ratio = ratio if better else 1.0 / ratio
    digits = 0 if round(ratio, 1) >= 10 else 1 if round(ratio, 1) > 1 \
        else 2
    return f"{ratio:.{digits}f}× {'better' if better else 'worse'} than"


def headlines(headline, table):
    """The computed claims of ``headline`` (compare.Headline) on
    ``table``: one per condition with ``against``, else one line over the
    conditions. Each is {"condition", "text", "segments"}: the text as
    strings and numbers, a number being (method, condition, table key,
    printed value), printed as the table prints it."""
    if headline is None:
        return []
    column, statistic = headline.metric, headline.statistic
    key = "success_rate" if column == "success_rate" \
        else f"{column}_{statistic}"
    cell = {(r["method"], r["condition"]): r for r in table}
    label = LABELS[column][0]
    what = label if column == "success_rate" else f"{label} {statistic}"
    method = headline.method
    conditions = headline.conditions or conditions_of(table)

    def number(name, condition, value):
        """The number as the table prints it, then its unit."""
        printed = value_text(column, value) if column == "success_rate" \
            else fmt(value)
        unit = value_text(column, value)[len(printed):]
        return [(name, condition, key, printed)] + ([unit] if unit else [])

    out = []
    if not headline.against:
        ran = [(c, _number(cell.get((method, c)), column, statistic))
               for c in conditions if (method, c) in cell]
        ran = [(c, v) for c, v in ran if v is not None]
        if ran:
            order = sorted(ran, key=lambda cv: cv[1])
            best, worst = order[0], order[-1]
            if not LABELS[column][2]:
                best, worst = worst, best
            count = f"{len(ran)} condition{'s' if len(ran) > 1 else ''}"
            out.append((None, [
                f"{method}: {what} from ", *number(method, *best),
                f" ({best[0]}) to ", *number(method, *worst),
                f" ({worst[0]}) over {count}."]))
    for condition in conditions if headline.against else ():
        mine = cell.get((method, condition))
        theirs = [(a, cell[a, condition]) for a in headline.against
                  if (a, condition) in cell]
        if mine is None or not theirs:
            continue
        v = _number(mine, column, statistic)
        segments = [f"On {condition}, {method}: {what} ",
                    *number(method, condition, v)]
        for k, (name, row) in enumerate(theirs):
            w = _number(row, column, statistic)
            phrase = _ratio_phrase(column, v, w)
            segments.append(" and " if 0 < k == len(theirs) - 1 else ", ")
            if phrase:
                segments += [f"{phrase} {name} (",
                             *number(name, condition, w), ")"]
            else:
                segments += [f"{name}: ", *number(name, condition, w)]
        segments.append(".")
        out.append((condition, segments))
    return [{"condition": condition, "segments": segments,
             "text": "".join(s if isinstance(s, str) else s[3]
                             for s in segments)}
            for condition, segments in out]


# --------------------------------------------------------------------------
# the page


_CSS = """
*{box-sizing:border-box}
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;
 margin:0 auto;padding:1.2em 1.5em;max-width:1400px;color:#222;
 line-height:1.4}
h1{font-size:1.5em;margin:.2em 0}h2{font-size:1.2em;margin-top:1.6em}
.sub{color:#555;margin:.2em 0 1em}
.headline{border-left:4px solid #1f77b4;background:#f3f7fb;
 padding:.6em 1em;margin:1em 0}
.headline li{margin:.25em 0}.headline small{color:#555}
.headline ul{margin:.3em 0;padding-left:1.3em}
.grid{display:grid;grid-template-columns:repeat(auto-fit,
 minmax(min(100%,560px),1fr));gap:1em;align-items:start}
figure{margin:0 0 1em;min-width:0}
figure svg{display:block;width:100%;height:auto}
figcaption{font-size:.85em;color:#555}
.scroll{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;font-size:13px;width:100%}
th,td{border:1px solid #ccc;padding:3px 6px}
th{background:#f0f0f0;font-weight:600;vertical-align:bottom}
td.cited{font-weight:700;background:#f3f7fb}
td.n{text-align:right;font-variant-numeric:tabular-nums;
 white-space:nowrap}
tr.condition th{background:#e4ecf5;text-align:left}
pre{background:#f7f7f7;padding:.8em;overflow-x:auto;font-size:12px;
 white-space:pre-wrap;word-break:break-word}
code{word-break:break-all}
"""


def _figure(svg, name):
    """An SVG file's text as a figure of the page: without its XML
    prologue, scaled down with the page (its viewBox kept), never up
    beyond its own size."""
    element = svg[svg.index("<svg"):]
    size = re.search(r'<svg[^>]*? width="([0-9.]+)pt"', element)
    width = f' style="max-width:{float(size.group(1)) * 4 / 3:.0f}px"' \
        if size else ""
    element = re.sub(r'<svg([^>]*?) width="[^"]*" height="[^"]*"',
                     r"<svg\1", element, count=1)
    return f'<figure id="{name}"{width}>{element}</figure>'


def _table_html(experiment, table, columns, cited=()):
    measures = [(c, LABELS[c][1]) for c in columns]
    head1 = ('<tr><th rowspan="2">method</th><th rowspan="2">success</th>'
             + "".join(
                 f'<th colspan="2">{html.escape(LABELS[c][0])}'
                 f'{" [" + html.escape(LABELS[c][1]) + "]"}</th>'
                 for c, _ in measures) + "</tr>")
    head2 = "<tr>" + "<th>median</th><th>p90</th>" * len(measures) + \
        "</tr>"
    width = 2 + 2 * len(measures)
    body = []
    for condition in conditions_of(table):
        c = experiment.conditions.get(condition)
        group = "; ".join(c.group) if c is not None else ""
        level = "" if c is None else f", level {fmt(float(c.level))}"
        body.append(
            f'<tr class="condition"><th colspan="{width}">'
            f"{html.escape(condition)} <small>({html.escape(group)}"
            f"{html.escape(level)})</small></th></tr>")
        for r in table:
            if r["condition"] != condition:
                continue
            cells = [f"<td>{html.escape(r['method'])}</td>",
                     _td(r, "success_rate",
                         value_text("success_rate", r["success_rate"]),
                         cited)]
            for column, _ in measures:
                for statistic in STATISTICS:
                    key = f"{column}_{statistic}"
                    cells.append(_td(r, key, fmt(r.get(key)), cited))
            body.append("<tr>" + "".join(cells) + "</tr>")
    return (f'<div class="scroll"><table id="table"><thead>{head1}{head2}'
            f'</thead><tbody>{"".join(body)}</tbody></table></div>')


def _td(row, key, text, cited):
    """A number of the table, named by its cell (method|condition|key);
    bold when the headline cites it."""
    name = f'{row["method"]}|{row["condition"]}|{key}'
    mark = " cited" if name in cited else ""
    return (f'<td class="n{mark}" data-cell="{html.escape(name)}">'
            f"{html.escape(text)}</td>")


def _headline_html(headline, lines):
    if not lines:
        return ""
    against = ", ".join(headline.against)
    metric = LABELS[headline.metric][0] + (
        "" if headline.metric == "success_rate"
        else f" ({headline.statistic})")
    caption = (f"The claim (the experiment's <code>headline:</code>): "
               f"{html.escape(headline.method)}"
               + (f" against {html.escape(against)}" if against else "")
               + f", {html.escape(metric)}.")
    items = []
    for line in lines:
        # each number of a claim names the table cell it is
        items.append("<li>" + "".join(
            html.escape(s) if isinstance(s, str) else
            f'<b data-cell="{html.escape(s[0])}|{html.escape(s[1])}|'
            f'{s[2]}">{html.escape(s[3])}</b>'
            for s in line["segments"]) + "</li>")
    return (f'<div class="headline" id="headline"><small>{caption}</small>'
            f'<ul>{"".join(items)}</ul></div>')


def _count(n, noun):
    return f"{n} {noun}{'' if n == 1 else 's'}"


def report_html(experiment, table, columns, charts, convergence, lines,
                agree, note=""):
    """One self-contained page: the headline, the charts (inline SVG),
    the convergence ECDFs, the table by condition (``columns``: the
    measures, compare.MEASURES) and the experiment (compare.Experiment);
    ``note``: the cells not run."""
    figures = "".join(_figure(svg, f"chart-{column}")
                      for column, svg in charts)
    ecdf = ""
    if convergence:
        ecdf = ('<h2>Convergence</h2><div class="wide">' + "".join(
            _figure(svg, f"ecdf-{column}") for column, svg in convergence)
            + "</div>")
    if agree:
        ecdf += (f"<p>Convergence times are the same for every method on "
                 f"{html.escape(', '.join(agree))} (no ECDF drawn).</p>")
    name = html.escape(experiment.display_name())
    quick = "" if experiment.max_duration is None else (
        f", runs of at most {fmt(float(experiment.max_duration))} s "
        f"(<code>--quick</code>)")
    cited = {"|".join(s[:3]) for line in lines for s in line["segments"]
             if not isinstance(s, str)}
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>drake-vio compare: {name}</title><style>{_CSS}</style></head><body>
<h1>drake-vio compare: {name}</h1>
<p class="sub">{_count(len(experiment.methods), "method")} ×
{_count(len(experiment.conditions), "condition")}
({_count(len(table), "cell")}) × {_count(experiment.seeds, "seed")} on
<code>{html.escape(experiment.scenario)}</code>{quick};
medians and 90th percentiles over the seeds.</p>
{_headline_html(experiment.headline, lines)}
<div class="grid">{figures}</div>
{ecdf}
<h2>Table</h2>{_table_html(experiment, table, columns, cited)}
<p>{html.escape(note)}</p>
<h2>Experiment <code>{name}</code></h2>
<pre>{html.escape(experiment.text)}</pre>
</body></html>
"""
