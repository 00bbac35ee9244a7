"""The viewer-fitting rules (rerun 0.41's viewer in a 1600 x 1000 window): y ranges the viewer
labels, legends placed off the data, the grid of panels and the blueprint. A rerun upgrade that
changes how the viewer draws touches this file alone."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from twin.record.series import (
    EXTRA_COLOR,
    PANEL_TITLES,
    PRESSURE_SCALE_BAR,
    controller_panels,
    error_unit,
    series_colors,
    values,
)
from twin.simulation.runner import Result


def whole_time(t0: float, t1: float) -> Any:
    """A plot's time axis opening on ``t0..t1`` [s], the whole run: the viewer's own default
    shows about a minute around the time cursor, so a 200 s run would open on its first 30 s
    (seen), and a diverged run's rows would fill the axis as if they were the whole run. The
    axis reaches TICK_PAD of the span past ``t1``, so the label of a tick at the run's end (the
    viewer centres it on its tick) is not cut by the plot's edge."""
    end = t1 + TICK_PAD * (t1 - t0)
    return rrb.TimeAxis(view_range=rr.TimeRange(start=rr.TimeRangeBoundary.absolute(seconds=t0),
                                                end=rr.TimeRangeBoundary.absolute(seconds=end)))


#: How far a time axis reaches past the run's end, as a share of its span: half a tick label
#: ("+20s", about 12 pt) of a run panel's 232 pt.
TICK_PAD = 0.05

#: The event log's columns: its time, level and text (the entity path is always /events).
EVENT_COLUMNS = rrb.archetypes.TextLogColumns(
    timeline_columns=[rrb.encodings.TimelineColumn("sim_time")],
    text_log_columns=[rrb.encodings.TextLogColumn("EntityPath", visible=False),
                      rrb.encodings.TextLogColumn("LogLevel"),
                      rrb.encodings.TextLogColumn("Body")])


#: The window the legend placement assumes [points] (the README's screenshots' size), the
#: size of one plot of a run layout in it (4 x 5 panels; run_grid gives each layout its own),
#: and of a legend's row and character there.
WINDOW_PT = (1600.0, 1000.0)
RUN_PLOT_PT = (232.0, 140.0)
LEGEND_ROW_PT, LEGEND_CHAR_PT, LEGEND_PAD_PT = 19.0, 5.5, 40.0
#: A legend's height beyond its rows: its frame and offset from the corner (12 pt seen).
LEGEND_GAP_PT = 12.0
#: The share of the left column the scene takes above the events, and the width over the
#: height of the scene view the cameras below were framed in (the run layout's: a third of
#: the window wide, that share of its height).
SCENE_SHARE = 0.6
SCENE_ASPECT = (WINDOW_PT[0] / 3.0) / ((WINDOW_PT[1] - 60.0) * SCENE_SHARE)
#: How much further back than the aspect ratio alone a taller view's eye goes (seen: 1.15
#: still cut the load force's label at the view's right edge).
TALL_MARGIN = 1.35


def camera(model: mujoco.MjModel | None, aspect: float = SCENE_ASPECT) -> Any:
    """A first-open 3D camera that frames the whole machine (the slide, its power unit and
    the pressure scale, or the boom with its payload) in a view ``aspect`` wide over high: a
    narrower view than :data:`SCENE_ASPECT` (the scene alone in its column, as in a replay)
    puts the eye further back along the same line, by the ratio and ``TALL_MARGIN`` (the
    load's force label reaches past the machine), so nothing is cropped."""
    back = 1.0 if aspect >= SCENE_ASPECT else TALL_MARGIN * SCENE_ASPECT / aspect
    if model is not None and int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                                   "boom")) >= 0:
        eye, target = np.array([0.85, -3.0, 1.3]), np.array([0.85, 0.0, 0.8])
    else:
        eye, target = np.array([0.41, -1.52, 0.78]), np.array([0.41, -0.1, 0.15])
    return rrb.archetypes.EyeControls3D(position=(target + back * (eye - target)).tolist(),
                                        look_target=target.tolist())


