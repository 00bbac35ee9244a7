"""Typed configs of the time signals a scenario names: references, loads, open-loop speeds.

Each kind is a frozen dataclass (twin.core.config) with ``build()`` returning the signal of
twin/physics/signals.py; the registries map a kind name to its config. A ``file`` is resolved
against the scenario's folder when the scenario is read (:func:`with_base_dir`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TypeVar

from twin.core.config import Config, num, text
from twin.core.errors import ConfigError
from twin.physics import signals

TIME = dict(unit="s", lo=0.0, lo_open=False)


def read_csv_columns(path: str, columns: tuple[str, str], where: str
                     ) -> tuple[list[float], list[float]]:
    """Two named numeric columns of a CSV file with a header row (UTF-8, a BOM allowed);
    every error names the file and, where there is one, the row."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as err:
        raise ConfigError(f"{where}.file: cannot read {path}: {err.strerror}") from None
    except (UnicodeDecodeError, csv.Error) as err:
        raise ConfigError(f"{where}.file: {path} is not a UTF-8 CSV text file ({err}); "
                          "allowed: a CSV in UTF-8 with a header row") from None
    if not rows or any(c not in rows[0] for c in columns):
        raise ConfigError(f"{where}.file: {path} needs the header columns {', '.join(columns)}")
    a: list[float] = []
    b: list[float] = []
    for i, r in enumerate(rows, start=2):             # row 1 is the header
        try:
            u, v = float(r[columns[0]]), float(r[columns[1]])
        except (TypeError, ValueError):
            raise ConfigError(f"{where}.file: {path} row {i}: {r[columns[0]]!r}, "
                              f"{r[columns[1]]!r} is not numeric") from None
        if not (math.isfinite(u) and math.isfinite(v)):
            raise ConfigError(f"{where}.file: {path} row {i}: {u!r}, {v!r}; allowed: finite "
                              "numbers")
        if a and u <= a[-1]:
            raise ConfigError(f"{where}.file: {path} row {i}: t = {u!r} after {a[-1]!r}; "
                              "allowed: strictly increasing times")
        a.append(u)
        b.append(v)
    return a, b


C = TypeVar("C", bound=Config)


def with_base_dir(cfg: C, base_dir: Path) -> C:
    """``cfg`` with its ``file`` (if any) made absolute against ``base_dir`` and checked."""
    if not hasattr(cfg, "file"):
        return cfg
    path = (base_dir / cfg.file).resolve()
    if not path.is_file():
        raise ConfigError(f"{cfg.where}.file: {cfg.file!r} not found (looked at {path})")
    return replace(cfg, file=str(path))  # type: ignore[call-arg]


# -- references (positions [m], with analytic derivatives) ----------------------------------------

@dataclass(frozen=True, kw_only=True)
class ReferenceConfig(Config):
    where = "reference"

    def build(self) -> Any:
        raise NotImplementedError


@dataclass(frozen=True, kw_only=True)
class NoReference(ReferenceConfig):
    kind = "none"

    def build(self) -> None:
        return None


def _scaled(base: signals.SineSum, scale: float, shift_m: float) -> signals.SineSum:
    """``base`` with its sine amplitudes times ``scale`` about its offset, moved by shift_m."""
    return signals.SineSum(base.offset + shift_m, [(a * scale, w, p) for a, w, p in base.terms])


@dataclass(frozen=True, kw_only=True)
class PaperSine(ReferenceConfig):
    """A paper reference, optionally scaled about its mean position and moved (the benchmark's
    judged cases keep the paper's shapes clear of both end stops, docs/protocol.md)."""

    scale: float = num(1.0, "", "factor on the sine amplitudes, about the mean position", 0.0,
                       10.0, True, False)
    shift_m: float = num(0.0, "m", "added to every position", -1.0, 1.0, False, False)


@dataclass(frozen=True, kw_only=True)
class SimpleSine(PaperSine):
    """0.15 sin(pi/5 t - pi/2) + 0.15 m (the paper's), then scale and shift_m."""

    kind = "simple-sine"

    def build(self) -> signals.SineSum:
        return _scaled(signals.simple_sine(), self.scale, self.shift_m)


@dataclass(frozen=True, kw_only=True)
class MultiSine(PaperSine):
    """The paper's multi-frequency sine, then scale and shift_m."""

    kind = "multi-sine"

    def build(self) -> signals.SineSum:
        return _scaled(signals.multi_sine(), self.scale, self.shift_m)


