"""The ``drake-vio`` command line.

Knows nothing about dynamics: each subcommand parses its arguments, calls a
``run`` function and prints where the results went. Bad input ends with a
one-line error on stderr and exit status 2, never a traceback.
"""

import argparse
import json
import os
import signal
import sys
import warnings


def _run_and_report(args, run, live=False):
    """Checks ``--out``, makes the Meshcat that records the replay (unless
    ``--no-replay``; ``live`` also prints its URL), calls ``run(meshcat)``
    and reports the metrics, warnings and where the results went."""
    from drake_vio.report.output import check_output_dir
    from drake_vio.report.replay import make_meshcat

    check_output_dir(args.out)
    meshcat = None if args.no_replay and not live else make_meshcat()
    if live:
        print(f"Meshcat (live, localhost only): {meshcat.web_url()}",
              file=sys.stderr)
    elif meshcat is not None:
        print(f"Meshcat recording the replay (localhost only, closed with "
              f"the run): {meshcat.web_url()}", file=sys.stderr)
    metrics = run(meshcat)
    print(json.dumps(metrics, indent=2))
    for warning in metrics["warnings"]:
        print(f"drake-vio: warning: {warning}", file=sys.stderr)
    print(f"results written to {args.out}/", file=sys.stderr)


def _sensors_demo(args):
    from drake_vio.demos.sensors_demo import SensorsDemoConfig, run

    config = SensorsDemoConfig(seed=args.seed)
    if args.seconds_per_side is not None:
        config.seconds_per_side = args.seconds_per_side
    config.imu.validate()
    config.stereo.validate()
    _run_and_report(args, lambda meshcat: run(config, args.out, meshcat))


def _observer_demo(args):
    from drake_vio.demos.observer_demo import ObserverDemoConfig, run

    config = ObserverDemoConfig(seed=args.seed)
    if args.seconds_per_side is not None:
        config.seconds_per_side = args.seconds_per_side
    if args.ideal:
        config.imu.ideal = True
        config.stereo.ideal = True
        config.stereo.rate_hz = 1000.0
    if args.flow_only:
        config.flow_only = True
    config.imu.validate()
    config.stereo.validate()
    config.observer.validate()
    _run_and_report(args, lambda meshcat: run(config, args.out, meshcat))


def _simulate(args):
    from drake_vio.scenario import load_scenario
    from drake_vio.simulate import write_results

    scenario = load_scenario(args.scenario, args.scenario_name,
                             args.scenario_text, allow_long=args.long)
    _run_and_report(args, lambda meshcat: write_results(
        scenario, args.out, meshcat, keep_failed=args.keep_failed,
        replay_file=not args.no_replay), live=args.meshcat)


def _modes(args):
    from drake_vio.modes import coupled_modes, format_modes
    from drake_vio.scenario import load_scenario

    scenario = load_scenario(args.scenario, args.scenario_name,
                             args.scenario_text)
    print(format_modes(coupled_modes(scenario)))


def _writable_out(name):
    """The --out folder of a resumable run, checked writable."""
    from drake_vio.report.output import check_output_dir
    out = check_output_dir(name, run=False)
    if out.exists() and not os.access(out, os.W_OK):
        raise ValueError(f"--out: {out} is not writable")
    if not os.access(out.resolve().parent, os.W_OK):
        raise ValueError(f"--out: {out.resolve().parent} is not writable")
    return out


def _resumable(run, out, kept):
    """``run()``; on Ctrl-C, SIGTERM or SIGHUP (the workers are ended by
    then), one line saying what was kept and where, exit 128 + signal.
    ``kept()``: the number of finished samples in ``out``."""
    try:
        return run()
    except (KeyboardInterrupt, Terminated) as e:
        signum = getattr(e, "signum", signal.SIGINT)
        what = ("interrupted" if signum == signal.SIGINT else
                f"stopped by {signal.Signals(signum).name}")
        count = kept()
        if count:
            print(f"drake-vio: {what}; {count} finished sample"
                  f"{'s are' if count > 1 else ' is'} kept in {out}: rerun "
                  f"the same command to continue", file=sys.stderr)
        else:
            print(f"drake-vio: {what} before any sample finished; nothing "
                  f"written", file=sys.stderr)
        raise SystemExit(128 + signum) from None


