"""Running a sweep: each run through twin.scenario.assembly, on threads or a Dask cluster, its row
appended to a CSV journal as it finishes (resumable), a Parquet copy and a summary at the end."""

from __future__ import annotations

import concurrent.futures as cf
import csv
import io
import json
import math
import os
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

from twin.core.errors import ConfigError, SweepInterruptedError
from twin.experiments.sweep.spec import STATUS_COLUMNS, Run, Sweep
from twin.scenario import assembly
from twin.simulation.metrics import METRIC_KEYS, METRICS_RECORD_EVERY


def run_one(sweep: Sweep, run: Run, rrd_dir: str | None = None) -> dict[str, Any]:
    """Run one point through the one case runner (twin.scenario.assembly.run_case, its status
    vocabulary: ok, diverged, refused, error); never raises for a run's own failure (it becomes
    the row's status), a bug included."""
    t0 = time.perf_counter()
    notes: list[str] = []

    def make() -> Any:
        scn = sweep.scenario_of(run)
        if not rrd_dir:         # only the metrics are kept: they come from every step anyway
            scn = replace(scn, record_every=max(scn.rows_every, METRICS_RECORD_EVERY))
        return scn

    def keep(scn: Any, result: Any) -> None:       # observes: a recording of the run
        if not rrd_dir:
            return
        from twin import record
        t_div = result.meta.get("diverged_at_s")
        name = f"run{run.run_id:05d}" + ("-diverged" if t_div is not None else "") + ".rrd"
        varied = "\n".join(f"* `{k}` = {v:.6g}" if isinstance(v, float) else f"* `{k}` = {v!r}"
                           for k, v in run.inputs.items())
        doc = (f"Run {run.run_id} of the sweep **{sweep.name}** (base {sweep.base_name}); "
               f"what this run varies:\n\n{varied or '* nothing (the base)'}")
        try:
            record.write_scenario_run(Path(rrd_dir) / name, result, scn,
                                      diverged=result.meta.get("diverged"), diverged_at_s=t_div,
                                      document=(f"Sweep run {run.run_id}", doc))
        except Exception as rec_err:      # the row is kept whatever the recording does
            notes.append(f" (no recording: {rec_err})")
    out = assembly.run_case(make, keep, catch_bugs=True)
    out.pop("diverged_at_s", None)
    row: dict[str, Any] = {"run_id": run.run_id, "key": run.key, **out}
    row["message"] = row.get("message", "") + "".join(notes)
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
