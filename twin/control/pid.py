"""Position-only PID baseline: motor speed from the position error, filtered D, anti-windup.

    e = y_d - x
    n = Kp e + Ki z + Kd e_f',    e_f' = (e - w)/T_f,  w' = (e - w)/T_f     (first-order filter)
    z' = e, frozen while n sits at the speed limit and e would drive it further (anti-windup)

It uses no reference derivative: this is the "PID" the paper most likely compared against, kept
as one row of the comparison. Gains: the paper gives none; the committed ones
(``tuned_gains("pid")``) come from ``scripts/tune_baselines.py pid``: a global search
(differential evolution over log10 Kp, Ki, Kd) minimising the RMS error of the undisturbed simple
sine, subject to a 6 dB gain margin over the whole stroke (:mod:`twin.control.linear`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.config import num
from twin.control.base import (
    BaselineConfig,
    Channel,
    command_channel,
    gain,
    limit_and_integrate,
)
from twin.control.linear import LinearController
from twin.params import PlantParams


@dataclass(frozen=True, kw_only=True)
class PIDConfig(BaselineConfig):
    kind = "pid"
    kd: float | None = gain("rev per m", "derivative gain")
    tf_s: float | None = num(None, "s", "derivative filter time constant", 0.0, math.inf,
                             optional=True)

    def build(self, nominal: PlantParams) -> PID:
        return PID(self.resolve(nominal))


class PID:
    name = "pid"
    channels = (
        Channel("pid_error", "m", "pid", "error"),
        Channel("pid_integral", "m*s", "pid", "integral"),
        Channel("pid_derivative", "m/s", "pid", "derivative"), command_channel())

    def __init__(self, config: PIDConfig) -> None:
        self.config = config
        self.kp, self.ki, self.kd, self.tf = config.gains("kp", "ki", "kd", "tf_s")
        self.limit = config.limit_rev_per_s

    def reset(self, plant: object, period_s: float) -> None:
        self.period_s = period_s
        self.z = 0.0
        self.w: float | None = None
        self.signals = (0.0, 0.0, 0.0, 0.0)

    def update(self, t: float, y: tuple[float, ...],
               ref: tuple[float, float, float, float] | None) -> float:
        e = ref[0] - y[0]  # type: ignore[index]
        if self.w is None:
            self.w = e
        de = (e - self.w) / self.tf
        self.w += self.period_s * de
        u_free = self.kp * e + self.ki * self.z + self.kd * de
        u, self.z = limit_and_integrate(u_free, e, self.z, self.period_s, self.limit)
        self.signals = (e, self.z, de, u)
        return u

    def linear(self) -> LinearController:
        """Feedback part for :mod:`twin.control.linear`: states (z, w), e = -x."""
        kp, ki, kd, tf = self.kp, self.ki, self.kd, self.tf
        return LinearController(
            a=np.array([[0.0, 0.0], [0.0, -1.0 / tf]]),
            b=np.array([[-1.0, 0.0, 0.0, 0.0], [-1.0 / tf, 0.0, 0.0, 0.0]]),
            c=np.array([ki, -kd / tf]),
            d=np.array([-kp - kd / tf, 0.0, 0.0, 0.0]))
