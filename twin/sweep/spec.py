"""The sweep file format: a TOML file -> a validated :class:`Sweep` of runs (grid axes times
Monte-Carlo samples), every run a valid scenario before anything starts."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from twin import files, scenario
from twin.config import Config, from_fields, from_table, integer, num
from twin.errors import ConfigError

#: The most runs a sweep may have (sized before it is expanded).
MAX_RUNS = 1_000_000

STATUS_COLUMNS = ("run_id", "key", "status", "message", "wall_s")
TOP_KEYS = ("name", "description", "base", "summary_by", "set", "grid", "monte_carlo")


@dataclass(frozen=True)
class Run:
    run_id: int
    inputs: dict[str, Any]          # axis key -> value (grid values and Monte-Carlo samples)
    fixed: str = ""                 # fingerprint of what every run shares (base, [set])

    @property
    def key(self) -> str:
        """A stable fingerprint of everything that defines the run: its inputs and the sweep's
        base scenario with its fixed settings (detects a changed sweep on resume)."""
        text = json.dumps(self.inputs, sort_keys=True) + self.fixed
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Sweep:
    name: str
    description: str
    base: scenario.Scenario         # the base scenario with [set] applied
    base_name: str
    axes: dict[str, list[Any]]
    mc_keys: tuple[str, ...]
    summary_by: tuple[str, ...]
    runs: tuple[Run, ...]

    @property
    def input_columns(self) -> tuple[str, ...]:
        return tuple(self.axes) + self.mc_keys

    #: every run's scenario, built and checked once when the sweep is read (a sweep's set-up is
    #: Python holding the GIL: built here it is not built again on a worker thread)
    prepared: dict[int, scenario.Scenario] = field(default_factory=dict, compare=False,
                                                    repr=False)

    def __getstate__(self) -> dict[str, Any]:
        """Pickled (a Dask cluster's task) without the prepared scenarios: a worker builds its
        run's own."""
        return {k: v for k, v in self.__dict__.items() if k != "prepared"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state, prepared={})

    def scenario_of(self, run: Run) -> scenario.Scenario:
        """The run's scenario: the base with the run's inputs as typed changes."""
        if run.run_id in self.prepared and self.runs[run.run_id] is run:
            return self.prepared[run.run_id]
        scn = scenario.with_changes(self.base, run.inputs)
        return replace(scn, name=f"{self.name}#{run.run_id}")


# -- reading and validating --------------------------------------------------------------------

def shipped() -> dict[str, Path]:
    root = resources.files("twin.scenarios")
    return {Path(str(p)).stem[len("sweep-"):]: Path(str(p)) for p in root.iterdir()
            if Path(str(p)).name.startswith("sweep-") and str(p).endswith(".toml")}


@dataclass(frozen=True, kw_only=True)
class Uniform(Config):
    where = "monte_carlo.parameters"
    kind = "uniform"
    low: float = num(doc="lower bound")
    high: float = num(doc="upper bound (> low)")

    def check_relations(self) -> None:
        if not self.low < self.high:
            raise ConfigError(f"{self.where}.high: got {self.high:g} with low {self.low:g}; "
                              "allowed: high > low")

    def sampler(self, rng: np.random.Generator) -> Callable[[], float]:
        return lambda: float(rng.uniform(self.low, self.high))


@dataclass(frozen=True, kw_only=True)
class LogUniform(Uniform):
    kind = "log-uniform"

    def check_relations(self) -> None:
        super().check_relations()
        if self.low <= 0.0:
            raise ConfigError(f"{self.where}.low: got {self.low:g}; allowed: > 0 for "
                              "log-uniform")

    def sampler(self, rng: np.random.Generator) -> Callable[[], float]:
        lo, hi = math.log(self.low), math.log(self.high)
        return lambda: float(math.exp(rng.uniform(lo, hi)))


@dataclass(frozen=True, kw_only=True)
class Normal(Config):
    where = "monte_carlo.parameters"
    kind = "normal"
    mean: float = num(doc="mean")
    std: float = num(doc="standard deviation", lo=0.0)

    def sampler(self, rng: np.random.Generator) -> Callable[[], float]:
        return lambda: float(rng.normal(self.mean, self.std))


DISTRIBUTION_KINDS: dict[str, type[Uniform | Normal]] = {
    "uniform": Uniform, "normal": Normal, "log-uniform": LogUniform}


@dataclass(frozen=True, kw_only=True)
class MonteCarlo(Config):
    where = "monte_carlo"
    samples: int = integer(doc="number of samples", lo=1)
    seed: int = integer(0, "seed of the sampler")


def _sample(rng: np.random.Generator, key: str, spec: object) -> Callable[[], float]:
    where = f"monte_carlo.parameters.{key}"
    try:
        dist = from_table(DISTRIBUTION_KINDS, spec, where, kind_key="distribution")
    except ConfigError as err:          # name the parameter, not only the distribution's field
        msg = str(err)
        if not msg.startswith(where):
            msg = msg.replace("monte_carlo.parameters.", f"{where}.", 1)
        raise ConfigError(msg) from None
    return dist.sampler(rng)


def _monte_carlo(mc: Any, axes: dict[str, list[Any]], seed: int | None = None
                 ) -> tuple[int, dict[str, Callable[[], float]]]:
    """A sweep's [monte_carlo] table checked: its number of samples and a seeded sampler per
    parameter (drawn in the table's order; ``seed`` instead of the table's)."""
    if mc is None:
        return 1, {}
    if not isinstance(mc, dict):
        raise ConfigError(f"monte_carlo: got {mc!r}; allowed: a table")
    top = from_fields(MonteCarlo, {k: v for k, v in mc.items() if k != "parameters"},
                      "monte_carlo")
    params = mc.get("parameters")
    if not isinstance(params, dict) or not params:
        raise ConfigError("monte_carlo.parameters: missing or empty; allowed: a table of "
                          "distributions")
    clash = sorted(set(params) & set(axes))
    if clash:
        raise ConfigError(f"monte_carlo.parameters.{clash[0]}: also a grid axis; allowed: "
                          "each key in one place")
    rng = np.random.Generator(np.random.PCG64(top.seed if seed is None else seed))
    return top.samples, {k: _sample(rng, k, v) for k, v in params.items()}


def monte_carlo_samples(source: str | Path, n: int) -> tuple[str, list[dict[str, float]]]:
    """The base scenario of a sweep and the first ``n`` of its Monte-Carlo samples, drawn as
    the sweep draws them (without building its grid)."""
    path = _path(source)
    data = files.read_toml_file(path, "sweep")
    count, samplers = _monte_carlo(data.get("monte_carlo"), {})
    if not samplers:
        raise ConfigError(f"sweep {path.stem}: no monte_carlo table")
    return str(data["base"]), [{k: f() for k, f in samplers.items()}
                               for _ in range(min(n, count))]


def monte_carlo_draw(source: str | Path, seed: int) -> dict[str, float]:
    """One sample of a sweep's Monte-Carlo table drawn with ``seed`` (a Gymnasium episode's
    plant, twin/gym.py)."""
    data = files.read_toml_file(_path(source), "sweep")
    _, samplers = _monte_carlo(data.get("monte_carlo"), {}, seed)
    if not samplers:
        raise ConfigError(f"sweep {source}: no monte_carlo table")
    return {k: f() for k, f in samplers.items()}


def parse(data: dict[str, Any], *, name: str, base_dir: Path) -> Sweep:
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise ConfigError(f"{unknown[0]}: unknown key; allowed: {', '.join(TOP_KEYS)}")
    if "base" not in data:
        raise ConfigError("base: missing; it is required (a shipped scenario or a file)")
    base = data["base"]
    if not isinstance(base, str):
        raise ConfigError(f"base: got {base!r}; allowed: a scenario name or path")
    base_path = base_dir / base
    base_data, base_name, scn_dir = files.read_toml(base_path if base_path.is_file() else base)
    table = data.get("set", {})
    if not isinstance(table, dict):
        raise ConfigError(f"set: got {table!r}; allowed: a table of dotted scenario keys")
    fixed = scenario.flatten(table)
    scenario.set_deferred(True)
    try:
        base_scn = scenario.parse(base_data, name=base_name, base_dir=scn_dir)
    finally:
        scenario.set_deferred(False)
    try:
        base_scn = scenario.with_changes(base_scn, fixed)
    except ConfigError as err:                     # name the [set] entry as written
        raise ConfigError(f"set.{err}") from None
    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise ConfigError(f"grid: got {grid!r}; allowed: a table of axes")
    axes: dict[str, list[Any]] = {}
    for k, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"grid.{k}: got {values!r}; allowed: a non-empty list of values")
        axes[k] = values
    mc = data.get("monte_carlo")
    if not axes and mc is None:
        raise ConfigError("grid: empty and no monte_carlo; allowed: at least one axis (a sweep "
                          "of the base alone is `ddh-twin run`)")
    n_grid = math.prod(len(v) for v in axes.values())
    n_samples, samplers = _monte_carlo(mc, axes)
    if samplers and n_samples * n_grid > MAX_RUNS:
        raise ConfigError(f"monte_carlo.samples: {n_samples} samples x {n_grid} grid points "
                          f"= {n_samples * n_grid} runs; allowed: at most {MAX_RUNS}")
    if n_grid > MAX_RUNS:
        raise ConfigError(f"grid: {n_grid} runs; allowed: at most {MAX_RUNS}")
    keys = list(axes) + list(samplers) + [f"set.{k}" for k in fixed]
    plain = [k.removeprefix("set.") for k in keys]
    for a, b in itertools.combinations(range(len(keys)), 2):
        ka, kb = plain[a], plain[b]
        if ka == kb or kb.startswith(ka + ".") or ka.startswith(kb + "."):
            raise ConfigError(f"{_where(keys[b])}: overlaps {_where(keys[a])}; allowed: keys "
                              "that set different things (one would shadow the other)")
    # samples are drawn once, in a fixed order, and shared by every grid point
    samples = [{k: f() for k, f in samplers.items()} for _ in range(n_samples)] if samplers \
        else [{}]
    fingerprint = json.dumps({"base": base_data, "set": fixed}, sort_keys=True, default=str)
    runs = []
    for i, (point, sample) in enumerate(itertools.product(
            itertools.product(*axes.values()) if axes else [()], samples)):
        runs.append(Run(i, {**dict(zip(axes, point, strict=True)), **sample}, fingerprint))
    by = data.get("summary_by")
    if by is None:
        by = default_summary_by(axes, bool(samplers))
    if not isinstance(by, list) or any(b not in axes for b in by):
        raise ConfigError(f"summary_by: got {by!r}; allowed: a list of grid axes "
                          f"({', '.join(axes) or 'none'})")
    sweep = Sweep(name=str(data.get("name", name)), description=str(data.get("description", "")),
                  base=base_scn, base_name=base_name, axes=axes,
                  mc_keys=tuple(samplers), summary_by=tuple(by), runs=tuple(runs))
    for run in sweep.runs:               # every run must be a valid scenario before we start
        try:
            scn = sweep.scenario_of(run)
            scn.reference.build()
            scn.load.build()
        except ConfigError as err:
            raise ConfigError(f"run {run.run_id} ({_inputs_text(run)}): {err}") from None
        sweep.prepared[run.run_id] = scn
    return sweep


