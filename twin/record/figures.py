"""The paper's figures as recordings: per case the position of every controller and each one's
tracking error on its own axis."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

import twin
from twin.record.layout import SETTLE_S, WINDOW_PT, legend_args, whole_time
from twin.record.series import MM


def controller_colour(kind: str) -> tuple[int, int, int]:
    """A controller kind's colour (its config's ``colour``)."""
    from twin.control import CONTROLLERS
    cfg = CONTROLLERS.get(kind)
    return cfg.colour if cfg is not None else (120, 200, 120)


def write_figure(path: str | Path, figure: int, cases: Sequence[str],
                 traces: dict[tuple[str, str], dict[str, np.ndarray]], *, fidelity: str,
                 controllers: Sequence[str] = ("absmc", "pid", "p-ff", "pi-ad")) -> Path:
    """One paper figure as a recording: per case, (a) position with y_d and every controller
    [mm], (b) each controller's tracking error on its own axis, in um where it stays below
    1 mm after the first second, mm otherwise; one sim_time timeline. Legends and y ranges
    as in a run's layout (:func:`legend_layout`), for a plot of this layout's size."""
    path = Path(path)
    views: list[rrb.Vertical] = []
    rec = rr.RecordingStream(f"ddh_twin_fig{figure}", recording_id=f"fig{figure}-{fidelity}")
    rec.send_recording_name(f"Fig. {figure} ({fidelity} fidelity)")
    n_rows = 2 + len(controllers)                    # the position panel takes two rows
    width = WINDOW_PT[0] / max(len(cases), 1) - 40.0
    row = (WINDOW_PT[1] - 60.0) / n_rows
    for case in cases:
        label = case.split("-")[-1].upper() if case.endswith(("f1", "f2")) else "no load"
        base = f"fig{figure}/{label.replace(' ', '_')}"
        error_panels: list[dict[str, Any]] = []
        t_pos: np.ndarray | None = None
        pos_cols: list[np.ndarray] = []
        pos_names: list[str] = []
        pos_colors: list[tuple[int, int, int]] = []
        for ctl in controllers:
            tr = traces.get((case, ctl))
            if tr is None:
                continue
            t = np.asarray(tr["t"])
            div = tr.get("diverged_at_s")
            note = "" if div is None else f", diverged at {float(div):.3g} s"
            idx = [rr.TimeColumn("sim_time", duration=t)]
            x_mm = np.asarray(tr["x"]) * MM
            rec.send_columns(f"{base}/position/{ctl}", indexes=idx,
                             columns=rr.Scalars.columns(scalars=x_mm))
            e = np.asarray(tr["e"])
            late = np.abs(e[t >= 1.0])
            um = late.size > 0 and float(np.nanmax(late)) < 1e-3    # um where it is um
            unit, factor = ("um", 1e6) if um else ("mm", MM)
            rec.send_columns(f"{base}/error/{ctl}", indexes=idx,
                             columns=rr.Scalars.columns(scalars=e * factor))
            color = [controller_colour(ctl)]
            rec.log(f"{base}/position/{ctl}", rr.SeriesLines(names=[ctl.upper() + note],
                                                             colors=color,
                                                             aggregation_policy="MinMax"),
                    static=True)
            rec.log(f"{base}/error/{ctl}", rr.SeriesLines(names=[f"e, {ctl.upper()} [{unit}]"],
                                                          colors=color,
                                                          aggregation_policy="MinMax"),
                    static=True)
            error_panels.append({"origin": f"/{base}/error/{ctl}",
                                 **legend_args(t, [e * factor], [], (width, row - 45.0),
                                               name=f"{label}: error, {ctl.upper()} "
                                                    f"[{unit}]{note}", settle_s=SETTLE_S)})
            if t_pos is None:
                t_pos = t
                rec.send_columns(f"{base}/position/y_d", indexes=idx,
                                 columns=rr.Scalars.columns(scalars=np.asarray(tr["y_d"]) * MM))
                rec.log(f"{base}/position/y_d", rr.SeriesLines(names=["y_d"],
                                                               colors=[[200, 200, 200]]),
                        static=True)
                pos_cols.append(np.asarray(tr["y_d"]) * MM)
                pos_names.append("y_d")
                pos_colors.append((200, 200, 200))
            if len(t) > len(t_pos):
                t_pos = t
            pos_cols.append(x_mm)
            pos_names.append(ctl.upper() + note)
            pos_colors.append(controller_colour(ctl))
        time_axis = None
        if t_pos is not None:         # a diverged run's rows are a prefix: pad them with NaN
            pos_cols = [np.concatenate([c, np.full(len(t_pos) - len(c), np.nan)])
                        for c in pos_cols]
            time_axis = whole_time(float(t_pos[0]), float(t_pos[-1]))
        position = rrb.TimeSeriesView(origin=f"/{base}/position", axis_x=time_axis,
                                      **legend_args(t_pos, pos_cols, pos_names,
                                                    (width, 2 * row - 45.0),
                                                    name=f"Fig. {figure}, {label}: position "
                                                         "[mm]", colors=pos_colors))
        errors = [rrb.TimeSeriesView(axis_x=time_axis, **kw) for kw in error_panels]
        views.append(rrb.Vertical(position, *errors, row_shares=[2] + [1] * len(errors)))
    rec.save(str(path), default_blueprint=rrb.Blueprint(
        rrb.Horizontal(*views),
        rrb.TimePanel(timeline="sim_time", play_state="paused", state="collapsed"),
        collapse_panels=True))
    rec.log("meta", rr.AnyValues(figure=figure, fidelity=fidelity, cases=", ".join(cases),
                                 package_version=twin.__version__), static=True)
    rec.flush()
    rec.disconnect()
    return path