@dataclass(frozen=True, kw_only=True)
class StepReference(ReferenceConfig):
    """before_m until t0_s, then after_m, blended over rise_time_s by a C3 smoothstep."""

    kind = "step"
    before_m: float = num(0.0, "m", "position before the step")
    after_m: float = num(unit="m", doc="position after the step")
    t0_s: float = num(0.0, doc="start of the step", hi=math.inf, **TIME)  # type: ignore[arg-type]
    rise_time_s: float = num(unit="s", doc="rise time (> 0: y_d''' must exist)", lo=0.0)

    def build(self) -> signals.Step:
        return signals.Step(self.before_m, self.after_m, self.t0_s, self.rise_time_s)


@dataclass(frozen=True, kw_only=True)
class TableReference(ReferenceConfig):
    """A CSV of t_s, position_m: a quintic spline, or a smoothing spline with smoothing > 0."""

    kind = "table"
    file: str = text(doc="CSV file with the columns t_s, position_m")
    smoothing: float = num(0.0, "", "smoothing of the spline (0: interpolating)", 0.0,
                           lo_open=False)

    def build(self) -> signals.SplineReference:
        ts, ys = read_csv_columns(self.file, ("t_s", "position_m"), "reference")
        return signals.SplineReference(ts, ys, self.smoothing)


@dataclass(frozen=True, kw_only=True)
class BoomAngleReference(ReferenceConfig):
    """A boom angle from low_deg up to high_deg and back every period_s (a raised cosine,
    starting at low_deg), tracked through the cylinder length of model/boom.xml's linkage
    (twin/physics/boom.py): the controllers get x_d(t) = L(theta_d(t)) - L_min and its
    derivatives."""

    kind = "boom-angle"
    low_deg: float = num(unit="deg", doc="lowest boom angle (the start)", lo=-90.0, hi=90.0,
                         lo_open=False, hi_open=False)
    high_deg: float = num(unit="deg", doc="highest boom angle", lo=-90.0, hi=90.0,
                          lo_open=False, hi_open=False)
    period_s: float = num(unit="s", doc="one lift and lower", lo=0.0)

    def check_relations(self) -> None:
        import mujoco

        from twin.physics.boom import BoomGeometry
        from twin.physics.physics_model import model_path
        g = BoomGeometry.of(mujoco.MjModel.from_xml_path(str(model_path("boom.xml"))))
        for name in ("low_deg", "high_deg"):
            x = g.length(math.radians(getattr(self, name))) - g.l_min
            if not 0.0 <= x <= 0.4:
                raise ConfigError(f"reference.{name}: got {getattr(self, name):g} deg, a "
                                  f"cylinder position of {x:.3f} m; allowed: angles whose "
                                  "position is within the stroke (about -11 to 40 deg)")

    def build(self) -> Any:
        import mujoco

        from twin.physics.boom import BoomGeometry, BoomReference
        from twin.physics.physics_model import model_path
        lo, hi = math.radians(self.low_deg), math.radians(self.high_deg)
        angle = signals.SineSum(0.5 * (lo + hi), [(0.5 * (hi - lo), 2.0 * math.pi / self.period_s,
                                                   -0.5 * math.pi)])
        model = mujoco.MjModel.from_xml_path(str(model_path("boom.xml")))
        return BoomReference(angle, BoomGeometry.of(model))


REFERENCES: dict[str, type[ReferenceConfig]] = {
    c.kind: c for c in (NoReference, SimpleSine, MultiSine, StepReference, TableReference,
                        BoomAngleReference)}


# -- loads (forces [N] on the piston, opposing extension) -----------------------------------------

@dataclass(frozen=True, kw_only=True)
class LoadConfig(Config):
    where = "load"

    def build(self) -> Callable[[float], float]:
        raise NotImplementedError


@dataclass(frozen=True, kw_only=True)
class NoLoad(LoadConfig):
    kind = "none"

    def build(self) -> Callable[[float], float]:
        return signals.Constant(0.0)


@dataclass(frozen=True, kw_only=True)
class LoadF1(LoadConfig):
    """F1 = 10 000 - 4 000 cos(5 t) N (the paper's)."""

    kind = "F1"

    def build(self) -> Callable[[float], float]:
        return signals.load_f1()


