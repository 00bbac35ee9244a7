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

import numpy as np

from twin.config import flag, num
from twin.control.base import (
    BaselineConfig,
    Channel,
    command_channel,
    gain,
    limit_and_integrate,
    velocity_feedforward_rev_per_m,
)
from twin.control.linear import LinearController
from twin.params import PlantParams


@dataclass(frozen=True, kw_only=True)
class PIADConfig(BaselineConfig):
    kind = "pi-ad"
    kpl: float | None = gain("rev/s per Pa", "load-pressure feedback gain K_L")
    tau_hp_s: float | None = num(None, "s", "high-pass time constant", 0.0, math.inf,
                                 optional=True)
    feedforward: bool = flag(True, "100 % velocity feed-forward")

    def build(self, nominal: PlantParams) -> PIAD:
        return PIAD(self.resolve(nominal), nominal)


class PIAD:
    name = "pi-ad"
    channels = (
        Channel("piad_error", "m", "pi-ad", "error"),
        Channel("piad_integral", "m*s", "pi-ad", "integral"),
        Channel("p_load_hp", "Pa", "pi-ad", "high-passed load pressure"),
        Channel("n_ff", "rev/s", "pi-ad", "feed-forward n_ff"), command_channel())

    def __init__(self, config: PIADConfig, nominal: PlantParams | None = None) -> None:
        nominal = nominal if nominal is not None else PlantParams()
        self.config = config
        self.kp, self.ki, self.kpl, self.tau = config.gains("kp", "ki", "kpl", "tau_hp_s")
        self.kff = velocity_feedforward_rev_per_m(nominal) if config.feedforward else 0.0
        self.alpha = nominal.cylinder.area_b_m2 / nominal.cylinder.area_a_m2
        self.limit = config.limit_rev_per_s

    def reset(self, plant: object, period_s: float) -> None:
        self.period_s = period_s
        self.z = 0.0
        self.w: float | None = None
        self.signals = (0.0,) * len(self.channels)

    def update(self, t: float, y: tuple[float, ...],
               ref: tuple[float, float, float, float] | None) -> float:
        e = ref[0] - y[0]  # type: ignore[index]
        p_l = y[3] - self.alpha * y[4]
        if self.w is None:
            self.w = p_l
        hp = p_l - self.w
        self.w += self.period_s * hp / self.tau
        n_ff = self.kff * ref[1]  # type: ignore[index]
        u_free = n_ff + self.kp * e + self.ki * self.z - self.kpl * hp
        u, self.z = limit_and_integrate(u_free, e, self.z, self.period_s, self.limit)
        self.signals = (e, self.z, hp, n_ff, u)
        return u

    def linear(self) -> LinearController:
        """Feedback part for :mod:`twin.control.linear`: states (z, w), e = -x."""
        al, tau = self.alpha, self.tau
        return LinearController(
            a=np.array([[0.0, 0.0], [0.0, -1.0 / tau]]),
            b=np.array([[-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0 / tau, -al / tau]]),
            c=np.array([self.ki, self.kpl]),
            d=np.array([-self.kp, 0.0, -self.kpl, self.kpl * al]))
