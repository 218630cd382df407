"""``drake-vio sweep``: many closed loops from one spec, one table
(docs/sweep.md).

A spec (YAML) names a scenario, overrides merged over it, a number of
samples, a seed and the fields to vary with their distributions; sample i
is a pure function of (seed, i). Each sample runs the closed loop
(``simulate``) and becomes one row: its status, whether it met the spec's
``success`` bounds, the varied values and the metrics flattened with dots.

Executors: a local process pool (``--jobs``) or a Dask cluster
(``--scheduler local`` starts a ``distributed.LocalCluster``, an address
connects to a running one). Each worker keeps its imports and its built
diagrams: samples that differ only in what the context sets (initial
estimate, seed, start configuration) reuse one diagram.

Each finished row is saved in DIR/rows/ at once, so rerunning an
interrupted sweep with the same arguments continues where it stopped; the
table (runs.csv, summary.json, summary.png, samples/) is written at the
end, each file replaced whole.
"""

import contextlib
import copy
import csv
import hashlib
import io
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import yaml

from drake_vio.scenario import dump_scenario
from drake_vio.validation import require_finite

DISTRIBUTIONS = ("uniform_so3", "uniform_box", "integers", "uniform",
                 "choice", "random_signs")
SPEC_FIELDS = ("scenario", "overrides", "samples", "seed", "vary",
               "success")
BOUNDS = ("max", "min")
# Fields a built diagram takes from the context: samples that differ only
# here share one diagram in a worker.
CONTEXT_FIELDS = ("seed", "observer.initial_rpy_deg",
                  "observer.initial_position", "observer.initial_velocity",
                  "arm.initial_joint_offset_deg")


class SpecError(ValueError):
    """A bad sweep spec or argument: one line naming the field."""


