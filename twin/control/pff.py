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
from typing import Any

import numpy as np

from twin.control.base import (
    BaselineConfig,
    Channel,
    CompiledController,
    command_channel,
    kernel_function,
    limit_and_integrate,
    velocity_feedforward_rev_per_m,
)
from twin.control.linear import LinearController
from twin.jit import carray, njit
from twin.params import PlantParams


@njit
def pff_law(p: Any, st: Any, sig: Any, x: float, v: float, a: float, p_a: float, p_b: float,
            yd: float, yd1: float) -> float:
    """P(I) + feed-forward (module doc), one update. p = (Kp, Ki, K_ff, dt, n_max); st = (z,);
    sig = (e, z, n_ff, u)."""
    kp, ki, kff, dt, lim = p[0], p[1], p[2], p[3], p[4]
    e = yd - x
    n_ff = kff * yd1
    u_free = n_ff + kp * e + ki * st[0]
    u, st[0] = limit_and_integrate(u_free, e, st[0], dt, lim)
    sig[0] = e
    sig[1] = st[0]
    sig[2] = n_ff
    sig[3] = u
    return float(u)


def _pff_kernel(p: Any, st: Any, sig: Any, i: int, t: float, x: float, v: float, a: float,
                p_a: float, p_b: float, yd: float, yd1: float, yd2: float, yd3: float) -> float:
    return pff_law(carray(p, 5, np.float64), carray(st, 1, np.float64),  # type: ignore[no-any-return]
                   carray(sig, 4, np.float64), x, v, a, p_a, p_b, yd, yd1)


PFF_KERNEL = kernel_function(_pff_kernel)


@dataclass(frozen=True, kw_only=True)
class PFFConfig(BaselineConfig):
    kind = "p-ff"

    def build(self, nominal: PlantParams) -> PFF:
        return PFF(self.resolve(nominal), nominal)


class PFF(CompiledController):
    name = "p-ff"
    channels = (
        Channel("pff_error", "m", "p-ff", "error"),
        Channel("pff_integral", "m*s", "p-ff", "integral"),
        Channel("n_ff", "rev/s", "p-ff", "n_ff"), command_channel())

    def __init__(self, config: PFFConfig, nominal: PlantParams | None = None) -> None:
        nominal = nominal if nominal is not None else PlantParams()
        self.config = config
        self.kp, self.ki = config.gains("kp", "ki")
        self.kff = velocity_feedforward_rev_per_m(nominal)
        self.limit = config.limit_rev_per_s
        self._setup([self.kp, self.ki, self.kff, 0.0, self.limit], 1, PFF_KERNEL, pff_law,
                    period_at=3)

    def linear(self) -> LinearController:
        """Feedback part for :mod:`twin.control.linear`: state z, e = -x."""
        return LinearController(a=np.zeros((1, 1)), b=np.array([[-1.0, 0.0, 0.0, 0.0]]),
                                c=np.array([self.ki]), d=np.array([-self.kp, 0.0, 0.0, 0.0]))