def _sweep(args):
    from drake_vio.sweep import check_jobs, kept_rows, load_spec, run_sweep

    spec = load_spec(args.spec, samples=args.samples,
                     allow_many=args.many_samples, allow_long=args.long)
    jobs = check_jobs(args.jobs, args.oversubscribe)
    out = _writable_out(args.out)
    summary = _resumable(lambda: run_sweep(spec, out, jobs=jobs,
                                           scheduler=args.scheduler),
                         out / "rows", lambda: kept_rows(out))
    low, high = summary["success_rate_wilson95"]
    print(json.dumps({k: summary[k] for k in (
        "samples", "succeeded", "success_rate", "success_rate_wilson95",
        "statuses", "worst_indices", "wall_time_s", "samples_per_s",
        "per_sample_overhead_fraction")}, indent=2))
    print(f"success {summary['succeeded']}/{summary['samples']} "
          f"({100 * summary['success_rate']:.1f} %, 95 % "
          f"[{100 * low:.1f}, {100 * high:.1f}] %); table written to "
          f"{args.out}/", file=sys.stderr)


def _compare(args):
    from drake_vio.compare import kept_cells, load_experiment, run_compare
    from drake_vio.sweep import check_jobs

    experiment = load_experiment(args.experiment, quick=args.quick,
                                 allow_many=args.many_samples,
                                 allow_long=args.long)
    jobs = check_jobs(args.jobs, args.oversubscribe)
    out = _writable_out(args.out)
    table = _resumable(lambda: run_compare(experiment, out, jobs=jobs,
                                           scheduler=args.scheduler),
                       out / "cells", lambda: kept_cells(out))
    _print_table(experiment, table)
    print(f"table.md, table.csv, figures and report.html written to "
          f"{args.out}/ (drake-vio report {args.out} rebuilds them)",
          file=sys.stderr)


def _print_table(experiment, table):
    """A comparison's table.md, then its headline."""
    from drake_vio.compare import skipped_note, table_markdown
    from drake_vio.report.comparison import headlines

    print(table_markdown(table, skipped_note(experiment)))
    for line in headlines(experiment.headline, table):
        print(line["text"])


def _report(args):
    from drake_vio.compare import rebuild_report
    from drake_vio.report.output import check_output_dir

    out = check_output_dir(args.folder, "FOLDER", run=False)
    table, experiment = rebuild_report(out, figure=args.figure)
    _print_table(experiment, table)
    print(f"table, figures and report.html rebuilt in {args.folder}/"
          + (f"; chart written to {args.figure}" if args.figure else ""),
          file=sys.stderr)


def _diagram(args):
    from drake_vio.block_diagram import write_block_diagram
    write_block_diagram(args.out, args.scenario_name)
    print(f"block diagram written to {args.out}", file=sys.stderr)


def _bench(args):
    if args.against is not None:
        from drake_vio.bench import main_against
        main_against(args.against, duration=args.duration,
                     repeat=args.repeat, text=args.scenario_text,
                     loops=args.loop)
        return
    if args.scenario_text is not None or args.loop is not None:
        raise SystemExit("drake-vio bench: --scenario-text and --loop go "
                         "with --against")
    from drake_vio.bench import main as bench_main
    bench_main(duration=args.duration, repeat=args.repeat)


def _positive(convert, noun):
    """An argparse type: ``convert`` the text, and it must be > 0."""
    def parse(text):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {noun}, got {text!r}") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be positive, got {text}")
        return value
    return parse


def _seed(text):
    """An argparse type: a whole number in [0, 2^32) (Drake's
    RandomGenerator)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a whole number, got {text!r}") from None
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(
            f"must be in [0, 2^32), got {text}")
    return value


def _finite_positive(text):
    value = _positive_float(text)
    if value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be finite, got {text}")
    return value


_positive_float = _positive(float, "a number")
_positive_int = _positive(int, "a whole number")


def _bound_flags(command):
    """The flags that lift a sweep's bounds (docs/sweep.md, "Bounds")."""
    from drake_vio.sweep import MAX_SAMPLES, OVERSUBSCRIBE
    command.add_argument("--many-samples", action="store_true",
                         help=f"allow more than {MAX_SAMPLES} samples")
    command.add_argument("--oversubscribe", action="store_true",
                         help=f"allow --jobs above the cores (up to "
                              f"{OVERSUBSCRIBE} per core)")
    command.add_argument("--long", action="store_true",
                         help="allow durations over 1 h")


