"""One closed-loop run of a named scenario with overrides, as metrics."""

from drake_vio.scenario import load_scenario
from drake_vio.simulate import metrics, series, simulate


def run_metrics(text, name="paper"):
    """metrics.json's content for scenario ``name`` with the YAML
    overrides ``text`` (no progress, no results folder)."""
    scenario = load_scenario(name=name, text=text)
    handles, data, wall, status = simulate(scenario, progress=False)
    return metrics(scenario, handles, data, wall,
                   series(scenario, handles, data), status)