#: The least distance between two labelled grid lines of a plot's axis in the viewer [points]
#: (seen: 22.4 labelled, 21.1 faded, 20 not).
LABEL_GAP_PT = 22.0
#: The margin of a plot's y range either side of its data, as a share of their span.
AXIS_PAD = 0.03
#: How far a plot's y range may grow to free a legend, at most: a multiple of the range its
#: data alone get (so the data still fill half the plot; a range that would have to grow more,
#: e.g. 0-480 bar to 0-1000, keeps its own and the title names the series instead).
MAX_GROWTH = 2.0
_CORNERS = ("LeftTop", "RightTop", "LeftBottom", "RightBottom")


def axis_range(lo: float, hi: float, plot_h_pt: float) -> tuple[float, float, float]:
    """The y range a plot of ``plot_h_pt`` points shows ``[lo, hi]`` on so that its axis has
    at least two labels, and the labelled step: ``(a, b, step)``.

    The viewer labels its grid lines at powers of ten only, and only those ``LABEL_GAP_PT``
    apart. The step is the smallest power of ten whose lines are that far apart once the range
    reaches a second line (the nearer one, where the data cross only one); the range is the
    data's so widened, with up to ``AXIS_PAD`` of its span either side as long as the step
    stays labelled (``-7.4..1.9`` mm on 142 points becomes about ``-10.3..2.2``, step 10).
    Constant data get a span of 20 % of their value (1 about zero)."""
    if not (math.isfinite(lo) and math.isfinite(hi) and math.isfinite(hi - lo)):
        return lo, hi, math.nan                 # (the viewer's own range then)
    if hi <= lo:
        half = 0.1 * abs(hi) if hi != 0.0 else 0.5
        lo, hi = lo - half, hi + half
    k = math.floor(math.log10(hi - lo)) - 1
    while True:
        step = 10.0 ** k
        first, last = math.ceil(lo / step), math.floor(hi / step)     # lines inside
        a, b = lo, hi
        if last == first:                 # one labelled line: reach the nearer next one
            below, above = (first - 1) * step, (first + 1) * step
            if lo - below <= above - hi:
                a = below
            else:
                b = above
        elif last < first:                # none: reach the two around the range
            a, b = math.floor(lo / step) * step, math.ceil(hi / step) * step
        widest = step * plot_h_pt / LABEL_GAP_PT
        if b - a <= widest:
            pad = min(AXIS_PAD * (hi - lo), 0.5 * (widest - (b - a)))
            return a - pad, b + pad, step
        k += 1


def _free(window: Sequence[np.ndarray], box: tuple[float, float, float, float]) -> bool:
    """Whether no sample of the ``window``'s columns lies inside the box's y extent."""
    eps = 1e-9 * max(abs(box[3] - box[2]), 1e-300)
    return not any(np.any((w > box[2] + eps) & (w < box[3] - eps)) for w in window)


def legend_size(names: Sequence[str], plot_pt: tuple[float, float] = RUN_PLOT_PT
                ) -> tuple[float, float]:
    """A legend's box as fractions of its plot: (width, height), for ``len(names)`` rows as
    wide as the longest name."""
    return (min(0.95, (LEGEND_CHAR_PT * max(len(n) for n in names) + LEGEND_PAD_PT)
                / plot_pt[0]),
            min(0.8, (LEGEND_ROW_PT * len(names) + LEGEND_GAP_PT) / plot_pt[1]))


def legend_box(t0: float, t1: float, y_range: tuple[float, float], names: Sequence[str],
               corner: str, plot_pt: tuple[float, float] = RUN_PLOT_PT
               ) -> tuple[float, float, float, float]:
    """The part of a plot of times ``t0..t1`` and ``y_range`` that a legend of ``names`` in
    ``corner`` covers: (t from, t to, y from, y to)."""
    w, h = legend_size(names, plot_pt)
    a, b = y_range
    ts = (t0, t0 + w * (t1 - t0)) if corner.startswith("Left") else (t1 - w * (t1 - t0), t1)
    ys = (b - h * (b - a), b) if corner.endswith("Top") else (a, a + h * (b - a))
    return ts[0], ts[1], ys[0], ys[1]


