"""``drake-vio bench``: real-time factors side by side, in one process.

Runs, interleaved and ``--repeat`` times each, in the same process on the
same machine:

1. the closed loop of the ``paper`` scenario (no replay, 100 Hz logging);
2. the closed loop of the ``realistic`` scenario (likewise);
3. both again on the integrators they used before (error-controlled RK3;
   RK2 on the 1 ms grid), which shows what the scenarios' own integrators
   buy;
4. the all-C++ loop a Drake user would write instead: the same plant under
   Drake's ``InverseDynamicsController`` tracking the same square through
   inverse kinematics (a joint-space spline through IK solutions), with no
   Python system in the loop;

and reports the median real-time factor of each with its spread, the
ratios, and the cost per call of the observer's derivative and of the
controller's torque output, each timed alone with its inputs fixed at their
values at the end of the paper run.
"""

import json
import sys
import time

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource

from drake_vio.arm import add_hydraulic_arm
from drake_vio.scenario import load_scenario
from drake_vio.simulate import simulate
from drake_vio.trajectory import square_joint_path


def cpp_loop_realtime_factor(scenario, duration):
    """Real-time factor of plant + InverseDynamicsController + IK spline."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    arm = add_hydraulic_arm(plant)
    plant.Finalize()
    t = scenario.trajectory
    path = square_joint_path(plant, arm, t.seconds_per_side, t.start_s)
    nq = plant.num_positions()
    controller = builder.AddSystem(InverseDynamicsController(
        plant, kp=np.full(nq, 400.0), ki=np.zeros(nq), kd=np.full(nq, 40.0),
        has_reference_acceleration=True))
    desired = builder.AddSystem(TrajectorySource(path, 1))
    accel = builder.AddSystem(TrajectorySource(path.derivative(2)))
    state = plant.get_state_output_port()
    builder.Connect(state, controller.get_input_port_estimated_state())
    builder.Connect(desired.get_output_port(),
                    controller.get_input_port_desired_state())
    builder.Connect(accel.get_output_port(),
                    controller.get_input_port_desired_acceleration())
    builder.Connect(controller.get_output_port_control(),
                    plant.get_actuation_input_port())
    LogVectorOutput(state, builder, scenario.log_period_s)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    context.SetAccuracy(scenario.simulator.accuracy)
    simulator.get_mutable_integrator().set_target_accuracy(
        scenario.simulator.accuracy)
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context),
                       path.value(0.0).ravel())
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    return duration / (time.perf_counter() - start)


def _cost_per_call(fn, calls=2000):
    fn()
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return 1e6 * (time.perf_counter() - start) / calls


def _isolated_context(system, root_context):
    """A context of ``system`` alone: its state from ``root_context`` and
    every input fixed at the value it had there."""
    own = system.GetMyContextFromRoot(root_context)
    context = system.CreateDefaultContext()
    context.SetTimeStateAndParametersFrom(own)
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i)
        if port.HasValue(own):
            port.FixValue(context, port.EvalAbstract(own))
    return context


def per_call_costs(handles):
    """µs per observer derivative and per controller torque output, each
    system alone with its inputs fixed at their end-of-run values; the
    state (observer) or the encoder input (controller) is nudged every call
    so that no cache answers."""
    root = handles["simulator"].get_context()
    observer, controller = handles["observer"], handles["controller"]
    observer_context = _isolated_context(observer, root)
    controller_context = _isolated_context(controller, root)
    derivatives = observer.AllocateTimeDerivatives()
    x0 = observer_context.get_continuous_state_vector().CopyToVector()
    joint_port = controller.GetInputPort("joint_state")
    q0 = joint_port.Eval(controller_context).copy()
    torque = controller.GetOutputPort("torque")
    tick = [0]

    def observer_call():
        tick[0] += 1
        x = x0.copy()
        x[12] += 1e-12 * (tick[0] % 2)
        observer_context.SetContinuousState(x)
        observer.CalcTimeDerivatives(observer_context, derivatives)

    def controller_call():
        tick[0] += 1
        q = q0.copy()
        q[0] += 1e-12 * (tick[0] % 2)
        joint_port.FixValue(controller_context, q)
        torque.Eval(controller_context)

    return {"observer_derivative_us": _cost_per_call(observer_call),
            "controller_torque_us": _cost_per_call(controller_call)}


# The loops timed, by name: (scenario, YAML merged over it). The last two
# are the same scenarios on the integrators they used before (error-
# controlled RK3; RK2 on the 1 ms grid), to show what the scenarios' own
# integrators buy (docs/performance.md).
LOOPS = {
    "paper": ("paper", None),
    "realistic": ("realistic", None),
    "paper_rk3_error_controlled": (
        "paper", "simulator: {integration_scheme: runge_kutta3, "
                 "use_error_control: true, accuracy: 1.0e-4}"),
    "realistic_rk2": (
        "realistic", "simulator: {integration_scheme: runge_kutta2}"),
}


def _scenario(name, duration):
    base, text = LOOPS[name]
    scenario = load_scenario(name=base, text=text)
    if duration is not None:
        scenario.duration = duration
    return scenario


def run(duration=None, repeat=3):
    """Times every loop ``repeat`` times, interleaved (so that a busy spell
    of the machine hits all of them alike), and reports the median real-
    time factor of each with its spread."""
    walls = {name: [] for name in LOOPS}
    cpp = []
    per_call = None
    paper = load_scenario(name="paper")
    length = duration if duration is not None else paper.duration
    for round_ in range(repeat):
        for name in LOOPS:
            scenario = _scenario(name, duration)
            print(f"bench {round_ + 1}/{repeat}: {name} "
                  f"({scenario.duration:.0f} s simulated) …", file=sys.stderr)
            handles, _, wall, _ = simulate(scenario, progress=False)
            walls[name].append(wall)
            if name == "paper" and per_call is None:
                per_call = per_call_costs(handles)
        print(f"bench {round_ + 1}/{repeat}: all-C++ inverse-dynamics loop …",
              file=sys.stderr)
        cpp.append(cpp_loop_realtime_factor(paper, length))
    results = {}
    for name, values in walls.items():
        simulated = _scenario(name, duration).duration
        factors = sorted(simulated / w for w in values)
        results[name] = {"simulated_s": simulated,
                         "wall_s": sorted(values),
                         "realtime_factor": float(np.median(factors)),
                         "realtime_factor_min_max": [factors[0],
                                                     factors[-1]]}
    results["per_call"] = per_call
    results["cpp_inverse_dynamics"] = {
        "simulated_s": length, "realtime_factor": float(np.median(cpp)),
        "realtime_factor_min_max": [min(cpp), max(cpp)]}
    rtf = {name: results[name]["realtime_factor"] for name in walls}
    cpp_rtf = results["cpp_inverse_dynamics"]["realtime_factor"]
    results["ratios"] = {
        "paper_over_cpp": rtf["paper"] / cpp_rtf,
        "realistic_over_cpp": rtf["realistic"] / cpp_rtf,
        "paper_over_realistic": rtf["paper"] / rtf["realistic"],
        "paper_over_paper_rk3": rtf["paper"]
        / rtf["paper_rk3_error_controlled"],
        "realistic_over_realistic_rk2": rtf["realistic"]
        / rtf["realistic_rk2"],
    }
    results["repeat"] = repeat
    return results


def main(duration=None, repeat=3):
    results = run(duration, repeat)
    print(json.dumps(results, indent=2))
    rows = [("paper closed loop", results["paper"]),
            ("realistic closed loop", results["realistic"]),
            ("paper, RK3 1e-4", results["paper_rk3_error_controlled"]),
            ("realistic, RK2", results["realistic_rk2"]),
            ("all-C++ IDC + IK loop", results["cpp_inverse_dynamics"])]
    print(f"\nreal-time factor (simulated s per wall s), same process, "
          f"median of {repeat} [min – max]:")
    for label, entry in rows:
        low, high = entry["realtime_factor_min_max"]
        print(f"  {label:24s} {entry['realtime_factor']:8.2f}×   "
              f"[{low:.2f} – {high:.2f}]")
    for key, value in results["per_call"].items():
        print(f"  {key:24s} {value:8.1f} µs")
