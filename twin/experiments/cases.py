"""The stated case sets of the tuning protocol (twin/experiments/tune.py, docs/controllers.md):
what a controller is tuned on and what it is judged on, disjoint.

A :class:`Case` is a shipped scenario and the typed changes that make it (applied by
``scenario.with_changes`` after the controller and the setting). The sets:

* :data:`JUDGED`: the benchmark's judged cases (docs/protocol.md): the paper's two references
  and three loads on the nominal plant, 20 s, scaled and moved to stay at least
  :data:`CLEARANCE_M` from both end stops (the simple sine 50-350 mm, the multi-sine 20-324
  mm), starting at rest at y_d(0).
* :data:`TRAINING`: the loaded judged simple sine (F1), 10 s, on six perturbed plants, each
  uncertain parameter on both sides of its nominal value, each with its own noise seed;
  the tuning adds the latency-mismatch cases of its setting (twin/experiments/tune.py).
  :data:`PROTOCOL_1_TRAINING` is the set the tunings before the protocol were made on (the
  paper's F1 sine from the retracted end stop, one noise seed), kept to re-run them.
* :data:`HELD_OUT`: the paper's six cases on the nominal plant, 20 s (the table of
  ``ddh-twin paper``): they start on the retracted end stop and return to it, so the benchmark
  judges them as their own family, the end-stop approach.
* :data:`EVALUATION`: the judged cases, the held-out six and beyond them what training never
  showed: other loads (a 14 kN load step, a constant 12 kN), a start in mid-stroke (a step
  reference from 50 mm to 250 mm over 3 s, loaded: its peak speed 0.15 m/s needs 2 270 rpm,
  within every drive's and clamp's 3 000 rpm), long runs (120 s), a Monte-Carlo sample of
  plants (the first :data:`MONTE_CARLO_CASES` samples of the shipped sweep
  ``monte-carlo-tuned``, both sides of nominal) and the boom (``boom-lift``, ``boom-pick`` with
  its payload picked and released).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Case:
    """One run of a set: a shipped scenario and the typed changes that make the case."""

    name: str
    scenario: str
    changes: Mapping[str, Any] = field(default_factory=dict)
    #: a case a tuning asks only to survive (and meet the constraints), not to track well:
    #: the latency-mismatch cases, whose error is the mismatch itself (one sample of y_d')
    survival_only: bool = False

    @property
    def key(self) -> str:
        return json.dumps([self.scenario, dict(self.changes)], sort_keys=True)


#: How far the judged references stay from both end stops [m].
CLEARANCE_M = 0.010
#: The changes that keep each paper reference clear of the stops (module doc).
CLEAR_OF_STOPS: dict[str, dict[str, Any]] = {
    "simple-sine": {"reference.shift_m": 0.05},
    "multi-sine": {"reference.scale": 0.9},
}

#: The judged cases (module doc): "<reference>[-f1|-f2], clear" on the paper's scenarios.
JUDGED: tuple[Case, ...] = tuple(
    Case(f"{name}, clear", name, CLEAR_OF_STOPS[name.removesuffix("-f1").removesuffix("-f2")])
    for name in ("simple-sine", "simple-sine-f1", "simple-sine-f2", "multi-sine",
                 "multi-sine-f1", "multi-sine-f2"))

#: The perturbed plants of the training set: (name, perturbations).
_PLANTS: tuple[tuple[str, dict[str, float]], ...] = (
    ("bulk modulus x 0.7", {"fluid.bulk_modulus_Pa": 0.7}),
    ("bulk modulus x 1.3", {"fluid.bulk_modulus_Pa": 1.3}),
    ("mass x 2", {"cylinder.mass_kg": 2.0}),
    ("mass x 0.5", {"cylinder.mass_kg": 0.5}),
    ("pump efficiency -5 %", {"pumps.efficiency_a": 0.95, "pumps.efficiency_b": 0.95}),
    ("pump efficiency +5 %", {"pumps.efficiency_a": 1.05, "pumps.efficiency_b": 1.05}),
)


def _perturbed(perturb: dict[str, float]) -> dict[str, Any]:
    return {f"perturb.{k}": v for k, v in perturb.items()}


#: The training set (module doc): the judged F1 sine, 10 s, a noise seed per plant. A
#: one-sided set (softer oil and heavier load only) let the tuner place ABSMC at the edge of its
#: stability on the stiff side, where it then diverged within 2 ms at bulk modulus x 1.3 or mass
#: x 0.5 (docs/results.md).
TRAINING: tuple[Case, ...] = tuple(
    Case(f"clear sine F1 10 s, {name}", "simple-sine-f1",
         {"duration_s": 10.0, **CLEAR_OF_STOPS["simple-sine"], **_perturbed(perturb),
          "seed": i + 1})
    for i, (name, perturb) in enumerate(_PLANTS))

#: The training set of the tunings made before the protocol (module doc), to re-run them.
PROTOCOL_1_TRAINING: tuple[Case, ...] = tuple(
    Case(f"sine F1 10 s, {name}", "simple-sine-f1", {"duration_s": 10.0, **_perturbed(perturb)})
    for name, perturb in _PLANTS)

#: The paper's six cases, nominal plant, 20 s.
HELD_OUT: tuple[Case, ...] = tuple(Case(name, name) for name in (
    "simple-sine", "simple-sine-f1", "simple-sine-f2", "multi-sine", "multi-sine-f1",
    "multi-sine-f2"))

#: How many samples of the shipped sweep ``monte-carlo-tuned`` the evaluation set takes.
MONTE_CARLO_CASES = 8

BEYOND: tuple[Case, ...] = (
    Case("sine, load step 14 kN at 5 s", "simple-sine",
         {"load.kind": "step", "load.after_N": 14000.0, "load.t0_s": 5.0,
          "load.rise_time_s": 0.2}),
    Case("multi-sine, constant 12 kN", "multi-sine",
         {"load.kind": "constant", "load.force_N": 12000.0}),
    Case("step 50 -> 250 mm over 3 s, F1, 10 s", "simple-sine-f1",
         {"reference.kind": "step", "reference.before_m": 0.05, "reference.after_m": 0.25,
          "reference.t0_s": 2.0, "reference.rise_time_s": 3.0, "duration_s": 10.0}),
    Case("sine F1 120 s", "simple-sine-f1", {"duration_s": 120.0}),
    Case("multi-sine F2 120 s", "multi-sine-f2", {"duration_s": 120.0}),
    Case("boom-lift", "boom-lift"),
    Case("boom-pick", "boom-pick"),
)


def monte_carlo(n: int = MONTE_CARLO_CASES) -> tuple[Case, ...]:
    """The first ``n`` plants of the shipped sweep ``monte-carlo-tuned`` (one way to draw
    them: the sweep's own sampler), each on its base case."""
    from twin.scenario.montecarlo import monte_carlo_samples
    base, samples = monte_carlo_samples("monte-carlo-tuned", n)
    return tuple(Case(f"Monte-Carlo sample {i + 1}", base, s) for i, s in enumerate(samples))


#: Every case a tuned controller is judged on (module doc).
EVALUATION: tuple[Case, ...] = JUDGED + HELD_OUT + BEYOND + monte_carlo()