def legend_layout(t: np.ndarray, columns: Sequence[np.ndarray], names: Sequence[str],
                  plot_pt: tuple[float, float] = RUN_PLOT_PT, *,
                  span: tuple[float, float] | None = None
                  ) -> tuple[str | None, tuple[float, float] | None]:
    """Where a panel's legend goes so that it covers no data, and the y range:
    ``(corner, y_range)``.

    The y range is :func:`axis_range` of the data. The legend covers :func:`legend_box`. Of the
    four corners (LeftTop, RightTop, LeftBottom, RightBottom, in that order on ties) the one
    whose box needs the least head room (or foot room) added to the range to hold no sample
    wins, and the range gets that room, as long as its axis keeps a labelled step (the same or
    the next power of ten) and it grows to at most ``MAX_GROWTH`` times its own. When no corner can
    be freed so, the corner is None (no legend: :func:`legend_args` names the series in the
    panel's title instead) and the range stays. No names: just the range. No finite data:
    (LeftTop, None). ``span``: the columns' :func:`_span` where the caller has it already."""
    t = np.asarray(t, dtype=float)
    vals = [np.asarray(c, dtype=float) for c in columns]
    span = span if span is not None else _span(vals)
    if t.size < 2 or span is None:
        return "LeftTop", None
    d_lo, d_hi = span
    lo, hi, step = axis_range(d_lo, d_hi, plot_pt[1])
    if not math.isfinite(step):
        return "LeftTop", None
    if not names:
        return "LeftTop", (lo, hi)
    h = legend_size(names, plot_pt)[1]
    t0, t1 = float(t[0]), float(t[-1])
    freed: list[tuple[float, str, tuple[float, float]]] = []
    rows: dict[tuple[int, int], tuple[list[np.ndarray], tuple[float, float] | None]] = {}
    for corner in _CORNERS:
        t_a, t_b, y_a, y_b = legend_box(t0, t1, (lo, hi), names, corner, plot_pt)
        i_a, i_b = int(np.searchsorted(t, t_a, "left")), int(np.searchsorted(t, t_b, "right"))
        if (i_a, i_b) not in rows:                      # (a side's two corners share them)
            w = [v[i_a:i_b] for v in vals]              # t is sorted: the box's rows
            rows[i_a, i_b] = w, _span(w)                # of their finite values
        window, w_span = rows[i_a, i_b]
        a, b = lo, hi
        if w_span and corner.endswith("Top"):           # box's lower edge above the data
            b = max(hi, (w_span[1] - h * lo) / (1.0 - h))
        elif w_span:                                    # its upper edge below them
            a = min(lo, (w_span[0] - h * hi) / (1.0 - h))
        if (a, b) != (lo, hi):
            a, b, s = axis_range(a, b, plot_pt[1])
            if corner.endswith("Top") and w_span:       # the pad moved the far end: again
                b = max(b, (w_span[1] - h * a) / (1.0 - h))
            elif w_span:
                a = min(a, (w_span[0] - h * b) / (1.0 - h))
            if ((b - a) * LABEL_GAP_PT > s * plot_pt[1] * (1 + 1e-12)
                    or s not in (step, 10.0 * step) or b - a > MAX_GROWTH * (hi - lo)):
                continue
        if _free(window, legend_box(t0, t1, (a, b), names, corner, plot_pt)):
            freed.append((b - a, corner, (a, b)))
    if freed:
        best = min(freed, key=lambda f: f[0])           # min keeps the first on ties
        return best[1], best[2]
    return None, (lo, hi)


def colour_name(rgb: Sequence[int]) -> str:
    """A plain word for a line's colour (RGB 0-255), by hue: grey below 20 % saturation,
    "light" before the hue above 88 % value and under 55 % saturation."""
    import colorsys
    h, s, v = colorsys.rgb_to_hsv(*(c / 255.0 for c in rgb[:3]))
    if s < 0.2:
        return "grey" if 0.25 < v < 0.9 else ("white" if v >= 0.9 else "black")
    hue = h * 360.0
    words = ((15, "red"), (45, "orange"), (70, "yellow"), (170, "green"), (200, "cyan"),
             (255, "blue"), (290, "violet"), (340, "pink"), (361, "red"))
    word = next(w for edge, w in words if hue < edge)
    return f"light {word}" if v > 0.88 and s < 0.55 else word


