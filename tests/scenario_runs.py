"""One closed-loop run of a named scenario with overrides, as metrics; a
``drake-vio simulate`` process caught once its run has started."""

import subprocess
import sys
import time

from drake_vio.scenario import load_scenario
from drake_vio.simulate import metrics, series, simulate


def run_metrics(text, name="paper"):
    """metrics.json's content for scenario ``name`` with the YAML
    overrides ``text`` (no progress, no results folder)."""
    scenario = load_scenario(name=name, text=text)
    handles, data, wall, status = simulate(scenario, progress=False)
    return metrics(scenario, handles, data, wall,
                   series(scenario, handles, data), status)


def start_simulate(folder, text):
    """A ``drake-vio simulate --no-replay --out X`` process of the
    scenario text ``text`` in ``folder``, returned once its run has
    started (its staging folder ``.X.partial-*`` exists)."""
    process = subprocess.Popen(
        [sys.executable, "-m", "drake_vio.cli", "simulate", "--no-replay",
         "--out", "X", "--scenario-text", text],
        cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    deadline = time.time() + 120
    while not list(folder.glob(".X.partial-*")):
        assert time.time() < deadline and process.poll() is None
        time.sleep(0.1)
    return process