@dataclass(frozen=True, kw_only=True)
class LoadF2(LoadConfig):
    """The triangle 6 -> 14 -> 6 kN with F1's period (DESIGN.md)."""

    kind = "F2"

    def build(self) -> Callable[[float], float]:
        return signals.load_f2()


@dataclass(frozen=True, kw_only=True)
class ConstantLoad(LoadConfig):
    kind = "constant"
    force_N: float = num(unit="N", doc="the force")

    def build(self) -> Callable[[float], float]:
        return signals.Constant(self.force_N)


@dataclass(frozen=True, kw_only=True)
class StepLoad(LoadConfig):
    kind = "step"
    before_N: float = num(0.0, "N", "force before the step")
    after_N: float = num(unit="N", doc="force after the step")
    t0_s: float = num(0.0, doc="start of the step", hi=math.inf, **TIME)  # type: ignore[arg-type]
    rise_time_s: float = num(0.0, doc="rise time (C3 smoothstep; 0: a jump)", hi=math.inf,
                             **TIME)  # type: ignore[arg-type]

    def build(self) -> Callable[[float], float]:
        return signals.Step(self.before_N, self.after_N, self.t0_s, self.rise_time_s)


@dataclass(frozen=True, kw_only=True)
class TableLoad(LoadConfig):
    kind = "table"
    file: str = text(doc="CSV file with the columns t_s, force_N (linear interpolation)")

    def build(self) -> Callable[[float], float]:
        ts, fs = read_csv_columns(self.file, ("t_s", "force_N"), "load")
        return signals.Table(ts, fs, "load.file")


LOADS: dict[str, type[LoadConfig]] = {
    c.kind: c for c in (NoLoad, LoadF1, LoadF2, ConstantLoad, StepLoad, TableLoad)}


# -- open-loop motor speed profiles (rpm at the edge, rev/s inside) --------------------------------

@dataclass(frozen=True, kw_only=True)
class SpeedConfig(Config):
    where = "controller.speed"

    def build(self) -> Callable[[float], float]:
        raise NotImplementedError


@dataclass(frozen=True, kw_only=True)
class ConstantSpeed(SpeedConfig):
    kind = "constant"
    speed_rpm: float = num(unit="rpm", doc="the speed")

    def build(self) -> Callable[[float], float]:
        return signals.Constant(self.speed_rpm / 60.0)


@dataclass(frozen=True, kw_only=True)
class StepSpeed(SpeedConfig):
    kind = "step"
    before_rpm: float = num(0.0, "rpm", "speed before the step")
    after_rpm: float = num(unit="rpm", doc="speed after the step")
    t0_s: float = num(0.0, doc="start of the step", hi=math.inf, **TIME)  # type: ignore[arg-type]
    rise_time_s: float = num(0.0, doc="rise time (C3 smoothstep; 0: a jump)", hi=math.inf,
                             **TIME)  # type: ignore[arg-type]

    def build(self) -> Callable[[float], float]:
        return signals.Step(self.before_rpm / 60.0, self.after_rpm / 60.0, self.t0_s,
                            self.rise_time_s)


@dataclass(frozen=True, kw_only=True)
class SineSpeed(SpeedConfig):
    kind = "sine"
    offset_rpm: float = num(0.0, "rpm", "mean speed")
    amplitude_rpm: float = num(unit="rpm", doc="amplitude")
    frequency_Hz: float = num(unit="Hz", doc="frequency", lo=0.0)
    phase_rad: float = num(0.0, "rad", "phase")

    def build(self) -> Callable[[float], float]:
        return signals.SineSum(self.offset_rpm / 60.0, [(
            self.amplitude_rpm / 60.0, 2.0 * math.pi * self.frequency_Hz, self.phase_rad)])


@dataclass(frozen=True, kw_only=True)
class TableSpeed(SpeedConfig):
    kind = "table"
    file: str = text(doc="CSV file with the columns t_s, speed_rpm (linear interpolation)")

    def build(self) -> Callable[[float], float]:
        ts, rpm = read_csv_columns(self.file, ("t_s", "speed_rpm"), "controller.speed")
        return signals.Table(ts, [r / 60.0 for r in rpm], "controller.speed.file")


SPEEDS: dict[str, type[SpeedConfig]] = {
    c.kind: c for c in (ConstantSpeed, StepSpeed, SineSpeed, TableSpeed)}
