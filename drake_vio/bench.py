"""``drake-vio bench``: real-time factors side by side, in one process.

Runs, interleaved and ``--repeat`` times each, in the same process on the
same machine:

1. the closed loop of the ``paper`` scenario (no replay, 100 Hz logging);
2. the closed loops of the ``realistic`` and ``hydraulic`` scenarios
   (likewise);
3. both again on the integrators they used before (error-controlled RK3;
   RK2 on the 1 ms grid), which shows what the scenarios' own integrators
   buy;
4. the yardstick, per scenario (``paper``, ``realistic``, ``hydraulic``):
   the joint-space loop a Drake user would write instead, Drake's
   ``InverseDynamicsController`` tracking the square through an IK joint
   spline, built by diagram.py from the scenario itself with
   ``loop.controller_law: joint_space_ik`` (``JointSpaceIkController``) and
   without the IMU, the camera and the observer, which that controller does
   not read: the same plant with its joint friction, the same encoders,
   control hold, actuation and integrator (``start_simulator``) as the
   loop it is compared with; and the same again without the friction (its
   two blocks, the plant's and the compensation's, are Python systems),
   which says what they cost (``joint_space_yardstick``);

and reports the median real-time factor of each with its spread, the
ratios, the cost per call of the observer's derivative and of the
controller's torque output, each timed alone with its inputs fixed at their
values at the end of the paper run, the cost per call of each
formula's numpy reference against its float kernel, and each estimator's
cost per update and per simulated second at the realistic rates
(``estimator_costs``).
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from pydrake.systems.framework import Diagram

from drake_vio.controller import reference
from drake_vio.controller.gains import ControllerGains
from drake_vio.controller.kernel import CorrectedLaw
from drake_vio.diagram import build_closed_loop
from drake_vio.landmarks import DEFAULT_LANDMARKS_W
from drake_vio.lie import psi, quaternion_from_rotation, rodrigues
from drake_vio.observer import invariant_ekf
from drake_vio.observer import kernel as observer_kernel
from drake_vio.observer import reference as observer_reference
from drake_vio.observer.gains import ObserverGains, landmark_geometry
from drake_vio.scenario import load_scenario
from drake_vio.simulate import run_closed_loop, start_simulator

# The scenarios the yardstick is built for, and the text that makes each
# one's loop the joint-space baseline.
YARDSTICKS = ("paper", "realistic", "hydraulic")
_JOINT_SPACE = "loop: {controller_law: joint_space_ik}"


def joint_space_yardstick(name, duration=None, friction=True):
    """The yardstick of scenario ``name``, ready to run: (scenario, its
    ClosedLoop, its started Simulator).

    The scenario's own closed loop with ``loop.controller_law:
    joint_space_ik`` (IK spline + ``InverseDynamicsController`` + friction
    compensation: ``JointSpaceIkController``), built by
    ``build_closed_loop`` without the estimation (IMU, camera, observer:
    the joint-space controller reads the encoders alone, so they would
    only run beside it) and logging the state only, and started by
    ``start_simulator`` as every run is: the scenario's SimulatorConfig,
    hence the same integrator and step grid as the loop it is compared
    with, and its control-rate hold if it has one.
    ``friction`` False: the plant without its joint friction and the
    controller without its compensation (not a physical arm; what the two
    Python blocks cost). On ``hydraulic`` the valves, cylinders and force
    loop are in (Python blocks, the cylinders' own friction included):
    it is the same plant, not an all-C++ loop."""
    scenario = load_scenario(name=name, text=_JOINT_SPACE)
    if duration is not None:
        scenario.duration = duration
    handles = build_closed_loop(scenario, log=("state",), estimation=False,
                                friction=friction)
    return scenario, handles, start_simulator(scenario, handles)


def python_leaf_systems(diagram):
    """Path names of the leaf systems of ``diagram`` (at any depth) that
    are written in Python, i.e. that cross into the interpreter when
    evaluated."""
    names = []
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            names += python_leaf_systems(system)
        elif not type(system).__module__.startswith("pydrake"):
            names.append(system.GetSystemPathname())
    return sorted(names)


def yardstick_realtime_factor(name, duration=None, friction=True):
    """(real-time factor, ClosedLoop, Simulator) of one run of
    ``joint_space_yardstick``; like ``simulate``, the wall time of
    ``AdvanceTo`` alone."""
    scenario, handles, simulator = joint_space_yardstick(name, duration,
                                                         friction)
    start = time.perf_counter()
    simulator.AdvanceTo(scenario.duration)
    return (scenario.duration / (time.perf_counter() - start), handles,
            simulator)


def _yardstick_entry(name, duration, friction, factors, handles,
                     simulator):
    """The results entry of one scenario's yardstick."""
    scenario = load_scenario(name=name, text=_JOINT_SPACE)
    config = scenario.simulator
    factors = sorted(factors)
    hold = handles.control_hold
    return {
        "simulated_s": duration if duration is not None
        else scenario.duration,
        "realtime_factor": float(np.median(factors)),
        "realtime_factor_min_max": [factors[0], factors[-1]],
        "steps": simulator.get_num_steps_taken(),
        "integration_scheme": config.integration_scheme,
        "max_step_size": config.max_step_size,
        "use_error_control": config.use_error_control,
        "control_hold_s": None if hold is None else hold.period(),
        "friction": friction,
        "python_blocks": python_leaf_systems(handles.diagram)}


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


def per_call_costs(loop_run):
    """µs per observer derivative and per controller torque output of
    ``loop_run`` (a ``simulate.ClosedLoopRun``), each system alone with its
    inputs fixed at their end-of-run values; the state (observer) or the
    encoder input (controller) is nudged every call so that no cache
    answers."""
    root = loop_run.simulator.get_context()
    observer, controller = loop_run.loop.observer, loop_run.loop.controller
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


def _observer_inputs(R, p):
    """The hybrid observer's kernel inputs for the default landmarks seen
    from pose (R, p), the paper's gains: the geometry, the reference's
    frame statistics, and their float forms."""
    geometry = landmark_geometry(DEFAULT_LANDMARKS_W, [True] * 6,
                                 ObserverGains())
    y = (DEFAULT_LANDMARKS_W - np.asarray(p)) @ R
    stats = observer_reference.frame_statistics(y, geometry)
    gravity = np.array([0.0, 0.0, -9.81])
    x = np.zeros(observer_kernel.STATE_SIZE)
    x[observer_kernel.Q_HAT] = quaternion_from_rotation(R)
    x[observer_kernel.DELTA_Q] = [1.0, 0.0, 0.0, 0.0]
    return SimpleNamespace(
        geometry=geometry, stats=stats, gravity=gravity, x=x.tolist(),
        rows=[tuple(r) for r in y.tolist()],
        weights=tuple(geometry.weights.tolist()),
        offsets=[tuple(w) for w in geometry.weighted_offsets.tolist()],
        C=tuple(stats.C.ravel().tolist()), s=tuple(stats.s.tolist()),
        p_c=tuple(geometry.centroid.tolist()),
        candidates=[tuple(Rq.ravel().tolist())
                    for Rq in geometry.candidates],
        k_R=ObserverGains().attitude_gain(gravity))


def kernel_costs(calls=2000):
    """µs per call of each formula's numpy reference and of its float
    kernel on the same random inputs, and their ratio (docs/performance.md,
    "Kernels")."""
    rng = np.random.default_rng(0)
    gains = ControllerGains.paper()
    law = CorrectedLaw(gains)
    R_e = rodrigues(2.0, rng.normal(size=3))
    p_e, z, z_d, zdot_d = (rng.normal(size=n) for n in (3, 6, 6, 6))
    X_e = psi(R_e, p_e)
    Rt, pt = tuple(R_e.ravel().tolist()), tuple(p_e.tolist())
    zt, z_dt, zdot_dt = (tuple(v.tolist()) for v in (z, z_d, zdot_d))

    o = _observer_inputs(R_e, [3.3, 0.0, 1.0])
    geometry, stats, gravity = o.geometry, o.stats, o.gravity
    gyro, accel = rng.normal(size=3), rng.normal(size=3)
    pairs = {
        "controller_flow": (
            lambda: (reference.commanded_twist_rate(
                X_e, z, z_d, zdot_d, 0.1, 2, gains),
                reference.theta_rate(X_e, 0.1, 2, gains)),
            lambda: law.flow(Rt, pt, zt, 0.1, 2, z_dt, zdot_dt)),
        "controller_jump_test": (
            lambda: reference.jump_target(X_e, 0.1, 2, gains),
            lambda: law.jump_test(Rt, pt, 0.1, 2)),
        "observer_flow": (
            lambda: observer_reference.flow(
                R_e, p_e, p_e, gyro, accel, stats, geometry, ObserverGains(),
                gravity),
            lambda: observer_kernel.flow(
                o.x, gyro.tolist(), accel.tolist(), o.C, o.s,
                geometry.total_weight, o.p_c, o.k_R, 25.0, 6.0,
                gravity.tolist())),
        "observer_jump_test": (
            lambda: observer_reference.jump_margin(R_e, stats, geometry),
            lambda: observer_kernel.jump_margin(Rt, o.C, o.candidates)),
    }
    out = {}
    for name, (slow, fast) in pairs.items():
        reference_us = _cost_per_call(slow, calls)
        kernel_us = _cost_per_call(fast, calls)
        out[name] = {"reference_us": reference_us, "kernel_us": kernel_us,
                     "reference_over_kernel": reference_us / kernel_us}
    return out


# Calls per simulated second in the realistic scenario: 1 ms steps with
# one derivative evaluation each (semi-explicit Euler), 30 Hz frames, the
# hybrid observer's jump test at each frame pickup and at its 10 Hz
# housekeeping; the InEKF propagates at the 200 Hz IMU, updates at 30 Hz
# and carries its estimate to the present at each step.
REALISTIC_RATES = {"steps": 1000, "frames": 30, "jump_tests": 40,
                   "imu": 200}


def estimator_costs(calls=2000):
    """µs per update of each estimator's runtime formulas on realistic
    inputs (6 landmarks), and the resulting ms of estimator work per
    simulated second at ``REALISTIC_RATES``."""
    rng = np.random.default_rng(1)
    gravity = np.array([0.0, 0.0, -9.81])
    R = rodrigues(0.3, rng.normal(size=3))
    v, p = rng.normal(size=3) * 0.1, np.array([3.3, 0.0, 1.0])
    gyro, accel = rng.normal(size=3) * 0.1, R.T @ -gravity
    y = (DEFAULT_LANDMARKS_W - p) @ R
    Sigma = np.repeat(np.eye(3)[None] * 1e-5, len(y), axis=0)
    rates = REALISTIC_RATES
    out = {}
    for name, bias_states in (("invariant_ekf", False),
                              ("invariant_ekf_bias", True)):
        config = invariant_ekf.InvariantEkfConfig(bias_states=bias_states)
        P = invariant_ekf.initial_covariance(config, v, p)
        bias = np.zeros(6) if bias_states else None
        Q_c = invariant_ekf.AssumedImuNoise(1.75e-4, 6e-4, 2e-5, 3e-3) \
            .continuous_covariance(bias_states)
        propagate = _cost_per_call(lambda P=P, bias=bias, Q_c=Q_c: (
            invariant_ekf.propagate(R, v, p, bias, P, gyro, accel, gravity,
                                    0.005, Q_c)), calls)
        update = _cost_per_call(lambda P=P, bias=bias: invariant_ekf.update(
            R, v, p, bias, P, DEFAULT_LANDMARKS_W, y, Sigma), calls)
        floats = (tuple(R.ravel().tolist()), tuple(v.tolist()),
                  tuple(p.tolist()), tuple(gyro.tolist()),
                  tuple(accel.tolist()), tuple(gravity.tolist()))
        carry = _cost_per_call(
            lambda floats=floats: invariant_ekf.carry_floats(*floats, 0.002),
            calls)
        out[name] = {
            "propagate_us": propagate, "update_us": update,
            "carry_us": carry,
            "per_simulated_s_ms": 1e-3 * (rates["imu"] * propagate
                                          + rates["frames"] * update
                                          + rates["steps"] * carry)}
    o = _observer_inputs(R, p)
    Rt = tuple(R.ravel().tolist())
    flow = _cost_per_call(lambda: observer_kernel.flow(
        o.x, gyro.tolist(), accel.tolist(), o.C, o.s,
        o.geometry.total_weight, o.p_c, o.k_R, 25.0, 6.0, gravity.tolist()),
        calls)
    frame = _cost_per_call(lambda: observer_kernel.frame_statistics(
        o.rows, o.weights, o.offsets), calls)
    jump = _cost_per_call(lambda: observer_kernel.jump_margin(
        Rt, o.C, o.candidates), calls)
    out["hybrid"] = {
        "flow_us": flow, "frame_us": frame, "jump_test_us": jump,
        "per_simulated_s_ms": 1e-3 * (rates["steps"] * flow
                                      + rates["frames"] * frame
                                      + rates["jump_tests"] * jump)}
    return out


# The loops timed, by name: (scenario, YAML merged over it). The
# ``_sampled`` and ``_continuous`` loops are the same scenarios with the
# other forms of the two hybrid blocks (drake_vio/loop.py; hydraulic ships
# the sampled ones, realistic the continuous ones); the last two are the
# same scenarios on the integrators they used before (error-controlled
# RK3; RK2 on the 1 ms grid), to show what the scenarios' own integrators
# buy (docs/performance.md).
_SAMPLED = "loop: {observer_form: sampled, controller_form: sampled}"
_CONTINUOUS = ("loop: {observer_form: continuous, "
               "controller_form: continuous}")
LOOPS = {
    "paper": ("paper", None),
    "realistic": ("realistic", None),
    "hydraulic": ("hydraulic", None),
    "realistic_sampled": ("realistic", _SAMPLED),
    "hydraulic_continuous": ("hydraulic", _CONTINUOUS),
    "paper_rk3_error_controlled": (
        "paper", "simulator: {integration_scheme: runge_kutta3, "
                 "use_error_control: true, accuracy: 1.0e-4}"),
    "realistic_rk2": (
        "realistic", "simulator: {integration_scheme: runge_kutta2}"),
    # realistic through the rendered camera (docs/camera.md, "Cost").
    "realistic_rendered": ("realistic_rendered", None),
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
    yardsticks = {(name, friction): [] for name in YARDSTICKS
                  for friction in (True, False)}
    yardstick_loops = {}
    per_call = None
    for round_ in range(repeat):
        for name in LOOPS:
            scenario = _scenario(name, duration)
            print(f"bench {round_ + 1}/{repeat}: {name} "
                  f"({scenario.duration:.0f} s simulated) …", file=sys.stderr)
            loop_run = run_closed_loop(scenario, progress=False)
            walls[name].append(loop_run.wall)
            if name == "paper" and per_call is None:
                per_call = per_call_costs(loop_run)
        for name, friction in yardsticks:
            print(f"bench {round_ + 1}/{repeat}: joint-space yardstick of "
                  f"{name}{'' if friction else ', no friction'} …",
                  file=sys.stderr)
            factor, handles, simulator = yardstick_realtime_factor(
                name, duration, friction)
            yardsticks[name, friction].append(factor)
            yardstick_loops[name, friction] = handles, simulator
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
    results["kernels"] = kernel_costs()
    results["estimators"] = estimator_costs()
    for key, friction in (("cpp_joint_space", True),
                          ("cpp_joint_space_no_friction", False)):
        results[key] = {
            name: _yardstick_entry(name, duration, friction,
                                   yardsticks[name, friction],
                                   *yardstick_loops[name, friction])
            for name in YARDSTICKS}
    # The old key, kept for readers of earlier figures: it was a second
    # copy of the loop (no joint friction, error-controlled integrator)
    # and is now the paper scenario's yardstick (module docstring).
    results["cpp_inverse_dynamics"] = dict(
        results["cpp_joint_space"]["paper"],
        note="alias of cpp_joint_space.paper (until issue 21: a frictionless "
             "copy of the loop on an error-controlled integrator)")
    rtf = {name: results[name]["realtime_factor"] for name in walls}

    def yardstick(name, key="cpp_joint_space"):
        return results[key][name]["realtime_factor"]

    results["ratios"] = {
        "paper_over_cpp": rtf["paper"] / yardstick("paper"),
        "realistic_over_cpp": rtf["realistic"] / yardstick("realistic"),
        "paper_over_realistic": rtf["paper"] / rtf["realistic"],
        "hydraulic_over_realistic": rtf["hydraulic"] / rtf["realistic"],
        "realistic_sampled_over_realistic": rtf["realistic_sampled"]
        / rtf["realistic"],
        "hydraulic_over_hydraulic_continuous": rtf["hydraulic"]
        / rtf["hydraulic_continuous"],
        "paper_over_paper_rk3": rtf["paper"]
        / rtf["paper_rk3_error_controlled"],
        "realistic_over_realistic_rk2": rtf["realistic"]
        / rtf["realistic_rk2"],
        # The rendered camera's cost: wall per simulated second against
        # realistic's (docs/camera.md, "Cost"; the bound is 4).
        "realistic_rendered_cost_over_realistic": rtf["realistic"]
        / rtf["realistic_rendered"],
    }
    # Per scenario, on the same plant, grid and integrator: the Python loop
    # over its yardstick, with and without the friction blocks in the
    # yardstick, and what those blocks cost the yardstick.
    for name in YARDSTICKS:
        results["ratios"].update({
            f"{name}_over_cpp_same_grid": rtf[name] / yardstick(name),
            f"{name}_over_cpp_same_grid_no_friction":
                rtf[name] / yardstick(name, "cpp_joint_space_no_friction"),
            f"cpp_same_grid_{name}_no_friction_over_friction":
                yardstick(name, "cpp_joint_space_no_friction")
                / yardstick(name)})
    results["repeat"] = repeat
    return results


# Run in a fresh interpreter on the checkout under test: the wall time of
# one closed loop (building excluded), as a line of JSON. A 1 s run first
# takes the one-off costs of a process's first simulation (lazy imports,
# first-call set-up), which a sweep worker pays once, out of the timing.
# argv: scenario name, duration ("none": the scenario's), and the
# scenario text merged over it (empty: none).
_ONE_LOOP = """
import json, sys
from drake_vio.scenario import load_scenario
from drake_vio.simulate import simulate
extra = {"text": sys.argv[3]} if sys.argv[3] else {}
scenario = load_scenario(name=sys.argv[1], **extra)
warm_up = load_scenario(name=sys.argv[1], **extra)
warm_up.duration = 1.0
simulate(warm_up, progress=False)
if sys.argv[2] != "none":
    scenario.duration = float(sys.argv[2])
_, _, wall, status = simulate(scenario, progress=False)
print(json.dumps({"wall_s": wall, "simulated_s": scenario.duration,
                  "status": status.status,
                  "reason": getattr(status, "reason", None),
                  "time_s": getattr(status, "time_s", None)}))
"""


def _loop_in_checkout(checkout, name, duration, text=None):
    env = dict(os.environ, PYTHONPATH=str(checkout))
    done = subprocess.run(
        [sys.executable, "-c", _ONE_LOOP, name, str(duration or "none"),
         text or ""],
        env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"bench --against: the run in {checkout} "
                           f"failed: {tail}")
    run = json.loads(done.stdout.strip().splitlines()[-1])
    if run.get("status") != "ok":
        raise RuntimeError(
            f"bench --against: the {name} run in {checkout} ended with "
            f"status {run.get('status')} at t = {run.get('time_s')} s "
            f"({run.get('reason')}): only runs that end ok are timed")
    return run


# The files that make a source tree a drake-vio checkout.
_CHECKOUT_FILES = ("drake_vio/__init__.py", "drake_vio/scenario.py",
                   "drake_vio/simulate.py")


# The loops --against times: paper and realistic, and hydraulic when both
# checkouts have that scenario (it came later).
AGAINST_LOOPS = ("paper", "realistic", "hydraulic")


def _has_scenario(checkout, name):
    """Whether the source tree ``checkout`` ships the scenario ``name``
    (in ``models/`` or ``drake_vio/models/``, as ``arm.MODELS_DIR``
    finds it)."""
    return any((checkout / models / "scenarios" / f"{name}.yaml").is_file()
               for models in ("models", Path("drake_vio") / "models"))


def against(other, duration=None, repeat=3, text=None, loops=None):
    """Real-time factors of the ``paper``, ``realistic`` and (when both
    checkouts have it) ``hydraulic`` loops of this checkout and of the
    checkout ``other`` (a source tree with a ``drake_vio`` package, e.g. a
    ``git worktree`` of an older commit), each run in a fresh interpreter,
    interleaved; medians and the ratio this / other. ``skipped`` names the
    loops one side lacks.

    ``loops``: only these of ``AGAINST_LOOPS``. ``text``: scenario YAML
    merged over each loop's scenario on both sides (e.g. ``"loop:
    {controller_form: sampled}"``; a side whose scenario rejects it fails
    with its one-line error)."""
    if loops is not None:
        unknown = sorted(set(loops) - set(AGAINST_LOOPS))
        if unknown:
            raise ValueError(f"--loop: {', '.join(unknown)} is not one of "
                             f"{', '.join(AGAINST_LOOPS)}")
    here = Path(__file__).resolve().parent.parent
    other = Path(other).resolve()
    missing = [f for f in _CHECKOUT_FILES if not (other / f).is_file()]
    if missing:
        raise ValueError(f"--against: {other} is not a drake-vio checkout "
                         f"(no {', '.join(missing)}); give the root of one "
                         f"(git worktree add)")
    names = [name for name in AGAINST_LOOPS
             if (loops is None or name in loops)
             and _has_scenario(here, name) and _has_scenario(other, name)]
    if not names:
        raise ValueError(f"--against: {other} and this checkout share none "
                         f"of the loops asked for "
                         f"({', '.join(loops or AGAINST_LOOPS)}): nothing "
                         f"to time")
    walls = {(side, name): [] for side in ("this", "other")
             for name in names}
    sides = [("this", here), ("other", other)]
    for round_ in range(repeat):
        for name in names:
            # Alternate which goes first, so that neither gains from order.
            for side, checkout in sides[::1 - 2 * (round_ % 2)]:
                print(f"bench --against {round_ + 1}/{repeat}: {name}, "
                      f"{side} ({checkout}) …", file=sys.stderr)
                run = _loop_in_checkout(checkout, name, duration, text)
                walls[side, name].append(run["simulated_s"] / run["wall_s"])
    results = {"this": str(here), "other": str(other), "repeat": repeat,
               "scenario_text": text, "loops": names,
               "skipped": [n for n in AGAINST_LOOPS if n not in names
                           and (loops is None or n in loops)]}
    for name in names:
        this = float(np.median(walls["this", name]))
        that = float(np.median(walls["other", name]))
        results[name] = {"this_realtime_factor": this,
                         "other_realtime_factor": that,
                         "this_over_other": this / that,
                         "this_all": sorted(walls["this", name]),
                         "other_all": sorted(walls["other", name])}
    return results


def main_against(other, duration=None, repeat=3, text=None, loops=None):
    results = against(other, duration, repeat, text, loops)
    print(json.dumps(results, indent=2))
    print(f"\nreal-time factor, median of {repeat}, this checkout against "
          f"{results['other']}:")
    for name in results["loops"]:
        entry = results[name]
        print(f"  {name:10s} {entry['this_realtime_factor']:7.2f}×  "
              f"{entry['other_realtime_factor']:7.2f}×   this/other "
              f"{entry['this_over_other']:.3f}")
    for name in results["skipped"]:
        print(f"  {name:10s} (not in both checkouts)")


def main(duration=None, repeat=3):
    results = run(duration, repeat)
    print(json.dumps(results, indent=2))
    rows = [("paper closed loop", results["paper"]),
            ("realistic closed loop", results["realistic"]),
            ("hydraulic closed loop", results["hydraulic"]),
            ("realistic, sampled forms", results["realistic_sampled"]),
            ("hydraulic, continuous forms",
             results["hydraulic_continuous"]),
            ("paper, RK3 1e-4", results["paper_rk3_error_controlled"]),
            ("realistic, RK2", results["realistic_rk2"]),
            ("realistic, rendered camera", results["realistic_rendered"]),
            *((f"yardstick {name}", results["cpp_joint_space"][name])
              for name in YARDSTICKS),
            *((f"yardstick {name}, no fr.",
               results["cpp_joint_space_no_friction"][name])
              for name in YARDSTICKS)]
    print(f"\nreal-time factor (simulated s per wall s), same process, "
          f"median of {repeat} [min – max]:")
    for label, entry in rows:
        low, high = entry["realtime_factor_min_max"]
        print(f"  {label:28s} {entry['realtime_factor']:8.2f}×   "
              f"[{low:.2f} – {high:.2f}]")
    print("\nPython loop / its joint-space yardstick (same plant, grid and "
          "integrator), with and without the yardstick's friction blocks; "
          "what those cost it:")
    ratios = results["ratios"]
    for name in YARDSTICKS:
        print(f"  {name:10s} {ratios[f'{name}_over_cpp_same_grid']:.3f}  "
              f"{ratios[f'{name}_over_cpp_same_grid_no_friction']:.3f}  "
              f"(yardstick without/with friction "
              f"{ratios[f'cpp_same_grid_{name}_no_friction_over_friction']:.2f}"
              f"×)")
    for key, value in results["per_call"].items():
        print(f"  {key:24s} {value:8.1f} µs")
    print("\nper call, numpy reference against float kernel:")
    for key, entry in results["kernels"].items():
        print(f"  {key:24s} {entry['reference_us']:8.1f} µs  "
              f"{entry['kernel_us']:8.1f} µs  "
              f"{entry['reference_over_kernel']:5.1f}×")
    print("\nestimators, µs per update and ms per simulated second "
          "(realistic rates):")
    for key, entry in results["estimators"].items():
        parts = "  ".join(f"{k[:-3]} {v:.1f} µs" for k, v in entry.items()
                          if k.endswith("_us"))
        print(f"  {key:20s} {parts}  → {entry['per_simulated_s_ms']:.1f} "
              f"ms/s")
