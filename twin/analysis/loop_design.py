"""The baselines' design procedures on the twin's own linearisation (``ddh-twin analyze
frequency --design``): :class:`TwinMargins` is the linear model twin.control.design's
procedures ask for, from twin/analysis/loop.py's loops; and the ``analyze frequency`` command."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin.analysis import loop
from twin.analysis.loop import PlantPart, controller_part, plant_part, stable_at
from twin.control.base import Controller
from twin.core.errors import ConfigError
from twin.physics.plant import Plant


class TwinMargins:
    """The design procedures' linear model (twin.control.design.Margins) as the twin itself
    linearised (twin/analysis/linearize.py): any fidelity, circuit option and mechanism, at rest
    under no load, at the control period ``period_s`` (default: every physics step), seen through
    ``sensor`` (a twin.physics.sensing.Sensor; None: ideal). The gain margin
    is the smallest factor g > 1 on the controller's output at which a closed-loop pole leaves
    the unit circle (a log grid, then bisection to 1e-6), as the analytic model's."""

    #: The positions over the stroke at which the worst margin is sought (the ends, where the
    #: piston rests on a stop, left out).
    FRACTIONS = tuple(i / 20.0 for i in range(1, 20))

    def __init__(self, params: Any, fidelity: str, dt: float = 1e-4,
                 period_s: float | None = None, sensor: Any = None) -> None:
        self.plant = Plant(params, fidelity, dt)
        self.period_s = period_s
        self.sensor = sensor
        self.stroke = params.cylinder.stroke_m
        self._parts: dict[float, PlantPart] = {}

    def part(self, x0: float) -> PlantPart:
        if x0 not in self._parts:
            self._parts[x0] = plant_part(self.plant, x0, 0.0, self.period_s, self.sensor)
        return self._parts[x0]

    def gain_margin(self, controller: Controller, x0: float, g_max: float = 1e6) -> float:
        part = self.part(x0)
        ctl = controller_part(self.plant, controller, part)
        prev = None
        for g in np.geomspace(1e-3, g_max, 361):
            if not stable_at(part, ctl, float(g)):
                if prev is None:
                    return 0.0
                lo, hi = prev, float(g)
                while hi / lo - 1.0 > 1e-6:
                    mid = math.sqrt(lo * hi)
                    lo, hi = (mid, hi) if stable_at(part, ctl, mid) else (lo, mid)
                return hi
            prev = float(g)
        return math.inf

    def worst_margin(self, controller: Controller) -> tuple[float, float]:
        best = (math.inf, 0.0)
        for f in self.FRACTIONS:
            gm = self.gain_margin(controller, f * self.stroke)
            if gm < best[0]:
                best = (gm, f * self.stroke)
        return best

    def lowest_frequency_position(self) -> float:
        """A grid over FRACTIONS, refined by a bounded search around its lowest point."""
        from scipy.optimize import minimize_scalar

        from twin.analysis.linearize import hydraulic_mode

        def f_n(x: float) -> float:
            return hydraulic_mode(self.part(float(x)).lin).frequency_Hz
        xs = [f * self.stroke for f in self.FRACTIONS]
        i = int(np.argmin([f_n(x) for x in xs]))
        lo, hi = xs[max(i - 1, 0)], xs[min(i + 1, len(xs) - 1)]
        res = minimize_scalar(f_n, bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-4 * self.stroke})
        return float(res.x)


def command(args: Any) -> str:
    """``ddh-twin analyze frequency SCENARIO``: the CLI's arguments checked, the report."""
    from twin import scenario
    from twin.analysis import frequency
    if args.controller not in (None, *loop.LINEAR_FORMS):
        raise ConfigError(f"--controller: got {args.controller!r}; allowed with analyze "
                          f"frequency: {', '.join(loop.LINEAR_FORMS)} (the kinds with a "
                          "linear form)")
    scn = scenario.load(args.scenario, args.set)
    at = frequency.positions(args.at, scn.true_plant.cylinder.stroke_m)
    text = []
    note = None
    if args.design:
        gains, note = design(scn, args.controller)
        scn = scenario.with_changes(scn, {"controller.kind": args.controller,
                                          **{f"controller.{k}": v for k, v in gains.items()}})
        text.append(note)
    text.append(loop.analyze(scn, at, 0.0 if args.load is None else args.load, args.output or "x",
                             args.controller, args.tuned, args.png, getattr(args, "recordings", ()),
                             keep=args.design,
                             json_path=args.json, design_note=note))
    return "\n".join(text)


#: The baselines whose design procedure is closed-form on a linear model (pid's is a search
#: over simulated runs: scripts/tune_baselines.py).
DESIGNED = ("p-ff", "pi-ad")


def design(scn: Any, kind: str | None) -> tuple[dict[str, float], str]:
    """``--design``: ``kind``'s procedure (twin.control.design) on the scenario's nominal plant
    as the twin linearises it (:class:`TwinMargins`: its fidelity, circuit, dt, the
    controller's period and its sensing). Returns the gains and a note with the --set line
    that runs them."""
    from twin.control import design
    if kind not in DESIGNED:
        raise ConfigError(f"--design: got --controller {kind}; allowed: {', '.join(DESIGNED)} "
                          "(pid's procedure is a search over simulated runs, "
                          "scripts/tune_baselines.py)")
    from twin.scenario.assembly import build_sensor
    margins = TwinMargins(scn.nominal_plant, scn.fidelity, scn.dt_s, scn.controller_period_s,
                          build_sensor(scn))
    design_of = design.design_pff if kind == "p-ff" else design.design_piad
    gains = design_of(scn.nominal_plant, margins)
    gains = {k: v for k, v in gains.items() if k != "tau_hp_s"}
    sets = " ".join(f"--set controller.{k}={v:.6g}" for k, v in gains.items())
    worst = margins.worst_margin(assembly_controller(scn, kind, gains))
    return gains, (f"{kind} designed by its procedure on the twin linearised ({scn.fidelity} "
                   f"fidelity, {scn.sensing.preset} sensing): {sets}\n  worst gain margin "
                   f"over the stroke {worst[0]:.3f} at "
                   f"{worst[1] * 1e3:.0f} mm (the design's {design.GAIN_MARGIN:g})")


def assembly_controller(scn: Any, kind: str, gains: dict[str, float]) -> Controller:
    """The scenario's ``kind`` controller with these gains, built as a run builds it."""
    from twin import scenario
    from twin.scenario import assembly
    return assembly.build_controller(scenario.with_changes(scn, {
        "controller.kind": kind, **{f"controller.{k}": v for k, v in gains.items()}}))
