"""A controller's loop around the linearised twin: L(z), S, T, gain and phase margins,
bandwidth, closed-loop poles. The controller is linearised the way the plant is
(twin/linearize.py): by central differences of its own compiled law (``Controller.update``), at
the operating point with the reference held there (y_d = x_0, its derivatives 0), ideal
sensing, at its control period T = N dt:

    plant over one period (the command held, as the runner holds it):
        s+ = A^N s + (sum_{i<N} A^i B) u,        y = C_y s,  y = (x, x', x'', p_A, p_B)
    controller:   c+ = A_c c + B_c y,            u = C_c c + D_c y

The loop is broken at the motor speed command: L(z) = -K(z) G(z) (negative feedback counted
in K), S = 1/(1 + L), T = L/(1 + L). The margins come from L on a dense frequency grid up to the
Nyquist frequency of T; the bandwidth is where |T| first falls below -3 dB. A margin means
little unless the closed loop is stable: :attr:`Loop.stable` (every closed-loop pole inside the
unit circle) says whether it is. ``x''`` is what an ideal sensor gives the controller: the
acceleration ``Plant.outputs`` reports, differentiated like the states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.control.base import CompiledController, Controller
from twin.errors import ConfigError
from twin.linearize import Linear, Stepper, linearize, state_scales
from twin.plant import Plant

#: The controllers whose law is linear at rest (a clamp not reached, no switching).
LINEAR_FORMS = ("pid", "p-ff", "pi-ad")
#: How close to the unit circle a pole counts as a neutral (structural) mode.
NEUTRAL = 1e-9

#: The controller's inputs, in the order Controller.update reads them.
INPUTS = ("x", "v", "a", "p_a", "p_b")


@dataclass(frozen=True)
class Loop:
    """The loop at one operating point (module doc); frequencies in Hz, margins as factors and
    degrees (inf: no crossing below the Nyquist frequency)."""

    A: np.ndarray            # the loop broken at u: L = C (zI - A)^-1 B
    B: np.ndarray
    C: np.ndarray
    period_s: float
    poles: np.ndarray        # closed-loop poles (z)
    gain_margin: float       # the factor on K that makes the loop cross -1 (upwards)
    lower_gain_margin: float     # a conditionally stable loop's factor downwards (0: none)
    phase_margin_deg: float      # the smallest over every gain crossing
    crossover_Hz: float
    bandwidth_Hz: float

    @property
    def stable(self) -> bool:
        """Every closed-loop pole inside the unit circle, or on it within NEUTRAL (the
        structural integrators neither input nor output sees: the leak-free plant's common
        pressure level, a disabled integral)."""
        return bool(np.max(np.abs(self.poles)) <= 1.0 + NEUTRAL)

    @property
    def largest_pole(self) -> float:
        """The largest closed-loop |z| other than the neutral modes (|z| within NEUTRAL of 1)."""
        r = np.abs(self.poles)
        rest = r[np.abs(r - 1.0) > NEUTRAL]
        return float(rest.max()) if rest.size else 1.0

    def L(self, freqs_Hz: Any) -> np.ndarray:
        n = self.A.shape[0]
        out = np.empty(len(freqs_Hz), dtype=complex)
        for i, f in enumerate(np.asarray(freqs_Hz, dtype=float)):
            z = np.exp(2j * math.pi * f * self.period_s)
            out[i] = (self.C @ np.linalg.solve(z * np.eye(n) - self.A, self.B))[0, 0]
        return out


def _outputs_of_controller(plant: Plant, lin: Linear) -> np.ndarray:
    """C_y: the rows of (x, x', x'', p_A, p_B) in the plant's linear state; x'' by central
    differences of ``Plant.outputs`` over the states."""
    stepper = Stepper(plant, lin.load_N, lin.point.n_cmd)
    n = len(lin.states)
    h = state_scales(stepper)
    rows = np.zeros((len(INPUTS), n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h[j]
        stepper.restore(e)
        up = plant.outputs(lin.load_N)
        stepper.restore(-e)
        down = plant.outputs(lin.load_N)
        rows[:, j] = (np.array(up) - np.array(down)) / (2.0 * h[j])
    stepper.restore(np.zeros(n))
    return rows


def _controller_model(controller: CompiledController, y0: np.ndarray,
                      ref: tuple[float, float, float, float]
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A_c, B_c, C_c, D_c) of a compiled controller's law at y0 with the reference ref."""
    st0 = np.array(controller._st, copy=True)
    sig0 = np.array(controller._sig, copy=True)

    def call(st: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
        controller._st[:] = st
        controller._sig[:] = sig0
        u = controller.update(0.0, tuple(float(v) for v in y), ref)
        return u, np.array(controller._st, copy=True)

    m, k = len(st0), len(y0)
    size_y = np.array([0.4, 0.1, 10.0, 1e7, 1e7]) * 1e-6
    size_c = np.maximum(np.abs(st0), 1e-3) * 1e-6
    a_c, b_c = np.zeros((m, m)), np.zeros((m, k))
    c_c, d_c = np.zeros((1, m)), np.zeros((1, k))
    for j in range(m):
        e = np.zeros(m)
        e[j] = size_c[j]
        (u1, s1), (u2, s2) = call(st0 + e, y0), call(st0 - e, y0)
        a_c[:, j], c_c[0, j] = (s1 - s2) / (2 * e[j]), (u1 - u2) / (2 * e[j])
    for j in range(k):
        e = np.zeros(k)
        e[j] = size_y[j]
        (u1, s1), (u2, s2) = call(st0, y0 + e), call(st0, y0 - e)
        b_c[:, j], d_c[0, j] = (s1 - s2) / (2 * e[j]), (u1 - u2) / (2 * e[j])
    call(st0, y0)
    controller._st[:] = st0
    return a_c, b_c, c_c, d_c


@dataclass(frozen=True)
class PlantPart:
    """The plant's side of a loop at one operating point, over one control period (module doc):
    s+ = a_n s + b_n u, y = c_y s; y0 the outputs there."""

    lin: Linear
    a_n: np.ndarray
    b_n: np.ndarray
    c_y: np.ndarray
    y0: np.ndarray
    steps: int


def plant_part(plant: Plant, x0_m: float, load_N: float = 0.0,
               period_s: float | None = None) -> PlantPart:
    """The plant at rest at x0_m under load_N, held over the control period (a multiple of dt);
    the plant is left at the point."""
    lin = linearize(plant, x0_m, load_N)
    period = plant.dt if period_s is None else period_s
    steps = max(1, round(period / plant.dt))
    a_n = np.linalg.matrix_power(lin.A, steps)
    b_n = sum((np.linalg.matrix_power(lin.A, i) @ lin.B for i in range(steps)),
              np.zeros_like(lin.B))
    c_y = _outputs_of_controller(plant, lin)
    return PlantPart(lin, a_n, b_n, c_y, np.array(plant.outputs(load_N), dtype=float), steps)


def controller_part(plant: Plant, controller: Controller, part: PlantPart
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A_c, B_c, C_c, D_c): the controller's law linearised at the point of ``part``."""
    if not isinstance(controller, CompiledController) or controller.name not in LINEAR_FORMS:
        raise ConfigError(f"controller: got {controller.name!r}; allowed: a controller with a "
                          f"linear form ({', '.join(LINEAR_FORMS)}; ABSMC switches on sgn(s) "
                          "and adapts, so it has none)")
    controller.reset(plant, part.steps * plant.dt)
    ref = (part.lin.x0_m, 0.0, 0.0, 0.0)
    for _ in range(3):          # its first updates start its filters at the operating point
        controller.update(0.0, tuple(part.y0.tolist()), ref)
    return _controller_model(controller, part.y0, ref)


def closed_loop(part: PlantPart, ctl: tuple[np.ndarray, ...], g: float = 1.0) -> np.ndarray:
    """The closed loop's state matrix, the controller's output scaled by g."""
    a_c, b_c, c_c, d_c = ctl
    a_n, b_n, c_y = part.a_n, part.b_n, part.c_y
    return np.block([[a_n + g * b_n @ d_c @ c_y, g * b_n @ c_c], [b_c @ c_y, a_c]])


#: Poles this close to z = 1 are the structural neutral modes (the position's and an
#: integral's at low gain, the leak-free common pressure level), whose |z| the differences
#: put at 1 +- 1e-9; a margin is where another pole leaves the unit circle.
AT_ONE = 1e-6


def stable_at(part: PlantPart, ctl: tuple[np.ndarray, ...], g: float) -> bool:
    """Every closed-loop pole but those within AT_ONE of z = 1 inside the unit circle (or
    within NEUTRAL of it) at gain g."""
    z = np.linalg.eigvals(closed_loop(part, ctl, g))
    rest = np.abs(z[np.abs(z - 1.0) > AT_ONE])
    return bool(rest.size == 0 or np.max(rest) <= 1.0 + NEUTRAL)


class TwinMargins:
    """The design procedures' linear model (twin.control.tuning.Margins) as the twin itself
    linearised (twin/linearize.py): any fidelity, circuit option and mechanism, at rest under
    no load, at the control period ``period_s`` (default: every physics step). The gain margin
    is the smallest factor g > 1 on the controller's output at which a closed-loop pole leaves
    the unit circle (a log grid, then bisection to 1e-6), as the analytic model's."""

    #: The positions over the stroke at which the worst margin is sought (the ends, where the
    #: piston rests on a stop, left out).
    FRACTIONS = tuple(i / 20.0 for i in range(1, 20))

    def __init__(self, params: Any, fidelity: str, dt: float = 1e-4,
                 period_s: float | None = None) -> None:
        self.plant = Plant(params, fidelity, dt)
        self.period_s = period_s
        self.stroke = params.cylinder.stroke_m
        self._parts: dict[float, PlantPart] = {}

    def part(self, x0: float) -> PlantPart:
        if x0 not in self._parts:
            self._parts[x0] = plant_part(self.plant, x0, 0.0, self.period_s)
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

        from twin.linearize import hydraulic_mode

        def f_n(x: float) -> float:
            return hydraulic_mode(self.part(float(x)).lin).frequency_Hz
        xs = [f * self.stroke for f in self.FRACTIONS]
        i = int(np.argmin([f_n(x) for x in xs]))
        lo, hi = xs[max(i - 1, 0)], xs[min(i + 1, len(xs) - 1)]
        res = minimize_scalar(f_n, bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-4 * self.stroke})
        return float(res.x)


def loop(plant: Plant, controller: Controller, x0_m: float, load_N: float = 0.0,
         period_s: float | None = None) -> Loop:
    """The loop of ``controller`` (a compiled controller: ``Controller.update`` with its state
    arrays) around the plant at rest at x0_m under load_N (module doc)."""
    part = plant_part(plant, x0_m, load_N, period_s)
    a_c, b_c, c_c, d_c = controller_part(plant, controller, part)
    a_n, b_n, c_y, steps = part.a_n, part.b_n, part.c_y, part.steps
    n, m = a_n.shape[0], a_c.shape[0]
    # the loop broken at u: w -> plant -> controller -> -u
    A = np.block([[a_n, np.zeros((n, m))], [b_c @ c_y, a_c]])
    B = np.vstack([b_n, np.zeros((m, 1))])
    C = -np.hstack([d_c @ c_y, c_c])
    poles = np.linalg.eigvals(closed_loop(part, (a_c, b_c, c_c, d_c)))
    t = steps * plant.dt
    proto = Loop(A, B, C, t, poles, math.inf, 0.0, math.inf, math.nan, math.nan)
    nyquist = 0.5 / t * 0.999
    freqs = np.geomspace(0.01, nyquist, 4000)
    for z in np.concatenate([np.linalg.eigvals(A), poles]):   # resolve every sharp resonance
        if abs(z) > 1e-12 and z.imag > 0.0:
            s = np.log(z) / t
            f0, width = abs(s.imag) / (2.0 * math.pi), max(abs(s.real) / (2.0 * math.pi), 1e-6)
            freqs = np.concatenate([freqs, f0 + width * np.linspace(-20.0, 20.0, 201)])
    freqs = np.unique(freqs[(freqs > 0.0) & (freqs < nyquist)])
    ell = proto.L(freqs)
    mag, phase = np.abs(ell), np.unwrap(np.angle(ell))
    gm, gm_low, pm, fc, bw = math.inf, 0.0, math.inf, math.nan, math.nan
    down = np.nonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))[0]
    if down.size:
        fc = float(freqs[int(down[0])])
    for i in np.nonzero((mag[:-1] >= 1.0) != (mag[1:] >= 1.0))[0]:   # every gain crossing
        margin = (math.degrees(phase[i]) + 180.0) % 360.0
        pm = min(pm, margin if margin <= 180.0 else margin - 360.0, key=abs)
    cross = np.nonzero(np.diff(np.floor((phase + math.pi) / (2 * math.pi))) != 0)[0]
    for i in cross:                                  # every phase crossing of -180 deg
        if 0.0 < mag[i] < 1.0:
            gm = min(gm, float(1.0 / mag[i]))
        elif mag[i] >= 1.0:
            gm_low = max(gm_low, float(1.0 / mag[i]))
    tee = np.abs(ell / (1.0 + ell))
    low = np.nonzero(tee < tee[0] / math.sqrt(2.0))[0]
    if low.size:
        bw = float(freqs[int(low[0])])
    return Loop(A, B, C, t, poles, gm, gm_low, pm, fc, bw)


