"""The tuning's small-signal stability constraint (docs/protocol.md): a candidate whose loop,
linearised at rest, is unstable costs as a run that diverges, before any case is run.

Why: a slowly growing mode hides under a tracking error for longer than any training case
lasts. Measured on tuned pid of paper fidelity and realistic sensing (protocol 2 before this
constraint): its loop at rest had a closed-loop pole at |z| = 1.0000643-1.0000814 per 0.5 ms
period (a growth of 0.13-0.16 1/s, phase margin 1.8-1.9 deg), invisible in the 10 s training
cases and the 20 s judged ones, and the 120 s held-out run diverged at 116.7 s on all 8 noise
seeds, its error growing about 3x per 10 s (0.11 1/s) from 40 s on.

The check (twin.analysis.loop): the nominal plant of the training set (its first case's
scenario without perturbations) at rest, unloaded, at a quarter, half and three quarters of the
stroke, seen through the setting's sensor model (its filters, observer and delay; noise off),
held over the control period; the candidate's law linearised there by central differences of
its own compiled update. Under sensing with a latency of d >= 1 samples the loop must also
be stable with d - 1 and d + 1 samples (the setpoint still aligned to d): the small-signal
form of the protocol's latency-mismatch constraint, whose 10 s survival runs cannot see a
slow instability either (measured: pid re-tuned with the nominal check alone, stable there,
diverged within 1.5 s when the sensors' sample period doubled, and was unstable at rest at
both mismatched latencies). With the largest closed-loop |z| over all these loops other than
the structural neutral modes, the growth rate is sigma = ln|z| / T_c [1/s], and an unstable
loop (sigma > 0) costs

    c_loop = 1 + max(0, 1 - t_e / T),     t_e = 1 / sigma (the e-folding time)

with T the training cases' length: like a run diverging at t_e (twin/experiments/tune.py).
It applies to every controller with a linear form at rest (twin.analysis.loop.LINEAR_FORMS:
pid, p-ff, pi-ad, adrc); ABSMC, which switches on sgn(s) and adapts, has none and is held to
its runs alone (as is a user's controller).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from twin import scenario
from twin.analysis import loop
from twin.core.errors import ConfigError
from twin.scenario import assembly

#: Where the loop is checked, as shares of the stroke (those of ``analyze frequency``).
POSITIONS = (0.25, 0.5, 0.75)


class LoopCheck:
    """The plant's side of the loops of one setting (computed once) and the cost of a
    candidate's loop there (module doc)."""

    def __init__(self, nominal: Any) -> None:
        plant = assembly.build(nominal, controller=False).plant
        stroke = nominal.true_plant.cylinder.stroke_m
        self.plant, self.horizon_s = plant, float(nominal.duration_s)
        d = nominal.sensing.delay_samples
        self.lags = (d,) + tuple(lag for lag in (d - 1, d + 1) if d >= 1 and lag >= 0)
        self.parts = []
        for lag in self.lags:             # the nominal latency, then the mismatched ones
            seen = scenario.with_changes(nominal, {"sensing.delay_samples": lag,
                                                   "sensing.assumed_delay_samples": d}
                                         ) if lag != d else nominal
            sensor = assembly.build_sensor(seen)
            self.parts += [loop.plant_part(plant, share * stroke, 0.0,
                                           nominal.controller_period_s, sensor)
                           for share in POSITIONS]
        self.period_s = self.parts[0].steps * plant.dt
        lags = ", ".join(map(str, self.lags))
        self.describe = (f"stable at rest at {', '.join(f'{p:.0%}' for p in POSITIONS)} of the "
                         f"stroke through the setting's sensors with {lags} samples of latency")

    def growth_per_s(self, scn: Any) -> float:
        """The largest closed-loop growth rate [1/s] over the positions of the controller of
        ``scn`` (negative: stable)."""
        ctl = assembly.build_controller(scn)
        worst = -math.inf
        for part in self.parts:
            z = loop.largest_pole(part, loop.controller_part(self.plant, ctl, part))
            worst = max(worst, math.log(max(z, 1e-300)) / self.period_s)
        return worst

    def cost(self, scn: Any) -> dict[str, Any]:
        """{"cost", "growth_per_s"}: 0 for a stable loop, else c_loop (module doc)."""
        sigma = self.growth_per_s(scn)
        if sigma <= math.log1p(loop.NEUTRAL) / self.period_s:
            return {"cost": 0.0, "growth_per_s": sigma, "check": self.describe}
        return {"cost": 1.0 + max(0.0, 1.0 - 1.0 / (sigma * self.horizon_s)),
                "growth_per_s": sigma, "check": self.describe}


class LoopConstraint:
    """The constraint of one tuning: ``self(changes)`` is the cost of a candidate's loop
    (:meth:`LoopCheck.cost`; a refused value 2), ``describe`` the check in words."""

    def __init__(self, scn_of: Callable[[Mapping[str, Any]], Any]) -> None:
        self.scn_of = scn_of
        self.check = LoopCheck(scn_of({}))
        self.describe = self.check.describe

    def __call__(self, params: Mapping[str, Any]) -> dict[str, Any]:
        try:
            return self.check.cost(self.scn_of(params))
        except ConfigError as err:
            return {"cost": 2.0, "growth_per_s": math.nan, "message": str(err),
                    "check": self.describe}


def loop_check(kind: str, scn_of: Callable[[Mapping[str, Any]], Any]
               ) -> LoopConstraint | None:
    """The constraint for ``kind`` (None: it has no linear form); ``scn_of(changes)``: the
    training set's nominal scenario with a candidate's changes."""
    return LoopConstraint(scn_of) if kind in loop.LINEAR_FORMS else None
