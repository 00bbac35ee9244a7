"""The recording of a twin following a live stream (``ddh-twin follow --rrd/--spawn/--connect``,
twin/rig/stream.py): what the drive measured beside the twin's estimate, the pumps' leakage
multiples with their 95 % bands (with ``--estimate``), the lag, and each alarm as an event. The
samples are sent as they arrive, in batches (``send_columns``, never one ``log`` per sample), so
a viewer shows the drive live; a file gets the same."""

from __future__ import annotations

from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

#: Panels: entity -> (title, [(series, source, factor)]); a source is ("twin" | "measured",
#: channel) or ("leakage", pump, 0 | 1 | 2 for the estimate, low, high) or ("lag",).
PANELS: dict[str, tuple[str, list[tuple[str, tuple[Any, ...], float]]]] = {
    "follow/x": ("Position [mm]", [("x measured", ("measured", "x"), 1e3),
                                   ("x twin", ("twin", "x"), 1e3)]),
    "follow/p_a": ("p_A [bar]", [("p_A measured", ("measured", "p_a"), 1e-5),
                                 ("p_A twin", ("twin", "p_a"), 1e-5)]),
    "follow/p_b": ("p_B [bar]", [("p_B measured", ("measured", "p_b"), 1e-5),
                                 ("p_B twin", ("twin", "p_b"), 1e-5)]),
    "follow/leakage_a": ("Pump A leakage [x calibrated]",
                         [("95 % low", ("leakage", "A", 1), 1.0),
                          ("95 % high", ("leakage", "A", 2), 1.0),
                          ("estimate", ("leakage", "A", 0), 1.0)]),
    "follow/leakage_b": ("Pump B leakage [x calibrated]",
                         [("95 % low", ("leakage", "B", 1), 1.0),
                          ("95 % high", ("leakage", "B", 2), 1.0),
                          ("estimate", ("leakage", "B", 0), 1.0)]),
    "follow/lag": ("Lag, arrival to estimate [ms]", [("lag", ("lag",), 1e3)]),
}


class FollowRecording:
    """Batches of a follower's samples to a file (``path``) and/or a viewer (``sink(rec,
    layout)``, twin.record.live_sink)."""

    def __init__(self, name: str, path: str | None, sink: Any) -> None:
        self.rec = rr.RecordingStream("ddh-twin follow", recording_id=f"follow {name}")
        self.sent = 0
        self.events = 0
        views: list[Any] = [rrb.TimeSeriesView(origin=ent, name=title)
                            for ent, (title, _) in PANELS.items()]
        views.append(rrb.TextLogView(origin="follow/events", name="Alarms"))
        layout = rrb.Blueprint(rrb.Grid(*views), collapse_panels=True)
        if path is not None:
            self.rec.save(path, default_blueprint=layout)
        if sink is not None:
            sink(self.rec, layout)
        for ent, (_, items) in PANELS.items():
            self.rec.log(ent, rr.SeriesLines(names=[n for n, _, _ in items]), static=True)

    def send(self, follow: Any) -> None:
        """The samples of ``follow`` (twin.rig.stream.Follow) not sent yet, and its new
        alarms."""
        n = len(follow.t)
        if n > self.sent:
            rows = slice(self.sent, n)
            idx = [rr.TimeColumn("stream_time", duration=np.asarray(follow.t[rows]))]
            for ent, (_, items) in PANELS.items():
                got = [self._values(follow, src, rows) for _, src, _ in items]
                cols = [c for c in got if c is not None]
                if len(cols) < len(items):
                    continue
                data = np.column_stack([c * f for c, (_, _, f) in zip(cols, items,
                                                                       strict=True)])
                self.rec.send_columns(ent, indexes=idx, columns=rr.Scalars.columns(
                    scalars=data if data.shape[1] > 1 else data[:, 0]))
            self.sent = n
        alarms = follow.alarms
        for t, pump, multiple in alarms[self.events:]:
            self.rec.set_time("stream_time", duration=t)
            self.rec.log("follow/events", rr.TextLog(
                f"ALARM: pump {pump} leaks {multiple:.2f} x its calibrated value",
                level="WARN"))
        self.events = len(alarms)

    def close(self) -> None:
        """Finish the file (and the viewer's stream)."""
        self.rec.flush()
        self.rec.disconnect()

    @staticmethod
    def _values(follow: Any, src: tuple[Any, ...], rows: slice) -> np.ndarray | None:
        if src[0] == "lag":
            return np.asarray(follow.lag_s[rows])
        if src[0] == "leakage":
            got = follow.leakage.get(src[1])
            return None if not got else np.asarray([v[src[2]] for v in got[rows]])
        table = follow.twin if src[0] == "twin" else follow.measured
        return np.asarray(table[src[1]][rows]) if src[1] in table else None