def report(plant: Plant, controller: Controller, positions_m: Any, load_N: float = 0.0) -> str:
    """The loop table of ``ddh-twin analyze frequency --controller``: per position."""
    lines = [f"\nloop of {controller.name} (broken at the speed command, ideal sensing):",
             f"{'x [mm]':>8s} {'stable':>7s} {'gain margin':>12s} {'phase margin':>13s} "
             f"{'crossover [Hz]':>15s} {'bandwidth [Hz]':>15s} {'max |pole|':>11s}",
             "(max |pole|: the largest closed-loop |z| but the neutral modes at 1)"]
    for x in positions_m:
        lp = loop(plant, controller, float(x), load_N)
        gm = f"{lp.gain_margin:.3g}" + (f" (>{lp.lower_gain_margin:.2g})"
                                         if lp.lower_gain_margin > 0.0 else "")
        lines.append(f"{x * 1e3:8.1f} {'yes' if lp.stable else 'NO':>7s} {gm:>12s} "
                     f"{lp.phase_margin_deg:12.1f}° {lp.crossover_Hz:15.3g} "
                     f"{lp.bandwidth_Hz:15.3g} {lp.largest_pole:11.7f}")
    return "\n".join(lines)


def command(args: Any) -> str:
    """``ddh-twin analyze frequency SCENARIO``: the CLI's arguments checked, the report."""
    from twin import linearize, scenario
    if args.cycles or args.json:
        raise ConfigError(f"{'--cycles' if args.cycles else '--json'}: only with analyze "
                          "energy")
    if args.controller not in (None, *LINEAR_FORMS):
        raise ConfigError(f"--controller: got {args.controller!r}; allowed with analyze "
                          f"frequency: {', '.join(LINEAR_FORMS)} (the kinds with a linear form)")
    scn = scenario.load(args.scenario, args.set)
    at = linearize.positions(args.at, scn.plant.cylinder.stroke_m)
    text = []
    if args.design:
        gains, note = design(scn, args.controller)
        scn = scenario.with_changes(scn, {"controller.kind": args.controller,
                                          **{f"controller.{k}": v for k, v in gains.items()}})
        text.append(note)
    text.append(analyze(scn, at, 0.0 if args.load is None else args.load, args.output or "x",
                        args.controller, args.tuned, args.png, args.rrd, keep=args.design))
    return "\n".join(text)


