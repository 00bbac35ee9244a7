"""Bode plots as a recording (``ddh-twin analyze frequency --rrd``): magnitude [dB] and phase
[deg] of every curve of twin.analysis.frequency.bode_curves, on a **logarithmic frequency
axis**. rerun plots against a timeline, which is linear and integer, so the timeline is
``log_frequency`` = round(1000 log10(f / Hz)): 0 is 1 Hz, 1000 is 10 Hz, 2000 is 100 Hz (the
recording's description says so). It opens paused, on the whole band, each panel's y range
fitted to its data with the legend where it covers none (twin.record.layout's rules), one
distinct colour per curve."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

import twin
from twin.record.layout import legend_args

#: The timeline: milli-decades of frequency (module doc).
TIMELINE = "log_frequency"
#: Distinct colours, one per curve (Okabe-Ito, readable by colour-blind viewers).
PALETTE = ((0, 114, 178), (213, 94, 0), (0, 158, 115), (204, 121, 167), (230, 159, 0),
           (86, 180, 233), (120, 120, 120), (240, 228, 66))
#: A Bode panel's plotting area in a 1600 x 1000 viewer with two panels a row [pt].
PLOT_PT = (760.0, 400.0)


def log_frequency(f_Hz: Any) -> np.ndarray:
    """The timeline's values for frequencies [Hz]: round(1000 log10 f)."""
    seq: np.ndarray = np.round(1000.0 * np.log10(np.asarray(f_Hz, dtype=float))).astype(np.int64)
    return seq


def write_bode(path: str | Path, curves: list[tuple[str, str, Any, Any]], title: str,
               output: str = "x", sink: Any = None) -> Path:
    """One recording: per group (``plant``, ``loop``) a magnitude and a phase panel, one series
    per curve (its label the series name); into ``path``, or to ``sink(rec, layout)`` (a live
    viewer, twin.record.live_sink)."""
    path = Path(path)
    rec = rr.RecordingStream("ddh_twin_bode", recording_id=f"bode-{title}")
    rec.send_recording_name(f"Bode: {title}")
    views = []
    seqs = [log_frequency(c[2]) for c in curves if len(c[2])]
    span = (int(min(s[0] for s in seqs)), int(max(s[-1] for s in seqs))) if seqs else (0, 1)
    axis_x = rrb.TimeAxis(view_range=rr.TimeRange(start=rr.TimeRangeBoundary.absolute(
        seq=span[0]), end=rr.TimeRangeBoundary.absolute(seq=span[1])))
    for group in ("plant", "loop"):
        mine = [c for c in curves if c[0] == group]
        if not mine:
            continue
        for quantity, unit in (("magnitude", "dB"), ("phase", "deg")):
            base = f"bode/{group}/{quantity}"
            xs, ys, names = [], [], []
            for i, (_, label, f, h) in enumerate(mine):
                h = np.asarray(h)
                y = (20.0 * np.log10(np.abs(h)) if quantity == "magnitude"
                     else np.degrees(np.unwrap(np.angle(h))))
                seq = log_frequency(f)
                ent = f"{base}/{i}"
                rec.log(ent, rr.SeriesLines(names=[label], colors=[PALETTE[i % len(PALETTE)]],
                                            widths=[2.0]), static=True)
                rec.send_columns(ent, indexes=[rr.TimeColumn(TIMELINE, sequence=seq)],
                                 columns=rr.Scalars.columns(scalars=y))
                xs.append(seq.astype(float))
                ys.append(y)
                names.append(label)
            grid_x, columns = _on_one_grid(xs, ys)
            what = f"{output}/n_cmd" if group == "plant" else "L (loop broken at n_cmd)"
            views.append(rrb.TimeSeriesView(
                origin=f"/{base}", axis_x=axis_x,
                **legend_args(grid_x, columns, names, PLOT_PT, name=f"{what}: {quantity} "
                              f"[{unit}]", colors=[PALETTE[i % len(PALETTE)]
                                                    for i in range(len(names))])))
    lo, hi = 10.0 ** (span[0] / 1000.0), 10.0 ** (span[1] / 1000.0)
    rec.log("description", rr.TextDocument(
        f"ddh-twin {twin.__version__}: {title}. x axis: log_frequency = 1000 log10(f / Hz) "
        f"(0 = 1 Hz, 1000 = 10 Hz, 2000 = 100 Hz, 3000 = 1 kHz); here {lo:.3g} to {hi:.3g} Hz."),
        static=True)
    layout = rrb.Blueprint(rrb.Grid(*views, grid_columns=2),
                           rrb.TimePanel(timeline=TIMELINE, play_state="paused",
                                         state="collapsed"),
                           collapse_panels=True)
    if sink is not None:
        sink(rec, layout)
    else:
        rec.save(str(path), default_blueprint=layout)
    rec.flush()
    rec.disconnect()
    return path


def _on_one_grid(xs: list[np.ndarray], ys: list[np.ndarray]
                 ) -> tuple[np.ndarray, list[np.ndarray]]:
    """The curves of one panel on the union of their x values (NaN where a curve has none),
    as the legend rules take them."""
    grid = np.unique(np.concatenate(xs)) if xs else np.zeros(0)
    out = []
    for x, y in zip(xs, ys, strict=True):
        col = np.full(grid.size, math.nan)
        col[np.searchsorted(grid, x)] = y
        out.append(col)
    return grid, out
