"""A measured log of a real drive, and the twin replayed against it (``ddh-twin replay``).

**The log format.** A CSV (UTF-8, header row) or Parquet file: one time column ``t_s`` and any
of the channels below, the unit in the column name as the scenario keys spell them; sampling
may be non-uniform. Other names are mapped with ``--map THEIR_NAME=OUR_NAME`` (e.g.
``--map Pos=x_mm``).

==========  ================================================  ===========
channel     column names                                      SI unit
==========  ================================================  ===========
n           n_rpm, n_rev_per_s, n_rad_per_s                   rev/s
n_cmd       n_cmd_rpm, n_cmd_rev_per_s, n_cmd_rad_per_s       rev/s
y_d         y_d_m, y_d_mm  (the reference, for a closed-loop replay)
x           x_m, x_mm                                         m
v           v_m_per_s, v_mm_per_s                             m/s
p_a, p_b    p_a_bar, p_a_Pa, p_b_bar, p_b_Pa                  Pa
p_acc       p_acc_bar, p_acc_Pa                               Pa
load        load_N, load_kN                                   N
==========  ================================================  ===========

Refused with one line naming the column or row: an unknown column or unit, times not strictly
increasing (a repeated or earlier time), a gap longer than MAX_GAP_FACTOR times the median
sample interval, any NaN or infinite value (the first row of the run and its length), fewer than
two rows, more than MAX_ROWS rows.

**Replay.** Open loop (``drive = "speed"``): the twin's motor gets the logged speed command
(``n_cmd``, or the logged speed ``n`` when there is no command) interpolated linearly at every
physics step, the drive as the scenario says; closed loop (``drive = "reference"``): the
scenario's controller tracks the logged reference ``y_d`` through the scenario's sensor model
(its ``[sensing]``, as in a run; both built by twin.scenario.assembly.build). The run starts
at the logged x, p_A and p_B (when logged: the median over the first START_WINDOW_S, the log
starting at rest), under the logged load when there is one (else the scenario's); a scenario's
``p_a0_bar`` and ``p_b0_bar`` replace the logged start pressures (what ``ddh-twin calibrate``
fits them as).
Every logged channel the twin also has is compared at the log's own times: the residual
(twin - measured) RMS and max per channel.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twin.core.errors import ConfigError

#: channel -> {column suffix: factor to SI}
CHANNELS: dict[str, dict[str, float]] = {
    "n": {"rpm": 1.0 / 60.0, "rev_per_s": 1.0, "rad_per_s": 1.0 / (2.0 * math.pi)},
    "n_cmd": {"rpm": 1.0 / 60.0, "rev_per_s": 1.0, "rad_per_s": 1.0 / (2.0 * math.pi)},
    "y_d": {"m": 1.0, "mm": 1e-3},
    "x": {"m": 1.0, "mm": 1e-3},
    "v": {"m_per_s": 1.0, "mm_per_s": 1e-3},
    "p_a": {"bar": 1e5, "Pa": 1.0},
    "p_b": {"bar": 1e5, "Pa": 1.0},
    "p_acc": {"bar": 1e5, "Pa": 1.0},
    "load": {"N": 1.0, "kN": 1e3},
}
TIME_COLUMN = "t_s"
#: The SI column of each channel (what write_csv and a live stream write).
SI_COLUMNS = {"n": "n_rev_per_s", "n_cmd": "n_cmd_rev_per_s", "y_d": "y_d_m", "x": "x_m",
              "v": "v_m_per_s", "p_a": "p_a_Pa", "p_b": "p_b_Pa", "p_acc": "p_acc_Pa",
              "load": "load_N"}
MAX_ROWS = 20_000_000
MAX_GAP_FACTOR = 20.0
#: The replay starts from the median of the samples in the log's first START_WINDOW_S (a log
#: starts at rest): a closed circuit keeps its pressure level, so one noisy first sample of p_A
#: or p_B would offset the whole replay.
START_WINDOW_S = 0.01
#: the channels the twin computes too, with their result column
COMPARED = {"x": "x", "v": "v", "p_a": "p_a", "p_b": "p_b", "p_acc": "p_acc", "n": "n"}


def allowed_columns() -> list[str]:
    return [TIME_COLUMN] + [f"{ch}_{unit}" for ch, units in CHANNELS.items() for unit in units]


def parse_column(name: str) -> tuple[str, float]:
    """(channel, factor to SI) of a column name, or a ConfigError naming it."""
    for ch in sorted(CHANNELS, key=len, reverse=True):      # n_cmd before n
        if name.startswith(ch + "_"):
            unit = name[len(ch) + 1:]
            if unit in CHANNELS[ch]:
                return ch, CHANNELS[ch][unit]
            raise ConfigError(f"log column {name!r}: unknown unit {unit!r} for {ch}; allowed: "
                              + ", ".join(f"{ch}_{u}" for u in CHANNELS[ch]))
    raise ConfigError(f"log column {name!r}: not a channel of the log format; allowed: "
                      f"{', '.join(allowed_columns())} (or --map {name}=ONE_OF_THEM)")


@dataclass
class RigLog:
    """A log in SI: its times [s] and each channel's values at them."""

    name: str
    t: np.ndarray
    channels: dict[str, np.ndarray] = field(default_factory=dict)

    def signal(self, channel: str) -> Interpolated:
        return Interpolated(self.t, self.channels[channel])


