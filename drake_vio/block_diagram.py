"""The closed loop's block diagram (the paper's missing Fig. 1), from
Drake's Graphviz export of the diagram that ``build_closed_loop`` builds.

Drake names Graphviz nodes after system ids, which depend on how many
systems a process has made before, and lists edges in a process-dependent
order; ``closed_loop_dot`` renumbers the ids in order of appearance and
sorts the edges, so the text depends on the code alone. The SVG carries
the SHA-256 of that text in a comment, so a test can check that the
committed ``diagrams/closed_loop.svg`` matches the code without Graphviz.
"""

import hashlib
import re
import shutil
import subprocess
from pathlib import Path

from drake_vio.diagram import build_closed_loop
from drake_vio.report.output import write_atomic
from drake_vio.scenario import load_scenario

DIAGRAM_DIR = Path(__file__).resolve().parents[1] / "diagrams"
_MARK = "drake-vio-dot-sha256:"


def closed_loop_dot(scenario=None):
    """Normalized Graphviz text of the closed loop (blocks, ports and
    connections; subsystems of the sensor blocks collapsed)."""
    scenario = scenario or load_scenario(name="realistic")
    diagram = build_closed_loop(scenario, log=False,
                                geometry=True).diagram
    dot = diagram.GetGraphvizString(max_depth=1)
    ids = {}

    def renumber(match):
        number = match.group(2)
        if number not in ids:
            ids[number] = str(len(ids))
        return match.group(1) + ids[number]

    # System ids appear as "digraph _<id>", "cluster<id>…" and node "s<id>".
    dot = re.sub(r"(digraph _|cluster|\bs)(\d+)", renumber, dot)
    # Drake emits the edges in a process-dependent order: sort them in place.
    lines = dot.split("\n")
    slots = [i for i, line in enumerate(lines) if " -> " in line]
    for i, line in zip(slots, sorted(lines[i] for i in slots), strict=True):
        lines[i] = line
    return "\n".join(lines)


def dot_digest(dot):
    return hashlib.sha256(dot.encode()).hexdigest()


def svg_digest(svg_text):
    """The DOT digest recorded in an SVG written by write_block_diagram."""
    match = re.search(_MARK + r"([0-9a-f]{64})", svg_text)
    return match.group(1) if match else None


def write_block_diagram(out, scenario_name="realistic"):
    """Renders the closed loop of the built-in scenario ``scenario_name``
    in the format ``out``'s suffix names: ``.svg`` (Graphviz's ``dot``;
    the normalized DOT text is written beside it, as the committed pairs
    in diagrams/ are) or ``.dot`` (the DOT text alone). Each file is
    written whole (a temporary file renamed over it) and never through a
    symbolic link."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".svg", ".dot"):
        raise ValueError(f"--out: {out} must end in .svg (the rendered "
                         f"diagram) or .dot (its Graphviz text)")
    if not out.resolve().parent.is_dir():
        raise ValueError(f"--out: the folder {out.resolve().parent} does "
                         f"not exist")
    targets = [out] if suffix == ".dot" else [out, out.with_suffix(".dot")]
    for target in targets:
        if target.is_symlink():
            raise ValueError(f"--out: {target} is a symbolic link; name the "
                             f"file itself")
        if target.exists() and not target.is_file():
            raise ValueError(f"--out: {target} is not a file")
    dot_binary = shutil.which("dot")
    if suffix == ".svg" and dot_binary is None:
        raise ValueError("drake-vio diagram needs Graphviz's dot program "
                         "(apt-get install graphviz) for an SVG; --out "
                         "x.dot writes the DOT text without it")
    dot = closed_loop_dot(load_scenario(name=scenario_name))
    if suffix == ".dot":
        write_atomic(out, dot)
        return
    svg = subprocess.run([dot_binary, "-Tsvg"], input=dot, text=True,
                         capture_output=True, check=True).stdout
    marker = f"<!-- {_MARK}{dot_digest(dot)} -->\n"
    svg = svg.replace("<svg", marker + "<svg", 1)
    write_atomic(out, svg)
    write_atomic(out.with_suffix(".dot"), dot)