@dataclass
class SweepSpec:
    """A parsed, checked sweep spec (module docstring)."""

    scenario: str = "paper"
    overrides: dict = field(default_factory=dict)
    samples: int = 100
    seed: int = 0
    vary: dict = field(default_factory=dict)
    success: dict = field(default_factory=dict)
    source: str = ""

    def digest(self):
        """Identifies the spec's samples (for resuming)."""
        text = json.dumps([self.scenario, self.overrides, self.seed,
                           self.vary, self.success], sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# --------------------------------------------------------------------------
# the spec


def read_yaml_file(path, what):
    """(text, data) of the YAML file ``path`` (duplicate keys rejected);
    SpecError naming the file and ``what`` it should be otherwise."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise SpecError(f"{path}: cannot read the {what}: "
                        f"{getattr(e, 'strerror', None) or e}") from None
    from drake_vio.scenario import load_yaml
    try:
        return text, load_yaml(text, str(path))
    except ValueError as e:
        raise SpecError(str(e)) from None


def load_spec(path, samples=None):
    """Reads and checks the spec file; ``samples`` overrides its count.

    Raises:
        SpecError: one line naming the file and the field at fault.
    """
    _, data = read_yaml_file(path, "sweep spec")
    return parse_spec(data, str(path), samples, base=Path(path).parent)


def parse_spec(data, source="spec", samples=None, base=None):
    """The SweepSpec of a YAML mapping (see ``load_spec``)."""
    if not isinstance(data, dict):
        raise SpecError(f"{source}: a sweep spec must be a mapping of "
                        f"{', '.join(SPEC_FIELDS)}")
    for key in data:
        if key not in SPEC_FIELDS:
            raise SpecError(f"{source}: unknown sweep field '{key}'; known "
                            f"fields: {', '.join(SPEC_FIELDS)}")
    spec = SweepSpec(source=source)
    scenario = data.get("scenario", "paper")
    if not isinstance(scenario, str) or not scenario:
        raise SpecError(f"{source}: scenario must be a scenario name or a "
                        f"file, got {scenario!r}")
    if scenario.endswith((".yaml", ".yml")) and base is not None and \
            not Path(scenario).is_absolute():
        scenario = str((Path(base) / scenario).resolve())
    spec.scenario = scenario
    overrides = data.get("overrides") or {}
    if not isinstance(overrides, dict):
        raise SpecError(f"{source}: overrides must be a mapping of "
                        f"scenario fields, got {overrides!r}")
    spec.overrides = overrides
    count = samples if samples is not None else data.get("samples", 100)
    if isinstance(count, bool) or not isinstance(count, int) or count <= 0:
        raise SpecError(f"{source}: samples must be a whole number > 0, got "
                        f"{count!r}")
    spec.samples = count
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"{source}: seed must be a whole number >= 0, got "
                        f"{seed!r}")
    spec.seed = seed
    vary = data.get("vary") or {}
    if not isinstance(vary, dict):
        raise SpecError(f"{source}: vary must map dotted scenario fields "
                        f"to distributions")
    for name, distribution in vary.items():
        _check_distribution(f"{source}: vary.{name}", distribution)
    spec.vary = vary
    success = data.get("success") or {}
    if not isinstance(success, dict):
        raise SpecError(f"{source}: success must map metrics to bounds")
    for name, bound in success.items():
        if (not isinstance(bound, dict) or not bound
                or any(k not in BOUNDS for k in bound)):
            raise SpecError(f"{source}: success.{name} must be a mapping "
                            f"with max and/or min, got {bound!r}")
        for key, value in bound.items():
            try:
                require_finite(f"success.{name}.{key}", value)
            except ValueError as e:
                raise SpecError(f"{source}: {e}") from None
    spec.success = success
    # Every varied field must be a scenario field that takes the value:
    # the first sample is loaded now, so a typo fails before any run.
    try:
        sample_scenario(spec, 0)
    except ValueError as e:
        raise SpecError(f"{source}: sample 0: {e}") from None
    return spec


def _check_distribution(name, distribution):
    if not isinstance(distribution, dict) or len(distribution) != 1:
        raise SpecError(f"{name} must be one distribution of "
                        f"{', '.join(DISTRIBUTIONS)}, got {distribution!r}")
    (kind, args), = distribution.items()
    if kind not in DISTRIBUTIONS:
        raise SpecError(f"{name}: unknown distribution '{kind}'; choose one "
                        f"of {', '.join(DISTRIBUTIONS)}")
    try:
        if kind == "uniform_so3":
            if args not in (None, {}):
                raise ValueError("uniform_so3 takes no arguments ({})")
        elif kind == "uniform_box":
            if not isinstance(args, dict) or set(args) != {"center",
                                                          "half_width"}:
                raise ValueError("uniform_box needs center and half_width")
            center = require_finite("center", args["center"])
            half = require_finite("half_width", args["half_width"])
            if center.shape != half.shape or center.ndim != 1 or np.any(
                    half < 0):
                raise ValueError("center and half_width must be lists of "
                                 "the same length, half_width >= 0")
        elif kind in ("integers", "uniform"):
            if not isinstance(args, list) or len(args) != 2:
                raise ValueError(f"{kind} needs [low, high]")
            low, high = require_finite(kind, args)
            if kind == "integers" and not all(
                    isinstance(a, int) and not isinstance(a, bool)
                    for a in args):
                raise ValueError("integers needs whole numbers")
            if not low <= high:
                raise ValueError("needs low <= high")
        elif kind == "choice":
            if not isinstance(args, list) or not args:
                raise ValueError("choice needs a non-empty list")
        elif kind == "random_signs":
            if not isinstance(args, dict) or set(args) != {"magnitude",
                                                          "size"}:
                raise ValueError("random_signs needs magnitude and size")
            require_finite("magnitude", args["magnitude"])
            size = args["size"]
            if isinstance(size, bool) or not isinstance(size, int) or \
                    size <= 0:
                raise ValueError("random_signs: size must be a whole "
                                 "number > 0")
    except ValueError as e:
        raise SpecError(f"{name}: {e}") from None


def _draw(rng, distribution):
    (kind, args), = distribution.items()
    if kind == "uniform_so3":
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        from pydrake.common.eigen_geometry import Quaternion
        from pydrake.math import RollPitchYaw
        rpy = RollPitchYaw(Quaternion(q)).vector()
        return [float(x) for x in np.degrees(rpy)]
    if kind == "uniform_box":
        center = np.asarray(args["center"], float)
        half = np.asarray(args["half_width"], float)
        return [float(x) for x in center + rng.uniform(-1, 1,
                                                       center.shape) * half]
    if kind == "integers":
        return int(rng.integers(args[0], args[1], endpoint=True))
    if kind == "uniform":
        return float(rng.uniform(args[0], args[1]))
    if kind == "random_signs":  # ±magnitude, each sign a fair coin
        signs = rng.choice([-1.0, 1.0], size=args["size"])
        return [float(args["magnitude"]) * float(x) for x in signs]
    return copy.deepcopy(args[int(rng.integers(len(args)))])


def sample_values(spec, index):
    """The varied values of sample ``index``: field → value, drawn from a
    generator seeded by (seed, index) alone."""
    rng = np.random.default_rng([spec.seed, index])
    return {name: _draw(rng, distribution)
            for name, distribution in spec.vary.items()}


def _set_dotted(tree, dotted, value):
    keys = dotted.split(".")
    node = tree
    for key in keys[:-1]:
        child = node.get(key)
        if not isinstance(child, dict):
            child = node[key] = {}
        node = child
    node[keys[-1]] = value


def merged(base, extra):
    """``extra`` merged over ``base`` (nested mappings merged, the rest
    replaced), both copied."""
    out = copy.deepcopy(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def sample_scenario(spec, index):
    """The Scenario of sample ``index`` (raises ValueError naming a bad
    field)."""
    from drake_vio.scenario import load_scenario
    tree = {}
    for name, value in sample_values(spec, index).items():
        _set_dotted(tree, name, value)
    text = yaml.safe_dump(merged(spec.overrides, tree))
    if spec.scenario.endswith((".yaml", ".yml")):
        return load_scenario(filename=spec.scenario, text=text)
    return load_scenario(name=spec.scenario, text=text)


# --------------------------------------------------------------------------
# one sample (runs in a worker)

_DIAGRAMS = {}  # worker-local: diagram key -> handles
_MAX_DIAGRAMS = 4


def _diagram_key(scenario):
    """What a built diagram depends on: the scenario without the
    CONTEXT_FIELDS, except the seed when the build draws from it (the
    perturbed landmark map of ``observer.landmark_map_error_m``)."""
    from pydrake.common.yaml import yaml_dump_typed
    neutral = copy.deepcopy(scenario)
    if not scenario.observer.landmark_map_error_m:
        neutral.seed = 0
    neutral.observer.initial_rpy_deg = [0.0] * 3
    neutral.observer.initial_position = [0.0] * 3
    neutral.observer.initial_velocity = [0.0] * 3
    neutral.arm.initial_joint_offset_deg = [0.0] * 6
    return yaml_dump_typed(neutral)


def _handles_for(scenario):
    """Built handles for ``scenario``, reused across samples that differ
    only in CONTEXT_FIELDS (``simulate`` sets those in the context)."""
    from drake_vio.diagram import build_closed_loop, start_configuration
    key = _diagram_key(scenario)
    handles = _DIAGRAMS.get(key)
    if handles is None:
        if len(_DIAGRAMS) >= _MAX_DIAGRAMS:
            _DIAGRAMS.pop(next(iter(_DIAGRAMS)))
        handles = _DIAGRAMS[key] = build_closed_loop(scenario)
    handles["q0"] = start_configuration(scenario, handles["plant"],
                                        handles["arm"],
                                        handles["trajectory"])
    return handles


def flatten(tree, prefix=""):
    """Nested metrics → {dotted name: scalar}; fixed lists of numbers get
    .0, .1, … and variable-length lists (jump times, warnings) are left
    out, except warnings, joined."""
    out = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        elif key == "warnings":
            out[name] = "; ".join(value)
        elif isinstance(value, list):
            if key.endswith("_times_s") or key == "engagement_times_s":
                continue
            for i, item in enumerate(value):
                if isinstance(item, (int, float)) or item is None:
                    out[f"{name}.{i}"] = item
        else:
            out[name] = value
    return out


def succeeded(row, success):
    """Status ok and every bound met (a null value fails its bound)."""
    if row.get("status") != "ok":
        return False
    for name, bound in success.items():
        value = row.get(name)
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return False
        if "max" in bound and not value <= bound["max"]:
            return False
        if "min" in bound and not value >= bound["min"]:
            return False
    return True


def run_sample(spec, index, reuse=True):
    """The row of sample ``index``; never raises (an exception becomes a
    row with status ``error``)."""
    start = time.perf_counter()
    row = {"index": index}
    values = sample_values(spec, index)
    for name, value in values.items():
        if isinstance(value, list):
            for i, item in enumerate(value):
                row[f"{name}.{i}"] = item
        else:
            row[name] = value
    try:
        from drake_vio.simulate import metrics, series, simulate
        scenario = sample_scenario(spec, index)
        handles = _handles_for(scenario) if reuse else None
        handles, data, wall, status = simulate(
            scenario, progress=False, handles=handles)
        result = metrics(scenario, handles, data, wall,
                         series(scenario, handles, data), status)
        row.update(flatten(result))
        row["status"], row["reason"] = result["status"], result["reason"]
    except Exception as error:  # a failure is a row, never a crash
        text = str(error).strip()
        row["status"] = "error"
        row["reason"] = (f"{type(error).__name__}: "
                         f"{text.splitlines()[0] if text else ''}")
    row["success"] = succeeded(row, spec.success)
    row["sample_wall_s"] = time.perf_counter() - start
    return row


def _worker_run(spec_data, index):
    spec = SweepSpec(**spec_data)
    return run_sample(spec, index)


# --------------------------------------------------------------------------
# executors


def worker_count(jobs):
    """``jobs``, or the machine's cores when it is None (or 0)."""
    return jobs or os.cpu_count() or 1


def process_pool(jobs=None):
    """The local executor: ``worker_count(jobs)`` spawned worker processes
    (each keeps its imports and built diagrams while the pool lives)."""
    return ProcessPoolExecutor(max_workers=worker_count(jobs),
                               mp_context=get_context("spawn"))


def _local_rows(spec, indices, jobs, pool=None):
    """The rows of ``indices`` from ``pool``, or from a pool of ``jobs``
    workers made for this sweep alone."""
    with (process_pool(jobs) if pool is None
          else contextlib.nullcontext(pool)) as pool:
        data = spec.__dict__
        futures = [pool.submit(_worker_run, data, i) for i in indices]
        try:
            for future in as_completed(futures):
                yield future.result()
        except BaseException:
            for future in futures:
                future.cancel()
            raise


def _dask_rows(spec, indices, jobs, scheduler):
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SpecError("--scheduler needs Dask: pip install -e "
                        "'.[cluster]'") from None
    cluster = None
    try:
        if scheduler == "local":
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            client = Client(cluster)
        else:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as e:
                raise SpecError(f"--scheduler: cannot reach the Dask "
                                f"scheduler at {scheduler} ({e})") from None
        with client:
            futures = client.map(_worker_run, [spec.__dict__] * len(indices),
                                 list(indices), pure=False)
            for future in as_completed(futures):
                yield future.result()
    finally:
        if cluster is not None:
            cluster.close()


# --------------------------------------------------------------------------
# the table


def wilson_interval(successes, n, z=1.959963984540054):
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return [0.0, 1.0]
    p = successes / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    # The interval holds p; rounding can put an end a few ulp past it
    # (at p = 1, centre + half < 1 for some n).
    return [min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half))]


