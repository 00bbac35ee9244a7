"""Scenario sweeps: grids and Monte-Carlo, run by local processes or a Dask cluster, resumable.

Sweep file (TOML; unknown keys are errors)::

    description = "..."
    base = "simple-sine-f1"              # a shipped scenario or a path relative to this file
    summary_by = ["controller.kind"]     # axes to group the summary by (default: see summary())

    [set]                                # fixed overrides of the base, dotted scenario keys
    duration_s = 10.0

    [grid]                               # axes: dotted scenario key -> non-empty list
    "controller.kind" = ["absmc", "pid"]
    "perturb.cylinder.mass_kg" = [0.5, 1.0, 2.0]
    "controller" = [{kind = "absmc"}, {kind = "absmc", projection = true}]   # whole tables too

    [monte_carlo]                        # N samples of each parameter, per grid point
    samples = 200
    seed = 1
    [monte_carlo.parameters]
    "perturb.cylinder.mass_kg" = {distribution = "uniform", low = 0.5, high = 2.0}
    "perturb.fluid.bulk_modulus_Pa" = {distribution = "log-uniform", low = 0.5, high = 1.5}
    "plant.pumps.efficiency_a" = {distribution = "normal", mean = 0.85, std = 0.03}

Runs are the cartesian product of the axes (times the samples). Every run is parsed before the
sweep starts, so a bad axis key or value is a one-line ConfigError naming it. Samples come from
numpy's PCG64 seeded by ``seed``: the same seed gives the same samples and the same results.

Results: one row per run -- its inputs, status (ok | diverged | error), message, wall time and
the metrics of twin.metrics.METRIC_KEYS -- appended to a CSV journal as each run finishes (one
flushed line per run, floats written exactly), so nothing done is lost; a Parquet copy is written
when the sweep ends. ``resume`` skips the runs whose rows are already in the journal.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import hashlib
import io
import itertools
import json
import math
import os
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from twin import assembly, scenario
from twin.config import Config, from_fields, from_table, integer, num
from twin.errors import ConfigError, DivergenceError, SweepInterruptedError, TwinError
from twin.metrics import METRIC_KEYS, METRICS_RECORD_EVERY

#: The most runs a sweep may have (sized before it is expanded).
MAX_RUNS = 1_000_000

STATUS_COLUMNS = ("run_id", "key", "status", "message", "wall_s")
TOP_KEYS = ("name", "description", "base", "summary_by", "set", "grid", "monte_carlo")


@dataclass(frozen=True)
class Run:
    run_id: int
    inputs: dict[str, Any]          # axis key -> value (grid values and Monte-Carlo samples)
    fixed: str = ""                 # fingerprint of what every run shares (base, [set])

    @property
    def key(self) -> str:
        """A stable fingerprint of everything that defines the run: its inputs and the sweep's
        base scenario with its fixed settings (detects a changed sweep on resume)."""
        text = json.dumps(self.inputs, sort_keys=True) + self.fixed
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Sweep:
    name: str
    description: str
    base: scenario.Scenario         # the base scenario with [set] applied
    base_name: str
    axes: dict[str, list[Any]]
    mc_keys: tuple[str, ...]
    summary_by: tuple[str, ...]
    runs: tuple[Run, ...]

    @property
    def input_columns(self) -> tuple[str, ...]:
        return tuple(self.axes) + self.mc_keys

    def scenario_of(self, run: Run) -> scenario.Scenario:
        """The run's scenario: the base with the run's inputs as typed changes."""
        scn = scenario.with_changes(self.base, run.inputs)
        return replace(scn, name=f"{self.name}#{run.run_id}")


# -- reading and validating --------------------------------------------------------------------

def shipped() -> dict[str, Path]:
    root = resources.files("twin.scenarios")
    return {Path(str(p)).stem[len("sweep-"):]: Path(str(p)) for p in root.iterdir()
            if Path(str(p)).name.startswith("sweep-") and str(p).endswith(".toml")}


@dataclass(frozen=True, kw_only=True)
class Uniform(Config):
    where = "monte_carlo.parameters"
    kind = "uniform"
    low: float = num(doc="lower bound")
    high: float = num(doc="upper bound (> low)")

    def check_relations(self) -> None:
        if not self.low < self.high:
            raise ConfigError(f"{self.where}.high: got {self.high:g} with low {self.low:g}; "
                              "allowed: high > low")

    def sampler(self, rng: np.random.Generator) -> Callable[[], float]:
        return lambda: float(rng.uniform(self.low, self.high))


@dataclass(frozen=True, kw_only=True)
class LogUniform(Uniform):
    kind = "log-uniform"

    def check_relations(self) -> None:
        super().check_relations()
        if self.low <= 0.0:
            raise ConfigError(f"{self.where}.low: got {self.low:g}; allowed: > 0 for "
                              "log-uniform")

    def sampler(self, rng: np.random.Generator) -> Callable[[], float]:
        lo, hi = math.log(self.low), math.log(self.high)
        return lambda: float(math.exp(rng.uniform(lo, hi)))


@dataclass(frozen=True, kw_only=True)
class Normal(Config):
    where = "monte_carlo.parameters"
    kind = "normal"
    mean: float = num(doc="mean")
    std: float = num(doc="standard deviation", lo=0.0)

    def sampler(self, rng: np.random.Generator) -> Callable[[], float]:
        return lambda: float(rng.normal(self.mean, self.std))


DISTRIBUTION_KINDS: dict[str, type[Uniform | Normal]] = {
    "uniform": Uniform, "normal": Normal, "log-uniform": LogUniform}


@dataclass(frozen=True, kw_only=True)
class MonteCarlo(Config):
    where = "monte_carlo"
    samples: int = integer(doc="number of samples", lo=1)
    seed: int = integer(0, "seed of the sampler")


def _sample(rng: np.random.Generator, key: str, spec: object) -> Callable[[], float]:
    where = f"monte_carlo.parameters.{key}"
    try:
        dist = from_table(DISTRIBUTION_KINDS, spec, where, kind_key="distribution")
    except ConfigError as err:          # name the parameter, not only the distribution's field
        msg = str(err)
        if not msg.startswith(where):
            msg = msg.replace("monte_carlo.parameters.", f"{where}.", 1)
        raise ConfigError(msg) from None
    return dist.sampler(rng)


def parse(data: dict[str, Any], *, name: str, base_dir: Path) -> Sweep:
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise ConfigError(f"{unknown[0]}: unknown key; allowed: {', '.join(TOP_KEYS)}")
    if "base" not in data:
        raise ConfigError("base: missing; it is required (a shipped scenario or a file)")
    base = data["base"]
    if not isinstance(base, str):
        raise ConfigError(f"base: got {base!r}; allowed: a scenario name or path")
    base_path = base_dir / base
    base_data, base_name, scn_dir = scenario.read_toml(base_path if base_path.is_file() else base)
    table = data.get("set", {})
    if not isinstance(table, dict):
        raise ConfigError(f"set: got {table!r}; allowed: a table of dotted scenario keys")
    fixed = scenario.flatten(table)
    scenario.set_deferred(True)
    try:
        base_scn = scenario.parse(base_data, name=base_name, base_dir=scn_dir)
    finally:
        scenario.set_deferred(False)
    try:
        base_scn = scenario.with_changes(base_scn, fixed)
    except ConfigError as err:                     # name the [set] entry as written
        raise ConfigError(f"set.{err}") from None
    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise ConfigError(f"grid: got {grid!r}; allowed: a table of axes")
    axes: dict[str, list[Any]] = {}
    for k, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"grid.{k}: got {values!r}; allowed: a non-empty list of values")
        axes[k] = values
    mc = data.get("monte_carlo")
    if not axes and mc is None:
        raise ConfigError("grid: empty and no monte_carlo; allowed: at least one axis (a sweep "
                          "of the base alone is `ddh-twin run`)")
    n_grid = math.prod(len(v) for v in axes.values())
    samplers: dict[str, Callable[[], float]] = {}
    n_samples = 1
    if mc is not None:
        if not isinstance(mc, dict):
            raise ConfigError(f"monte_carlo: got {mc!r}; allowed: a table")
        top = from_fields(MonteCarlo, {k: v for k, v in mc.items() if k != "parameters"},
                          "monte_carlo")
        params = mc.get("parameters")
        if not isinstance(params, dict) or not params:
            raise ConfigError("monte_carlo.parameters: missing or empty; allowed: a table of "
                              "distributions")
        clash = sorted(set(params) & set(axes))
        if clash:
            raise ConfigError(f"monte_carlo.parameters.{clash[0]}: also a grid axis; allowed: "
                              "each key in one place")
        n_samples = top.samples
        if n_samples * n_grid > MAX_RUNS:
            raise ConfigError(f"monte_carlo.samples: {n_samples} samples x {n_grid} grid points "
                              f"= {n_samples * n_grid} runs; allowed: at most {MAX_RUNS}")
        rng = np.random.Generator(np.random.PCG64(top.seed))
        samplers = {k: _sample(rng, k, v) for k, v in params.items()}
    if n_grid > MAX_RUNS:
        raise ConfigError(f"grid: {n_grid} runs; allowed: at most {MAX_RUNS}")
    keys = list(axes) + list(samplers) + [f"set.{k}" for k in fixed]
    plain = [k.removeprefix("set.") for k in keys]
    for a, b in itertools.combinations(range(len(keys)), 2):
        ka, kb = plain[a], plain[b]
        if ka == kb or kb.startswith(ka + ".") or ka.startswith(kb + "."):
            raise ConfigError(f"{_where(keys[b])}: overlaps {_where(keys[a])}; allowed: keys "
                              "that set different things (one would shadow the other)")
    # samples are drawn once, in a fixed order, and shared by every grid point
    samples = [{k: f() for k, f in samplers.items()} for _ in range(n_samples)] if samplers \
        else [{}]
    fingerprint = json.dumps({"base": base_data, "set": fixed}, sort_keys=True, default=str)
    runs = []
    for i, (point, sample) in enumerate(itertools.product(
            itertools.product(*axes.values()) if axes else [()], samples)):
        runs.append(Run(i, {**dict(zip(axes, point, strict=True)), **sample}, fingerprint))
    by = data.get("summary_by")
    if by is None:
        by = default_summary_by(axes, bool(samplers))
    if not isinstance(by, list) or any(b not in axes for b in by):
        raise ConfigError(f"summary_by: got {by!r}; allowed: a list of grid axes "
                          f"({', '.join(axes) or 'none'})")
    sweep = Sweep(name=str(data.get("name", name)), description=str(data.get("description", "")),
                  base=base_scn, base_name=base_name, axes=axes,
                  mc_keys=tuple(samplers), summary_by=tuple(by), runs=tuple(runs))
    for run in sweep.runs:               # every run must be a valid scenario before we start
        try:
            scn = sweep.scenario_of(run)
            scn.reference.build()
            scn.load.build()
        except ConfigError as err:
            raise ConfigError(f"run {run.run_id} ({_inputs_text(run)}): {err}") from None
    return sweep


def _where(key: str) -> str:
    return key if key.startswith("set.") else f"grid/monte_carlo {key!r}"


def _inputs_text(run: Run) -> str:
    text = ", ".join(f"{k} = {v!r}" for k, v in run.inputs.items())
    return text if len(text) < 120 else text[:117] + "..."


def default_summary_by(axes: dict[str, list[Any]], monte_carlo: bool) -> list[str]:
    """Group by every grid axis under Monte-Carlo; else by the non-numeric axes (or none)."""
    if monte_carlo:
        return list(axes)
    return [k for k, vs in axes.items() if not all(isinstance(v, (int, float)) for v in vs)]


def load(source: str | Path) -> Sweep:
    path = Path(source)
    if not path.is_file():
        table = shipped()
        if str(source) not in table:
            raise ConfigError(f"sweep: {str(source)!r} is neither a file nor a shipped sweep; "
                              f"shipped: {', '.join(sorted(table))}")
        path = table[str(source)]
    data = scenario.read_toml_file(path, "sweep")
    name = path.stem[len("sweep-"):] if path.stem.startswith("sweep-") else path.stem
    return parse(data, name=name, base_dir=path.parent)


# -- running ---------------------------------------------------------------------------------------

def run_one(sweep: Sweep, run: Run, rrd_dir: str | None = None) -> dict[str, Any]:
    """Run one point; never raises for a run's own failure (it becomes the row's status)."""
    t0 = time.perf_counter()
    row: dict[str, Any] = {"run_id": run.run_id, "key": run.key, "message": ""}
    try:
        scn = sweep.scenario_of(run)
        if not rrd_dir:         # only the metrics are kept: they come from every step anyway
            scn = replace(scn, record_every=max(scn.record_every, METRICS_RECORD_EVERY))
        result, metrics = assembly.execute(scn)
        row.update(status="ok", **metrics)
        if rrd_dir:
            from twin import record
            record.write_scenario_run(Path(rrd_dir) / f"run{run.run_id:05d}.rrd", result, scn)
    except DivergenceError as err:
        row.update(status="diverged", message=str(err))
        if rrd_dir and err.partial is not None:     # the run a user wants to see, marked
            from twin import record
            try:
                record.write_scenario_run(
                    Path(rrd_dir) / f"run{run.run_id:05d}-diverged.rrd", err.partial, scn,
                    diverged=str(err), diverged_at_s=err.time_s)
            except Exception as rec_err:  # the row is kept whatever the recording does
                row["message"] += f" (no recording: {rec_err})"
    except TwinError as err:
        row.update(status="error", message=str(err))
    except Exception as err:  # a bug must not stop the sweep: record it and go on
        row.update(status="error", message=f"{type(err).__name__}: {err}")
    row["wall_s"] = time.perf_counter() - t0
    return row


def columns(sweep: Sweep) -> list[str]:
    return list(STATUS_COLUMNS) + list(sweep.input_columns) + list(METRIC_KEYS)


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return repr(v)                         # exact round trip
    if isinstance(v, (dict, list)):
        return json.dumps(v, sort_keys=True)
    return "" if v is None else str(v)


def format_row(sweep: Sweep, run: Run, row: dict[str, Any]) -> str:
    full = {**row, **run.inputs}
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_cell(full.get(c)) for c in columns(sweep)])
    return buf.getvalue()


def read_journal(path: Path, sweep: Sweep) -> dict[int, dict[str, str]]:
    """Rows already in the journal by run_id; a torn last line (killed mid-write) is dropped."""
    if not path.exists():
        return {}
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
        path.write_text(text, encoding="utf-8")
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is not None and list(reader.fieldnames) != columns(sweep):
        raise ConfigError(f"--resume: {path} has other columns than this sweep; "
                          "allowed: the results file of the same sweep")
    done = {}
    keys = {r.run_id: r.key for r in sweep.runs}
    for line, r in enumerate(reader, start=2):
        try:
            rid = int(r["run_id"])
        except (TypeError, ValueError):
            raise ConfigError(f"--resume: {path} line {line}: run_id {r['run_id']!r} is not a "
                              "run number; allowed: the results file of this sweep") from None
        if keys.get(rid) != r["key"]:
            raise ConfigError(f"--resume: run {rid} in {path} has other inputs than this sweep; "
                              "allowed: the results file of the same sweep")
        done[rid] = r
    return done


class Progress:
    """A progress line on stderr: count, failures so far, time left."""

    def __init__(self, total: int, done: int, stream: TextIO = sys.stderr) -> None:
        self.total, self.done, self.failures = total, done, 0
        self.start_done = done
        self.t0 = time.perf_counter()
        self.stream = stream
        self.tty = stream.isatty()
        self._last_decile = -1

    def update(self, ok: bool) -> None:
        self.done += 1
        self.failures += 0 if ok else 1
        frac = self.done / self.total
        rate = (self.done - self.start_done) / max(time.perf_counter() - self.t0, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        line = (f"[{bar}] {self.done}/{self.total}  failures {self.failures}  "
                f"left ~{left:.0f} s")
        if self.tty:
            self.stream.write("\r" + line + ("\n" if self.done == self.total else ""))
        elif int(10 * frac) != self._last_decile or self.done == self.total:
            self._last_decile = int(10 * frac)
            self.stream.write(line + "\n")
        self.stream.flush()


def execute(sweep: Sweep, results_csv: Path, *, workers: int = 1, scheduler: str | None = None,
            resume: bool = False, rrd_dir: str | None = None,
            progress: TextIO | None = sys.stderr) -> list[dict[str, str]]:
    """Run the sweep, appending each finished run to ``results_csv``; returns all rows."""
    if results_csv.exists() and not resume:
        raise ConfigError(f"--out: {results_csv} exists; allowed: --resume to continue it, or "
                          "another path")
    done = read_journal(results_csv, sweep) if resume else {}
    pending = [r for r in sweep.runs if r.run_id not in done]
    if not results_csv.exists() or results_csv.stat().st_size == 0:
        with open(results_csv, "w", encoding="utf-8", newline="") as fh:
            csv.writer(fh, lineterminator="\n").writerow(columns(sweep))
    bar = Progress(len(sweep.runs), len(done), progress) if progress is not None else None
    fh = open(results_csv, "a", encoding="utf-8", newline="")

    def journal(run: Run, row: dict[str, Any]) -> None:
        fh.write(format_row(sweep, run, row))
        fh.flush()
        os.fsync(fh.fileno())
        if bar is not None:
            bar.update(row["status"] == "ok")

    try:
        if scheduler is None and workers == 1:
            for run in pending:
                journal(run, run_one(sweep, run, rrd_dir))
        else:
            _execute_pool(sweep, pending, journal, workers, scheduler, rrd_dir)
    except KeyboardInterrupt:
        fh.close()
        n = len(read_journal(results_csv, sweep))
        raise SweepInterruptedError(n, len(sweep.runs)) from None
    fh.close()
    rows = list(read_journal(results_csv, sweep).values())
    write_parquet(results_csv.with_suffix(".parquet"), sweep, rows)
    return rows


def _execute_pool(sweep: Sweep, pending: Sequence[Run],
                  journal: Callable[[Run, dict[str, Any]], None],
                  workers: int, scheduler: str | None, rrd_dir: str | None) -> None:
    client = None
    if scheduler is not None:
        try:
            from distributed import Client
        except ImportError:
            raise ConfigError("--scheduler: needs Dask; allowed after "
                              "pip install 'ddh-twin[dask]'") from None
        try:
            client = Client(scheduler, timeout=10)  # type: ignore[no-untyped-call]
        except OSError as err:
            raise ConfigError(f"--scheduler: cannot reach {scheduler}: {err}") from None
        executor: cf.Executor = client.get_executor()  # type: ignore[no-untyped-call]
    else:       # threads: the compiled loop releases the GIL (no start-up, no pickling)
        executor = cf.ThreadPoolExecutor(max_workers=workers)
    futures: dict[cf.Future[dict[str, Any]], Run] = {}
    try:
        futures = {executor.submit(run_one, sweep, run, rrd_dir): run for run in pending}
        for fut in cf.as_completed(futures):
            journal(futures[fut], fut.result())
    finally:
        for fut in futures:
            fut.cancel()
        if client is not None:
            executor.shutdown(wait=False)          # Dask's executor has no cancel_futures
            client.close()  # type: ignore[no-untyped-call]
        else:
            executor.shutdown(wait=False, cancel_futures=True)


def write_parquet(path: Path, sweep: Sweep, rows: list[dict[str, str]]) -> None:
    """The journal as a typed table (numbers as float64, inputs as given, text as strings)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    cols: dict[str, list[Any]] = {c: [] for c in columns(sweep)}
    numeric = set(METRIC_KEYS) | {"wall_s"}
    for r in sorted(rows, key=lambda r: int(r["run_id"])):
        for c in cols:
            v = r.get(c, "")
            if c == "run_id":
                cols[c].append(int(v))
            elif c in numeric:
                cols[c].append(float(v) if v != "" else None)
            else:
                cols[c].append(v)
    pq.write_table(pa.table(cols), path)


# -- the summary -------------------------------------------------------------------------------

def summary(sweep: Sweep, rows: list[dict[str, str]], metric: str = "max_abs_error_m") -> str:
    """Per group of ``summary_by``: runs, failures, median and worst of ``metric`` [mm]."""
    groups: dict[tuple[str, ...], list[dict[str, str]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in sweep.summary_by), []).append(r)
    head = [*sweep.summary_by, "runs", "failures", "median [mm]", "worst [mm]"]
    lines = []
    for g, rs in sorted(groups.items()):
        ok = [float(r[metric]) for r in rs if r["status"] == "ok" and r[metric] != ""]
        med = f"{statistics.median(ok) * 1e3:.4f}" if ok else "-"
        worst = f"{max(ok) * 1e3:.4f}" if ok else "-"
        lines.append([*g, str(len(rs)), str(len(rs) - len(ok)), med, worst])
    widths = [max(len(h), *(len(x[i]) for x in lines)) for i, h in enumerate(head)]
    out = [f"{metric} by {', '.join(sweep.summary_by) or 'all runs'}:",
           "  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))]
    out += ["  ".join(x.ljust(w) for x, w in zip(row, widths, strict=True)) for row in lines]
    return "\n".join(out)
