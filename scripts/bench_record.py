"""Benchmark: wall time of a 20 s paper case with and without writing a recording.

    python scripts/bench_record.py [--repeats 3] [--case simple-sine-f1] [--fidelity full]

Prints the median and spread of (a) the simulation alone, (b) the simulation plus record.write
at the default decimation (1 kHz series, 50 Hz scene), and the overhead as a share of (a), and
(c) rerun's own cost beside it, right after each write (:func:`rerun_own_write`): the same
series' columns, made in advance, sent with ``send_columns`` into a new recording and saved (no
layout, no scene, no events): what any writer of these samples pays.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr

from twin import record, scenario
from twin.physics.plant import model_path
from twin.scenario import assembly
from twin.simulation.runner import Result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--case", default="simple-sine-f1")
    ap.add_argument("--fidelity", default="full", choices=("paper", "full"))
    args = ap.parse_args()
    scn = scenario.load(args.case, (f"fidelity={args.fidelity}",))
    model = mujoco.MjModel.from_xml_path(str(model_path()))
    sim, rec_t, size = [], [], 0
    bare: list[float] = []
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


if __name__ == "__main__":
    main()