def _where(key: str) -> str:
    return key if key.startswith("set.") else f"grid/monte_carlo {key!r}"


def _inputs_text(run: Run) -> str:
    text = ", ".join(f"{k} = {v!r}" for k, v in run.inputs.items())
    return text if len(text) < 120 else text[:117] + "..."


def default_summary_by(axes: dict[str, list[Any]], monte_carlo: bool) -> list[str]:
    """Group by every grid axis under Monte-Carlo; else by the non-numeric axes (or none)."""
    if monte_carlo:
        return list(axes)
    return [k for k, vs in axes.items() if not all(isinstance(v, (int, float)) for v in vs)]


def _path(source: str | Path) -> Path:
    path = Path(source)
    if not path.is_file():
        table = shipped()
        if str(source) not in table:
            raise ConfigError(f"sweep: {str(source)!r} is neither a file nor a shipped sweep; "
                              f"shipped: {', '.join(sorted(table))}")
        path = table[str(source)]
    return path


def load(source: str | Path) -> Sweep:
    path = _path(source)
    data = files.read_toml_file(path, "sweep")
    name = path.stem[len("sweep-"):] if path.stem.startswith("sweep-") else path.stem
    return parse(data, name=name, base_dir=path.parent)


# -- running ---------------------------------------------------------------------------------------