class Interpolated:
    """A logged channel as a signal of time: linear between samples, held at the ends."""

    def __init__(self, t: np.ndarray, y: np.ndarray) -> None:
        self.t, self.y = t, y

    def sample(self, times: Any) -> np.ndarray:
        return np.asarray(np.interp(np.asarray(times, dtype=float), self.t, self.y))

    def __call__(self, t: float) -> float:
        return float(np.interp(t, self.t, self.y))


def _read_table(path: Path) -> dict[str, np.ndarray]:
    if path.suffix.lower() == ".parquet":
        try:
            import pyarrow.parquet as pq
            table = pq.read_table(path)
        except (OSError, ValueError) as err:
            raise ConfigError(f"log: cannot read {path}: {err}") from None
        out = {}
        for name in table.column_names:
            try:
                out[name] = np.asarray(table.column(name).to_numpy(zero_copy_only=False),
                                       dtype=float)
            except (TypeError, ValueError):
                raise ConfigError(f"log column {name!r}: not numeric") from None
        return out
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise ConfigError(f"log: {path} is empty; allowed: a CSV with a header row")
            header = [h.strip() for h in header]
            rows: list[list[float]] = []
            for i, row in enumerate(reader, start=2):
                if len(rows) >= MAX_ROWS:
                    raise ConfigError(f"log: {path} has more than {MAX_ROWS} rows; allowed: "
                                      f"at most {MAX_ROWS} (split it)")
                if len(row) != len(header):
                    raise ConfigError(f"log: {path} row {i}: {len(row)} values for "
                                      f"{len(header)} columns")
                try:
                    rows.append([float(v) if v.strip() != "" else math.nan for v in row])
                except ValueError:
                    raise ConfigError(f"log: {path} row {i}: a value is not a number "
                                      f"({row!r})") from None
    except OSError as err:
        raise ConfigError(f"log: cannot read {path}: {err.strerror}") from None
    except (UnicodeDecodeError, csv.Error) as err:
        raise ConfigError(f"log: {path} is not a UTF-8 CSV text file ({err})") from None
    data = np.array(rows, dtype=float).reshape(len(rows), len(header))
    return {name: data[:, j] for j, name in enumerate(header)}


def read(path: str | Path, mapping: dict[str, str] | None = None) -> RigLog:
    """A log file checked and converted to SI (module doc)."""
    path = Path(path)
    raw = _read_table(path)
    mapping = dict(mapping or {})
    for theirs in mapping:
        if theirs not in raw:
            raise ConfigError(f"--map {theirs}={mapping[theirs]}: the log has no column "
                              f"{theirs!r}; it has: {', '.join(raw)}")
    raw = {mapping.get(k, k): v for k, v in raw.items()}
    if TIME_COLUMN not in raw:
        raise ConfigError(f"log: no time column {TIME_COLUMN!r}; allowed: a column t_s in "
                          "seconds (or --map YOUR_TIME=t_s)")
    t = raw.pop(TIME_COLUMN)
    if len(t) < 2:
        raise ConfigError(f"log: {len(t)} rows; allowed: at least two")
    if len(t) > MAX_ROWS:
        raise ConfigError(f"log: {len(t)} rows; allowed: at most {MAX_ROWS} (split it)")
    _check_finite(TIME_COLUMN, t)
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        i = int(np.nonzero(dt <= 0.0)[0][0])
        what = "the same time as" if dt[i] == 0.0 else "an earlier time than"
        raise ConfigError(f"log: row {i + 3} ({TIME_COLUMN} = {t[i + 1]:g}) is {what} the row "
                          f"before ({t[i]:g}); allowed: strictly increasing times")
    median = float(np.median(dt))
    if np.any(dt > MAX_GAP_FACTOR * median):
        i = int(np.nonzero(dt > MAX_GAP_FACTOR * median)[0][0])
        raise ConfigError(f"log: a gap of {dt[i]:g} s after t = {t[i]:g} s (row {i + 2}); "
                          f"allowed: gaps up to {MAX_GAP_FACTOR:g} x the median sample "
                          f"interval {median:g} s (split the log there)")
    log = RigLog(path.name, t)
    for name, values in raw.items():
        channel, factor = parse_column(name)
        if channel in log.channels:
            raise ConfigError(f"log column {name!r}: a second column for {channel}; allowed: "
                              "one unit per channel")
        _check_finite(name, values)
        log.channels[channel] = values * factor
    if not log.channels:
        raise ConfigError("log: no channel besides the time; allowed: "
                          + ", ".join(allowed_columns()[1:]))
    return log


