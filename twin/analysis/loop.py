"""A controller's loop around the linearised twin: L(z), S, T, gain and phase margins,
bandwidth, closed-loop poles. The controller is linearised the way the plant is
(twin/analysis/linearize.py): by central differences of its own compiled law
(``Controller.update``), at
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
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.analysis.linearize import Linear, Stepper, linearize, state_scales
from twin.control.base import CompiledController, Controller
from twin.core.errors import ConfigError
from twin.physics.plant import Plant

#: The controllers whose law is linear at rest (a clamp not reached, no switching).
LINEAR_FORMS = ("pid", "p-ff", "pi-ad", "adrc")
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
        """Every closed-loop pole inside the unit circle (within NEUTRAL) but the structural
        neutral modes within AT_ONE of z = 1 (integrators neither input nor output sees: the
        leak-free plant's common pressure level, a disabled integral, which the differences
        put at 1 +- 1e-9; more with a sensor model's filters)."""
        return self.largest_pole <= 1.0 + NEUTRAL

    @property
    def largest_pole(self) -> float:
        """The largest closed-loop |z| other than the neutral modes (within AT_ONE of z = 1)."""
        rest = np.abs(self.poles[np.abs(self.poles - 1.0) > AT_ONE])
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
    sig0 = np.array(controller._iv, copy=True)

    def call(st: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
        controller._st[:] = st
        controller._iv[:] = sig0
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
               period_s: float | None = None, sensor: Any = None) -> PlantPart:
    """The plant at rest at x0_m under load_N, held over the control period (a multiple of dt),
    and seen through ``sensor`` (a twin.physics.sensing.Sensor; None or ideal: the true outputs);
    the plant is left at the point."""
    lin = linearize(plant, x0_m, load_N)
    period = plant.dt if period_s is None else period_s
    steps = max(1, round(period / plant.dt))
    a_n = np.linalg.matrix_power(lin.A, steps)
    b_n = sum((np.linalg.matrix_power(lin.A, i) @ lin.B for i in range(steps)),
              np.zeros_like(lin.B))
    c_y = _outputs_of_controller(plant, lin)
    y0 = np.array(plant.outputs(load_N), dtype=float)
    if sensor is not None and not sensor.ideal:
        a_n, b_n, c_y = _seen(a_n, b_n, c_y, sensor, y0, steps * plant.dt)
    return PlantPart(lin, a_n, b_n, c_y, y0, steps)


def _seen(a_n: np.ndarray, b_n: np.ndarray, c_y: np.ndarray, sensor: Any, y0: np.ndarray,
          period_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plant as the controller sees it through the sensor model (twin.physics.sensing.sense,
    noise and the encoder's quantisation off: a small-signal model): the law's filter and
    observer states linearised by central differences at the rest point, then its delay as a
    shift register of d samples. States (plant, sensor, delay line); output the measured y."""
    from twin.physics.sensing import N_SENSOR_STATE, sense
    sensor.reset(tuple(y0.tolist()), period_s)
    sp = np.array(sensor.sp, copy=True)
    d = int(sp[15])
    sp[0] = sp[1] = sp[2] = sp[15] = 0.0           # noise, quantisation and delay off
    keep = [0, 1] + ([2, 3, 4, 5] if sp[4] > 0.5 else [])   # p filters (+ the observer)
    s0 = np.array(sensor.ss[:N_SENSOR_STATE], copy=True)

    def law(s: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ss = s0.copy()
        ss[keep] = s
        out = sense(sp, ss, 0.0, 0.0, 0.0, *(float(v) for v in y))
        return ss[keep].copy(), np.array(out, dtype=float)
    size_s = 1e-6 * np.maximum(np.abs(s0[keep]), 1.0)
    size_y = 1e-6 * np.array([0.4, 0.1, 10.0, 1e7, 1e7])
    ns, ny = len(keep), 5
    a_s, b_s = np.zeros((ns, ns)), np.zeros((ns, ny))
    c_s, d_s = np.zeros((ny, ns)), np.zeros((ny, ny))
    for j in range(ns):
        e = np.zeros(ns)
        e[j] = size_s[j]
        (s1, o1), (s2, o2) = law(s0[keep] + e, y0), law(s0[keep] - e, y0)
        a_s[:, j], c_s[:, j] = (s1 - s2) / (2 * e[j]), (o1 - o2) / (2 * e[j])
    for j in range(ny):
        e = np.zeros(ny)
        e[j] = size_y[j]
        (s1, o1), (s2, o2) = law(s0[keep], y0 + e), law(s0[keep], y0 - e)
        b_s[:, j], d_s[:, j] = (s1 - s2) / (2 * e[j]), (o1 - o2) / (2 * e[j])
    n, nq = a_n.shape[0], ns + ny * d
    a_q = np.zeros((nq, nq))            # the sensor's states, then the delay line (newest first)
    b_q = np.zeros((nq, ny))
    a_q[:ns, :ns], b_q[:ns] = a_s, b_s
    if d:
        a_q[ns:ns + ny, :ns], b_q[ns:ns + ny] = c_s, d_s          # today's output goes in
        for k in range(1, d):
            a_q[ns + ny * k:ns + ny * (k + 1), ns + ny * (k - 1):ns + ny * k] = np.eye(ny)
        h, jy = np.zeros((ny, nq)), np.zeros((ny, ny))
        h[:, ns + ny * (d - 1):] = np.eye(ny)                     # the oldest comes out
    else:
        h, jy = np.hstack([c_s, np.zeros((ny, nq - ns))]), d_s
    a = np.block([[a_n, np.zeros((n, nq))], [b_q @ c_y, a_q]])
    b = np.vstack([b_n, np.zeros((nq, b_n.shape[1]))])
    c = np.hstack([jy @ c_y, h])
    return a, b, c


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


def sampled_state_matrix(part: PlantPart, ctl: tuple[np.ndarray, ...], g: float = 1.0
                         ) -> np.ndarray:
    """The sampled closed loop's state matrix (the plant part discretised over a control period
    + the controller), the controller's output scaled by g."""
    a_c, b_c, c_c, d_c = ctl
    a_n, b_n, c_y = part.a_n, part.b_n, part.c_y
    return np.block([[a_n + g * b_n @ d_c @ c_y, g * b_n @ c_c], [b_c @ c_y, a_c]])


#: Poles this close to z = 1 are the structural neutral modes (the position's and an
#: integral's at low gain, the leak-free common pressure level), whose |z| the differences
#: put at 1 +- 1e-9; a margin is where another pole leaves the unit circle.
AT_ONE = 1e-6


def largest_pole(part: PlantPart, ctl: tuple[np.ndarray, ...], g: float = 1.0) -> float:
    """The largest closed-loop |z| but the neutral modes within AT_ONE of z = 1 (1.0 when no
    other pole is left) at gain g."""
    z = np.linalg.eigvals(sampled_state_matrix(part, ctl, g))
    rest = np.abs(z[np.abs(z - 1.0) > AT_ONE])
    return float(rest.max()) if rest.size else 1.0


def stable_at(part: PlantPart, ctl: tuple[np.ndarray, ...], g: float) -> bool:
    """Every closed-loop pole but those within AT_ONE of z = 1 inside the unit circle (or
    within NEUTRAL of it) at gain g."""
    return largest_pole(part, ctl, g) <= 1.0 + NEUTRAL


def loop(plant: Plant, controller: Controller, x0_m: float, load_N: float = 0.0,
         period_s: float | None = None, sensor: Any = None) -> Loop:
    """The loop of ``controller`` (a compiled controller: ``Controller.update`` with its state
    arrays) around the plant at rest at x0_m under load_N (module doc), seen through
    ``sensor`` (None: ideal sensing)."""
    part = plant_part(plant, x0_m, load_N, period_s, sensor)
    a_c, b_c, c_c, d_c = controller_part(plant, controller, part)
    a_n, b_n, c_y, steps = part.a_n, part.b_n, part.c_y, part.steps
    n, m = a_n.shape[0], a_c.shape[0]
    # the loop broken at u: w -> plant -> controller -> -u
    A = np.block([[a_n, np.zeros((n, m))], [b_c @ c_y, a_c]])
    B = np.vstack([b_n, np.zeros((m, 1))])
    C = -np.hstack([d_c @ c_y, c_c])
    poles = np.linalg.eigvals(sampled_state_matrix(part, (a_c, b_c, c_c, d_c)))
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


def report(name: str, sensing: str, positions_m: Any, loops: list[Loop]) -> str:
    """The loop table of ``ddh-twin analyze frequency --controller``: per position."""
    period = loops[0].period_s if loops else math.nan
    lines = [f"\nloop of {name} (broken at the speed command, {sensing} sensing, control "
             f"period {period * 1e3:g} ms):",
             f"{'x [mm]':>8s} {'stable':>7s} {'gain margin':>12s} {'phase margin':>13s} "
             f"{'crossover [Hz]':>15s} {'bandwidth [Hz]':>15s} {'max |pole|':>11s}",
             "(max |pole|: the largest closed-loop |z| but the neutral modes at 1)"]
    for x, lp in zip(positions_m, loops, strict=True):
        gm = f"{lp.gain_margin:.3g}" + (f" (>{lp.lower_gain_margin:.2g})"
                                         if lp.lower_gain_margin > 0.0 else "")
        lines.append(f"{x * 1e3:8.1f} {'yes' if lp.stable else 'NO':>7s} {gm:>12s} "
                     f"{lp.phase_margin_deg:12.1f}° {lp.crossover_Hz:15.3g} "
                     f"{lp.bandwidth_Hz:15.3g} {lp.largest_pole:11.7f}")
    return "\n".join(lines)


def analyze(scn: Any, positions_m: list[float], load_N: float, output: str,
            controller: str | None, tuned: bool, png: str | None,
            recordings: Sequence[tuple[str, Any]] = (),
            keep: bool = False, json_path: str | None = None, design_note: str | None = None
            ) -> str:
    """``ddh-twin analyze frequency``: the plant's report, the loop of ``controller`` (a kind,
    with its tuned values when ``tuned``; the scenario's controller settings as they are when
    ``keep``), Bode plots into ``png`` and the ``recordings`` ((path, None) a file, ("live",
    sink) a viewer), the data (as
    twin/analysis/frequency.py describes it) into ``json_path``."""
    from pathlib import Path

    from twin import scenario
    from twin.analysis import frequency
    from twin.core import files
    from twin.scenario import assembly
    for path, flag in ((png, "--png"), (json_path, "--json")):
        if path:
            files.check_writable(Path(path), flag)
    plant = assembly.build(scn, controller=False).plant
    data, lins = frequency.plant_data(plant, positions_m, load_N, output)
    data = {"scenario": scn.name, "fidelity": scn.fidelity, **data, "loop": None,
            "design": design_note}
    text = [frequency.report(data)]
    loops = []
    if controller:
        if not keep:
            scn = scenario.with_changes(scn, {"controller.kind": controller,
                                              "controller.tuned": tuned})
        ctl = assembly.build_controller(scn)
        sensor = assembly.build_sensor(scn)
        at = [loop(plant, ctl, x, load_N, scn.controller_period_s, sensor)
              for x in positions_m]
        text.append(report(ctl.name, scn.sensing.preset, positions_m, at))
        data["loop"] = {"controller": ctl.name, "sensing": scn.sensing.preset,
                        "period_s": at[0].period_s if at else None,
                        "rows": frequency.loop_rows(positions_m, at)}
        loops = [(f"{ctl.name} at {x * 1e3:.0f} mm", lp)
                 for x, lp in zip(positions_m, at, strict=True)]
    if png:
        frequency.bode_png(png, lins, output, loops)
        text.append(f"written to {png}")
    if json_path:
        files.dump_json(Path(json_path), data)
        text.append(f"written to {json_path}")
    for target, sink in recordings:
        from twin.record.bode import write_bode
        write_bode(target, frequency.bode_curves(lins, output, loops),
                   f"{scn.name}, {scn.fidelity} fidelity", output, sink=sink)
        if sink is None:
            text.append(f"recording written to {target}")
    return "\n".join(text)
