"""Scenario files: one TOML file describes one run; this module validates and builds it.

Format (every key optional unless marked; unknown keys are errors)::

    name = "simple-sine-f1"          # default: the file name
    description = "..."
    fidelity = "paper"                # paper | full
    duration_s = 20.0                 # required
    dt_s = 1e-4                       # physics step
    x0_m = 0.0                        # start position; default y_d(0), else 0
    record_every = 1                  # keep every k-th physics step in the result
    seed = 0                          # for sensor noise

    [plant.cylinder]                  # any field of twin.params: cylinder, fluid, pumps,
    mass_kg = 100.0                   #   accumulator, valves, motor -- the controller's model
    [perturb]                         # factors applied to the real plant only (robustness):
    "cylinder.mass_kg" = 2.0          #   "section.field" = factor
    [controller]
    kind = "open-loop"                # open-loop | absmc | pid | p-ff | pi-ad (+ own keys)
    period_s = 1e-4                   # default: every physics step; a whole number of steps
    [controller.speed]                # open-loop only: constant | step | sine | table
    kind = "step"  ...
    [reference]                       # none | simple-sine | multi-sine | step | table
    [load]                            # none | F1 | F2 | constant | step | table
    [sensing]                         # twin.sensing: position_resolution_m, position_noise_m,
                                      #   pressure_noise_Pa, pressure_bandwidth_Hz, estimator,
                                      #   observer_bandwidth_Hz, delay_samples

Every error is a ConfigError whose one-line message names the key and what is allowed.
"""

from __future__ import annotations

import csv
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

from twin import signals
from twin.errors import ConfigError, DivergenceError
from twin.params import FIDELITIES, PlantParams, check_value

# -- a tiny schema language ----------------------------------------------------------------------


@dataclass(frozen=True)
class Num:
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = True
    hi_open: bool = True
    unit: str = ""

    def check(self, key: str, v: object) -> float:
        return check_value(key, v, self.lo, self.hi, self.lo_open, self.hi_open, self.unit)


@dataclass(frozen=True)
class Int:
    lo: int = 0

    def check(self, key: str, v: object) -> int:
        if isinstance(v, bool) or not isinstance(v, int) or v < self.lo:
            raise ConfigError(f"{key}: got {v!r}; allowed: an integer >= {self.lo}")
        return v


@dataclass(frozen=True)
class Choice:
    options: tuple[str, ...]

    def check(self, key: str, v: object) -> str:
        if v not in self.options:
            raise ConfigError(f"{key}: got {v!r}; allowed: {', '.join(self.options)}")
        return str(v)


@dataclass(frozen=True)
class Text:
    def check(self, key: str, v: object) -> str:
        if not isinstance(v, str):
            raise ConfigError(f"{key}: got {v!r}; allowed: a string")
        return v


@dataclass(frozen=True)
class Flag:
    def check(self, key: str, v: object) -> bool:
        if not isinstance(v, bool):
            raise ConfigError(f"{key}: got {v!r}; allowed: true or false")
        return v


@dataclass(frozen=True)
class NumList:
    length: int
    item: Num = field(default_factory=Num)

    def check(self, key: str, v: object) -> tuple[float, ...]:
        if not isinstance(v, list) or len(v) != self.length:
            raise ConfigError(f"{key}: got {v!r}; allowed: a list of {self.length} numbers")
        return tuple(self.item.check(f"{key}[{i}]", x) for i, x in enumerate(v))


REQUIRED = object()
Schema = Mapping[str, tuple[Any, Any]]      # key -> (spec, default or REQUIRED)


