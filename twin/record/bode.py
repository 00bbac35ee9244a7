"""Bode plots as a recording (``ddh-twin analyze frequency --rrd``): magnitude [dB] and phase
[deg] of every curve of twin.analysis.frequency.bode_curves, on the timeline ``frequency_mHz``
(rerun's plot axis is a timeline: integer millihertz, linear; zoom into the band of interest)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

import twin


def write_bode(path: str | Path, curves: list[tuple[str, str, Any, Any]], title: str,
               output: str = "x", sink: Any = None) -> Path:
    """One recording: per group (``plant``, ``loop``) a magnitude and a phase panel, one series
    per curve (its label the series name); into ``path``, or to ``sink(rec, layout)`` (a live
    viewer, twin.record.live_sink)."""
    path = Path(path)
    rec = rr.RecordingStream("ddh_twin_bode", recording_id=f"bode-{title}")
    rec.send_recording_name(f"Bode: {title}")
    views = []
    for group in ("plant", "loop"):
        mine = [c for c in curves if c[0] == group]
        if not mine:
            continue
        for quantity, unit in (("magnitude", "dB"), ("phase", "deg")):
            base = f"bode/{group}/{quantity}"
            for i, (_, label, f, h) in enumerate(mine):
                h = np.asarray(h)
                y = (20.0 * np.log10(np.abs(h)) if quantity == "magnitude"
                     else np.degrees(np.unwrap(np.angle(h))))
                ent = f"{base}/{i}"
                rec.log(ent, rr.SeriesLines(names=[label]), static=True)
                rec.send_columns(ent, indexes=[rr.TimeColumn(
                    "frequency_mHz", sequence=np.round(np.asarray(f) * 1e3).astype(np.int64))],
                    columns=rr.Scalars.columns(scalars=y))
            what = f"{output}/n_cmd" if group == "plant" else "L (loop broken at n_cmd)"
            views.append(rrb.TimeSeriesView(name=f"{what}: {quantity} [{unit}]",
                                            origin=f"/{base}"))
    rec.log("description", rr.TextDocument(
        f"ddh-twin {twin.__version__}: {title}. x axis: frequency in mHz (linear)."),
        static=True)
    layout = rrb.Blueprint(rrb.Grid(*views),
                           rrb.TimePanel(timeline="frequency_mHz", state="collapsed"),
                           collapse_panels=True)
    if sink is not None:
        sink(rec, layout)
    else:
        rec.save(str(path), default_blueprint=layout)
    rec.flush()
    rec.disconnect()
    return path
