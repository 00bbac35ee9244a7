"""P (optionally PI) position control with 100 % velocity feed-forward: the industrial default.

    e = y_d - x
    n = K_ff y_d' + Kp e + Ki z,    z' = e (frozen while n is limited and e drives it further)
    K_ff = A_A / (D_A eta_A)        (twin.control.base.velocity_feedforward_rev_per_m, nominal)

This is how hydraulic positioning libraries run an axis out of the box (Beckhoff's TF5810
hydraulic positioning: P control with 100 % velocity feed-forward by default, I optional):
the feed-forward moves the axis, the P term only corrects what the model misses. It uses y_d and
y_d', as ABSMC does (ABSMC uses up to y_d'''), and only the position of y.

Gains (``tuned_gains("p-ff")``, ``scripts/tune_baselines.py p-ff``): Kp is half the plain-P
stability limit of the linearised plant at its weakest position over the stroke, a 6 dB gain
margin (the feed-forward does not move the poles); Ki = 0, the library default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.control.base import (
    BaselineConfig,
    Channel,
    command_channel,
    limit_and_integrate,
    velocity_feedforward_rev_per_m,
)
from twin.control.linear import LinearController
from twin.params import PlantParams


@dataclass(frozen=True, kw_only=True)
class PFFConfig(BaselineConfig):
    kind = "p-ff"

    def build(self, nominal: PlantParams) -> PFF:
        return PFF(self.resolve(nominal), nominal)


class PFF:
    name = "p-ff"
    channels = (
        Channel("pff_error", "m", "p-ff", "error"),
        Channel("pff_integral", "m*s", "p-ff", "integral"),
        Channel("n_ff", "rev/s", "p-ff", "feed-forward n_ff"), command_channel())

    def __init__(self, config: PFFConfig, nominal: PlantParams | None = None) -> None:
        nominal = nominal if nominal is not None else PlantParams()
        self.config = config
        self.kp, self.ki = config.gains("kp", "ki")
        self.kff = velocity_feedforward_rev_per_m(nominal)
        self.limit = config.limit_rev_per_s

    def reset(self, plant: object, period_s: float) -> None:
        self.period_s = period_s
        self.z = 0.0
        self.signals = (0.0, 0.0, 0.0, 0.0)

    def update(self, t: float, y: tuple[float, ...],
               ref: tuple[float, float, float, float] | None) -> float:
        e = ref[0] - y[0]  # type: ignore[index]
        n_ff = self.kff * ref[1]  # type: ignore[index]
        u_free = n_ff + self.kp * e + self.ki * self.z
        u, self.z = limit_and_integrate(u_free, e, self.z, self.period_s, self.limit)
        self.signals = (e, self.z, n_ff, u)
        return u

    def linear(self) -> LinearController:
        """Feedback part for :mod:`twin.control.linear`: state z, e = -x."""
        return LinearController(a=np.zeros((1, 1)), b=np.array([[-1.0, 0.0, 0.0, 0.0]]),
                                c=np.array([self.ki]), d=np.array([-self.kp, 0.0, 0.0, 0.0]))