def take(table: object, schema: Schema, where: str) -> dict[str, Any]:
    """Validate ``table`` against ``schema``: unknown, missing keys and bad values are errors."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where or 'scenario'}: got {table!r}; allowed: a table")
    prefix = f"{where}." if where else ""
    unknown = sorted(set(table) - set(schema))
    if unknown:
        raise ConfigError(f"{prefix}{unknown[0]}: unknown key; allowed: "
                          f"{', '.join(sorted(schema))}")
    out: dict[str, Any] = {}
    for key, (spec, default) in schema.items():
        if key in table:
            out[key] = spec.check(prefix + key, table[key])
        elif default is REQUIRED:
            raise ConfigError(f"{prefix}{key}: missing; it is required")
        else:
            out[key] = default
    return out


def take_kind(table: object, kinds: Mapping[str, Schema], where: str) -> dict[str, Any]:
    """A table with a ``kind`` key choosing which schema the rest must follow."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: got {table!r}; allowed: a table with a kind key")
    kind = Choice(tuple(kinds)).check(f"{where}.kind", table.get("kind", "none")
                                      if "none" in kinds else table.get("kind"))
    rest = {k: v for k, v in table.items() if k != "kind"}
    out = take(rest, kinds[kind], where)
    out["kind"] = kind
    return out


TIME = Num(0.0, math.inf, False, True, "s")
ANY = Num()

SPEED_KINDS: dict[str, Schema] = {
    "constant": {"speed_rpm": (ANY, REQUIRED)},
    "step": {"before_rpm": (ANY, 0.0), "after_rpm": (ANY, REQUIRED), "t0_s": (TIME, 0.0),
             "rise_time_s": (TIME, 0.0)},
    "sine": {"offset_rpm": (ANY, 0.0), "amplitude_rpm": (ANY, REQUIRED),
             "frequency_Hz": (Num(0.0, math.inf, True), REQUIRED), "phase_rad": (ANY, 0.0)},
    "table": {"file": (Text(), REQUIRED)},
}
LOAD_KINDS: dict[str, Schema] = {
    "none": {}, "F1": {}, "F2": {},
    "constant": {"force_N": (ANY, REQUIRED)},
    "step": {"before_N": (ANY, 0.0), "after_N": (ANY, REQUIRED), "t0_s": (TIME, 0.0),
             "rise_time_s": (TIME, 0.0)},
    "table": {"file": (Text(), REQUIRED)},
}
REFERENCE_KINDS: dict[str, Schema] = {
    "none": {}, "simple-sine": {}, "multi-sine": {},
    "step": {"before_m": (ANY, 0.0), "after_m": (ANY, REQUIRED), "t0_s": (TIME, 0.0),
             "rise_time_s": (Num(0.0, math.inf, True, True, "s"), REQUIRED)},
    "table": {"file": (Text(), REQUIRED),
              "smoothing": (Num(0.0, math.inf, False, True), 0.0)},
}
SENSING: Schema = {
    "position_resolution_m": (Num(0.0, 1e-2, False, False, "m"), 0.0),
    "position_noise_m": (Num(0.0, 1e-2, False, False, "m"), 0.0),
    "pressure_noise_Pa": (Num(0.0, 1e7, False, False, "Pa"), 0.0),
    "pressure_bandwidth_Hz": (Num(0.0, math.inf, True, True, "Hz (omit: no filter)"), math.inf),
    "estimator": (Choice(("true", "observer")), "true"),
    "observer_bandwidth_Hz": (Num(0.0, 1e5, True, False, "Hz"), 50.0),
    "delay_samples": (Int(0), 0),
}

POSITIVE = Num(0.0, math.inf, True, True)
NONNEG = Num(0.0, math.inf, False, True)