#: The baselines whose design procedure is closed-form on a linear model (pid's is a search
#: over simulated runs: scripts/tune_baselines.py).
DESIGNED = ("p-ff", "pi-ad")


def design(scn: Any, kind: str | None) -> tuple[dict[str, float], str]:
    """``--design``: ``kind``'s procedure (twin.control.tuning) on the scenario's nominal plant
    as the twin linearises it (:class:`TwinMargins`: its fidelity, circuit, dt and the
    controller's period). Returns the gains and a note with the --set line that runs them."""
    from twin.control import tuning
    if kind not in DESIGNED:
        raise ConfigError(f"--design: got --controller {kind}; allowed: {', '.join(DESIGNED)} "
                          "(pid's procedure is a search over simulated runs, "
                          "scripts/tune_baselines.py)")
    margins = TwinMargins(scn.nominal, scn.fidelity, scn.dt_s, scn.controller_period_s)
    gains = (tuning.design_pff if kind == "p-ff" else tuning.design_piad)(scn.nominal, margins)
    gains = {k: v for k, v in gains.items() if k != "tau_hp_s"}
    sets = " ".join(f"--set controller.{k}={v:.6g}" for k, v in gains.items())
    worst = margins.worst_margin(assembly_controller(scn, kind, gains))
    return gains, (f"{kind} designed by its procedure on the twin linearised ({scn.fidelity} "
                   f"fidelity): {sets}\n  worst gain margin over the stroke {worst[0]:.3f} at "
                   f"{worst[1] * 1e3:.0f} mm (the design's {tuning.GAIN_MARGIN:g})")


