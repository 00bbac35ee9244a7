"""A simulated frequency-response analysis of the nonlinear twin, as a lab does it: the check
of the linearised model (twin/analysis/linearize.py) against the twin itself
(tests/analysis/test_linearize.py,
docs/verification.md)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin.analysis.linearize import OUTPUTS, trim
from twin.core.errors import ConfigError
from twin.physics.plant import Plant


class _RampedSine:
    """offset + a sin(2 pi f t), its amplitude ramped up over ``ramp_s`` by a C1 smoothstep (a
    slow ramp leaves the lightly damped resonance almost unrung, as a lab FRA starts)."""

    def __init__(self, amplitude: float, f_Hz: float, ramp_s: float, offset: float) -> None:
        self.a, self.w, self.t_ramp, self.offset = amplitude, 2.0 * math.pi * f_Hz, ramp_s, offset

    def sample(self, times: Any) -> np.ndarray:
        t = np.asarray(times, dtype=float)
        r = np.clip(t / self.t_ramp, 0.0, 1.0)
        y: np.ndarray = self.offset + self.a * r * r * (3.0 - 2.0 * r) * np.sin(self.w * t)
        return y

    def __call__(self, t: float) -> float:
        return float(self.sample(np.array([t]))[0])


def response(plant: Plant, x0_m: float, f_Hz: float, *, load_N: float = 0.0,
                       amplitude_rev_per_s: float = 0.2, output: str = "x",
                       ramp_s: float = 0.5, settle_s: float = 0.1, window_s: float = 0.2
                       ) -> complex:
    """A frequency-response analysis of the nonlinear twin, as a lab does it: the motor speed
    command n_trim + a sin(2 pi f t) from rest at x0_m (the point of :func:`trim`),
    ramped in over max(ramp_s, 3 periods), then
    max(settle_s, 3 periods) to settle, then the output's component at f over the whole periods
    of max(window_s, 4 periods) (least squares on cos, sin, an offset and a drift), divided by
    the command's: H(f) in SI units per rev/s."""
    from twin.control.open_loop import OpenLoop
    from twin.physics.signals import Constant
    from twin.simulation.runner import simulate

    if output not in OUTPUTS:
        raise ConfigError(f"output: got {output!r}; allowed: {', '.join(OUTPUTS)}")
    if not (f_Hz > 0.0 and f_Hz < 0.5 / plant.dt):
        raise ConfigError(f"frequency: got {f_Hz:g} Hz; allowed: 0 < f < {0.5 / plant.dt:g} Hz "
                          "(the physics step's Nyquist frequency)")
    period = 1.0 / f_Hz
    ramp = max(ramp_s, 3.0 * period)
    periods = math.ceil(max(window_s, 4.0 * period) / period)
    total = ramp + max(settle_s, 3.0 * period) + periods * period
    dt = plant.dt
    n_steps = math.ceil(total / dt)
    op = trim(plant, x0_m, load_N)                            # where linearize() starts
    result = simulate(plant, OpenLoop(_RampedSine(amplitude_rev_per_s, f_Hz, ramp, op.n_cmd)),
                      Constant(load_N), n_steps * dt, x0=x0_m, p_a0=op.p_a, p_b0=op.p_b)
    t = result.t
    if output == "p_l":
        y = result["p_a"] - plant.circuit.area_b / plant.circuit.area_a * result["p_b"]
    else:
        y = result[output]
    k0 = n_steps - round(periods * period / dt)
    tw, yw = t[k0:], y[k0:]
    w = 2.0 * math.pi * f_Hz
    basis = np.column_stack([np.cos(w * tw), np.sin(w * tw), np.ones_like(tw), tw - tw[0]])
    (alpha, beta, _, _), *_ = np.linalg.lstsq(basis, yw, rcond=None)
    return complex(alpha, -beta) / complex(0.0, -amplitude_rev_per_s)