_WORST_BY = ("observer.attitude_converged_s", "observer.position_converged_s",
             "torque.peak_demand_fraction", "joints.peak_speed_fraction",
             "tracking.rms_position_error_m",
             "tracking.engaged_estimation_error_deg",
             "tracking.engaged_estimation_error_m")


def summarize(spec, rows, wall_s, jobs, executor):
    """summary.json's content."""
    n = len(rows)
    ok = sum(bool(r["success"]) for r in rows)
    numeric = sorted({k for r in rows for k, v in r.items()
                      if isinstance(v, (int, float))
                      and not isinstance(v, bool) and k != "index"})
    quantiles = {}
    for key in numeric:
        values = np.array([r[key] for r in rows
                           if isinstance(r.get(key), (int, float))
                           and r.get(key) is not None], dtype=float)
        values = values[np.isfinite(values)]
        if values.size:
            quantiles[key] = dict(zip(
                ("0", "0.5", "0.9", "0.99", "1"),
                (float(x) for x in np.quantile(values, [0, .5, .9, .99, 1])),
                strict=True))
    failed = [r["index"] for r in rows if not r["success"]]
    worst_by = {}
    for key in _WORST_BY:
        ranked = sorted(
            (r for r in rows if r.get(key) is not None),
            key=lambda r, key=key: -float(r[key]))
        never = [r["index"] for r in rows
                 if r.get(key) is None and r["status"] == "ok"
                 and key.endswith("_s")]
        worst_by[key] = (never + [r["index"] for r in ranked])[:5]
    statuses = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    simulated = sum(r.get("wall_time_s") or 0.0 for r in rows)
    per_sample = sum(r["sample_wall_s"] for r in rows)
    return {
        "spec": spec.source,
        "scenario": spec.scenario,
        "samples": n,
        "succeeded": ok,
        "success_rate": ok / n if n else 0.0,
        "success_rate_wilson95": wilson_interval(ok, n),
        "statuses": statuses,
        "errors": statuses.get("error", 0),
        "failed_indices": failed,
        "worst_indices": (failed + worst_by[
            "tracking.rms_position_error_m"])[:10],
        "worst_by": worst_by,
        "quantiles": quantiles,
        "executor": executor,
        "jobs": jobs,
        "wall_time_s": wall_s,
        "samples_per_s": n / wall_s if wall_s > 0 else None,
        "per_sample_overhead_fraction": (1.0 - simulated / per_sample
                                         if per_sample > 0 else None),
    }


