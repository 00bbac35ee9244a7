"""The tuner's bookkeeping around scipy's differential evolution (twin/experiments/tune.py):
the search space, the journal a tuning resumes from, and exact racing.

**Racing** (exact early stopping). Differential evolution's selection is greedy and pairwise: a
generation's trial i replaces population member i when its cost is at most that member's
(scipy's ``_accept_trial``: ``trial <= target``). The tuner's cost is the worst case over the
training cases (a maximum), so once the cases run so far already cost more than the target,
the trial loses whatever the rest would cost: its remaining cases are not run, and the
partial maximum (a lower bound of its cost, above the target) is returned. DE then rejects it
exactly as it would have with every case run, keeps nothing of it, and so takes the same path:
the same population, the same best and the same result, in fewer runs (tested against a search
without racing). The targets are the population's costs in scipy's order: after the initial
population, its costs with the best swapped into slot 0 (scipy's ``_promote_lowest_energy``),
then before every further generation the population costs the callback receives
(``intermediate_result.population_energies``). The cases of a trial run in the order of how
often each has been the worst of a fully run candidate so far (most often first), which only
changes how soon a loser is stopped. A cut candidate's journal row says so (``complete``:
false); replayed against a higher target it runs its remaining cases.
"""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from twin.control import CONTROLLERS
from twin.control.tuned import setting_key
from twin.core.config import Tunable
from twin.core.errors import ConfigError
from twin.experiments.cases import Case

#: The keys of a journal row's stamp (an absent one: None, as a plain search writes no options).
STAMP_KEYS = ("setting", "training", "options")


@dataclass(frozen=True)
class Dimension:
    """One searched number: the config key, its element (lists) and its Tunable."""

    key: str
    index: int | None
    tunable: Tunable

    @property
    def bounds(self) -> tuple[float, float]:
        t = self.tunable
        return (math.log10(t.lo), math.log10(t.hi)) if t.scale == "log" else (t.lo, t.hi)

    def value(self, u: float) -> float:
        return float(10.0 ** u) if self.tunable.scale == "log" else float(u)

    @property
    def label(self) -> str:
        return self.key if self.index is None else f"{self.key}[{self.index}]"


def dimensions(kind: str) -> list[Dimension]:
    """The search space of a controller kind (module doc)."""
    cfg = CONTROLLERS[kind]
    defaults = cfg().resolve(_nominal())
    out = []
    for key, t in cfg.tunables().items():
        current = getattr(defaults, "lam" if key == "lambda" else key)
        if isinstance(current, tuple):
            out += [Dimension(key, i, t) for i in range(len(current))]
        else:
            out.append(Dimension(key, None, t))
    return out


def _nominal() -> Any:
    from twin.physics.params import PlantParams
    return PlantParams()


def decode(dims: Sequence[Dimension], x: Sequence[float]) -> dict[str, Any]:
    """The typed controller changes of a point of the search space."""
    out: dict[str, Any] = {}
    lists: dict[str, dict[int, float]] = {}
    for d, u in zip(dims, x, strict=True):
        if d.index is None:
            out[f"controller.{d.key}"] = d.value(u)
        else:
            lists.setdefault(d.key, {})[d.index] = d.value(u)
    for key, elems in lists.items():
        out[f"controller.{key}"] = [elems[i] for i in range(len(elems))]
    return out


def journal_stamp(kind: str, fidelity: str, sensing: str, training: Sequence[Case],
                  options: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """What a journal row's cost depends on besides the candidate: the setting, the training
    set and the structural options (a row written for others must not be replayed)."""
    out: dict[str, Any] = {"setting": setting_key(kind, fidelity, sensing),
                           "training": [c.key for c in training]}
    if options:
        out["options"] = dict(sorted(options.items()))
    return out


def read_journal(path: Path | None, stamp: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """A journal's rows by candidate: cost, cases (None where a cut candidate did not run
    one) and whether every case ran; a torn last line is the interrupted candidate."""
    if path is None or not path.exists():
        return {}
    out = {}
    lines = path.read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines, 1):
        try:
            row = json.loads(line)
            entry = {"cost": float(row["cost"]), "cases": row["cases"],
                     "complete": bool(row.get("complete", True)), "loop": row.get("loop")}
            written_for = {k: row.get(k) for k in STAMP_KEYS}
        except (ValueError, KeyError, TypeError):
            if i == len(lines):
                break                      # a torn last line: the interrupted candidate
            raise ConfigError(f"--journal: {path.name} line {i} is not a tuning journal "
                              "row") from None
        if written_for != {k: stamp.get(k) for k in STAMP_KEYS}:
            raise ConfigError(
                f"--journal: {path.name} line {i} was written for "
                f"{written_for.get('setting') or 'another version'} with "
                f"{len(written_for.get('training') or [])} other training cases; allowed: a "
                f"journal of {stamp['setting']} with this training set (or a new file)")
        out[row["x"]] = entry
    return out


class Race:
    """Racing's state (module doc): the targets of the next generation's trials and how often
    each training case was a candidate's worst. ``enabled=False`` runs every case of every
    candidate (the search without racing the tests hold it against)."""

    def __init__(self, n_cases: int, enabled: bool = True) -> None:
        self.enabled = enabled
        self.targets: list[float] | None = None
        self.worst_counts = [0] * n_cases
        self._lock = threading.Lock()

    def order(self) -> list[int]:
        """The training cases in the order a candidate runs them: most often worst first."""
        with self._lock:
            counts = list(self.worst_counts)
        return sorted(range(len(counts)), key=lambda i: (-counts[i], i))

    def was_worst(self, i: int) -> None:
        with self._lock:
            self.worst_counts[i] += 1

    def population(self, energies: Sequence[float]) -> None:
        """The population's costs in scipy's order (the callback's): the next targets."""
        self.targets = [float(e) for e in energies]

    def mapper(self, pool_map: Callable[..., Any],
               cost: Callable[[Sequence[float], float], float]) -> Callable[..., list[float]]:
        """The map-like callable scipy evaluates a generation with: each candidate's cost
        under its target (infinity: no racing, the initial population included)."""
        def run(func: Any, xs: Any) -> list[float]:
            xs = list(xs)
            bounds = (self.targets if self.enabled and self.targets is not None
                      and len(self.targets) == len(xs) else [math.inf] * len(xs))
            values = list(pool_map(lambda a: cost(a[0], a[1]), zip(xs, bounds, strict=True)))
            if self.targets is None:       # the initial population: its best goes to slot 0
                best = min(range(len(values)), key=values.__getitem__)
                promoted = list(values)
                promoted[0], promoted[best] = promoted[best], promoted[0]
                self.targets = promoted
            return values
        return run


def worst_of(results: Sequence[Mapping[str, Any] | None], order: Sequence[int],
             run: Callable[[int], dict[str, Any]], bound: float
             ) -> tuple[float, list[Any], bool, int]:
    """A candidate's cases run in ``order`` (``results``: those already run, None for the
    rest) until their maximum cost exceeds ``bound``: (that maximum, the results, whether
    every case ran, the runs made)."""
    out: list[Any] = list(results)
    worst, runs = -math.inf, 0
    for i in order:
        if out[i] is None:
            out[i] = run(i)
            runs += 1
        worst = max(worst, float(out[i]["cost"]))
        if worst > bound:
            break
    complete = all(r is not None for r in out)
    if complete:
        worst = max(float(r["cost"]) for r in out)
    return worst, out, complete, runs
