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
    to ``out`` (SVG) with Graphviz's ``dot`` and writes the normalized DOT
    text beside it."""
    dot_binary = shutil.which("dot")
    if dot_binary is None:
        raise ValueError("drake-vio diagram needs Graphviz's dot program "
                         "(apt-get install graphviz)")
    out = Path(out)
    if not out.resolve().parent.is_dir():
        raise ValueError(f"--out: the folder {out.resolve().parent} does "
                         f"not exist")
    dot = closed_loop_dot(load_scenario(name=scenario_name))
    svg = subprocess.run([dot_binary, "-Tsvg"], input=dot, text=True,
                         capture_output=True, check=True).stdout
    marker = f"<!-- {_MARK}{dot_digest(dot)} -->\n"
    svg = svg.replace("<svg", marker + "<svg", 1)
    out.write_text(svg, encoding="utf-8")
    out.with_suffix(".dot").write_text(dot, encoding="utf-8")
