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

from twin.control.base import (
    BaselineConfig,
    Channel,
    CompiledController,
    Layout,
    command_channel,
    gain,
    limit_and_integrate,
)
from twin.control.linear import LinearController
from twin.core.config import Tunable, num
from twin.core.jit import njit
from twin.physics.params import PlantParams

CHANNELS = (
    Channel("pid_error", "m", "pid", "error"),
    Channel("pid_integral", "m*s", "pid", "integral"),
    Channel("pid_derivative", "m/s", "pid", "derivative"), command_channel())
LAYOUT = Layout(params=("kp", "ki", "kd", "tf", "dt", "n_max"), state=("z", "w", "started"),
                channels=CHANNELS)
P, S, G = LAYOUT.p, LAYOUT.s, LAYOUT.g


@njit
def pid_law(p: Any, st: Any, iv: Any, i: int, t: float, x: float, v: float, a: float,
            p_a: float, p_b: float, yd: float, yd1: float, yd2: float, yd3: float) -> float:
    """The PID of the module doc, one update (arrays as LAYOUT). The filter starts at the
    first error (no kick)."""
    kp, ki, kd, tf, dt, lim = p[P.kp], p[P.ki], p[P.kd], p[P.tf], p[P.dt], p[P.n_max]
    e = yd - x
    if st[S.started] == 0.0:
        st[S.w] = e
        st[S.started] = 1.0
    de = (e - st[S.w]) / tf
    st[S.w] += dt * de
    u_free = kp * e + ki * st[S.z] + kd * de
    u, st[S.z] = limit_and_integrate(u_free, e, st[S.z], dt, lim)
    iv[G.pid_error] = e
    iv[G.pid_integral] = st[S.z]
    iv[G.pid_derivative] = de
    iv[G.u] = u
    return float(u)


@dataclass(frozen=True, kw_only=True)
class PIDConfig(BaselineConfig):
    kind = "pid"
    colour = (60, 120, 230)
    kd: float | None = gain("rev per m", "derivative gain", Tunable(1e-6, 1e2, "log"))
    tf_s: float | None = num(None, "s", "derivative filter time constant", 0.0, math.inf,
                             optional=True, tune=Tunable(1e-5, 1e-1, "log"))

    def build(self, nominal: PlantParams) -> PID:
        return PID(self.resolve(nominal))


class PID(CompiledController):
    name = "pid"
    channels = CHANNELS
    layout, law = LAYOUT, pid_law
    reference_derivatives = 0

    def __init__(self, config: PIDConfig) -> None:
        self.config = config
        self.kp, self.ki, self.kd, self.tf = config.gains("kp", "ki", "kd", "tf_s")
        self.limit = config.limit_rev_per_s
        self._setup(kp=self.kp, ki=self.ki, kd=self.kd, tf=self.tf, dt=0.0, n_max=self.limit)

    def linear(self) -> LinearController:
        """Feedback part for :mod:`twin.control.linear`: states (z, w), e = -x."""
        kp, ki, kd, tf = self.kp, self.ki, self.kd, self.tf
        return LinearController(
            a=np.array([[0.0, 0.0], [0.0, -1.0 / tf]]),
            b=np.array([[-1.0, 0.0, 0.0, 0.0], [-1.0 / tf, 0.0, 0.0, 0.0]]),
            c=np.array([ki, -kd / tf]),
            d=np.array([-kp - kd / tf, 0.0, 0.0, 0.0]))
