"""The twin beside a running drive (issue 34, item 2): ``ddh-twin stream`` plays a log as a live
stream of measurements, ``ddh-twin follow`` runs the twin in step with one.

**The message format.** UDP, one datagram per sample: a UTF-8 JSON object holding the time
``t_s`` and any columns of a rig log (twin/rig/log.py: the same names and units, e.g.
``{"t_s": 0.012, "n_cmd_rpm": 120.0, "x_mm": 50.1, "p_a_bar": 35.2, "p_b_bar": 10.1}``); a
stream ends with ``{"end": true}`` (or when nothing arrives for ``timeout_s``). The address is
``udp://HOST:PORT``. The first sample's columns are checked as a log's are (an unknown column or
unit is an error naming it); a later datagram that is not such an object, repeats or goes back
in time is dropped and counted, so one bad packet does not stop a twin beside a machine.

**Following.** The plant is the scenario's, built as a replay builds it (the same drive and
circuit), started at rest at the first sample's x, p_A and p_B (each where logged). At each
sample k (time t_k) it advances the whole physics steps from its time to t_k under the speed
command of sample k-1 (``n_cmd``, or the logged speed ``n``; held, as the drive held it: the
next command is not known yet) and the load of sample k-1 when logged (else the scenario's
load at that time); its state then is the twin's estimate for sample k, compared with what the
sample measured. The lag of a sample is the wall time from its datagram's arrival to that
estimate; a follower keeps up when the lags stay bounded (the report gives their median, 95th
percentile and maximum, and the wall time over the stream's time).
"""

from __future__ import annotations

import json
import math
import socket
import time
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlparse

import numpy as np

from twin.core.errors import ConfigError
from twin.rig.log import COMPARED, SI_COLUMNS, TIME_COLUMN, RigLog, parse_column

#: A datagram is at most this long [bytes].
MAX_DATAGRAM = 65_507
#: A follower's recording gets the new samples every this much stream time [s].
RECORD_EVERY_S = 0.1
#: The twin's estimate for each sample (SI), kept whether or not the sample measured it.
ESTIMATED = ("x", "v", "p_a", "p_b", "p_acc", "n")
END = {"end": True}


def address(url: str) -> tuple[str, int]:
    """(host, port) of ``udp://HOST:PORT``, or a ConfigError naming what is allowed."""
    u = urlparse(url)
    try:
        port = u.port
    except ValueError:
        port = None
    if u.scheme != "udp" or not u.hostname or port is None or u.path not in ("", "/"):
        raise ConfigError(f"stream address: got {url!r}; allowed: udp://HOST:PORT, e.g. "
                          "udp://127.0.0.1:9870")
    return u.hostname, port


def messages(log: RigLog) -> list[bytes]:
    """Each sample of a log as its datagram (module doc), in SI columns."""
    names = list(log.channels)
    cols = [SI_COLUMNS[n] for n in names]
    out = []
    for i, t in enumerate(log.t.tolist()):
        sample = {TIME_COLUMN: t}
        sample.update({c: float(log.channels[n][i]) for c, n in zip(cols, names, strict=True)})
        out.append(json.dumps(sample).encode())
    return out


def stream(log: RigLog, url: str, speed: float = 1.0) -> dict[str, float]:
    """Send a log's samples to ``url`` at their times (``speed`` times as fast; 0: at once),
    then the end message. Returns what was sent: samples, the log's span [s], the wall time
    [s] and the largest lateness of a sample against its time [s]."""
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed >= 0.0):
        raise ConfigError(f"--speed: got {speed!r}; allowed: a number >= 0 (0: at once)")
    host, port = address(url)
    data = messages(log)
    t = log.t - log.t[0]
    late = 0.0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        start = time.perf_counter()
        for ti, msg in zip(t.tolist(), data, strict=True):
            if speed > 0.0:
                due = start + ti / speed
                wait = due - time.perf_counter()
                if wait > 0.0:
                    time.sleep(wait)
                late = max(late, time.perf_counter() - due)
            sock.sendto(msg, (host, port))
        sock.sendto(json.dumps(END).encode(), (host, port))
        wall = time.perf_counter() - start
    return {"samples": float(len(data)), "span_s": float(t[-1]), "wall_s": wall,
            "max_late_s": late}


