"""Scenario files: one TOML file describes one run; this module reads and validates it into a
typed :class:`Scenario` (building and running it is twin/scenario/assembly.py).

Format (every key optional unless marked; unknown keys are errors)::

    name = "simple-sine-f1"          # default: the file name
    description = "..."
    fidelity = "paper"                # paper | full
    duration_s = 20.0                 # required
    dt_s = 1e-4                       # physics step
    x0_m = 0.0                        # start position; default y_d(0), else 0
    record_every = 10                 # keep every k-th physics step (default: rows at 1 kHz)
    seed = 0                          # for sensor noise

    [plant.cylinder]                  # any field of twin.physics.params: cylinder, fluid, pumps,
    mass_kg = 100.0                   #   accumulator, valves, motor -- the controller's model
    [perturb]                         # factors applied to the real plant only (robustness):
    "cylinder.mass_kg" = 2.0          #   "section.field" = factor
    [controller]
    kind = "open-loop"                # twin.control.CONTROLLERS: absmc | pid | p-ff | pi-ad |
    period_s = 1e-4                   #   open-loop, each with its own keys (its config class)
    [controller.speed]                # open-loop only: twin.physics.signal_configs.SPEEDS
    kind = "step"  ...
    [reference]                       # twin.physics.signal_configs.REFERENCES
    [load]                            # twin.physics.signal_configs.LOADS
    [sensing]                         # twin.physics.sensing.SensingParams

Every section is a typed config (twin/core/config.py), so each error is a ConfigError whose one line
names the key and what is allowed. A scenario is changed one way, :func:`with_changes` (typed
values by dotted key, through dataclasses.replace): ``--set`` (:func:`load`), a sweep's
``[set]`` and axes and ``paper`` all come through it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from twin.control import CONTROLLERS
from twin.control.base import ControllerConfig
from twin.core.config import (
    Config,
    check_relations_of,
    choice,
    from_table,
    integer,
    nearest,
    num,
    set_relations_deferred,
    text,
)
from twin.core.errors import ConfigError
from twin.core.files import parse_assignment, read_toml
from twin.physics.params import FIDELITIES, PlantParams, with_fidelity
from twin.physics.sensing import SensingParams, sensing_table
from twin.physics.signal_configs import (
    LOADS,
    REFERENCES,
    LoadConfig,
    NoLoad,
    NoReference,
    ReferenceConfig,
    with_base_dir,
)
from twin.scenario.plant_keys import perturb_table, perturbed, plant_table

#: The default rate of a result's rows [Hz] (a recording's series are drawn at it; the
#: metrics come from every physics step whatever the row rate, twin/simulation/totals.py).
ROW_RATE_HZ = 1000.0

#: The sections of a scenario file (everything else is a top-level key).
SECTIONS = ("plant", "perturb", "controller", "reference", "load", "sensing")


def _default_controller() -> ControllerConfig:
    from twin.control.open_loop import OpenLoopConfig
    from twin.physics.signal_configs import ConstantSpeed
    return OpenLoopConfig(speed=ConstantSpeed(speed_rpm=0.0))


@dataclass(frozen=True, kw_only=True)
class Scenario(Config):
    """One run: settings, ``nominal_plant`` (the ``[plant]`` table: what the controller is set up
    with), the ``perturb`` factors that make ``true_plant`` from it (the machine that runs), and
    the typed configs of every part."""

    where = ""
    name: str = text("scenario", "the run's name (default: the file name)")
    description: str = text("", "what this case is")
    fidelity: str = choice("paper", FIDELITIES, "paper | full (twin/physics/hydraulics.py)")
    duration_s: float = num(unit="s", doc="length of the run", lo=0.0, hi=1e5, hi_open=False)
    dt_s: float = num(1e-4, "s", "physics step", 0.0, 1e-2, hi_open=False)
    x0_m: float | None = num(None, "m", "start position (default: y_d(0), else 0)", 0.0,
                             math.inf, False, optional=True)
    record_every: int | None = integer(None, "keep every k-th physics step in the result "
                                       "(default: rows at 1 kHz, ROW_RATE_HZ)", lo=1,
                                       optional=True)
    p_a0_bar: float | None = num(None, "bar", "initial chamber A pressure, absolute (default: "
                                 "the one that holds load(0))", 0.0, 1e4, False, False,
                                 optional=True)
    p_b0_bar: float | None = num(None, "bar", "initial chamber B pressure, absolute (default: "
                                 "the accumulator's initial pressure)", 0.0, 1e4, False, False,
                                 optional=True)
    seed: int = integer(0, "seed of the sensor noise")
    nominal_plant: PlantParams = field(default_factory=PlantParams)
    perturb: Mapping[str, float] = field(default_factory=dict)
    controller: ControllerConfig = field(default_factory=_default_controller)
    reference: ReferenceConfig = field(default_factory=NoReference)
    load: LoadConfig = field(default_factory=NoLoad)
    sensing: SensingParams = field(default_factory=SensingParams)
    base_dir: Path = Path(".")

    def check_relations(self) -> None:
        if self.controller.needs_reference and self.reference.kind == "none":
            raise ConfigError(f"reference.kind: got 'none' with controller "
                              f"{self.controller.kind!r}; allowed: "
                              + ", ".join(k for k in REFERENCES if k != "none"))
        if self.controller.tuned:
            self.controller_config()              # tuned values exist for this setting
        ctl, smp = self.controller.period_s, self.sensing.sample_period_s
        if ctl is not None and smp is not None and ctl != smp:
            raise ConfigError(f"sensing.sample_period_s: got {smp:g} s with controller.period_s "
                              f"{ctl:g} s; allowed: one of the two, or both equal (the "
                              "controller runs at the sensors' sample rate)")
        if self.controller_period_s is not None:
            from twin.simulation.runner import steps_per
            steps_per(self.controller_period_s, self.dt_s, "controller.period_s" if smp is None
                      else "sensing.sample_period_s")
        plant = self.true_plant                # the perturbed plant must be valid too
        from twin.simulation.runner import check_size, whole_steps
        n_steps = whole_steps(self.duration_s, self.dt_s)
        check_size(n_steps, self.rows_every)
        stroke = plant.cylinder.stroke_m
        if self.x0_m is not None and self.x0_m > stroke:
            raise ConfigError(f"x0_m: got {self.x0_m:g} m; allowed: within the stroke "
                              f"[0, {stroke:g}] m")
        if self.reference.kind != "none":      # at every physics step, as the run samples it
            try:
                _check_reference(self.reference, self.dt_s, n_steps, stroke)
            except TypeError:                  # a config holding a list: not hashable
                _check_reference.__wrapped__(self.reference, self.dt_s, n_steps, stroke)

    @property
    def rows_every(self) -> int:
        """The row interval the run keeps [physics steps]: ``record_every``, or by default the
        one of ROW_RATE_HZ (at least every step)."""
        if self.record_every is not None:
            return self.record_every
        return max(1, round(1.0 / (ROW_RATE_HZ * self.dt_s)))

    def controller_config(self) -> ControllerConfig:
        """The controller's config as it runs: with ``tuned = true`` the committed tuned values
        of this scenario's setting (fidelity, sensing preset) in its tunable fields; every value
        decided elsewhere made explicit (``resolve``)."""
        cfg = self.controller
        if cfg.tuned:
            from twin.control.tuned import setting_fidelity, tuned_params
            values = tuned_params(cfg.kind, setting_fidelity(
                self.fidelity, self.nominal_plant.circuit.topology), self.sensing.preset)
            fields_: dict[str, Any] = {("lam" if k == "lambda" else k): (
                tuple(v) if isinstance(v, list) else v) for k, v in values.items()}
            cfg = replace(cfg, **fields_, tuned=False)
        return cfg.resolve(self.nominal_plant)

    @property
    def true_plant(self) -> PlantParams:
        """The machine that runs: the nominal plant with its fidelity preset resolved (every
        field saying "auto" set as ``fidelity`` says, twin.physics.params.with_fidelity) and the
        perturbations applied."""
        return perturbed(with_fidelity(self.nominal_plant, self.fidelity), self.perturb)

    @property
    def p_a0_Pa(self) -> float | None:
        """The start pressure of chamber A in SI (``p_a0_bar`` at the file's edge), or None."""
        return None if self.p_a0_bar is None else self.p_a0_bar * 1e5

    @property
    def p_b0_Pa(self) -> float | None:
        """The start pressure of chamber B in SI (``p_b0_bar`` at the file's edge), or None."""
        return None if self.p_b0_bar is None else self.p_b0_bar * 1e5

    @property
    def controller_period_s(self) -> float | None:
        """The control period: the sensors' sample period or the controller's (None: dt)."""
        smp = self.sensing.sample_period_s
        return smp if smp is not None else self.controller.period_s


def set_deferred(on: bool) -> None:
    """While on, a Scenario and every config in it skip their relations between keys (the
    reference within the stroke, the period against dt, rod below bore, ...): a file that is
    changed before it runs is checked once, after the changes (:func:`load`,
    :func:`with_changes`, a sweep's ``[set]``). Per thread."""
    set_relations_deferred(on)


@functools.lru_cache(maxsize=64)
def _check_reference(reference: ReferenceConfig, dt_s: float, n_steps: int, stroke: float
                     ) -> None:
    """The reference within the stroke at every physics step, as the run samples it (cached:
    a sweep checks the same reference for every run)."""
    import numpy as np

    from twin.physics.signals import sample
    ref = reference.build()
    for k0 in range(0, n_steps + 1, 1_000_000):
        ts = np.arange(k0, min(k0 + 1_000_000, n_steps + 1)) * dt_s
        ys = sample(ref, ts)
        bad = np.nonzero((ys < -1e-9) | (ys > stroke + 1e-9) | ~np.isfinite(ys))[0]
        if bad.size:
            i = int(bad[0])
            raise ConfigError(f"reference: y_d = {ys[i]:g} m at t = {ts[i]:g} s; "
                              f"allowed: positions within the stroke [0, {stroke:g}] "
                              "m (metres, not mm)")

#: Top-level keys of a scenario file.
TOP_KEYS = ("name", "description", "fidelity", "duration_s", "dt_s", "x0_m", "record_every",
            "seed", "p_a0_bar", "p_b0_bar")


def parse(data: dict[str, Any], *, name: str = "scenario", base_dir: Path = Path(".")) -> Scenario:
    """Validate a scenario given as a dict (as read from TOML): TOML tables -> typed configs."""
    if not isinstance(data, dict):
        raise ConfigError(f"scenario: got {data!r}; allowed: a table")
    top = {k: v for k, v in data.items() if k not in SECTIONS}
    for key in top:
        if key not in TOP_KEYS:
            raise ConfigError(f"{key}: unknown key{nearest(key, (*TOP_KEYS, *SECTIONS))}; "
                              f"allowed: {', '.join(sorted(TOP_KEYS))}, and the sections "
                              f"{', '.join(SECTIONS)}")
    if "duration_s" not in top:
        raise ConfigError("duration_s: missing; it is required")
    nominal = plant_table(data.get("plant", {}))
    perturb = perturb_table(data.get("perturb", {}), nominal)
    if "controller" in data:
        controller = from_table(CONTROLLERS, _with_kind(data["controller"]), "controller")
    else:
        controller = _default_controller()
    reference = from_table(REFERENCES, data.get("reference", {}), "reference",
                           default_kind="none")
    load = from_table(LOADS, data.get("load", {}), "load", default_kind="none")
    sensing = sensing_table(data.get("sensing", {}))
    return Scenario(**{"name": name, **top}, nominal_plant=nominal, perturb=perturb,
                    controller=_with_dirs(controller, base_dir),
                    reference=_with_dirs(reference, base_dir),
                    load=_with_dirs(load, base_dir), sensing=sensing, base_dir=base_dir)


def _with_dirs(cfg: Any, base_dir: Path) -> Any:
    """A config whose files (its own, or its speed profile's) are read relative to base_dir."""
    if hasattr(cfg, "speed"):
        cfg = replace(cfg, speed=with_base_dir(cfg.speed, base_dir))
    return with_base_dir(cfg, base_dir)


def with_changes(scn: Scenario, changes: Mapping[str, Any]) -> Scenario:
    """``scn`` with typed values set by dotted key, each through dataclasses.replace (and so
    validated): ``fidelity``, ``controller.kind``, ``controller.projection``,
    ``controller.speed.after_rpm``, ``load.kind``, ``reference.kind``, ``sensing.preset``,
    ``sensing.delay_samples``, ``plant.cylinder.mass_kg`` (or ``bore_mm``: datasheet units),
    ``perturb.cylinder.mass_kg`` (a factor), ... This is the one way a scenario is changed: the
    command line's ``--set``, a sweep's ``[set]`` and axes, ``paper`` and code all come here.

    A ``kind`` makes a fresh config of that kind from the keys given with it (``reference.kind
    = "table"`` with ``reference.file``), a controller keeping its period; a table value
    replaces a whole section; a preset comes before the fields that override it. The relations
    between keys are checked once, on the changed scenario."""
    rest = dict(changes)
    grouped: list[tuple[str, Any]] = []
    for prefix in sorted({k[:-len(".kind")] for k in changes if k.endswith(".kind")}, key=len):
        if prefix + ".kind" not in rest:
            continue                                  # taken by a shorter prefix's table
        table: dict[str, Any] = {}
        for k in [k for k in rest if k.startswith(prefix + ".")]:
            _nest(table, k[len(prefix) + 1:].split("."), rest.pop(k), k)
        grouped.append((prefix, table))
    first = [(k, v) for k, v in rest.items() if k.endswith(".preset") or k in
             ("controller", "reference", "load")]
    ordered = first + grouped + [(k, v) for k, v in rest.items() if (k, v) not in first]
    outer = set_relations_deferred(True)     # relations between keys: once, on the result,
    try:                                     # in whatever order the keys came
        for key, value in ordered:
            scn = _change(scn, key, value)
    finally:
        set_relations_deferred(outer)
    if not outer:
        _check_all_relations(scn)
    return scn


def _check_all_relations(scn: Scenario) -> None:
    """The relations of every config in the scenario, then its own; the plant's named under
    ``plant.`` as the keys are written."""
    try:
        check_relations_of(scn.nominal_plant)
    except ConfigError as err:
        raise ConfigError(f"plant.{err}") from None
    for f in fields(scn):
        if f.name != "nominal_plant":
            check_relations_of(getattr(scn, f.name))
    scn.check_relations()


def _nest(table: dict[str, Any], path: list[str], value: Any, key: str) -> None:
    """Put value at path in a nested table (the keys given with a kind)."""
    node = table
    for p in path[:-1]:
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"{key}: {p} is given as a value and as a table; allowed: one")
        node = nxt
    node[path[-1]] = value


def flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Dotted keys from a TOML table (``[set]``: ``controller.kind = "pid"`` and
    ``"controller.kind" = "pid"`` alike); ``perturb``'s keys stay dotted factors."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping) and not dotted.endswith(".file"):
            out.update(flatten(value, dotted + "."))
        else:
            out[dotted] = value
    return out


def _with_kind(table: Any) -> Any:
    """A controller table with a user's controller (FILE.py:CLASS, module:CLASS, an entry
    point: twin/control/plugins.py) loaded and named by its registered kind."""
    if isinstance(table, Mapping) and "kind" in table:
        from twin.control.plugins import kind_of
        return {**table, "kind": kind_of(table["kind"])}
    return table


def _change(scn: Scenario, key: str, value: Any) -> Scenario:
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ConfigError(f"{key!r}: not a dotted scenario key")
    head, rest = parts[0], parts[1:]
    if head in TOP_KEYS and not rest:
        return replace(scn, **{head: value})
    if head == "plant" and len(rest) == 2:
        return replace(scn, nominal_plant=plant_table({rest[0]: {rest[1]: value}},
                                                      base=scn.nominal_plant))
    if head == "perturb" and rest:
        factors = {**scn.perturb, **perturb_table({".".join(rest): value}, scn.nominal_plant)}
        return replace(scn, perturb=factors)
    registries: dict[str, Any] = {"controller": CONTROLLERS, "reference": REFERENCES,
                                  "load": LOADS}
    if head in registries:
        current: Config = getattr(scn, head)
        if rest == ["kind"]:
            rest, value = [], {"kind": value}
        if head == "controller" and not rest:
            value = _with_kind(value)
        if not rest:
            period = getattr(current, "period_s", None)
            if head == "controller" and isinstance(value, Mapping) and "period_s" not in value \
                    and period is not None:           # a new kind keeps the control period
                value = {**value, "period_s": period}
            new = from_table(registries[head], value, head)
        else:
            new = _set_field(current, rest, value, head)
        return replace(scn, **{head: _with_dirs(new, scn.base_dir)})
    if head == "sensing" and rest == ["preset"]:
        return replace(scn, sensing=sensing_table({"preset": value}))
    if head == "sensing" and len(rest) == 1:
        return replace(scn, sensing=_set_field(scn.sensing, rest, value, "sensing"))
    raise ConfigError(f"{key}: unknown key{nearest(head, (*TOP_KEYS, *SECTIONS))}; allowed: "
                      f"{', '.join(TOP_KEYS)}, or a dotted key in {', '.join(SECTIONS)}")


