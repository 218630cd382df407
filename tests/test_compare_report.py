"""The comparison's report (docs/compare.md, "The report"): charts that
name every condition and show every method and seed, a headline computed
from the table, outputs written all at once, a page that fits a 1280 px
window (headless Chromium), and ``drake-vio report`` rebuilding it all
from the folder."""

import errno
import json
import re
from html.parser import HTMLParser

import numpy as np
import pytest
import yaml
from headless_chromium import CHROMIUM, PROBE, SKIP_REASON, dump_dom

from drake_vio import cli, compare
from drake_vio.compare import cell_rows, parse_experiment, write_outputs
from drake_vio.report import comparison, output

EXPERIMENT = {
    "scenario": "paper",
    "seeds": 5,
    "methods": {"vi": {}, "encoders": {"loop": {
        "feedback": "proprioceptive"}}, "ik": {"loop": {
            "controller_law": "joint_space_ik"}}},
    "conditions": {
        "rigid_arm": {"group": "machine", "level": 0.0},
        "flexible_jib_with_long_name": {"group": "machine", "level": 1.0},
        "vi_only": {"group": "VI", "level": 2.0, "methods": ["vi"]},
    },
    "headline": {"method": "vi", "against": ["encoders", "ik"]},
}

# tracking RMS [m] of seed i: vi ~2 mm everywhere; the encoders' schemes
# equal to each other, 2 mm on the rigid arm and 20 mm on the jib.
_BASE = {"vi": 2.0, "encoders": 1.8, "ik": 1.8}


def _rows(method, condition, seeds=5):
    jib = condition.startswith("flexible") and method != "vi"
    return [{"success": True, "seed": i,
             "tracking.rms_position_error_m": 1e-3 * (
                 (20.0 if jib else _BASE[method]) + 0.1 * i),
             "tracking.rms_attitude_error_deg": 0.1 + 0.01 * i,
             "observer.rms_position_error_m": 1e-3 * (1 + 0.05 * i),
             "observer.attitude_converged_s": 0.5 + 0.1 * i,
             "observer.position_converged_s": 0.9 + 0.1 * i
             + (0.5 if method == "ik" else 0.0)}
            for i in range(seeds)]


def _table(experiment):
    return [cell_rows(_rows(m, c, experiment.seeds), m, c, experiment)
            for m, c in experiment.cells()]


def test_the_headline_is_computed_from_the_table():
    experiment = parse_experiment(EXPERIMENT, check_cells=False)
    lines = comparison.headlines(experiment.headline, _table(experiment))
    # one claim per condition with a cell of vi and of a method against it
    assert [line["condition"] for line in lines] == [
        "rigid_arm", "flexible_jib_with_long_name"]
    vi = np.median([2.0 + 0.1 * i for i in range(5)])  # 2.2 mm
    them = np.median([20.0 + 0.1 * i for i in range(5)])  # 20.2 mm
    assert lines[1]["text"] == (
        f"On flexible_jib_with_long_name, vi: tracking RMS position error "
        f"median {vi:.3g} mm, {them / vi:.1f}× better than encoders "
        f"({them:.3g} mm) and {them / vi:.1f}× better than ik "
        f"({them:.3g} mm).")
    assert "9.2× better than encoders (20.2 mm)" in lines[1]["text"]
    rigid = np.median([1.8 + 0.1 * i for i in range(5)])
    assert f"{vi / rigid:.1f}× worse than encoders" in lines[0]["text"]
    # without `against`: the method's range over the conditions
    one = parse_experiment({**EXPERIMENT, "headline": {
        "method": "vi", "metric": "position_converged", "statistic": "p90"}},
        check_cells=False)
    table = _table(one)
    p90 = np.quantile([0.9 + 0.1 * i for i in range(5)], 0.9)
    assert table[0]["position_converged_p90"] == pytest.approx(p90)
    for row, value in zip(table, (1.0, 3.25, 2.0, 9.0, 9.0, 9.0, 9.0),
                          strict=True):
        row["position_converged_p90"] = value
    line, = comparison.headlines(one.headline, table)
    assert line["text"] == (
        "vi: position converged (1 cm) p90 from 1 s (rigid_arm) to 3.25 s "
        "(flexible_jib_with_long_name) over 3 conditions.")


