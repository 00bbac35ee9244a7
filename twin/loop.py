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


def loop(plant: Plant, controller: Controller, x0_m: float, load_N: float = 0.0,
         period_s: float | None = None) -> Loop:
    """The loop of ``controller`` (a compiled controller: ``Controller.update`` with its state
    arrays) around the plant at rest at x0_m under load_N (module doc)."""
    lin = linearize(plant, x0_m, load_N)
    period = plant.dt if period_s is None else period_s
    steps = max(1, round(period / plant.dt))
    a_n = np.linalg.matrix_power(lin.A, steps)
    b_n = sum((np.linalg.matrix_power(lin.A, i) @ lin.B for i in range(steps)),
              np.zeros_like(lin.B))
    c_y = _outputs_of_controller(plant, lin)
    if not isinstance(controller, CompiledController) or controller.name not in LINEAR_FORMS:
        raise ConfigError(f"controller: got {controller.name!r}; allowed: a controller with a "
                          f"linear form ({', '.join(LINEAR_FORMS)}; ABSMC switches on sgn(s) "
                          "and adapts, so it has none)")
    controller.reset(plant, steps * plant.dt)
    y0 = np.array(plant.outputs(load_N), dtype=float)
    ref = (x0_m, 0.0, 0.0, 0.0)
    for _ in range(3):          # its first updates start its filters at the operating point
        controller.update(0.0, tuple(y0.tolist()), ref)
    a_c, b_c, c_c, d_c = _controller_model(controller, y0, ref)
    n, m = a_n.shape[0], a_c.shape[0]
    # the loop broken at u: w -> plant -> controller -> -u
    A = np.block([[a_n, np.zeros((n, m))], [b_c @ c_y, a_c]])
    B = np.vstack([b_n, np.zeros((m, 1))])
    C = -np.hstack([d_c @ c_y, c_c])
    closed = np.block([[a_n + b_n @ d_c @ c_y, b_n @ c_c], [b_c @ c_y, a_c]])
    poles = np.linalg.eigvals(closed)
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
    return analyze(scn, at, 0.0 if args.load is None else args.load, args.output or "x",
                   args.controller, args.tuned, args.png)


def analyze(scn: Any, positions_m: list[float], load_N: float, output: str,
            controller: str | None, tuned: bool, png: str | None) -> str:
    """``ddh-twin analyze frequency``: the plant's report, the loop of ``controller`` (a kind,
    with its tuned values when ``tuned``), and Bode plots into ``png``."""
    from pathlib import Path

    from twin import assembly, files, linearize, scenario
    if png:
        files.check_writable(Path(png), "--png")
    plant = Plant(scn.plant, scn.fidelity, scn.dt_s)
    text = [linearize.report(plant, positions_m, load_N, output)]
    loops = []
    if controller:
        scn = scenario.with_changes(scn, {"controller.kind": controller,
                                          "controller.tuned": tuned})
        ctl = assembly.build_controller(scn)
        text.append(report(plant, ctl, positions_m, load_N))
        loops = [(f"{ctl.name} at {x * 1e3:.0f} mm", loop(plant, ctl, x, load_N))
                 for x in positions_m]
    if png:
        linearize.bode_png(png, [linearize.linearize(plant, x, load_N) for x in positions_m],
                           output, loops)
        text.append(f"written to {png}")
    return "\n".join(text)