#: Controller kinds and their keys. Defaults of None are filled by the controller (PID: the
#: committed tuned gains).
CONTROLLER_KINDS: dict[str, Schema] = {
    "open-loop": {"period_s": (TIME, None)},    # its [controller.speed] is checked in parse()
    "absmc": {
        "period_s": (TIME, None),
        "k1": (POSITIVE, 200.0), "k2": (POSITIVE, 200.0),
        "c1": (POSITIVE, 0.5), "c2": (POSITIVE, 0.5),
        "h1": (NONNEG, 0.01), "h2": (NONNEG, 0.01),
        "lambda": (NumList(5, POSITIVE), (1.0, 1.0, 0.5, 0.3, 100.0)),
        "initial_estimates": (Choice(("nominal", "zero")), "nominal"),
        "switching": (Choice(("sign", "boundary-layer")), "sign"),
        "boundary_layer": (POSITIVE, 1e-3),
        "projection": (Flag(), False),
    },
    "pid": {
        "period_s": (TIME, None),
        "kp": (NONNEG, None), "ki": (NONNEG, None), "kd": (NONNEG, None),
        "tf_s": (POSITIVE, None),
        "limit_rpm": (POSITIVE, None),
    },
    "p-ff": {
        "period_s": (TIME, None),
        "kp": (NONNEG, None), "ki": (NONNEG, None),
        "limit_rpm": (POSITIVE, None),
    },
    "pi-ad": {
        "period_s": (TIME, None),
        "kp": (NONNEG, None), "ki": (NONNEG, None), "kpl": (NONNEG, None),
        "tau_hp_s": (POSITIVE, None), "feedforward": (Flag(), True),
        "limit_rpm": (POSITIVE, None),
    },
}
#: The baselines: their keys left out (None) take the committed tuned gains.
BASELINES = ("pid", "p-ff", "pi-ad")


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    fidelity: str
    duration_s: float
    dt_s: float
    x0_m: float | None
    record_every: int
    seed: int
    nominal: PlantParams            # what the controller is set up with
    plant: PlantParams              # the machine that runs (nominal x perturbations)
    perturb: dict[str, float]
    controller: dict[str, Any]
    reference: dict[str, Any]
    load: dict[str, Any]
    sensing: dict[str, Any]
    base_dir: Path

    @property
    def controller_period_s(self) -> float | None:
        return self.controller.get("period_s")


TOP: Schema = {
    "name": (Text(), None), "description": (Text(), ""),
    "fidelity": (Choice(FIDELITIES), "paper"),
    "duration_s": (Num(0.0, 1e5, True, False, "s"), REQUIRED),
    "dt_s": (Num(0.0, 1e-2, True, False, "s"), 1e-4),
    "x0_m": (Num(0.0, math.inf, False, True, "m"), None),
    "record_every": (Int(1), 1), "seed": (Int(0), 0),
}
SECTIONS = ("plant", "perturb", "controller", "reference", "load", "sensing")


def _plant_params(table: object, where: str = "plant") -> PlantParams:
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: got {table!r}; allowed: a table of parameter sections")
    base = PlantParams()
    parts: dict[str, Any] = {}
    sections = {f.name: f for f in fields(PlantParams)}
    for sec, values in table.items():
        if sec not in sections:
            raise ConfigError(f"{where}.{sec}: unknown section; allowed: {', '.join(sections)}")
        if not isinstance(values, dict):
            raise ConfigError(f"{where}.{sec}: got {values!r}; allowed: a table")
        current = getattr(base, sec)
        names = {f.name for f in fields(current) if not f.name.startswith("_")}
        for key in values:
            if key not in names:
                raise ConfigError(f"{where}.{sec}.{key}: unknown key; allowed: "
                                  f"{', '.join(sorted(names))}")
        try:
            parts[sec] = replace(current, **values)
        except ConfigError as err:
            raise ConfigError(f"{where}.{err}") from None
    return replace(base, **parts)


def perturbed(params: PlantParams, factors: Mapping[str, float]) -> PlantParams:
    """``params`` with each "section.field" multiplied by its factor."""
    out = params
    for dotted, factor in factors.items():
        sec, _, name = dotted.partition(".")
        part = getattr(out, sec)
        try:
            out = replace(out, **{sec: replace(part, **{name: getattr(part, name) * factor})})
        except ConfigError as err:
            raise ConfigError(f"perturb.{dotted}: makes {err}") from None
    return out