def keyed_title(name: str, names: Sequence[str], colors: Sequence[Sequence[int]]) -> str:
    """A panel's title that names its series by colour, the key first (a small panel cuts a
    long title at its end): "Pressures [bar]" with p_A red and p_B blue becomes
    "p_A red, p_B blue [bar] (Pressures)"."""
    key = ", ".join(f"{n} {colour_name(c)}" for n, c in zip(names, colors, strict=True))
    if name.endswith("]") and " [" in name:
        head, unit = name[:-1].rsplit(" [", 1)
        return f"{key} [{unit}] ({head})"
    return f"{key} ({name})" if name else key


#: A run's start that may lie off its plots' scale [s] (the error unit's rule, series.error_unit),
#: when the run is at least SETTLE_RUNS times as long and the start spans more than
#: TRANSIENT_RATIO times what the rest does: a start transient does not set the steady view.
SETTLE_S, SETTLE_RUNS, TRANSIENT_RATIO = 1.0, 4.0, 3.0


def steady_columns(t: np.ndarray, columns: Sequence[np.ndarray], settle_s: float | None
                   ) -> tuple[list[np.ndarray], str, tuple[float, float] | None]:
    """The columns a plot's range and legend are fitted to, a note for its title, and their
    span (:func:`_span`) where it was found on the way (None: not known): as they are (""),
    or, when the first ``settle_s`` of the run span more than ``TRANSIENT_RATIO`` times the
    rest (a start transient, e.g. the error while a controller catches its reference), with
    those first samples clipped to the rest's span (", first 1 s off scale"): the plot opens
    on the steady part, the transient running off its edges."""
    cols = [np.asarray(c, dtype=float) for c in columns]
    if settle_s is None or t.size < 2 or not cols or (
            float(t[-1] - t[0]) < SETTLE_RUNS * settle_s):
        return cols, "", None
    first = int(np.searchsorted(t, t[0] + settle_s, "left"))   # t sorted: the late rows
    rest = _span([c[first:] for c in cols])
    every = _merged(_span([c[:first] for c in cols]), rest)    # (one pass over each row)
    if every is None or rest is None:
        return cols, "", every
    lo, hi = rest
    if not hi > lo or every[1] - every[0] <= TRANSIENT_RATIO * (hi - lo):
        return cols, "", every
    late = np.arange(t.size) >= first
    return ([np.where(late, c, np.clip(c, lo, hi)) for c in cols],
            f", first {settle_s:g} s off scale", rest)     # (the clipped start lies within)


def _merged(a: tuple[float, float] | None, b: tuple[float, float] | None
            ) -> tuple[float, float] | None:
    """The span of two parts' values from each part's span (None: no finite values)."""
    if a is None or b is None:
        return a if b is None else b
    return min(a[0], b[0]), max(a[1], b[1])


def _span(columns: Sequence[np.ndarray]) -> tuple[float, float] | None:
    """(min, max) of the finite values of ``columns``; None when there are none."""
    lo, hi = math.inf, -math.inf
    for c in columns:
        if not c.size:
            continue
        c_lo, c_hi = float(c.min()), float(c.max())      # both finite: so is every value
        if not (math.isfinite(c_lo) and math.isfinite(c_hi)):
            f = c[np.isfinite(c)]
            if not f.size:
                continue
            c_lo, c_hi = float(f.min()), float(f.max())
        lo, hi = min(lo, c_lo), max(hi, c_hi)
    return (lo, hi) if lo <= hi else None