def test_the_headline_names_only_what_the_experiment_has():
    """Checked before any run: cells are not even built (the scenario
    name is not loaded) when the headline is wrong."""
    bad = {**EXPERIMENT, "scenario": "no_such_scenario",
           "headline": {"method": "vi", "against": "encoders",
                        "conditions": ["vi_only"]}}
    with pytest.raises(compare.SpecError, match=(
            r"headline.conditions names 'vi_only', which has no cell of "
            r"encoders \(conditions.vi_only.methods\)")):
        parse_experiment(bad)
    with pytest.raises(compare.SpecError, match="headline.against: no "
                       "condition has a cell of vi beside one of ik"):
        parse_experiment({**EXPERIMENT, "conditions": {
            "a": {"methods": ["vi"]}, "b": {"methods": ["encoders"]}},
            "headline": {"method": "vi", "against": "ik"}},
            check_cells=False)


@pytest.mark.parametrize("name", sorted(
    p.stem for p in compare.EXPERIMENT_DIR.glob("*.yaml")))
def test_every_shipped_experiment_has_a_headline(name):
    path = compare.EXPERIMENT_DIR / f"{name}.yaml"
    experiment = parse_experiment(yaml.safe_load(path.read_text("utf-8")),
                                  str(path), check_cells=False)
    headline = experiment.headline
    assert headline is not None and headline.method in experiment.methods
    if len(experiment.methods) > 1:
        assert headline.against  # a comparison, not one method's numbers


def test_a_dollar_in_a_group_name_is_a_dollar_not_mathtext(tmp_path):
    """Issue 32, defect 11: `group: "$x^$"` passed every check and then
    matplotlib's mathtext failed the report after every run."""
    experiment = parse_experiment({
        **EXPERIMENT, "methods": {"vi": {}}, "headline": {"method": "vi"},
        "conditions": {"a": {"group": "$x^$"},
                       "b": {"group": "cost in \\$ \\and ^{bad$"}}},
        check_cells=False)
    write_outputs(experiment, _table(experiment), tmp_path)
    # one method: its convergence ECDF has a panel per group, so the
    # groups reach matplotlib as titles, drawn literally
    svg = (tmp_path / "attitude_converged_ecdf.svg").read_text()
    assert ">$x^$</text>" in svg
    assert ">cost in \\$ \\and ^{bad$</text>" in svg


def test_the_chart_shows_every_seed_of_every_method_by_condition():
    experiment = parse_experiment(EXPERIMENT, check_cells=False)
    table = _table(experiment)
    fig = comparison.grouped_chart(table, "tracking_position")
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels == list(experiment.conditions)
    dots = [c.get_offsets() for c in ax.collections if len(c.get_offsets())]
    # 7 cells × 5 seeds, each a dot; encoders and ik are equal, yet on
    # their own rows
    assert sum(len(d) for d in dots) == 7 * 5
    heights = {tuple(np.round(d[:, 1], 6)) for d in dots}
    assert len(heights) == 7
    assert [t.get_text() for t in fig.legends[0].get_texts()] == [
        "vi", "encoders", "ik"]
    # 1.8 to 20.4 mm: more than a decade, so log, labelled plainly
    assert ax.get_xscale() == "log"
    assert ax.get_xlim() == pytest.approx((1.0, 50.0))  # labelled ends
    fig.canvas.draw()
    ticks = [t.get_text() for t in ax.get_xticklabels()
             if t.get_visible() and t.get_text()]
    assert set(ticks) >= {"2", "5", "10", "20"}, ticks
    assert not any("10^" in t or "×" in t or "$" in t for t in ticks)
    # the attitude spans 0.1-0.14°: linear from 0
    fig = comparison.grouped_chart(table, "tracking_attitude")
    assert fig.axes[0].get_xscale() == "linear"
    assert fig.axes[0].get_xlim()[0] == 0.0