def _perturb_table(table: object, nominal: PlantParams) -> dict[str, float]:
    if not isinstance(table, dict):
        raise ConfigError(f"perturb: got {table!r}; allowed: a table of factors")
    out = {}
    for dotted, factor in table.items():
        sec, _, name = dotted.partition(".")
        part = getattr(nominal, sec, None) if sec in {f.name for f in fields(PlantParams)} \
            else None
        if part is None or name not in {f.name for f in fields(part)}:
            raise ConfigError(f"perturb.{dotted}: unknown parameter; allowed: section.field of "
                              "cylinder, fluid, pumps, accumulator, valves, motor")
        out[dotted] = Num(0.0, math.inf, False, True).check(f"perturb.{dotted}", factor)
    return out


def parse(data: dict[str, Any], *, name: str = "scenario", base_dir: Path = Path(".")) -> Scenario:
    """Validate a scenario given as a dict (as read from TOML)."""
    top = take({k: v for k, v in data.items() if k not in SECTIONS}, TOP, "")
    nominal = _plant_params(data.get("plant", {}))
    perturb = _perturb_table(data.get("perturb", {}), nominal)
    plant = perturbed(nominal, perturb)
    ctl_table = data.get("controller", {"kind": "open-loop", "speed": {"kind": "constant",
                                                                        "speed_rpm": 0.0}})
    if not isinstance(ctl_table, dict):
        raise ConfigError(f"controller: got {ctl_table!r}; allowed: a table with a kind key")
    speed = ctl_table.get("speed")
    ctl_rest = {k: v for k, v in ctl_table.items() if k != "speed"}
    controller = take_kind(ctl_rest, CONTROLLER_KINDS, "controller")
    if controller["kind"] == "open-loop":
        if speed is None:
            raise ConfigError("controller.speed: missing; open-loop needs a speed profile")
        controller["speed"] = take_kind(speed, SPEED_KINDS, "controller.speed")
    elif controller["kind"] in BASELINES:
        from twin.control.base import tuned_gains
        for k, v in tuned_gains(controller["kind"]).items():
            if controller[k] is None:
                controller[k] = v                 # the committed tuned gains, made explicit
        if controller["limit_rpm"] is None:       # the drive's own speed limit
            controller["limit_rpm"] = nominal.motor.speed_limit_rpm
    if controller["kind"] != "open-loop" and speed is not None:
        raise ConfigError(f"controller.speed: unknown key for kind {controller['kind']!r}; "
                          "only open-loop takes a speed profile")
    reference = take_kind(data.get("reference", {"kind": "none"}), REFERENCE_KINDS, "reference")
    if controller["kind"] != "open-loop" and reference["kind"] == "none":
        raise ConfigError(f"reference.kind: got 'none' with controller {controller['kind']!r}; "
                          "allowed: simple-sine, multi-sine, step, table")
    load = take_kind(data.get("load", {"kind": "none"}), LOAD_KINDS, "load")
    sensing = take(data.get("sensing", {}), SENSING, "sensing")
    for sect in (controller.get("speed"), reference, load):
        if sect and "file" in sect:
            path = (base_dir / sect["file"]).resolve()
            if not path.is_file():
                raise ConfigError(f"file: {sect['file']!r} not found (looked at {path})")
            sect["file"] = str(path)
    dt = top["dt_s"]
    if controller.get("period_s") is not None:
        from twin.runner import steps_per
        steps_per(controller["period_s"], dt, "controller.period_s")
    return Scenario(
        name=top["name"] or name, description=top["description"], fidelity=top["fidelity"],
        duration_s=top["duration_s"], dt_s=dt, x0_m=top["x0_m"],
        record_every=top["record_every"], seed=top["seed"], nominal=nominal, plant=plant,
        perturb=perturb, controller=controller, reference=reference, load=load, sensing=sensing,
        base_dir=base_dir)


# -- files, --set overrides ------------------------------------------------------------------------

