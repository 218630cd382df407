"""Instructions of a window of simulated steps, counted by callgrind.

Not a test: the measurement behind docs/performance.md, "Issue 31".
Instruction counts do not depend on the machine's load, unlike wall
time. The loop is built and started as ``simulate.run_closed_loop``
starts it (the scenario's simulator, its estimate, the run monitor), run
uninstrumented to ``start`` seconds, then counted for ``window`` seconds.
Run it from the checkout to measure (PYTHONPATH=.)::

    valgrind --tool=callgrind --instr-atstart=no --collect-atstart=no \\
        --callgrind-out-file=/tmp/cg.out \\
        "$(python3 -c "import sys; print(sys.executable)")" \\
        tests/callgrind_steps.py realistic 2.0 0.3
    python3 tests/callgrind_steps.py --total /tmp/cg.out

The interpreter must be named itself (valgrind would trace a pyenv shim,
not Python). Counting starts and stops through callgrind's client
requests, from a two-function C helper compiled on first use (gcc,
valgrind/callgrind.h).
"""

import ctypes
import subprocess
import sys
import tempfile
from pathlib import Path

_HELPER = r"""
#include <valgrind/callgrind.h>
void cg_start(void) {
    CALLGRIND_START_INSTRUMENTATION;
    CALLGRIND_TOGGLE_COLLECT;
}
void cg_stop(void) {
    CALLGRIND_TOGGLE_COLLECT;
    CALLGRIND_STOP_INSTRUMENTATION;
}
"""


def _helper():
    folder = Path(tempfile.gettempdir()) / "drake_vio_callgrind"
    folder.mkdir(exist_ok=True)
    lib = folder / "cg_toggle.so"
    if not lib.exists():
        source = folder / "cg_toggle.c"
        source.write_text(_HELPER)
        subprocess.run(["gcc", "-O1", "-shared", "-fPIC", "-o", str(lib),
                        str(source)], check=True)
    return ctypes.CDLL(str(lib))


def total(path):
    """The collected instruction count of a callgrind output file."""
    counts = [int(line.split()[1])
              for line in Path(path).read_text().splitlines()
              if line.startswith(("summary:", "totals:"))]
    if not counts:
        raise ValueError(f"{path}: no summary line")
    return max(counts)


def main(name, start, window):
    from drake_vio.report.progress import progress_monitor  # noqa: F401
    from drake_vio.run_status import RunMonitor
    from drake_vio.scenario import load_scenario
    from drake_vio.simulate import (
        build_closed_loop,
        set_initial_estimate,
        start_simulator,
    )

    scenario = load_scenario(name=name)
    scenario.duration = start + window
    # The wall-clock watchdog would stop a run slowed down by valgrind.
    scenario.failure.min_realtime_fraction = 1e-12
    handles = build_closed_loop(scenario, None)
    simulator = start_simulator(scenario, handles)
    context = simulator.get_mutable_context()
    set_initial_estimate(scenario, handles, context)
    monitor = RunMonitor(handles, scenario.failure, None,
                         estimate_in_loop=handles.estimate_in_loop)
    simulator.set_monitor(monitor)
    simulator.AdvanceTo(start)
    helper = _helper()
    helper.cg_start()
    simulator.AdvanceTo(start + window)
    helper.cg_stop()
    print(f"{name}: counted [{start}, {context.get_time()}] s, "
          f"{monitor.status}")


if __name__ == "__main__":
    if sys.argv[1] == "--total":
        print(total(sys.argv[2]))
    else:
        main(sys.argv[1], float(sys.argv[2]), float(sys.argv[3]))