def test_ecdfs_only_where_the_methods_differ():
    experiment = parse_experiment(EXPERIMENT, check_cells=False)
    table = _table(experiment)
    # ik converges later in position: a panel per condition it enters
    panels, agree = comparison.convergence_panels(table,
                                                  "position_converged")
    assert [title for title, _ in panels] == [
        "rigid_arm", "flexible_jib_with_long_name"]
    assert agree == ["vi_only"]  # one method: nothing to compare
    # the attitude times are the same for every method: no figure
    assert comparison.convergence_chart(table, "attitude_converged") is None
    assert comparison.agreeing_conditions(table) == ["vi_only"]


def test_the_experiment_is_named_as_given_never_by_an_absolute_path(
        tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "e.yaml").write_text(
        yaml.safe_dump(EXPERIMENT, sort_keys=False))
    experiment = compare.load_experiment("sub/e.yaml")
    assert experiment.display_name() == "sub/e.yaml"
    experiment = compare.load_experiment(tmp_path / "sub" / "e.yaml")
    assert experiment.display_name() == "sub/e.yaml"
    write_outputs(experiment, _table(experiment), tmp_path / "out")
    assert str(tmp_path) not in (tmp_path / "out" / "report.html").read_text()
    shipped = compare.load_experiment("estimators")
    assert shipped.display_name() == \
        "estimators (models/experiments/estimators.yaml)"