def _demo_parser(commands, name, default_out, help_text):
    """A demo subcommand with the arguments every demo takes."""
    demo = commands.add_parser(name, help=help_text)
    demo.add_argument("--out", default=default_out,
                      help="output folder (default: %(default)s)")
    demo.add_argument("--seed", type=_seed, default=0,
                      help="seed of the sensor noise, a whole number in "
                           "[0, 2^32) (default: %(default)s)")
    demo.add_argument("--seconds-per-side", type=_finite_positive,
                      default=None, help="time per side of the square [s]")
    demo.add_argument("--no-replay", action="store_true",
                      help="skip the Meshcat replay (replay.html)")
    return demo


def _scenario_flags(parser):
    """The flags that choose a scenario (``scenario.load_scenario``'s
    arguments): --scenario, --scenario-name, --scenario-text."""
    parser.add_argument("--scenario", default=None, metavar="FILE",
                        help="scenario YAML file")
    parser.add_argument("--scenario-name", default=None, metavar="NAME",
                        help="built-in scenario in models/scenarios "
                             "(default: paper)")
    parser.add_argument("--scenario-text", default=None, metavar="YAML",
                        help="YAML merged over the scenario, e.g. "
                             "'controller: {hybrid: false}'")


def make_parser():
    parser = argparse.ArgumentParser(
        prog="drake-vio",
        description="Hybrid visual-inertial task-space control of a "
                    "hydraulic manipulator (Hashemi & Mattila 2023) on "
                    "Drake.")
    commands = parser.add_subparsers(dest="command", required=True)

    sim = commands.add_parser(
        "simulate",
        help="run the paper's closed-loop experiment (a scenario) and write "
             "its results")
    _scenario_flags(sim)
    sim.add_argument("--out", default="results/paper",
                     help="output folder (default: %(default)s)")
    sim.add_argument("--meshcat", action="store_true",
                     help="serve the live Meshcat view (localhost only)")
    sim.add_argument("--no-replay", action="store_true",
                     help="skip the Meshcat replay (replay.html)")
    sim.add_argument("--long", action="store_true",
                     help="allow a duration over 1 h")
    sim.add_argument("--keep-failed", action="store_true",
                     help="write the partial results of a run that fails "
                          "(it still exits non-zero)")
    sim.set_defaults(func=_simulate)

    modes = commands.add_parser(
        "modes",
        help="the plant's coupled modes at the start pose, no controller "
             "(oil columns, jib): Hz, damping, shapes by joint")
    _scenario_flags(modes)
    modes.set_defaults(func=_modes)

    sweep = commands.add_parser(
        "sweep", help="run the samples of a sweep spec (many closed loops) "
                      "and write one table")
    sweep.add_argument("spec", metavar="SPEC.yaml", help="sweep spec")
    sweep.add_argument("--out", required=True, help="output folder")
    sweep.add_argument("--jobs", type=_positive_int, default=None,
                       help="worker processes (default: the number of "
                            "cores)")
    sweep.add_argument("--scheduler", default=None, metavar="local|ADDRESS",
                       help="run on Dask: 'local' starts a LocalCluster, an "
                            "address (tcp://host:8786) connects to one")
    sweep.add_argument("--samples", type=_positive_int, default=None,
                       help="number of samples (default: the spec's)")
    _bound_flags(sweep)
    sweep.set_defaults(func=_sweep)

    compare = commands.add_parser(
        "compare", help="a grid of methods × conditions × seeds through the "
                        "sweep engine: table.md, table.csv, report.html")
    compare.add_argument("experiment", metavar="EXPERIMENT.yaml",
                         help="an experiment file, or the name of a "
                              "shipped one (models/experiments/: "
                              "calibration, estimators, hydraulic, "
                              "sensor_envelope)")
    compare.add_argument("--out", required=True, help="output folder")
    compare.add_argument("--jobs", type=_positive_int, default=None,
                         help="worker processes (default: all cores)")
    compare.add_argument("--scheduler", default=None,
                         metavar="local|ADDRESS",
                         help="run on Dask instead (see sweep)")
    compare.add_argument("--quick", action="store_true",
                         help="2 seeds per cell, runs of at most 8 s (a smoke "
                              "run)")
    _bound_flags(compare)
    compare.set_defaults(func=_compare)

    report = commands.add_parser(
        "report", help="rebuild a comparison's table, figures and "
                       "report.html from its folder, running nothing")
    report.add_argument("folder", metavar="FOLDER",
                        help="the --out folder of a drake-vio compare")
    report.add_argument("--figure", default=None, metavar="FILE.svg|.png",
                        help="also write the chart of the headline's "
                             "metric to this file (e.g. docs/figures/"
                             "hydraulic_tracking.svg)")
    report.set_defaults(func=_report)

    diagram = commands.add_parser(
        "diagram", help="render the closed-loop block diagram (Graphviz)")
    diagram.add_argument("--out", default="diagrams/closed_loop.svg",
                         help="an .svg file (with its .dot text beside it) "
                              "or a .dot file (default: %(default)s)")
    diagram.add_argument("--scenario-name", default="realistic",
                         choices=("realistic", "hydraulic"),
                         help="the loop of this built-in scenario (default: "
                              "%(default)s; diagrams/hydraulic_loop.svg is "
                              "the hydraulic one)")
    diagram.set_defaults(func=_diagram)

    bench = commands.add_parser(
        "bench", help="real-time factors of the closed loop against an "
                      "all-C++ inverse-dynamics loop, side by side")
    bench.add_argument("--duration", type=_positive_float, default=None,
                       help="simulated seconds per run (default: the "
                            "scenarios' own)")
    bench.add_argument("--repeat", type=_positive_int, default=3,
                       help="runs of each loop, interleaved; the median is "
                            "reported (default: %(default)s)")
    bench.add_argument("--against", metavar="CHECKOUT", default=None,
                       help="instead: the paper and realistic loops (and "
                            "hydraulic, when both have it) of this checkout "
                            "against those of another source tree "
                            "(e.g. `git worktree add /tmp/old HEAD~3`), "
                            "each in a fresh interpreter, interleaved")
    bench.add_argument("--loop", action="append", default=None,
                       choices=("paper", "realistic", "hydraulic"),
                       help="with --against: time only this loop "
                            "(repeatable; default: all that both have)")
    bench.add_argument("--scenario-text", default=None, metavar="YAML",
                       help="with --against: YAML merged over each timed "
                            "scenario on both sides, e.g. \"loop: "
                            "{controller_form: sampled}\"")
    bench.set_defaults(func=_bench)

    demo = _demo_parser(
        commands, "sensors-demo", "results/sensors",
        "move the arm around the square and record the IMU and stereo "
        "landmark sensor")
    demo.set_defaults(func=_sensors_demo)

    demo = _demo_parser(
        commands, "observer-demo", "results/observer",
        "run the hybrid observer while the arm moves around the square "
        "(joint-space control on true states)")
    demo.add_argument("--ideal", action="store_true",
                      help="exact sensors, stereo at 1 kHz (the paper's "
                           "assumptions)")
    demo.add_argument("--flow-only", action="store_true",
                      help="disable the observer's jumps")
    demo.set_defaults(func=_observer_demo)
    return parser


