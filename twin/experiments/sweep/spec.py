"""The sweep file format: a TOML file -> a validated :class:`Sweep` of runs (grid axes times
Monte-Carlo samples), every run a valid scenario before anything starts."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from twin import scenario
from twin.core import files
from twin.core.errors import ConfigError
from twin.scenario.montecarlo import checked, sweep_path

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
    scenario.set_deferred(True)     # the relations between keys: on each run's scenario (below),
    try:                            # so [set] and an axis may make a valid pair together
        base_scn = scenario.parse(base_data, name=base_name, base_dir=scn_dir)
        try:
            base_scn = scenario.with_changes(base_scn, fixed)
        except ConfigError as err:                 # name the [set] entry as written
            raise ConfigError(f"set.{err}") from None
    finally:
        scenario.set_deferred(False)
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
    n_samples, samplers = checked(mc, axes)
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


def load(source: str | Path) -> Sweep:
    path = sweep_path(source)
    data = files.read_toml_file(path, "sweep")
    name = path.stem[len("sweep-"):] if path.stem.startswith("sweep-") else path.stem
    return parse(data, name=name, base_dir=path.parent)


# -- running ---------------------------------------------------------------------------------------