def shipped() -> dict[str, Path]:
    """Scenario files shipped with the package, by name."""
    root = resources.files("twin.scenarios")
    return {Path(str(p)).stem: Path(str(p)) for p in root.iterdir()
            if str(p).endswith(".toml") and not Path(str(p)).stem.startswith("sweep-")}


def read_toml(source: str | Path) -> tuple[dict[str, Any], str, Path]:
    """Read a scenario by path or shipped name: (data, name, base_dir)."""
    path = Path(source)
    if not path.is_file():
        table = shipped()
        if str(source) in table:
            path = table[str(source)]
        else:
            raise ConfigError(f"scenario: {str(source)!r} is neither a file nor a shipped scenario;"
                              f" shipped: {', '.join(sorted(table))}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"scenario: {path.name} is not valid TOML: {err}") from None
    except OSError as err:
        raise ConfigError(f"scenario: cannot read {path}: {err.strerror}") from None
    return data, path.stem, path.parent


def set_path(data: dict[str, Any], key: str, value: Any, where: str = "--set") -> None:
    """Set a dotted key in scenario data (``perturb.section.field`` keeps its dotted name)."""
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ConfigError(f"{where}: got key {key!r}; allowed: a dotted scenario key")
    if parts[0] == "perturb" and len(parts) > 2:
        parts = ["perturb", ".".join(parts[1:])]
    node = data
    for p in parts[:-1]:
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"{where} {key}: {p} is not a table")
        node = nxt
    node[parts[-1]] = value


def apply_set(data: dict[str, Any], assignment: str) -> None:
    """Apply one ``--set key.path=value`` (value in TOML syntax; bare words are strings)."""
    key, sep, raw = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set: got {assignment!r}; allowed: key.path=value")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    set_path(data, key, value)


def load(source: str | Path, sets: list[str] | tuple[str, ...] = ()) -> Scenario:
    data, name, base = read_toml(source)
    for s in sets:
        apply_set(data, s)
    return parse(data, name=name, base_dir=base)


# -- building the run ------------------------------------------------------------------------------