def _check_finite(name: str, values: np.ndarray) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        run = int(np.argmax(~bad[i:])) if (~bad[i:]).any() else int(bad[i:].size)
        raise ConfigError(f"log column {name!r}: {run} missing or non-finite value(s) from "
                          f"row {i + 2}; allowed: finite numbers (fill or cut that stretch)")


@dataclass(frozen=True)
class Residual:
    channel: str
    unit: str
    rms: float
    max_abs: float
    rms_measured: float        # the measured channel's own RMS about its mean, for scale


UNITS = {"x": ("mm", 1e3), "v": ("mm/s", 1e3), "p_a": ("bar", 1e-5), "p_b": ("bar", 1e-5),
         "p_acc": ("bar", 1e-5), "n": ("rpm", 60.0)}


def replay(log: RigLog, scn: Any, drive: str = "speed") -> tuple[Any, list[Residual]]:
    """The twin driven as the log says (module doc): (its Result, the residual per channel)."""
    from twin.control.open_loop import OpenLoop
    from twin.scenario import assembly
    from twin.simulation.runner import simulate

    if drive not in ("speed", "reference"):
        raise ConfigError(f"--drive: got {drive!r}; allowed: speed, reference")
    ch = log.channels
    t0 = float(log.t[0])
    shifted = RigLog(log.name, log.t - t0, ch)
    duration = math.floor((float(log.t[-1]) - t0) / scn.dt_s) * scn.dt_s
    if duration < scn.dt_s:
        raise ConfigError(f"log: it spans {log.t[-1] - t0:g} s; allowed: at least one physics "
                          f"step ({scn.dt_s:g} s)")
    b = assembly.build(scn, controller=drive == "reference")
    load = shifted.signal("load") if "load" in ch else b.load
    reference = None
    sensor = None                                # an open loop reads no sensor
    if drive == "speed":
        key = "n_cmd" if "n_cmd" in ch else ("n" if "n" in ch else None)
        if key is None:
            raise ConfigError("--drive speed: the log has neither n_cmd nor n; allowed: a log "
                              "with the motor speed or its command (or --drive reference)")
        controller: Any = OpenLoop(shifted.signal(key))
    else:
        if "y_d" not in ch:
            raise ConfigError("--drive reference: the log has no y_d column; allowed: y_d_m or "
                              "y_d_mm (or --drive speed)")
        from twin.physics.signals import SplineReference
        reference = SplineReference(shifted.t.tolist(), ch["y_d"].tolist(), smoothing=0.0)
        controller = b.controller
        sensor = b.sensor                        # the scenario's [sensing], as in a run
    plant = b.plant
    start = shifted.t <= START_WINDOW_S         # the start state: the median of its samples
    stroke = scn.true_plant.cylinder.stroke_m        # (a noisy x(0) at an end stop stays inside)

    def initial(name: str) -> float | None:
        return float(np.median(ch[name][start])) if name in ch else None
    x0 = min(max(initial("x") or 0.0, 0.0), stroke) if "x" in ch else scn.x0_m
    p_a0 = scn.p_a0_Pa if scn.p_a0_Pa is not None else initial("p_a")   # the scenario's first
    p_b0 = scn.p_b0_Pa if scn.p_b0_Pa is not None else initial("p_b")
    result = simulate(plant, controller, load, duration, reference=reference,
                      control_period_s=scn.controller_period_s, x0=x0, p_a0=p_a0, p_b0=p_b0,
                      sensor=sensor)
    result = with_measured(result, shifted)
    return result, residuals(result, log)