@dataclass
class Follow:
    """What a follower saw (module doc): per sample its time, the twin's estimate
    (:data:`ESTIMATED`), the values it measured of them and the lag; the datagrams it
    dropped."""

    t: list[float] = field(default_factory=list)
    lag_s: list[float] = field(default_factory=list)
    twin: dict[str, list[float]] = field(default_factory=dict)
    measured: dict[str, list[float]] = field(default_factory=dict)
    dropped: int = 0
    wall_s: float = 0.0
    #: with an estimator (twin/rig/online.py): per sample each pump's leakage multiple and
    #: its 95 % band, (estimate, low, high); the alarms raised, (time [s], pump, estimate)
    leakage: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    alarms: list[tuple[float, str, float]] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """Samples, span, lags [s] (median, 95 %, max), wall over span, residual RMS and max per
        compared channel (twin - measured, SI), dropped datagrams."""
        lag = np.asarray(self.lag_s)
        span = self.t[-1] - self.t[0] if len(self.t) > 1 else 0.0
        out: dict[str, Any] = {"samples": len(self.t), "dropped": self.dropped,
                               "span_s": span, "wall_s": self.wall_s,
                               "wall_over_span": self.wall_s / span if span > 0 else math.nan,
                               "lag_median_s": float(np.median(lag)) if len(lag) else math.nan,
                               "lag_p95_s": float(np.percentile(lag, 95)) if len(lag) else
                               math.nan, "lag_max_s": float(lag.max()) if len(lag) else math.nan,
                               "residuals": {}}
        for ch, meas in self.measured.items():
            d = np.asarray(self.twin[ch]) - np.asarray(meas)
            out["residuals"][ch] = {"rms": float(np.sqrt(np.mean(d * d))),
                                    "max_abs": float(np.max(np.abs(d)))}
        if self.leakage:
            out["leakage_final"] = {p: {"multiple": v[-1][0], "low": v[-1][1],
                                        "high": v[-1][2]} for p, v in self.leakage.items()}
            out["alarms"] = [{"t_s": t, "pump": p, "multiple": m} for t, p, m in self.alarms]
        return out

    def report(self) -> str:
        s = self.summary()
        lines = [f"followed {s['samples']} samples over {s['span_s']:.4g} s in {s['wall_s']:.4g}"
                 f" s wall ({s['wall_over_span']:.3g} of real time), {s['dropped']} dropped",
                 f"lag from arrival to the twin's estimate: median {1e3 * s['lag_median_s']:.3g}"
                 f" ms, 95 % {1e3 * s['lag_p95_s']:.3g} ms, max {1e3 * s['lag_max_s']:.3g} ms"]
        for ch, r in s["residuals"].items():
            lines.append(f"  residual {ch:<6} RMS {r['rms']:.4g}  max {r['max_abs']:.4g} (SI)")
        for pump, v in s.get("leakage_final", {}).items():
            lines.append(f"  pump {pump} leakage at the end: {v['multiple']:.3f} x calibrated "
                         f"(95 % {v['low']:.3f}-{v['high']:.3f})")
        for a in s.get("alarms", []):
            lines.append(f"  ALARM at {a['t_s']:.3f} s: pump {a['pump']} leaks {a['multiple']:.2f}"
                         " x its calibrated value")
        return "\n".join(lines)


def _sample(raw: bytes) -> dict[str, Any] | None:
    try:
        obj = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return None
    return obj if isinstance(obj, dict) else None


