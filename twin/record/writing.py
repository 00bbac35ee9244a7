"""Writing a recording: to an .rrd file, to a live viewer, or streamed while the run goes; one
recording per run, its series sent with send_columns, its metadata static."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

import twin
from twin.record.events import events
from twin.record.layout import blueprint, run_time_range
from twin.record.scene import log_scene
from twin.record.series import (
    pressure_scale_bar,
    series_colors,
    series_for,
    stride_for,
    values,
)
from twin.simulation.runner import Result


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(value, (list, tuple)):
        out[prefix] = json.dumps(list(value))
    elif value is None:
        out[prefix] = "none"
    else:
        out[prefix] = value


def _meta_value(value: Any) -> pa.Array:
    """One metadata value as an Arrow array of its own type (rerun's per-process type registry
    would drop a key whose earlier recording in the process had another type: none there, a
    float here); as its text where Arrow has no type for it (a path, an object)."""
    try:
        return pa.array([value])
    except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError, TypeError,
            OverflowError):
        return pa.array([str(value)])


def write(path: str | Path, result: Result, *, model: mujoco.MjModel,
          metadata: dict[str, Any], series_hz: float = 1000.0, scene_hz: float = 50.0,
          stability: str | None = None, diverged: str | None = None,
          diverged_at_s: float | None = None, recording_id: str | None = None,
          sink: Any = None, stream: LiveStream | None = None,
          extra_panels: tuple[str, ...] = (), document: tuple[str, str] | None = None) -> Path:
    """Write ``result`` as an .rrd file at ``path`` (one recording; blueprint stored in it),
    or hand it to ``sink(rec, layout)`` (a live viewer), or finish a ``stream`` that already
    sent the first rows of its series while the run went.

    Everything about the run comes from the result: the limits of the drive that ran make
    saturation events and its rated torque is drawn beside the motor torque (where the motor is
    modelled), the mechanism's executed events are logged and placed in the scene.
    ``extra_panels`` and ``document`` ((title, markdown), shown under the scene): what an
    analysis adds to the run's layout (:func:`twin.record.layout.blueprint`)."""
    rated_torque_Nm = (result.meta.get("drive") or {}).get("rated_torque_Nm")
    path = Path(path)
    scale = pressure_scale_bar(result)
    stride = stride_for(result, series_hz) if len(result) else 1
    span = run_time_range(result, metadata)
    ev = events(result, stability=stability, diverged=diverged,
                diverged_at_s=diverged_at_s) if len(result) else []
    if diverged is not None and not len(result):
        ev = [(float(diverged_at_s or 0.0), "ERROR", diverged)]
    first = 0

    sent: dict[str, list[np.ndarray]] = {}      # the series' columns, sent and fitted to

    def layout() -> rrb.Blueprint:
        return blueprint(series, result, scale_bar=scale, model=model,
                         rated_torque_Nm=rated_torque_Nm, stride=stride, time_range=span,
                         has_events=bool(ev), extra_panels=extra_panels,
                         document=document[0] if document else None,
                         sent_columns=sent if first == 0 else None)
    later = False                   # the layout sent last, while rerun encodes the data
    if stream is not None and stream.rec is not None:
        rec, series, first = stream.rec, stream.series, stream.sent
        rec.send_blueprint(layout())
    else:
        rec = rr.RecordingStream(application_id(result), recording_id=recording_id)
        rec.send_recording_name(recording_name(result, metadata))
        series = series_for(result)
        if sink is None:            # a file: its default layout, as save(default_blueprint=)
            rec.save(str(path))
            later = True
        else:
            sink(rec, layout())
    if len(result) > 0:         # the bulk first: rerun encodes it while the rest is made
        _send_series(rec, result, series, stride, first, keep=sent)
    meta: dict[str, Any] = {"package_version": twin.__version__,
                            "series_hz": series_hz, "scene_hz": scene_hz}
    _flatten("", metadata, meta)
    rec.log("meta", rr.AnyValues(**{k: _meta_value(v) for k, v in meta.items()}), static=True)
    if document is not None:
        rec.log("document", rr.TextDocument(document[1], media_type=rr.MediaType.MARKDOWN),
                static=True)
    if len(result) > 0:
        t = result.t[::stride]
        idx = [rr.TimeColumn("sim_time", duration=t)]
        if first == 0:
            _series_styles(rec, series)
        if rated_torque_Nm is not None:
            rec.log("signals/motor/torque_rated", rr.SeriesLines(names=["rated"],
                                                                 colors=[[150, 150, 150]]),
                    static=True)
            rec.send_columns("signals/motor/torque_rated", indexes=[idx[0]],
                             columns=rr.Scalars.columns(scalars=np.full(len(t),
                                                                        rated_torque_Nm)))
        s3 = stride_for(result, scene_hz)
        log_scene(rec, model, result, s3, result.t[::s3], scale)
    if ev:
        rec.send_columns("events", indexes=[rr.TimeColumn("sim_time",
                                                          duration=[e[0] for e in ev])],
                         columns=rr.TextLog.columns(text=[e[2] for e in ev],
                                                    level=[e[1] for e in ev]))
    if later:
        rec.send_blueprint(layout(), make_active=False, make_default=True)
    rec.flush()
    rec.disconnect()
    return path