def residuals(result: Any, log: RigLog, window: tuple[float, float] | None = None
              ) -> list[Residual]:
    """A replay's residual (twin - measured) per logged channel at the log's samples in
    ``window`` [s from the log's start] (default: all the run covers)."""
    t = log.t - log.t[0]
    lo, hi = window or (0.0, math.inf)
    inside = (t >= lo) & (t <= min(hi, float(result.t[-1]) + 1e-12))
    out = []
    for name, col in COMPARED.items():
        if name not in log.channels or not inside.any():
            continue
        measured = log.channels[name][inside]
        r = np.interp(t[inside], result.t, result[col]) - measured
        unit, f = UNITS[name]
        out.append(Residual(name, unit, float(np.sqrt(np.mean(r * r))) * f,
                            float(np.max(np.abs(r))) * f, float(np.std(measured)) * f))
    return out


#: the twin's channel a logged one is drawn beside in a recording (twin.record: "x measured" in
#: orange beside x; in a replay "measured" is the rig's log)
MEASURED_COLUMNS = {"x": "x_meas", "v": "v_meas", "p_a": "p_a_meas", "p_b": "p_b_meas"}


def with_measured(result: Any, log: RigLog) -> Any:
    """The result with the logged channels added as its ``*_meas`` columns, interpolated at its
    rows (NaN before the log starts or after it ends, or where a channel is not logged): the
    recorder draws them beside the twin's own."""
    from twin.physics.sensing import MEASURED_CHANNELS
    from twin.simulation.runner import Result
    if any(name in result for name in MEASURED_CHANNELS):
        return result
    t = result.t
    cols = np.full((len(t), len(MEASURED_CHANNELS)), math.nan)
    for channel, column in MEASURED_COLUMNS.items():
        if channel in log.channels:
            cols[:, MEASURED_CHANNELS.index(column)] = np.interp(
                t, log.t, log.channels[channel], left=math.nan, right=math.nan)
    return Result(result.names + MEASURED_CHANNELS, np.hstack([result.data, cols]),
                  result.meta, result.steps, result.totals)


def report(residuals: list[Residual]) -> str:
    lines = [f"{'channel':8s} {'residual RMS':>14s} {'residual max':>14s} {'measured spread':>16s}"]
    for r in residuals:
        lines.append(f"{r.channel:8s} {r.rms:10.4g} {r.unit:>3s} {r.max_abs:10.4g} {r.unit:>3s}"
                     f" {r.rms_measured:12.4g} {r.unit:>3s}")
    return "\n".join(lines)


#: The noise a synthetic log carries by default (sigma, SI): a 1 um encoder, pressure
#: transducers of 0.1 % of 250 bar (twin.physics.sensing's realistic preset).
SYNTHETIC_NOISE = {"x": 1e-6, "p_a": 25e3, "p_b": 25e3}


def synthesize(scn: Any, t: Any, n_cmd: Any, noise: dict[str, float] | None = None,
               seed: int = 0, delay_s: float = 0.0) -> RigLog:
    """A log made by the twin itself: the scenario's plant driven open loop by the speed
    command n_cmd [rev/s] at the times t [s] (linear between them, as a replay drives it),
    each channel of ``noise`` (default SYNTHETIC_NOISE) logged at t with that Gaussian noise
    (seeded), ``delay_s`` late. For testing a calibration against known parameters."""
    t = np.asarray(t, dtype=float)
    base = RigLog("synthetic", t, {"n_cmd": np.asarray(n_cmd, dtype=float)})
    result, _ = replay(base, scn, "speed")
    rng = np.random.default_rng(seed)
    channels = {"n_cmd": base.channels["n_cmd"]}
    for name, sigma in (SYNTHETIC_NOISE if noise is None else noise).items():
        clean = np.interp(t - delay_s, result.t, result[COMPARED[name]])
        channels[name] = clean + rng.normal(0.0, sigma, len(t))
    return RigLog("synthetic", t, channels)


def write_csv(log: RigLog, path: str | Path) -> None:
    """A log as CSV in the log format (SI columns: t_s, n_cmd_rev_per_s, x_m, p_a_Pa, ...)."""
    si = SI_COLUMNS
    names = list(log.channels)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow([TIME_COLUMN] + [si[n] for n in names])
        for i, ti in enumerate(log.t):
            w.writerow([repr(float(ti))] + [repr(float(log.channels[n][i])) for n in names])