def legend_args(t: np.ndarray | None, columns: Sequence[np.ndarray], names: Sequence[str],
                plot_pt: tuple[float, float] = RUN_PLOT_PT, *, name: str = "",
                colors: Sequence[Sequence[int]] | None = None,
                settle_s: float | None = None) -> dict[str, Any]:
    """The TimeSeriesView arguments (``name``: the panel's title) of :func:`legend_layout`;
    fewer than two names: no legend. Where no corner is free of data, or before there are data
    (``t`` None: the viewer's own range then), the legend is hidden and the title names each
    series by its colour (``colors``, one per name; :func:`keyed_title`); without colours the
    legend stays, top left. ``settle_s``: a start that may lie off scale
    (:func:`steady_columns`; the title says so)."""
    shown = len(names) > 1
    note = ""
    corner: str | None
    if t is None:                 # no data yet (a live stream's first layout): nothing to
        corner, y_range = None, None            # place a legend by, so the title keys them
    else:
        t = np.asarray(t, dtype=float)
        columns, note, span = steady_columns(t, columns, settle_s)
        corner, y_range = legend_layout(t, columns, names if shown else (), plot_pt,
                                        span=span)
    out: dict[str, Any] = {"name": name + note} if name else {}
    if corner is None and shown:
        if colors is None:                  # nothing to name them by: the legend stays
            out["plot_legend"] = rrb.PlotLegend(corner=rrb.components.Corner2D.LeftTop,
                                                visible=shown)
        else:
            out["name"] = keyed_title(name, names, colors) + note
            out["plot_legend"] = rrb.PlotLegend(visible=False)
    else:
        out["plot_legend"] = rrb.PlotLegend(corner=getattr(rrb.components.Corner2D,
                                                           corner or "LeftTop"), visible=shown)
    if y_range is not None:
        out["axis_y"] = rrb.ScalarAxis(range=y_range, zoom_lock=False)
    return out


#: The plant's panels of a run layout, in their order (those the result has).
PLANT_PANELS = ("signals/position", "signals/error", "signals/pressure", "signals/motor/speed",
                "signals/motor/command", "signals/spool", "signals/motor/torque", "signals/flows",
                "signals/load", "signals/temperatures")


def panel_paths(series: dict[str, list[tuple[str, str, float]]],
                extra: Sequence[str] = ()) -> list[str]:
    """The series a run layout shows, one panel each, in order: the plant's that the result
    has, what the controller saw (with a sensor model), the controller's panels, its
    estimates. With ``extra`` panels (an analysis's, e.g. the power per component): the
    position, those, and the plant's other panels only."""
    plant = [p for p in PLANT_PANELS if p in series]
    if extra:
        return plant[:1] + [e for e in extra if e in series and e not in plant] + plant[1:]
    return (plant
            + [p for p in series if p.startswith("signals/measured/")]
            + [p for p in series if p.startswith("controller/") and "/estimates/" not in p]
            + [p for p in series if "/estimates/" in p])


