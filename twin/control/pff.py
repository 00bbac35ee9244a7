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
    Layout,
    command_channel,
    limit_and_integrate,
    velocity_feedforward_rev_per_m,
)
from twin.control.linear import LinearController
from twin.core.jit import njit
from twin.physics.params import PlantParams

CHANNELS = (
    Channel("pff_error", "m", "p-ff", "error"),
    Channel("pff_integral", "m*s", "p-ff", "integral"),
    Channel("n_ff", "rev/s", "p-ff", "n_ff"), command_channel())
LAYOUT = Layout(params=("kp", "ki", "kff", "dt", "n_max"), state=("z",), channels=CHANNELS)
P, S, G = LAYOUT.p, LAYOUT.s, LAYOUT.g


@njit
def pff_law(p: Any, st: Any, iv: Any, i: int, t: float, x: float, v: float, a: float,
            p_a: float, p_b: float, yd: float, yd1: float, yd2: float, yd3: float) -> float:
    """P(I) + feed-forward (module doc), one update (arrays as LAYOUT)."""
    kp, ki, kff, dt, lim = p[P.kp], p[P.ki], p[P.kff], p[P.dt], p[P.n_max]
    e = yd - x
    n_ff = kff * yd1
    u_free = n_ff + kp * e + ki * st[S.z]
    u, st[S.z] = limit_and_integrate(u_free, e, st[S.z], dt, lim)
    iv[G.pff_error] = e
    iv[G.pff_integral] = st[S.z]
    iv[G.n_ff] = n_ff
    iv[G.u] = u
    return float(u)


@dataclass(frozen=True, kw_only=True)
class PFFConfig(BaselineConfig):
    kind = "p-ff"
    colour = (240, 170, 40)

    def build(self, nominal: PlantParams) -> PFF:
        return PFF(self.resolve(nominal), nominal)


class PFF(CompiledController):
    name = "p-ff"
    channels = CHANNELS
    layout, law = LAYOUT, pff_law
    reference_derivatives = 1

    def __init__(self, config: PFFConfig, nominal: PlantParams | None = None) -> None:
        nominal = nominal if nominal is not None else PlantParams()
        self.config = config
        self.kp, self.ki = config.gains("kp", "ki")
        self.kff = velocity_feedforward_rev_per_m(nominal)
        self.limit = config.limit_rev_per_s
        self._setup(kp=self.kp, ki=self.ki, kff=self.kff, dt=0.0, n_max=self.limit)

    def linear(self) -> LinearController:
        """Feedback part for :mod:`twin.control.linear`: state z, e = -x."""
        return LinearController(a=np.zeros((1, 1)), b=np.array([[-1.0, 0.0, 0.0, 0.0]]),
                                c=np.array([self.ki]), d=np.array([-self.kp, 0.0, 0.0, 0.0]))