def assembly_controller(scn: Any, kind: str, gains: dict[str, float]) -> Controller:
    """The scenario's ``kind`` controller with these gains, built as a run builds it."""
    from twin import assembly, scenario
    return assembly.build_controller(scenario.with_changes(scn, {
        "controller.kind": kind, **{f"controller.{k}": v for k, v in gains.items()}}))


def analyze(scn: Any, positions_m: list[float], load_N: float, output: str,
            controller: str | None, tuned: bool, png: str | None, rrd: str | None = None,
            keep: bool = False) -> str:
    """``ddh-twin analyze frequency``: the plant's report, the loop of ``controller`` (a kind,
    with its tuned values when ``tuned``; the scenario's controller settings as they are when
    ``keep``), and Bode plots into ``png`` and the recording ``rrd``."""
    from pathlib import Path

    from twin import assembly, files, linearize, scenario
    for path, flag in ((png, "--png"), (rrd, "--rrd")):
        if path:
            files.check_writable(Path(path), flag)
    plant = Plant(scn.plant, scn.fidelity, scn.dt_s)
    text = [linearize.report(plant, positions_m, load_N, output)]
    loops = []
    if controller:
        if not keep:
            scn = scenario.with_changes(scn, {"controller.kind": controller,
                                              "controller.tuned": tuned})
        ctl = assembly.build_controller(scn)
        text.append(report(plant, ctl, positions_m, load_N))
        loops = [(f"{ctl.name} at {x * 1e3:.0f} mm", loop(plant, ctl, x, load_N))
                 for x in positions_m]
    lins = ([linearize.linearize(plant, x, load_N) for x in positions_m] if png or rrd
            else [])
    if png:
        linearize.bode_png(png, lins, output, loops)
        text.append(f"written to {png}")
    if rrd:
        from twin.record.bode import write_bode
        write_bode(rrd, linearize.bode_curves(lins, output, loops),
                   f"{scn.name}, {scn.fidelity} fidelity", output)
        text.append(f"recording written to {rrd}")
    return "\n".join(text)