def _series_styles(rec: rr.RecordingStream, series: dict[str, list[tuple[str, str, float]]]
                   ) -> None:
    for ent, items in series.items():           # MinMax: a switching signal stays visible
        rec.log(ent, rr.SeriesLines(names=[it[0] for it in items], colors=series_colors(items),
                                    widths=series_widths(len(items)),
                                    aggregation_policy="MinMax"), static=True)


def series_widths(n: int) -> list[float]:
    """Line widths of a panel's n series [pt], in drawing order: each drawn later is thinner,
    so where two coincide (T_motor and T_pumps of an ideal drive, n_cmd and n) the one below
    shows as a border around the one on top instead of vanishing under it."""
    if n < 2:
        return [1.5] * n
    return [round(1.0 + 2.0 * (n - 1 - i) / (n - 1), 3) for i in range(n)]


def _send_series(rec: rr.RecordingStream, result: Result,
                 series: dict[str, list[tuple[str, str, float]]], stride: int, first: int,
                 keep: dict[str, list[np.ndarray]] | None = None) -> None:
    """The series' samples from result row ``first`` on (every ``stride``-th row); ``keep``:
    where each entity's columns are put as sent (for the layout's legends to be fitted to).

    An entity's rows are made in one array: its plain channels gathered from the result's rows
    in one pass (a result is row-major), the others (a rate, a limit, a difference) column by
    column; then handed to rerun as they are (:func:`_scalars`)."""
    rows = slice(-(-first // stride) * stride, len(result), stride)
    t = result.t[rows]
    if t.size == 0:
        return
    idx = [rr.TimeColumn("sim_time", duration=t)]
    data = result.data[rows]
    offsets: dict[int, np.ndarray] = {}
    for ent, items in series.items():
        cols = [result.names.index(ch) if ":" not in ch and ch in result else -1
                for _, ch, _ in items]
        if min(cols) >= 0:
            block = data[:, cols]                               # a new (rows, k) array
            if any(f != 1.0 for _, _, f in items):
                np.multiply(block, [f for _, _, f in items], out=block)
        else:
            block = np.empty((t.size, len(items)))
            for j, (_, ch, f) in enumerate(items):
                np.multiply(values(result, ch, rows), f, out=block[:, j])
        if keep is not None:
            keep[ent] = [block[:, j] for j in range(len(items))]
        k = len(items)
        if k not in offsets:
            offsets[k] = np.arange(0, t.size * k + 1, k, dtype=np.int32)
        rec.send_columns(ent, indexes=idx, columns=_scalars(block, offsets[k]))


_SCALARS = rr.Scalars.descriptor_scalars()


def _scalars(block: np.ndarray, offsets: np.ndarray) -> list[rr.ComponentColumn]:
    """``rr.Scalars.columns(scalars=block)`` for a C-contiguous (rows, k) float64 block, without
    rerun's two copies of it: the block as an Arrow array (no copy), a row's k values by the
    ``offsets`` (0, k, 2k, ...). The same column, value for value (tested)."""
    return [rr.ComponentColumn(_SCALARS, rr.components.ScalarBatch(pa.array(block.reshape(-1))),
                               offsets=offsets)]


class LiveStream:
    """Sends a run's series to a viewer while it simulates: the runner's ``observer``, called
    with the rows so far (it only reads them); :func:`write` with ``stream=`` finishes it (the
    rest of the series, the scene, the events, the final layout)."""

    def __init__(self, metadata: dict[str, Any], model: mujoco.MjModel, *, spawn: bool,
                 connect: str | None, series_hz: float = 1000.0) -> None:
        self.metadata, self.model = metadata, model
        self.spawn, self.connect = spawn, connect
        self.series_hz = series_hz
        self.rec: rr.RecordingStream | None = None
        self.series: dict[str, list[tuple[str, str, float]]] = {}
        self.sent = 0

    def __call__(self, partial: Result) -> None:
        if len(partial) < 2:
            return
        if self.rec is None:
            self.rec = rr.RecordingStream(application_id(partial))
            self.rec.send_recording_name(recording_name(partial, self.metadata))
            self.series = series_for(partial)
            live_sink(self.spawn, self.connect)(self.rec, blueprint(
                self.series, partial, model=self.model, place_legends=False,
                time_range=run_time_range(partial, self.metadata)))
            _series_styles(self.rec, self.series)
        _send_series(self.rec, partial, self.series, stride_for(partial, self.series_hz),
                     self.sent)
        self.sent = len(partial)


def application_id(result: Result) -> str:
    """One application id per kind of recording layout (the viewer keeps one blueprint per
    id): the controller's name, and whether the run had a sensor model."""
    kind = str(result.meta.get("controller", "run")).replace("-", "_")
    sensed = "_sensed" if "x_meas" in result else ""
    return f"ddh_twin_run_{kind}{sensed}"


def recording_name(result: Result, metadata: dict[str, Any]) -> str:
    """What the viewer's recordings panel lists: scenario, fidelity, controller."""
    return " | ".join(str(v) for v in (metadata.get("scenario", "run"),
                                        metadata.get("fidelity", result.meta.get("fidelity")),
                                        result.meta.get("controller", "")) if v)


def write_scenario_run(path: str | Path, result: Result, scn: Any, *, series_hz: float = 1000.0,
                       scene_hz: float = 50.0, diverged: str | None = None,
                       diverged_at_s: float | None = None, sink: Any = None,
                       stream: LiveStream | None = None, extra_panels: tuple[str, ...] = (),
                       document: tuple[str, str] | None = None) -> Path:
    """The one way a scenario's run (or a diverged run's partial result) becomes a recording:
    the scenario's MJCF and metadata beside the result (which says which drive ran, with which
    limits, and what the mechanism did), the eq. 31 report."""
    return write(path, result, model=scenario_model(scn), metadata=scenario_metadata(scn),
                 series_hz=series_hz, scene_hz=scene_hz,
                 stability=result.meta.get("stability"), diverged=diverged,
                 diverged_at_s=diverged_at_s, sink=sink, stream=stream,
                 extra_panels=extra_panels, document=document)


def scenario_model(scn: Any) -> mujoco.MjModel:
    """The shipped MJCF a scenario's plant uses (for its scene)."""
    from twin.physics.physics_model import shipped_model
    return mujoco.MjModel.from_xml_path(str(shipped_model(scn.true_plant)))


def live_stream(scn: Any, spawn: bool, connect: str | None, series_hz: float) -> LiveStream:
    """A :class:`LiveStream` set up for a scenario's run (its metadata and model)."""
    return LiveStream(scenario_metadata(scn), scenario_model(scn), spawn=spawn,
                      connect=connect, series_hz=series_hz)


def live_sink(spawn: bool, connect: str | None) -> Any:
    """A ``sink`` for :func:`write` that sends the recording to a viewer instead of a file:
    a new one (``spawn``) or the one at ``connect`` (a rerun+http:// gRPC URL)."""
    def sink(rec: rr.RecordingStream, layout: rrb.Blueprint) -> None:
        if spawn:
            rec.spawn(default_blueprint=layout)
        else:
            rec.connect_grpc(connect, default_blueprint=layout)
    return sink


def scenario_metadata(scn: Any) -> dict[str, Any]:
    """Static metadata of a scenario run: names, fidelity, controller settings, parameters."""
    return {"scenario": scn.name, "description": scn.description, "fidelity": scn.fidelity,
            "dt_s": scn.dt_s, "duration_s": scn.duration_s,
            "controller": scn.controller_config().as_table(),
            "reference": scn.reference.as_table(), "load": scn.load.as_table(),
            "sensing": scn.sensing.as_table(), "perturb": dict(scn.perturb),
            "plant": asdict(scn.true_plant),
            "rated_torque_Nm": scn.true_plant.motor.rated_torque_Nm}