def test_the_outputs_appear_all_at_once_or_not_at_all(tmp_path,
                                                      monkeypatch):
    """A full disk while writing the outputs leaves the older ones as
    they were, byte for byte, and no partial file."""
    experiment = parse_experiment(EXPERIMENT, check_cells=False)
    table = _table(experiment)
    write_outputs(experiment, table, tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert {"report.html", "table.csv", "tracking_position.svg",
            "position_converged_ecdf.svg", "compare.json"} <= set(before)
    calls = []

    def full_disk(fd):
        calls.append(fd)
        if len(calls) == 4:
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(output.os, "fsync", full_disk)
    changed = [dict(r, tracking_position_median=99.0) for r in table]
    with pytest.raises(OSError, match="No space left on device.*keeps the "
                       "files it had") as info:
        write_outputs(experiment, changed, tmp_path)
    assert "\n" not in str(info.value)
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert after == before
    monkeypatch.undo()
    # and a write that succeeds replaces a symlink, not its target
    target = tmp_path.parent / f"{tmp_path.name}-precious.txt"
    target.write_text("precious")
    (tmp_path / "table.md").unlink()
    (tmp_path / "table.md").symlink_to(target)
    write_outputs(experiment, changed, tmp_path)
    assert target.read_text() == "precious"
    assert not (tmp_path / "table.md").is_symlink()


def _compare_folder(tmp_path, experiment_data, seeds):
    """A finished comparison's folder as compare leaves it, rows made
    up (the rebuild reads only the rows)."""
    folder = tmp_path / "cmp"
    folder.mkdir()
    (folder / "experiment.yaml").write_text(
        yaml.safe_dump(experiment_data, sort_keys=False))
    experiment = parse_experiment(experiment_data, check_cells=False)
    for m, c in experiment.cells():
        rows = folder / "cells" / f"{m}__{c}" / "rows"
        rows.mkdir(parents=True)
        for row in _rows(m, c, seeds):
            (rows / f"{row['seed']}.json").write_text(json.dumps(row))
    return folder


def test_drake_vio_report_rebuilds_from_the_folder(tmp_path, capsys):
    folder = _compare_folder(tmp_path, EXPERIMENT, seeds=3)
    figure = tmp_path / "figures" / "chart.svg"
    figure.parent.mkdir()
    assert cli.main(["report", str(folder), "--figure", str(figure)]) == 0
    # an older folder has no compare.json: its cells' 3 rows are used
    facts = json.loads((folder / "compare.json").read_text())
    assert facts["seeds"] == 3 and len(facts["headline"]) == 2
    with open(folder / "table.csv") as f:
        header, *lines = f.read().splitlines()
    column = header.split(",").index("tracking_position_median")
    assert float(lines[0].split(",")[column]) == pytest.approx(2.1)
    assert ">flexible_jib_with_long_name</text>" in figure.read_text()
    # rebuilt twice, the same files (no date, no random ids)
    first = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    assert cli.main(["report", str(folder)]) == 0
    assert first == {p.name: p.read_bytes() for p in folder.iterdir()
                     if p.is_file()}
    capsys.readouterr()
    # what cannot be rebuilt: one line, exit 2
    for args, message in (
            ([str(tmp_path)], "no experiment.yaml here"),
            ([str(folder), "--figure", str(tmp_path / "x.dot")],
             "must end in .svg or .png"),
            ([str(folder), "--figure", str(tmp_path / "no" / "x.svg")],
             "does not exist")):
        assert cli.main(["report", *args]) == 2
        error = capsys.readouterr().err
        assert message in error and error.count("\n") == 1, error
    (folder / "cells" / "vi__rigid_arm" / "rows" / "2.json").unlink()
    (folder / "compare.json").write_text(json.dumps({"seeds": 3}))
    assert cli.main(["report", str(folder)]) == 2
    assert "cells/vi__rigid_arm holds 2 of 3 rows" in capsys.readouterr().err


class _Page(HTMLParser):
    """What a reader sees: the text of each <svg> (in order), the
    headline's numbers and the table's cells by name."""

    def __init__(self):
        super().__init__()
        self.svg_text, self.headline, self.table = [], {}, {}
        self._svg, self._cell, self._where = 0, None, None
        self.root = {}

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "html":
            self.root = attrs
        if tag == "svg":
            self._svg += 1
            self.svg_text.append([])
        if attrs.get("id") == "headline":
            self._where = "headline"
        if attrs.get("id") == "table":
            self._where = "table"
        if "data-cell" in attrs:
            self._cell = (tag, attrs["data-cell"])

    def handle_endtag(self, tag):
        if tag == "svg":
            self._svg -= 1
        if self._cell and tag == self._cell[0]:
            self._cell = None

    def handle_data(self, data):
        if self._svg:
            self.svg_text[-1].append(data)
        if self._cell:
            target = self.headline if self._where == "headline" \
                else self.table
            target.setdefault(self._cell[1], []).append(data.strip())


def _check_page(page_file, conditions, methods=(), window_width=1280):
    probe = page_file.with_name("probe.html")
    probe.write_text(page_file.read_text().replace("</body>",
                                                   PROBE + "</body>"))
    dom = dump_dom(probe, window=f"{window_width},900")
    page = _Page()
    page.feed(dom)
    root = page.root
    assert int(root["data-scroll-width"]) <= int(root["data-client-width"]), \
        root
    assert int(root["data-widest-right"]) <= window_width, root
    charts = [" ".join(t) for t in page.svg_text[:3]]
    assert len(charts) == 3
    for text in charts:
        for name in [*conditions, *methods]:
            assert name in text, (name, text[:200])
    assert page.headline
    for cell, printed in page.headline.items():
        assert printed[0] == page.table[cell][0], cell
    return page


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason=SKIP_REASON)
def test_the_report_fits_1280_px_and_its_headline_is_the_table(tmp_path):
    """In headless Chromium at 1280 px: nothing wider than the window,
    every condition and method named in each chart's text, and every
    number of the headline equal to the table's cell it names; with 36
    conditions of one method (the sensor envelope's shape) as well."""
    experiment = parse_experiment(EXPERIMENT, check_cells=False)
    write_outputs(experiment, _table(experiment), tmp_path)
    page = _check_page(tmp_path / "report.html", experiment.conditions,
                       experiment.methods)
    assert len(page.headline) == 6  # 2 conditions × (vi + 2 others)
    envelope = compare.EXPERIMENT_DIR / "sensor_envelope.yaml"
    many = parse_experiment(yaml.safe_load(envelope.read_text("utf-8")),
                            check_cells=False)
    many.seeds = 2
    table = []
    for k, condition in enumerate(many.conditions):
        rows = _rows("vi", "rigid", 2)
        for row in rows:
            row["tracking.rms_position_error_m"] *= 1 + 0.05 * k
        table.append(cell_rows(rows, "vi_hybrid", condition, many))
    (tmp_path / "many").mkdir()
    write_outputs(many, table, tmp_path / "many")
    page = _check_page(tmp_path / "many" / "report.html", many.conditions)
    assert len(page.headline) == 2  # the best and the worst condition
    assert re.fullmatch(r"[0-9.]+", page.headline[
        "vi_hybrid|px0.3_cam10_imu100|tracking_position_p90"][0])
