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
from typing import Any

import numpy as np

from twin.config import num
from twin.control.base import (
    BaselineConfig,
    Channel,
    CompiledController,
    command_channel,
    gain,
    kernel_function,
    limit_and_integrate,
)
from twin.control.linear import LinearController
from twin.jit import carray, njit
from twin.params import PlantParams


@njit
def pid_law(p: Any, st: Any, sig: Any, x: float, v: float, a: float, p_a: float, p_b: float,
            yd: float, yd1: float) -> float:
    """The PID of the module doc, one update. p = (Kp, Ki, Kd, T_f, dt, n_max); st = (z, w,
    started); sig = (e, z, e_f', u). The filter starts at the first error (no kick)."""
    kp, ki, kd, tf, dt, lim = p[0], p[1], p[2], p[3], p[4], p[5]
    e = yd - x
    if st[2] == 0.0:
        st[1] = e
        st[2] = 1.0
    de = (e - st[1]) / tf
    st[1] += dt * de
    u_free = kp * e + ki * st[0] + kd * de
    u, st[0] = limit_and_integrate(u_free, e, st[0], dt, lim)
    sig[0] = e
    sig[1] = st[0]
    sig[2] = de
    sig[3] = u
    return float(u)


def _pid_kernel(p: Any, st: Any, sig: Any, i: int, t: float, x: float, v: float, a: float,
                p_a: float, p_b: float, yd: float, yd1: float, yd2: float, yd3: float) -> float:
    return pid_law(carray(p, 6, np.float64), carray(st, 3, np.float64),  # type: ignore[no-any-return]
                   carray(sig, 4, np.float64), x, v, a, p_a, p_b, yd, yd1)


PID_KERNEL = kernel_function(_pid_kernel)


@dataclass(frozen=True, kw_only=True)
class PIDConfig(BaselineConfig):
    kind = "pid"
    kd: float | None = gain("rev per m", "derivative gain")
    tf_s: float | None = num(None, "s", "derivative filter time constant", 0.0, math.inf,
                             optional=True)

    def build(self, nominal: PlantParams) -> PID:
        return PID(self.resolve(nominal))


class PID(CompiledController):
    name = "pid"
    channels = (
        Channel("pid_error", "m", "pid", "error"),
        Channel("pid_integral", "m*s", "pid", "integral"),
        Channel("pid_derivative", "m/s", "pid", "derivative"), command_channel())

    def __init__(self, config: PIDConfig) -> None:
        self.config = config
        self.kp, self.ki, self.kd, self.tf = config.gains("kp", "ki", "kd", "tf_s")
        self.limit = config.limit_rev_per_s
        self._setup([self.kp, self.ki, self.kd, self.tf, 0.0, self.limit], 3, PID_KERNEL,
                    pid_law, period_at=4)

    def linear(self) -> LinearController:
        """Feedback part for :mod:`twin.control.linear`: states (z, w), e = -x."""
        kp, ki, kd, tf = self.kp, self.ki, self.kd, self.tf
        return LinearController(
            a=np.array([[0.0, 0.0], [0.0, -1.0 / tf]]),
            b=np.array([[-1.0, 0.0, 0.0, 0.0], [-1.0 / tf, 0.0, 0.0, 0.0]]),
            c=np.array([ki, -kd / tf]),
            d=np.array([-kp - kd / tf, 0.0, 0.0, 0.0]))