def _set_field(cfg: Config, path: list[str], value: Any, where: str) -> Any:
    from twin.core.config import keys_of
    known = keys_of(type(cfg))
    name = path[0]
    if name not in known:
        kind = f" for kind {cfg.kind!r}" if cfg.kind else ""
        hint = nearest(name, [*known, "kind"] if cfg.kind else known)
        raise ConfigError(f"{where}.{name}: unknown key{kind}{hint}; allowed: "
                          f"{', '.join(sorted(known))}")
    f = known[name]
    if len(path) > 1:
        value = _set_field(getattr(cfg, f.name), path[1:], value, f"{where}.{name}")
    return replace(cfg, **{f.name: value})


def load(source: str | Path, sets: list[str] | tuple[str, ...] = (),
         controller: str | None = None, sensing: str | None = None) -> Scenario:
    """A scenario file (or shipped name) with ``--set`` assignments applied, each a typed
    change (:func:`with_changes`, the one way a scenario is changed). ``controller`` is
    ``controller.kind`` (that kind with its defaults, keeping ``period_s``) and ``sensing``
    ``sensing.preset``, both before the assignments. The file alone need not satisfy the
    relations between keys (a reference within the stroke, ...): the changed scenario must."""
    data, name, base = read_toml(source)
    set_deferred(True)
    try:
        scn = parse(data, name=name, base_dir=base)
    finally:
        set_deferred(False)
    changes: dict[str, Any] = {}
    if controller is not None:
        changes["controller.kind"] = controller
    if sensing is not None:
        changes["sensing.preset"] = sensing
    for assignment in sets:
        key, value = parse_assignment(assignment)
        changes.pop(key, None)             # a later assignment of the same key wins
        changes[key] = value
    return with_changes(scn, changes)