def _si(sample: dict[str, Any]) -> dict[str, float] | None:
    """The channels of a sample in SI (None when a value is not a finite number)."""
    out = {}
    for key, value in sample.items():
        if key == TIME_COLUMN:
            continue
        ch, factor = parse_column(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            return None
        out[ch] = float(value) * factor
    return out


def follow(url: str, scn: Any, timeout_s: float = 5.0, ready: Any = None,
           estimate: Any = None, recording: Any = None) -> Follow:
    """Run the twin in step with the stream arriving at ``url`` (module doc) until its end
    message or ``timeout_s`` of silence. ``ready()`` is called once the socket listens.
    ``estimate`` (twin.rig.online.Settings): the twin is the online estimator of
    twin/rig/online.py, each sample's measurements correcting its state and the pumps'
    leakage, instead of the open-loop twin. ``recording`` (twin.record.following
    .FollowRecording): the samples sent to it every RECORD_EVERY_S of stream time, and at the
    end."""
    from twin.scenario import assembly
    host, port = address(url)
    if not (math.isfinite(timeout_s) and timeout_s > 0.0):
        raise ConfigError(f"--timeout: got {timeout_s!r}; allowed: a number of seconds > 0")
    b = assembly.build(scn, controller=False)
    plant, dt = b.plant, scn.dt_s
    out = Follow()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        try:
            sock.bind((host, port))
        except OSError as err:
            raise ConfigError(f"follow: cannot listen at {url} ({err.strerror}); allowed: a "
                              "free local UDP port") from None
        sock.settimeout(timeout_s)
        if ready is not None:
            ready()
        t_prev = math.nan
        t_twin, cmd, load_prev, key = 0.0, 0.0, None, None
        start_wall = math.nan
        t_sent = -math.inf
        while True:
            try:
                raw = sock.recv(MAX_DATAGRAM)
            except TimeoutError:
                break
            arrived = time.perf_counter()
            sample = _sample(raw)
            if sample == END:
                break
            t = sample.get(TIME_COLUMN) if sample is not None else None
            if not isinstance(t, (int, float)) or isinstance(t, bool) or not math.isfinite(t) \
                    or t <= t_prev:
                out.dropped += 1
                continue
            try:
                values = _si(sample)                       # type: ignore[arg-type]
            except ConfigError:
                if not out.t:                             # the first sample sets the format
                    raise
                values = None
            if values is None:
                out.dropped += 1
                continue
            if not out.t:                                  # the start: at rest where it is
                start_wall = arrived
                key = "n_cmd" if "n_cmd" in values else ("n" if "n" in values else None)
                if key is None:
                    raise ConfigError("follow: the stream has neither n_cmd nor n; allowed: "
                                      "samples with the motor's speed command or speed")
                plant.reset(x0=values.get("x", scn.x0_m or 0.0),
                            load0=values.get("load", b.load(0.0)), p_a0=values.get("p_a"),
                            p_b0=values.get("p_b"))
                if estimate is not None:
                    from twin.rig.online import Estimator
                    est = Estimator(plant, estimate)
                    est.start()
                    out.leakage = {"A": [], "B": []}
                    out.alarms = est.alarms              # the estimator's list, as it grows
                t0 = float(t)
                out.twin = {ch: [] for ch in ESTIMATED}
                out.measured = {ch: [] for ch in COMPARED if ch in values}
            else:
                n_steps = int(round((float(t) - t0 - t_twin) / dt))
                if n_steps >= 1:
                    load = load_prev if load_prev is not None else b.load(t_twin)
                    if estimate is not None:
                        est.predict(cmd, load, n_steps)
                    else:
                        plant.advance(cmd, load, n_steps)
                    t_twin += n_steps * dt
            if estimate is not None:
                est.update(values, float(t) - t0)
                for pump in ("A", "B"):
                    out.leakage[pump].append(est.multiple(pump))
            state = _estimate(plant, values.get("load", load_prev or 0.0))
            for ch in ESTIMATED:
                out.twin[ch].append(state[ch])
            for ch in out.measured:
                out.measured[ch].append(values.get(ch, math.nan))
            out.t.append(float(t))
            out.lag_s.append(time.perf_counter() - arrived)
            if recording is not None and float(t) - t_sent >= RECORD_EVERY_S:
                recording.send(out)
                t_sent = float(t)
            cmd = values.get(key, cmd)                     # type: ignore[arg-type]
            load_prev = values.get("load", load_prev)
            t_prev = float(t)
        out.wall_s = time.perf_counter() - start_wall if out.t else 0.0
    if recording is not None:
        recording.send(out)
        recording.close()
    if not out.t:
        raise ConfigError(f"follow: no sample arrived at {url} within {timeout_s:g} s; "
                          "allowed: a stream in the format of twin/rig/stream.py")
    return out


def _estimate(plant: Any, load: float) -> dict[str, float]:
    x, v, _, p_a, p_b = plant.outputs(load)
    p_acc = plant.pressures[2]
    return {"x": x, "v": v, "p_a": p_a, "p_b": p_b, "p_acc": p_acc,
            "n": float(plant.circuit_state[3])}
