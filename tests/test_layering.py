"""The package's imports run one way, as the README's layout section says:
cli → runs → wiring → blocks → base (a module may use its own layer and
those below); report is used by runs and imports only base."""

import ast
from pathlib import Path

import pytest

import drake_vio

PACKAGE = Path(drake_vio.__file__).parent
BASE = {"lie", "lie_floats", "arm", "jib", "validation", "scratch",
        "landmarks", "calibration"}
BLOCKS = {"actuation", "friction", "sensors", "observer", "controller",
          "trajectory", "run_status"}
WIRING = {"scenario", "diagram", "closed_loop", "loop", "modes"}
RUNS = {"simulate", "sweep", "bench", "block_diagram", "demos", "compare",
        "jib_margin"}
LAYERS = {**{m: 0 for m in BASE}, **{m: 1 for m in BLOCKS},
          **{m: 2 for m in WIRING}, **{m: 3 for m in RUNS},
          "report": 3, "cli": 4}


def _top(module):
    """The first component after drake_vio (``controller`` for
    drake_vio.controller.kernel)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _imports(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and \
                node.module.startswith("drake_vio"):
            yield node.module
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names
                        if a.name.startswith("drake_vio"))


MODULES = sorted(p for p in PACKAGE.rglob("*.py")
                 if "models" not in p.relative_to(PACKAGE).parts)


@pytest.mark.parametrize("path", MODULES,
                         ids=[str(p.relative_to(PACKAGE)) for p in MODULES])
def test_imports_point_down(path):
    relative = path.relative_to(PACKAGE).with_suffix("")
    top = relative.parts[0]
    if top == "__init__":
        return
    assert top in LAYERS, f"{top}: give the new module a layer here"
    for module in _imports(path):
        target = _top(module)
        if not target or target == top:
            continue
        assert target in LAYERS, f"{module}: unknown module"
        if top == "report":
            assert LAYERS[target] == 0, (
                f"report/{relative.name} imports {module}: report reads "
                f"results and builds nothing")
        else:
            assert LAYERS[target] <= LAYERS[top], (
                f"{relative} imports {module}, which is above it")