class Terminated(BaseException):
    """SIGTERM or SIGHUP: unwinds like Ctrl-C, so that every staging
    folder is removed on the way out."""

    def __init__(self, signum):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


_RECEIVED = []  # the signals received, in order
_DEFERRED = [False]  # True while pydrake loads: a signal is only noted


def _terminate(signum, frame):
    """The first signal unwinds the run (Ctrl-C as KeyboardInterrupt,
    SIGTERM and SIGHUP as Terminated); a second one is noted while the
    clean-up, which is bounded, runs; a third ends the process at once
    (pool workers exit by themselves when their parent is gone)."""
    _RECEIVED.append(signum)
    if len(_RECEIVED) == 1 and not _DEFERRED[0]:
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise Terminated(signum)
    if len(_RECEIVED) >= 3:
        os.write(2, f"drake-vio: stopped by {signal.Signals(signum).name} "
                    f"during the clean-up\n".encode())
        os._exit(128 + signum)


def _stopped(signum):
    print(f"drake-vio: stopped by {signal.Signals(signum).name}; nothing "
          f"written", file=sys.stderr)
    return 128 + signum


def _one_line(text, limit=500):
    """The first line of ``text`` cut to ``limit`` characters (as
    ``validation.one_line``, which this module does not import: it would
    bring numpy in before the signal handlers)."""
    text = str(text).strip()
    first = text.splitlines()[0] if text else ""
    return (f"{first[:limit]}… ({len(first)} characters)"
            if len(first) > limit else first)