def run_grid(series: dict[str, list[tuple[str, str, float]]], extra: Sequence[str] = ()
             ) -> tuple[int, tuple[float, float]]:
    """The run layout's plot grid for these series: (columns, one plot's size [points] in the
    ``WINDOW_PT`` window), the grid taking 2/3 of its width."""
    n_panels = len(panel_paths(series, extra))
    columns = 4 if n_panels > 12 else 3
    return columns, (WINDOW_PT[0] * 2 / 3 / columns - 35.0,
                     (WINDOW_PT[1] - 60.0) / -(-n_panels // columns) - 45.0)


def blueprint(series: dict[str, list[tuple[str, str, float]]], result: Result, *,
              scale_bar: tuple[float, float] = PRESSURE_SCALE_BAR,
              model: mujoco.MjModel | None = None, rated_torque_Nm: float | None = None,
              place_legends: bool = True, stride: int = 1,
              time_range: tuple[float, float] | None = None, has_events: bool = True,
              extra_panels: Sequence[str] = (), document: str | None = None,
              sent_columns: dict[str, list[np.ndarray]] | None = None) -> rrb.Blueprint:
    """The layout stored in the file: the scene and events left, one panel per quantity right
    (the unit in its title), every controller panel and estimate visible (no tabs), side panels
    and time panel collapsed. Each legend is placed where it covers none of ``result``'s data
    (:func:`legend_layout`); ``place_legends=False`` (a live stream's first layout, sent before
    the data) puts them top left. ``stride``: the rows the recording's series hold (every
    ``stride``-th), which the ranges and legends are fitted to. ``time_range`` [s]: what every
    plot's time axis opens on (:func:`whole_time`; the run's whole duration). ``has_events``:
    whether the run has events (their log is shown only then; a layout names only what its
    recording holds). ``extra_panels``: series shown after the position that a run layout
    leaves out (:func:`panel_paths`). ``document``: the title of a text document the
    recording holds at ``/document``, shown under the scene. ``sent_columns``: each series
    entity's columns at those rows where they are already made (the ones sent)."""
    t = result.t[::stride] if place_legends and len(result) > 1 else None
    time_axis = None if time_range is None else whole_time(*time_range)
    columns, plot_pt = run_grid(series, extra_panels)

    def legend(path: str, name: str, shown: bool = True,
               extra: Sequence[tuple[str, float]] = ()) -> dict[str, Any]:
        items = series.get(path, [])
        made = None if sent_columns is None else sent_columns.get(path)
        cols = ([] if t is None else (made if made is not None else [
            values(result, ch, slice(None, None, stride)) * f for _, ch, f in items])
                + [np.full(len(t), v) for _, v in extra])
        names = [n for n, *_ in items] + [n for n, _ in extra] if shown else []
        fixed = series_colors(items)
        colors = None if fixed is None else list(fixed) + [EXTRA_COLOR] * len(extra)
        return legend_args(t, cols, names, plot_pt, name=name, colors=colors,
                           settle_s=SETTLE_S)

    def view(path: str, name: str | None = None, shown: bool = True) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin="/" + path, axis_x=time_axis,
                                  **legend(path, name or PANEL_TITLES[path], shown))

    titles = {p: title for p, (title, _) in controller_panels(result).items()}
    titles["signals/error"] = PANEL_TITLES["signals/error"].format(unit=error_unit(result)[0])
    no_legend = ("signals/error", "signals/motor/command", "signals/flows")
    panels = []
    for p in panel_paths(series, extra_panels):
        if p == "signals/motor/torque":             # with the rated torque beside it
            rated = () if rated_torque_Nm is None else (("rated", rated_torque_Nm),)
            panels.append(rrb.TimeSeriesView(
                origin="/signals/motor", axis_x=time_axis,
                contents=["/signals/motor/torque"] + (["/signals/motor/torque_rated"]
                                                      if rated else []),
                **legend(p, PANEL_TITLES[p], extra=rated)))
        else:
            panels.append(view(p, titles.get(p), shown=p not in no_legend
                               and "/estimates/" not in p))     # (keyed in their titles)
    lo, hi = scale_bar
    log = rrb.TextLogView(name="Events", origin="/events", columns=EVENT_COLUMNS)
    time_panel = rrb.TimePanel(timeline="sim_time", play_state="paused", state="collapsed")
    if len(result) == 0:                 # diverged before its first row: the event alone
        return rrb.Blueprint(log, time_panel, collapse_panels=True)
    ghost = "; grey ghost: y_d" if "y_d" in result else ""
    below = ([rrb.TextDocumentView(name=document, origin="/document")] if document else []
             ) + ([log] if has_events else [])
    tall = (WINDOW_PT[1] - 60.0) * (SCENE_SHARE if below else 1.0)
    scene = rrb.Spatial3DView(name=f"Scene (oil colour: {lo:g} to {hi:g} bar, this run{ghost})",
                              origin="/world",
                              eye_controls=camera(model, WINDOW_PT[0] / 3.0 / tall))
    shares = [SCENE_SHARE] + [(1.0 - SCENE_SHARE) / len(below)] * len(below) if below else [1.0]
    left = rrb.Vertical(scene, *below, row_shares=shares)
    return rrb.Blueprint(
        rrb.Horizontal(left, rrb.Grid(*panels, grid_columns=columns), column_shares=[1, 2]),
        time_panel, collapse_panels=True)


def run_time_range(result: Result, metadata: dict[str, Any]) -> tuple[float, float] | None:
    """The time a run's plots open on [s]: from its first row to the end of its scenario's
    duration (a diverged or still running run's rows stop earlier), or to its last row."""
    if len(result) == 0:
        return None
    t0, t1 = float(result.t[0]), float(result.t[-1])
    duration = metadata.get("duration_s")
    if isinstance(duration, (int, float)) and math.isfinite(duration):
        t1 = max(t1, float(duration))
    return (t0, t1) if t1 > t0 else None


