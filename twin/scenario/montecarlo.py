"""Monte-Carlo plants: the distributions of a sweep's ``[monte_carlo]`` table, its seeded
samplers, and the draws that the sweeps, the evaluation case set and the Gymnasium environments
take from a shipped (or any) sweep file. Below every user of it, so a Gymnasium episode's plant
and a sweep's sample are drawn by one sampler."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from twin.core.config import Config, from_fields, from_table, integer, num
from twin.core.errors import ConfigError
from twin.core.files import read_toml_file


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


def checked(mc: Any, axes: dict[str, list[Any]], seed: int | None = None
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
    path = sweep_path(source)
    data = read_toml_file(path, "sweep")
    count, samplers = checked(data.get("monte_carlo"), {})
    if not samplers:
        raise ConfigError(f"sweep {path.stem}: no monte_carlo table")
    return str(data["base"]), [{k: f() for k, f in samplers.items()}
                               for _ in range(min(n, count))]


def monte_carlo_draw(source: str | Path, seed: int) -> dict[str, float]:
    """One sample of a sweep's Monte-Carlo table drawn with ``seed`` (a Gymnasium episode's
    plant, twin/interfaces/gym.py)."""
    data = read_toml_file(sweep_path(source), "sweep")
    _, samplers = checked(data.get("monte_carlo"), {}, seed)
    if not samplers:
        raise ConfigError(f"sweep {source}: no monte_carlo table")
    return {k: f() for k, f in samplers.items()}


def sweep_path(source: str | Path) -> Path:
    path = Path(source)
    if not path.is_file():
        table = shipped()
        if str(source) not in table:
            raise ConfigError(f"sweep: {str(source)!r} is neither a file nor a shipped sweep; "
                              f"shipped: {', '.join(sorted(table))}")
        path = table[str(source)]
    return path