def read_csv_columns(path: str, columns: tuple[str, str], where: str) -> tuple[list[float],
                                                                                list[float]]:
    """Two named numeric columns of a CSV file with a header row."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as err:
        raise ConfigError(f"{where}.file: cannot read {path}: {err.strerror}") from None
    if not rows or any(c not in rows[0] for c in columns):
        raise ConfigError(f"{where}.file: {path} needs the header columns {', '.join(columns)}")
    try:
        a = [float(r[columns[0]]) for r in rows]
        b = [float(r[columns[1]]) for r in rows]
    except (TypeError, ValueError):
        raise ConfigError(f"{where}.file: {path} has a non-numeric value") from None
    return a, b


def build_speed(spec: dict[str, Any]) -> Callable[[float], float]:
    """Open-loop speed profile [rev/s] from its validated spec (rpm at the edge)."""
    k = spec["kind"]
    if k == "constant":
        return signals.Constant(spec["speed_rpm"] / 60.0)
    if k == "step":
        return signals.Step(spec["before_rpm"] / 60.0, spec["after_rpm"] / 60.0, spec["t0_s"],
                            spec["rise_time_s"])
    if k == "sine":
        return signals.SineSum(spec["offset_rpm"] / 60.0, [(spec["amplitude_rpm"] / 60.0,
                               2.0 * math.pi * spec["frequency_Hz"], spec["phase_rad"])])
    ts, rpm = read_csv_columns(spec["file"], ("t_s", "speed_rpm"), "controller.speed")
    return signals.Table(ts, [r / 60.0 for r in rpm], "controller.speed.file")


def build_load(spec: dict[str, Any]) -> Callable[[float], float]:
    k = spec["kind"]
    if k == "none":
        return signals.Constant(0.0)
    if k == "F1":
        return signals.load_f1()
    if k == "F2":
        return signals.load_f2()
    if k == "constant":
        return signals.Constant(spec["force_N"])
    if k == "step":
        return signals.Step(spec["before_N"], spec["after_N"], spec["t0_s"], spec["rise_time_s"])
    ts, fs = read_csv_columns(spec["file"], ("t_s", "force_N"), "load")
    return signals.Table(ts, fs, "load.file")


def build_reference(spec: dict[str, Any]) -> Any:
    k = spec["kind"]
    if k == "none":
        return None
    if k == "simple-sine":
        return signals.simple_sine()
    if k == "multi-sine":
        return signals.multi_sine()
    if k == "step":
        return signals.Step(spec["before_m"], spec["after_m"], spec["t0_s"], spec["rise_time_s"])
    ts, ys = read_csv_columns(spec["file"], ("t_s", "position_m"), "reference")
    return signals.SplineReference(ts, ys, spec["smoothing"])


def build_controller(scn: Scenario) -> Any:
    """The controller of a scenario, set up with the nominal plant (not the perturbed one)."""
    from twin.control.absmc import ABSMC
    from twin.control.open_loop import OpenLoop
    from twin.control.pff import PFF
    from twin.control.piad import PIAD
    from twin.control.pid import PID

    cfg = scn.controller
    kind = cfg["kind"]
    if kind == "open-loop":
        return OpenLoop(build_speed(cfg["speed"]))
    if kind == "absmc":
        return ABSMC(k1=cfg["k1"], k2=cfg["k2"], c1=cfg["c1"], c2=cfg["c2"], h1=cfg["h1"],
                     h2=cfg["h2"], lam=cfg["lambda"], nominal=scn.nominal,
                     initial=(0.0,) * 5 if cfg["initial_estimates"] == "zero" else None,
                     switching="sign" if cfg["switching"] == "sign" else "sat",
                     boundary_layer=cfg["boundary_layer"], projection=cfg["projection"])
    limit = cfg["limit_rpm"] / 60.0
    if kind == "p-ff":
        return PFF(kp=cfg["kp"], ki=cfg["ki"], nominal=scn.nominal, limit_rev_per_s=limit)
    if kind == "pi-ad":
        return PIAD(kp=cfg["kp"], ki=cfg["ki"], kpl=cfg["kpl"], tau_hp_s=cfg["tau_hp_s"],
                    feedforward=cfg["feedforward"], nominal=scn.nominal, limit_rev_per_s=limit)
    return PID(kp=cfg["kp"], ki=cfg["ki"], kd=cfg["kd"], tf_s=cfg["tf_s"],
               limit_rev_per_s=limit)


def build_sensor(scn: Scenario) -> Any:
    """The scenario's sensor model (twin.sensing), or None when the sensing is ideal."""
    from twin.sensing import SensingParams, Sensor
    sensor = Sensor(SensingParams(**scn.sensing), scn.nominal, scn.seed)
    return None if sensor.ideal else sensor


def execute(scn: Scenario) -> tuple[Any, dict[str, float]]:
    """Build and run a scenario: (Result, metrics). DivergenceError propagates."""
    from twin.metrics import summarize
    from twin.plant import Plant
    from twin.runner import simulate

    plant = Plant(scn.plant, scn.fidelity, scn.dt_s)
    reference = build_reference(scn.reference)
    controller = build_controller(scn)
    report = getattr(controller, "report", None)
    try:
        result = simulate(plant, controller, build_load(scn.load), scn.duration_s,
                          reference=reference, control_period_s=scn.controller_period_s,
                          record_every=scn.record_every, x0=scn.x0_m, sensor=build_sensor(scn))
    except DivergenceError as err:
        if report is not None and err.partial is not None:
            err.partial.meta["stability"] = report.message()
        raise
    if report is not None:
        result.meta["stability"] = report.message()
    period = getattr(reference, "period_s", math.inf)
    metrics = summarize(result, rated_torque_Nm=scn.plant.motor.rated_torque_Nm,
                        reference_period_s=period)
    return result, metrics