def _columns(spec, rows):
    varied = [k for k in rows[0] if any(k == name or k.startswith(name + ".")
                                        for name in spec.vary)]
    first = ["index", "status", "reason", "success"] + varied + [
        "observer.initial_attitude_error_deg", "wall_time_s",
        "sample_wall_s"]
    rest = sorted({k for r in rows for k in r} - set(first))
    return first + rest


def _write_atomic(path, text):
    temporary = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    temporary.write_text(text, encoding="utf-8")
    os.replace(temporary, path)


def write_table(spec, rows, out, summary):
    """runs.csv, summary.json, summary.png and samples/<i>.yaml of the
    failed samples, each file replaced whole."""
    rows = sorted(rows, key=lambda r: r["index"])
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=_columns(spec, rows),
                            extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
    samples = out / "samples"
    samples.mkdir(exist_ok=True)
    for r in rows:
        if not r["success"]:
            try:
                text = dump_scenario(sample_scenario(spec, r["index"]))
            except ValueError as e:
                text = f"# sample {r['index']} does not load: {e}\n"
            _write_atomic(samples / f"{r['index']}.yaml", text)
    from drake_vio.report.figures import sweep_figure
    temporary = out / f".summary.png.tmp-{os.getpid()}.png"
    sweep_figure(rows, summary, temporary)
    os.replace(temporary, out / "summary.png")
    _write_atomic(out / "summary.json", json.dumps(summary, indent=2))
    _write_atomic(out / "runs.csv", buffer.getvalue())


