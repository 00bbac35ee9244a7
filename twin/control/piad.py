"""PI position control with velocity feed-forward and active damping from the chamber pressures.

    e   = y_d - x
    p_L = p_A - (A_B/A_A) p_B                       load pressure (hydraulic force / A_A)
    w'  = (p_L - w) / tau                           so p_L - w is p_L through a high-pass
    n   = K_ff y_d' + Kp e + Ki z - K_L (p_L - w),  z' = e (frozen while n is limited)

The pressure feedback is the active damping of pump-controlled cylinders (the Aalborg line of
work on pump-controlled and DDH cylinder drives: PI position loop plus high-pass filtered
load-pressure feedback): fed back to the pump speed, a pressure acts like a leakage across the
cylinder and damps the almost undamped hydraulic mode (zeta = 0.001 from B alone); the high-pass
keeps it from softening the axis against a steady load. K_ff = A_A/(D_A eta_A) as in p-ff
(``feedforward = false`` drops it).

Gains (``tuned_gains("pi-ad")``, ``scripts/tune_baselines.py pi-ad``), at the position of the
lowest hydraulic eigenfrequency x*: K_L maximises the damping ratio of the hydraulic mode with
the position loop open; Kp is the largest for which the whole controller output may be doubled
(6 dB gain margin) at x*, then confirmed at every position of the stroke; Ki = Kp w_c / 5 with the
position-loop crossover w_c = Kp D_A eta_A / A_A (the PI corner a factor 5 below crossover).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.control.base import (
    BaselineConfig,
    Channel,
    CompiledController,
    Layout,
    command_channel,
    gain,
    limit_and_integrate,
    velocity_feedforward_rev_per_m,
)
from twin.control.linear import LinearController
from twin.core.config import Tunable, flag, num
from twin.core.jit import njit
from twin.physics.params import PlantParams

CHANNELS = (
    Channel("piad_error", "m", "pi-ad", "error"),
    Channel("piad_integral", "m*s", "pi-ad", "integral"),
    Channel("p_load_hp", "Pa", "pi-ad", "HP(p_L)"),
    Channel("n_ff", "rev/s", "pi-ad", "n_ff"), command_channel())
LAYOUT = Layout(params=("kp", "ki", "kpl", "tau", "kff", "alpha", "dt", "n_max"),
                state=("z", "w", "started"), channels=CHANNELS)
P, S, G = LAYOUT.p, LAYOUT.s, LAYOUT.g


@njit
def piad_law(p: Any, st: Any, iv: Any, i: int, t: float, x: float, v: float, a: float,
             p_a: float, p_b: float, yd: float, yd1: float, yd2: float, yd3: float) -> float:
    """PI + feed-forward + high-passed load-pressure feedback (module doc), one update (arrays
    as LAYOUT; alpha = A_B/A_A). The high-pass starts at the first load pressure."""
    kp, ki, kpl, tau = p[P.kp], p[P.ki], p[P.kpl], p[P.tau]
    kff, alpha, dt, lim = p[P.kff], p[P.alpha], p[P.dt], p[P.n_max]
    e = yd - x
    p_l = p_a - alpha * p_b
    if st[S.started] == 0.0:
        st[S.w] = p_l
        st[S.started] = 1.0
    hp = p_l - st[S.w]
    st[S.w] += dt * hp / tau
    n_ff = kff * yd1
    u_free = n_ff + kp * e + ki * st[S.z] - kpl * hp
    u, st[S.z] = limit_and_integrate(u_free, e, st[S.z], dt, lim)
    iv[G.piad_error] = e
    iv[G.piad_integral] = st[S.z]
    iv[G.p_load_hp] = hp
    iv[G.n_ff] = n_ff
    iv[G.u] = u
    return float(u)


@dataclass(frozen=True, kw_only=True)
class PIADConfig(BaselineConfig):
    kind = "pi-ad"
    colour = (60, 190, 90)
    structural = ("feedforward",)
    kpl: float | None = gain("rev/s per Pa", "load-pressure feedback gain K_L",
                             Tunable(1e-9, 1e-3, "log"))
    tau_hp_s: float | None = num(None, "s", "high-pass time constant", 0.0, math.inf,
                                 optional=True, tune=Tunable(1e-3, 10.0, "log"))
    feedforward: bool = flag(True, "100 % velocity feed-forward")

    def build(self, nominal: PlantParams) -> PIAD:
        return PIAD(self.resolve(nominal), nominal)


class PIAD(CompiledController):
    name = "pi-ad"
    channels = CHANNELS
    layout, law = LAYOUT, piad_law
    reference_derivatives = 1

    def __init__(self, config: PIADConfig, nominal: PlantParams | None = None) -> None:
        nominal = nominal if nominal is not None else PlantParams()
        self.config = config
        self.kp, self.ki, self.kpl, self.tau = config.gains("kp", "ki", "kpl", "tau_hp_s")
        self.kff = velocity_feedforward_rev_per_m(nominal) if config.feedforward else 0.0
        self.alpha = nominal.cylinder.area_b_m2 / nominal.cylinder.area_a_m2
        self.limit = config.limit_rev_per_s
        self._setup(kp=self.kp, ki=self.ki, kpl=self.kpl, tau=self.tau, kff=self.kff,
                    alpha=self.alpha, dt=0.0, n_max=self.limit)

    def linear(self) -> LinearController:
        """Feedback part for :mod:`twin.control.linear`: states (z, w), e = -x."""
        al, tau = self.alpha, self.tau
        return LinearController(
            a=np.array([[0.0, 0.0], [0.0, -1.0 / tau]]),
            b=np.array([[-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0 / tau, -al / tau]]),
            c=np.array([self.ki, self.kpl]),
            d=np.array([-self.kp, 0.0, -self.kpl, self.kpl * al]))
