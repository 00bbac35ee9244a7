"""Benchmark: wall time of a 20 s paper case with and without writing a recording.

    python scripts/bench_record.py [--repeats 3] [--case simple-sine-f1] [--fidelity full]

Prints the median and spread of (a) the simulation alone, (b) the simulation plus record.write
at the default decimation (1 kHz series, 50 Hz scene), and the overhead as a share of (a), and
(c) rerun's own cost beside it, right after each write (:func:`rerun_own_write`): the same
series' columns, made in advance, sent with ``send_columns`` into a new recording and saved (no
layout, no scene, no events): what any writer of these samples pays; and (d) rerun's own cost
of the whole recording (:func:`rerun_replay_write`): every call the write makes on its
recording (series, styles, scene, metadata, events, layout), with its arguments as the write
made them, made again into a new recording and saved: what the write costs without any of the
twin's own work, the least a write of this content can take with this rerun.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import rerun as rr

from twin import record, scenario
from twin.physics.physics_model import model_path
from twin.record.writing import application_id, recording_name
from twin.scenario import assembly
from twin.simulation.runner import Result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--case", default="simple-sine-f1")
    ap.add_argument("--fidelity", default="full", choices=("paper", "full"))
    args = ap.parse_args()
    steal0 = cpu_times()
    scn = scenario.load(args.case, (f"fidelity={args.fidelity}",))
    model = mujoco.MjModel.from_xml_path(str(model_path()))
    sim, rec_t, size = [], [], 0
    bare: list[float] = []
    whole: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            t0 = time.perf_counter()
            result, _ = assembly.execute(scn)
            t1 = time.perf_counter()
            out = Path(tmp) / f"run{i}.rrd"
            record.write(out, result, model=model, metadata=record.scenario_metadata(scn),
                         stability=result.meta.get("stability"))
            t2 = time.perf_counter()
            sim.append(t1 - t0)
            rec_t.append(t2 - t1)
            size = out.stat().st_size
            wall, n_series, n_cols, n_rows = rerun_own_write(result)    # paired with it
            bare.append(wall)
            whole.append(rerun_replay_write(result, model, scn)[0])
    ms, mr = statistics.median(sim), statistics.median(rec_t)
    mb = statistics.median(bare)
    print(f"case {args.case}, {args.fidelity} fidelity, {scn.duration_s:g} s at dt = "
          f"{scn.dt_s:g} s, {args.repeats} repeats")
    print(f"simulation alone      : median {ms:.3f} s  (min {min(sim):.3f}, max {max(sim):.3f})")
    print(f"recording (write)     : median {mr:.3f} s  (min {min(rec_t):.3f}, "
          f"max {max(rec_t):.3f}), file {size / 1e6:.1f} MB")
    print(f"overhead of --rrd     : {100.0 * mr / ms:.1f} % of the simulation time")
    print(f"rerun's own cost      : median {mb:.3f} s  (min {min(bare):.3f}, max {max(bare):.3f})"
          f" to send the same {n_series} series ({n_cols} columns x {n_rows} rows) and save; "
          f"the twin's write is {mr / mb:.2f}x that (median of the pairs "
          f"{statistics.median(a / b for a, b in zip(rec_t, bare, strict=True)):.2f}x)")
    mw = statistics.median(whole)
    print(f"rerun's own, whole    : median {mw:.3f} s  (min {min(whole):.3f}, max {max(whole):.3f})"
          f" to make every call of the write again with its arguments made in advance and save;"
          f" the twin's write is {mr / mw:.2f}x that (median of the pairs "
          f"{statistics.median(a / b for a, b in zip(rec_t, whole, strict=True)):.2f}x)")
    print(steal_text(steal0))


def rerun_own_write(result: Result, series_hz: float = 1000.0) -> tuple[float, int, int, int]:
    """(wall [s], series, columns, rows) of rerun's own part of a recording's write: the
    result's series at ``series_hz`` (as record.write sends them), made in advance, sent with
    ``send_columns`` into a new recording and saved to a file; no layout, scene, events or
    metadata."""
    series = record.series_for(result)
    stride = record.stride_for(result, series_hz)
    t = result.t[::stride]
    made = {ent: np.column_stack([record.values(result, ch, slice(None, None, stride)) * f
                                  for _, ch, f in items]) for ent, items in series.items()}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        rec = rr.RecordingStream("bench_bare", recording_id=f"bare{time.perf_counter_ns()}")
        rec.save(str(Path(tmp) / "bare.rrd"))
        idx = [rr.TimeColumn("sim_time", duration=t)]
        for ent, cols in made.items():
            rec.send_columns(ent, indexes=idx, columns=rr.Scalars.columns(scalars=cols))
        rec.flush()
        rec.disconnect()
        wall = time.perf_counter() - t0
    return wall, len(made), sum(c.shape[1] for c in made.values()), len(t)


def rerun_replay_write(result: Result, model: mujoco.MjModel, scn: Any,
                       keep: Path | None = None) -> tuple[float, int]:
    """(wall [s], calls) of rerun's own part of the whole recording's write: every call
    ``record.write`` makes on its recording (log, send_columns; the layout it stores),
    captured with their arguments as the write made them (archetypes, columns, the
    blueprint), then made again into a new recording saved to a file, as a file's write
    makes them (the layout last, as its default). What remains of the write's cost with none
    of the twin's own work: the floor of a write of this content with this rerun. ``keep``:
    where to save the recording so made (else a temporary file)."""
    calls: list[tuple[str, tuple[Any, ...], dict[str, Any]]] = []
    stored: list[Any] = []

    def capture(rec: rr.RecordingStream, layout: Any) -> None:
        stored.append(layout)
        for name in ("log", "send_columns"):       # this recording's calls kept, not sent
            setattr(rec, name, lambda *a, _n=name, **k: calls.append((_n, a, k)))

    metadata = record.scenario_metadata(scn)
    record.write("unused.rrd", result, model=model, metadata=metadata,
                 stability=result.meta.get("stability"), sink=capture)
    app, name = application_id(result), recording_name(result, metadata)   # (made in advance)
    with tempfile.TemporaryDirectory() as tmp:
        target = keep if keep is not None else Path(tmp) / "replay.rrd"
        t0 = time.perf_counter()
        rec = rr.RecordingStream(app, recording_id=f"replay{time.perf_counter_ns()}")
        rec.send_recording_name(name)
        rec.save(str(target))
        for name, a, k in calls:
            getattr(rec, name)(*a, **k)
        rec.send_blueprint(stored[0], make_active=False, make_default=True)
        rec.flush()
        rec.disconnect()
        return time.perf_counter() - t0, len(calls)


def cpu_times() -> tuple[int, int] | None:
    """(steal, total) jiffies of all CPUs since boot (Linux /proc/stat), None elsewhere: with
    :func:`steal_text`, how much of a benchmark's time the hypervisor gave to other guests."""
    try:
        with open("/proc/stat") as f:
            fields = [int(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


def steal_text(before: tuple[int, int] | None) -> str:
    """The CPU steal since ``before`` (:func:`cpu_times`) as one line for a benchmark's end."""
    after = cpu_times()
    if before is None or after is None or after[1] <= before[1]:
        return "CPU steal during the benchmark: not known on this machine"
    share = (after[0] - before[0]) / (after[1] - before[1])
    return (f"CPU steal during the benchmark: {100.0 * share:.1f} % of the CPUs' time went to "
            "other guests of this VM's host (/proc/stat; a host's other load can slow this "
            "machine without it: compare the floors measured beside each figure)")


if __name__ == "__main__":
    main()