def _progress(done, total, failed, started, file=sys.stderr):
    elapsed = time.perf_counter() - started
    eta = elapsed / done * (total - done) if done else float("nan")
    eta_text = ("?" if math.isnan(eta)
                else f"{int(eta // 60)}m{int(eta % 60):02d}s")
    print(f"  sweep: {done}/{total} done, {failed} failed, ETA {eta_text}",
          file=file, flush=True)


def run_sweep(spec, out, jobs=None, scheduler=None, progress=True,
              progress_every=None, pool=None):
    """Runs the samples not yet done in ``out``/rows and writes the table;
    returns the summary. ``pool``: a ``process_pool`` to run them on (kept
    open: ``drake-vio compare`` runs all its cells on one, so its workers
    start and import once); None = one made for this sweep (local runs
    only)."""
    out = Path(out)
    jobs = worker_count(jobs)
    rows_dir = out / "rows"
    marker = rows_dir / "spec.txt"
    digest = spec.digest()
    if marker.exists() and marker.read_text().strip() != digest:
        raise SpecError(f"--out: {out} holds rows of another sweep spec; "
                        f"choose another folder or remove {rows_dir}")
    rows = {}
    for path in rows_dir.glob("*.json"):
        try:
            row = json.loads(path.read_text())
        except (OSError, ValueError):
            continue  # a half-written row from an interruption: rerun it
        if 0 <= row.get("index", -1) < spec.samples:
            rows[row["index"]] = row
    todo = [i for i in range(spec.samples) if i not in rows]
    started = time.perf_counter()
    executor = "local" if scheduler is None else f"dask:{scheduler}"
    stream = (_local_rows(spec, todo, jobs, pool) if scheduler is None
              else _dask_rows(spec, todo, jobs, scheduler))
    every = progress_every or max(1, spec.samples // 50)
    failed = sum(not r["success"] for r in rows.values())
    done_now = 0
    for row in stream:
        if not marker.exists():  # the first row: nothing is written before
            rows_dir.mkdir(parents=True, exist_ok=True)
            marker.write_text(digest + "\n")
        rows[row["index"]] = row
        _write_atomic(rows_dir / f"{row['index']}.json", json.dumps(row))
        failed += not row["success"]
        done_now += 1
        if progress and (done_now % every == 0 or len(rows) == spec.samples):
            _progress(len(rows), spec.samples, failed, started)
    wall = time.perf_counter() - started
    ordered = [rows[i] for i in range(spec.samples)]
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(spec, ordered, wall, jobs, executor)
    summary["resumed_samples"] = spec.samples - len(todo)
    write_table(spec, ordered, out, summary)
    return summary