def main(argv=None, exiting=False):
    """Runs the command ``argv``; returns its exit status. ``exiting``
    (the ``drake-vio`` command itself): after an interruption the
    signals stay ignored instead of getting their old handlers back, so
    that a further one cannot kill the process with the signal instead
    of the status chosen here."""
    # The handlers come first: building the parser imports the sweep's
    # module and with it pydrake (~0.7 s), and a signal then must not
    # print pydrake's import traceback.
    handlers = {}
    for signum in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
        try:
            handlers[signum] = signal.signal(signum, _terminate)
        except ValueError:  # not the main thread (an embedding program)
            pass
    _RECEIVED.clear()
    try:
        return _main(argv)
    except SystemExit as e:
        if _RECEIVED and isinstance(e.code, int):  # an interruption's
            return e.code
        raise
    except KeyboardInterrupt:
        print("drake-vio: interrupted; nothing written", file=sys.stderr)
        return 130
    except Terminated as e:
        return _stopped(e.signum)
    except Exception:
        # A signal inside a C++ module's initialisation comes back as
        # that import's error (pydrake: "ImportError: initialization
        # failed"), not as the exception the handler raised.
        if not _RECEIVED:
            raise
        if _RECEIVED[0] == signal.SIGINT:
            print("drake-vio: interrupted; nothing written", file=sys.stderr)
            return 130
        return _stopped(_RECEIVED[0])
    finally:
        for signum, handler in handlers.items():
            signal.signal(signum, signal.SIG_IGN if exiting and _RECEIVED
                          else handler)


def _main(argv):
    # numpy's RuntimeWarnings (an overflow in a diverging run) would break
    # the one-line rule: the run's status says what happened.
    warnings.simplefilter("ignore", RuntimeWarning)
    # An exception raised inside pydrake's C++ initialisation makes Drake
    # log a critical line and fail the import: while the parser's imports
    # load pydrake a signal is only noted, and acted on right after.
    _DEFERRED[0] = True
    try:
        parser = make_parser()
    finally:
        _DEFERRED[0] = False
    args = parser.parse_args(argv)
    if _RECEIVED:  # a signal while pydrake loaded
        if _RECEIVED[0] == signal.SIGINT:
            raise KeyboardInterrupt
        raise Terminated(_RECEIVED[0])
    try:
        args.func(args)
    except (ValueError, OSError, RuntimeError) as e:
        # A signal raised inside a Drake callback can come back as a
        # RuntimeError (the C++ frames in between do not keep its type).
        if _RECEIVED:
            return _stopped(_RECEIVED[0])
        message = _one_line(e) or type(e).__name__
        print(f"drake-vio: error: {message}", file=sys.stderr)
        return 2
    except SystemExit as e:
        # pydrake raises a Drake assertion as SystemExit(message): one
        # line and status 2 like any other error; the program's own
        # exits (a status, or a "drake-vio …" line) pass.
        if isinstance(e.code, str) and not e.code.startswith("drake-vio"):
            if _RECEIVED:
                return _stopped(_RECEIVED[0])
            print(f"drake-vio: error: Drake assertion: "
                  f"{_one_line(e.code)}", file=sys.stderr)
            return 2
        raise  # an exit status chosen here (an interruption's, 128 + n)
    except Exception as e:  # Drake's own errors, or any other: one line
        if _RECEIVED:
            return _stopped(_RECEIVED[0])
        print(f"drake-vio: error: {type(e).__name__}: {_one_line(e)}",
              file=sys.stderr)
        return 2
    return 0


def entry_point():
    """The ``drake-vio`` command: ``main``'s exit status. After an
    interruption the process only exits, so further signals are ignored
    from here on: one arriving while the interpreter shuts down (its
    handlers already restored to the defaults) would otherwise kill it
    with the signal instead of the status ``main`` chose."""
    status = main(exiting=True)
    if _RECEIVED:
        for signum in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
            signal.signal(signum, signal.SIG_IGN)
    sys.exit(status)


if __name__ == "__main__":
    entry_point()
