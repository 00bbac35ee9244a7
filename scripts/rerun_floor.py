"""rerun's own cost of a recording's series, for any rerun release: is a newer one cheaper?

    python scripts/rerun_floor.py dump series.npz [--case simple-sine-f1] [--fidelity full]
                                  [--duration-s S]
    python scripts/rerun_floor.py time series.npz [--repeats 9]
    python scripts/rerun_floor.py calls [--repeats 15]

``dump`` runs the case with the twin and saves its recording's series entities as they are
sent (record.series_for at the default 1 kHz: one (rows, k) block per entity, in display
units) with their time column. ``time`` imports only numpy and rerun: it sends those blocks
with ``send_columns`` into a new recording saved to a file, as the twin sends them, and prints
the median and least wall time and the file's size. ``calls`` (rerun alone too) times what the
rest of a write is made of: one static ``log`` of a transform and a primitive (as each geom of
the scene is logged), and a layout of 20 time-series panels with a time axis, a scalar range
and a legend each (as the run layout's) built and stored with ``send_blueprint``. Run ``time``
and ``calls`` from a virtual environment
with another rerun-sdk (``pip install rerun-sdk==X numpy``) beside this project's, alternating,
to compare releases on the same series (docs/performance.md, twelfth session).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def dump(path: Path, case: str, fidelity: str, duration_s: float | None = None) -> None:
    from twin import record, scenario
    from twin.scenario import assembly

    sets = (f"fidelity={fidelity}",) + (() if duration_s is None else
                                         (f"duration_s={duration_s!r}",))
    scn = scenario.load(case, sets)
    result, _ = assembly.execute(scn)
    series = record.series_for(result)
    stride = record.stride_for(result, 1000.0)
    rows = slice(None, None, stride)
    blocks = {f"series{i}": np.column_stack([record.values(result, ch, rows) * f
                                             for _, ch, f in items])
              for i, items in enumerate(series.values())}
    np.savez(path, t=result.t[rows], entities=np.array(list(series)), **blocks)
    print(f"{path}: {len(series)} entities, {sum(b.shape[1] for b in blocks.values())} "
          f"columns x {len(result.t[rows])} rows")


def time_writes(path: Path, repeats: int) -> None:
    import rerun as rr

    z = np.load(path)
    t = z["t"]
    made = [(str(ent), np.ascontiguousarray(z[f"series{i}"]))
            for i, ent in enumerate(z["entities"])]

    def one() -> tuple[float, int]:
        with tempfile.TemporaryDirectory() as tmp:
            target = Path(tmp) / "floor.rrd"
            t0 = time.perf_counter()
            rec = rr.RecordingStream("rerun_floor", recording_id=f"f{time.perf_counter_ns()}")
            rec.save(str(target))
            idx = [rr.TimeColumn("sim_time", duration=t)]
            for ent, block in made:
                rec.send_columns(ent, indexes=idx, columns=rr.Scalars.columns(scalars=block))
            rec.flush()
            rec.disconnect()
            return time.perf_counter() - t0, target.stat().st_size

    one()                                   # (the first recording of a process: not timed)
    runs = [one() for _ in range(repeats)]
    walls = [w for w, _ in runs]
    print(f"rerun-sdk {rr.__version__}: {len(made)} entities x {len(t)} rows, median "
          f"{statistics.median(walls) * 1e3:.1f} ms (least {min(walls) * 1e3:.1f} ms), file "
          f"{runs[0][1] / 1e6:.1f} MB")


def time_calls(repeats: int) -> None:
    import rerun as rr
    import rerun.blueprint as rrb

    def layout() -> rrb.Blueprint:
        axis = rrb.TimeAxis(view_range=rr.TimeRange(
            start=rr.TimeRangeBoundary.absolute(seconds=0.0),
            end=rr.TimeRangeBoundary.absolute(seconds=21.0)))
        views = [rrb.TimeSeriesView(origin=f"/signals/s{i}", name=f"panel {i}", axis_x=axis,
                                    axis_y=rrb.ScalarAxis(range=(0.0, 1.0)),
                                    plot_legend=rrb.PlotLegend(corner="LeftTop"))
                 for i in range(20)]
        return rrb.Blueprint(rrb.Horizontal(rrb.Spatial3DView(origin="/world"),
                                            rrb.Grid(*views, grid_columns=4)),
                             rrb.TimePanel(timeline="sim_time"), collapse_panels=True)

    def one(i: int, tmp: str) -> tuple[float, float, float]:
        rec = rr.RecordingStream("rerun_floor", recording_id=f"c{i}")
        rec.save(str(Path(tmp) / "calls.rrd"))
        t0 = time.perf_counter()
        for j in range(100):
            rec.log(f"world/geom{j}", rr.Transform3D(
                translation=[0.0, 0.0, float(j)], quaternion=rr.Quaternion(xyzw=[0, 0, 0, 1])),
                rr.Boxes3D(half_sizes=[[1.0, 1.0, 1.0]], colors=[[10, 20, 30]],
                           fill_mode="solid"), static=True)
        t1 = time.perf_counter()
        made = layout()
        t2 = time.perf_counter()
        rec.send_blueprint(made, make_active=False, make_default=True)
        t3 = time.perf_counter()
        rec.flush()
        rec.disconnect()
        return (t1 - t0) / 100, t2 - t1, t3 - t2

    with tempfile.TemporaryDirectory() as tmp:
        one(0, tmp)                         # (the first recording of a process: not timed)
        runs = [one(i, tmp) for i in range(1, repeats + 1)]
    med = [statistics.median(r[k] for r in runs) for k in range(3)]
    print(f"rerun-sdk {rr.__version__}: a static log of a transform and a box "
          f"{med[0] * 1e6:.0f} us; a 20-panel layout built {med[1] * 1e3:.2f} ms, "
          f"send_blueprint {med[2] * 1e3:.2f} ms (medians of {repeats})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    d = sub.add_parser("dump", help="run the case and save its recording's series")
    d.add_argument("file", type=Path)
    d.add_argument("--case", default="simple-sine-f1")
    d.add_argument("--fidelity", default="full", choices=("paper", "full"))
    d.add_argument("--duration-s", type=float, default=None,
                   help="the case's duration instead of its own [s]")
    t = sub.add_parser("time", help="time rerun alone sending them (numpy and rerun only)")
    t.add_argument("file", type=Path)
    t.add_argument("--repeats", type=int, default=9)
    c = sub.add_parser("calls", help="time rerun alone logging and storing a layout")
    c.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    if args.what == "dump":
        dump(args.file, args.case, args.fidelity, args.duration_s)
    elif args.what == "calls":
        if args.repeats < 1:
            ap.error(f"--repeats must be at least 1, not {args.repeats}")
        time_calls(args.repeats)
    else:
        if args.repeats < 1:
            ap.error(f"--repeats must be at least 1, not {args.repeats}")
        if not args.file.is_file():
            ap.error(f"no file {args.file} (make it with 'dump')")
        time_writes(args.file, args.repeats)


if __name__ == "__main__":
    main()
