"""Per-run data lives in the context: one diagram serves two contexts
interleaved step by step, and each gets the run it gets alone."""

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.math import RollPitchYaw
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from drake_vio.diagram import build_closed_loop
from drake_vio.scenario import load_scenario


def _simulator(scenario, handles, seed, rpy):
    simulator = Simulator(handles.diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    context.SetAccuracy(scenario.simulator.accuracy)
    handles.diagram.SetRandomContext(context, RandomGenerator(seed))
    plant, observer = handles.plant, handles.observer
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context),
                       handles.q0)
    observer.set_estimate(
        observer.GetMyMutableContextFromRoot(context),
        RollPitchYaw(np.radians(rpy)).ToRotationMatrix().matrix(),
        [0.0, 0.0, 0.0], [3.5, 0.2, 1.1])
    simulator.Initialize()
    return simulator


def _logs(handles, simulator):
    context = simulator.get_context()
    return {name: log.FindLog(context).data().copy()
            for name, log in handles.logs.items()}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper", "realistic"])
def test_two_interleaved_contexts_equal_two_separate_runs(name):
    scenario = load_scenario(name=name, text="{duration: 1.6}")
    handles = build_closed_loop(scenario)
    starts = [(3, [10.0, -20.0, 150.0]), (4, [170.0, 5.0, -60.0])]
    times = np.arange(1, 161) * 0.01  # the same stops for every run
    alone = []
    for seed, rpy in starts:
        simulator = _simulator(scenario, handles, seed, rpy)
        for t in times:
            simulator.AdvanceTo(t)
        alone.append(_logs(handles, simulator))
    both = [_simulator(scenario, handles, seed, rpy) for seed, rpy in starts]
    for t in times:
        for simulator in both:
            simulator.AdvanceTo(t)
    for run, simulator in zip(alone, both, strict=True):
        logs = _logs(handles, simulator)
        for key, data in run.items():
            np.testing.assert_array_equal(logs[key], data, err_msg=key)
    # The two starts differ (the test compares two different runs).
    assert not np.array_equal(alone[0]["estimate"], alone[1]["estimate"])
