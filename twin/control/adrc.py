"""ADRC: a linear extended state observer (ESO) of the pump-controlled cylinder with the
disturbance as a state, and the usual bandwidth parameterisation (Gao 2003; for pump- and
valve-controlled hydraulic drives e.g. Yao et al. 2014, Guo et al. 2015).

The model the ESO holds is the drive's first-order velocity channel, everything else lumped
into the "total disturbance" f (load-pressure leakage, compressibility, the hydraulic mode,
friction, model error):

    x' = b0 n + f,      b0 = D_A eta_A / A_A  [m/rev]   (the nominal plant's numbers)

ESO, discretised on the control period h with both observer poles at z = beta = exp(-w_o h)
(the discrete counterpart of the continuous l1 = 2 w_o, l2 = w_o^2; stable for every w_o h,
as the Euler form is not), in the current-estimator form: at each sample the measured x
corrects the prediction, the law reads the corrected estimate, then the estimate is predicted
with the command actually applied (so a limited command winds nothing up):

    e_o = x - z1
    z1 += (l1 - h l2) e_o,   z2 += l2 e_o,     l1 = 2 (1 - beta),  l2 = (1 - beta)^2 / h
    n   = sat( (w_c (y_d - z1) + y_d' - z2) / b0 )
    z1 += h (z2 + b0 n)

With the disturbance cancelled the tracking error obeys e' = -w_c e: a first-order loop of
bandwidth w_c, the velocity feed-forward y_d'/b0 the same 100 % feed-forward p-ff and pi-ad
use. Two numbers, as the parameterisation intends: the controller bandwidth ``bandwidth_Hz``
(w_c = 2 pi f_c) and the observer's ``observer_ratio`` (w_o = ratio w_c).

``disturbance = "ramp"`` (a structural option; a tuning searches both models and keeps the
better, ``ADRCConfig.variants``) is the generalised ESO (Miklosovic & Gao 2005; Godbole et al.
2013): f is modelled as a ramp, its rate z3 a third state, so a disturbance that moves with the
reference (the drive's lag, leakage at the load pressure of a sine) is followed without the
constant model's lag. All three poles at beta, the same current-estimator form (the gains from
Ackermann's formula on the discrete chain):

    z1 += (1 - beta^3) e_o,  z2 += 3 (1 - beta)^2 (1 + beta) / (2 h) e_o,
    z3 += (1 - beta)^3 / h^2 e_o
    n   = sat( (w_c (y_d - z1) + y_d' - z2 - h z3 / 2) / b0 )   (f over the coming period)
    z1 += h (z2 + b0 n) + h^2 / 2 z3,   z2 += h z3

(with z3 = 0 and its gain 0 this is the constant model above: 1 - beta^2 = l1 - h l2).

Design from the plant's numbers (the defaults, twin.control.design.design_adrc, the same rule
as the other baselines): w_o = :data:`OBSERVER_RATIO` w_c (the usual 3-5), and the largest f_c
whose loop keeps a 6 dB gain margin at the position of the lowest hydraulic eigenfrequency, on
the linear plant with the ESO in continuous time (:meth:`ADRC.linear`). The hydraulic mode the
first-order model leaves out is almost undamped (zeta ~ 0.001 from B alone), so the margin, not
a rule of thumb such as f_h / 10 (measured: diverges), sets the bandwidth: about 1 Hz.
``ddh-twin tune adrc`` searches both by the protocol every controller is tuned by.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Self

import numpy as np

from twin.control.base import (
    Channel,
    CompiledController,
    ControllerConfig,
    Layout,
    command_channel,
    command_limit_rpm,
    velocity_feedforward_rev_per_m,
)
from twin.control.linear import LinearController
from twin.core.config import Tunable, choice, num
from twin.core.jit import njit
from twin.physics.params import PlantParams

#: The design's observer bandwidth w_o / w_c.
OBSERVER_RATIO = 3.0

CHANNELS = (
    Channel("adrc_error", "m", "adrc", "y_d - x_hat"),
    Channel("adrc_x_hat", "m", "adrc", "x_hat"),
    Channel("adrc_disturbance", "m/s", "adrc", "f_hat"),
    Channel("adrc_disturbance_rate", "m/s^2", "adrc", "f_hat' (ramp model; 0 otherwise)"),
    Channel("n_ff", "rev/s", "adrc", "n_ff"), command_channel())
LAYOUT = Layout(params=("wc", "wo", "b0", "dt", "n_max", "ramp"),
                state=("z1", "z2", "z3", "started"), channels=CHANNELS)
P, S, G = LAYOUT.p, LAYOUT.s, LAYOUT.g


@njit
def adrc_law(p: Any, st: Any, iv: Any, i: int, t: float, x: float, v: float, a: float,
             p_a: float, p_b: float, yd: float, yd1: float, yd2: float, yd3: float) -> float:
    """The ESO's correction, the law and the ESO's prediction (module doc), one update (arrays
    as LAYOUT). The estimate starts at the first measured x with no disturbance."""
    wc, wo, b0, h, lim = p[P.wc], p[P.wo], p[P.b0], p[P.dt], p[P.n_max]
    if st[S.started] == 0.0:
        st[S.z1] = x
        st[S.z2] = 0.0
        st[S.z3] = 0.0
        st[S.started] = 1.0
    beta = math.exp(-wo * h)
    e_o = x - st[S.z1]
    if p[P.ramp] == 0.0:                    # f constant: two states
        l1 = 2.0 * (1.0 - beta)
        l2 = (1.0 - beta) * (1.0 - beta) / h
        z1 = st[S.z1] + (l1 - h * l2) * e_o
        z2 = st[S.z2] + l2 * e_o
        z3 = 0.0
        f_ahead = z2
    else:                                   # f a ramp: its rate z3 the third state
        q = 1.0 - beta
        z1 = st[S.z1] + (1.0 - beta * beta * beta) * e_o
        z2 = st[S.z2] + 1.5 * q * q * (1.0 + beta) / h * e_o
        z3 = st[S.z3] + q * q * q / (h * h) * e_o
        f_ahead = z2 + 0.5 * h * z3         # f over the coming period, on average
    n_ff = yd1 / b0
    u_free = (wc * (yd - z1) - f_ahead) / b0 + n_ff
    u = lim if u_free > lim else (-lim if u_free < -lim else u_free)
    if p[P.ramp] == 0.0:
        st[S.z1] = z1 + h * (z2 + b0 * u)
        st[S.z2] = z2
    else:
        st[S.z1] = z1 + h * (z2 + b0 * u) + 0.5 * h * h * z3
        st[S.z2] = z2 + h * z3
        st[S.z3] = z3
    iv[G.adrc_error] = yd - z1
    iv[G.adrc_x_hat] = z1
    iv[G.adrc_disturbance] = z2
    iv[G.adrc_disturbance_rate] = z3
    iv[G.n_ff] = n_ff
    iv[G.u] = u
    return float(u)


@dataclass(frozen=True, kw_only=True)
class ADRCConfig(ControllerConfig):
    """``adrc``: keys left out take the design from the nominal plant (:func:`design_adrc`);
    the speed limit defaults to the drive's."""

    kind = "adrc"
    colour = (0, 160, 200)
    structural = ("disturbance",)
    variants = ({}, {"disturbance": "ramp"})
    limit_rpm: float | None = num(None, "rpm", "speed command limit (default: "
                                  "motor.speed_limit_rpm)", 0.0, math.inf, True, True,
                                  optional=True)
    bandwidth_Hz: float | None = num(None, "Hz", "controller bandwidth f_c, w_c = 2 pi f_c "
                                     "(default: the design, a 6 dB gain margin)", 0.0, 1e5, True,
                                     optional=True, tune=Tunable(0.1, 300.0, "log"))
    observer_ratio: float | None = num(None, "", "observer bandwidth over the controller's, "
                                       f"w_o / w_c (default: {OBSERVER_RATIO:g})", 0.0, 1e3,
                                       True, optional=True, tune=Tunable(1.0, 30.0, "log"))
    disturbance: str = choice("constant", ("constant", "ramp"),
                              "the ESO's model of the total disturbance: constant (two states, "
                              "the usual ESO) or a ramp (three, the generalised ESO)")

    def resolve(self, nominal: PlantParams) -> Self:
        changes: dict[str, Any] = {}
        if self.bandwidth_Hz is None or self.observer_ratio is None:
            from twin.control.design import design_adrc
            d = design_adrc(nominal)
            changes = {k: v for k, v in d.items() if getattr(self, k) is None}
        if self.limit_rpm is None:
            changes["limit_rpm"] = command_limit_rpm(nominal)
        return replace(self, **changes) if changes else self

    def build(self, nominal: PlantParams) -> ADRC:
        return ADRC(self.resolve(nominal), nominal)


class ADRC(CompiledController):
    name = "adrc"
    channels = CHANNELS
    layout, law = LAYOUT, adrc_law
    reference_derivatives = 1

    def __init__(self, config: ADRCConfig, nominal: PlantParams | None = None) -> None:
        nominal = nominal if nominal is not None else PlantParams()
        if config.bandwidth_Hz is None or config.observer_ratio is None \
                or config.limit_rpm is None:
            config = config.resolve(nominal)
        self.config = config
        self.wc = 2.0 * math.pi * float(config.bandwidth_Hz)  # type: ignore[arg-type]
        self.wo = self.wc * float(config.observer_ratio)      # type: ignore[arg-type]
        self.b0 = 1.0 / velocity_feedforward_rev_per_m(nominal)
        self.limit = float(config.limit_rpm) / 60.0           # type: ignore[arg-type]
        self.ramp = config.disturbance == "ramp"
        self._setup(wc=self.wc, wo=self.wo, b0=self.b0, dt=0.0, n_max=self.limit,
                    ramp=1.0 if self.ramp else 0.0)

    def linear(self) -> LinearController:
        """The feedback part in continuous time for :mod:`twin.control.linear` (reference 0):
        the ESO z1' = z2 + b0 n + l1 (x - z1), z2' = l2 (x - z1) with l1 = 2 w_o, l2 = w_o^2
        (ramp: z2' = z3 + l2 (x - z1), z3' = l3 (x - z1), l1 = 3 w_o, l2 = 3 w_o^2,
        l3 = w_o^3), fed with the command it computes, n = -(w_c z1 + z2) / b0 (so a factor on
        the plant's input is what the gain margin measures)."""
        wo, wc, b0 = self.wo, self.wc, self.b0
        if not self.ramp:
            l1, l2 = 2.0 * wo, wo * wo
            return LinearController(
                a=np.array([[-(wc + l1), 0.0], [-l2, 0.0]]),
                b=np.array([[l1, 0.0, 0.0, 0.0], [l2, 0.0, 0.0, 0.0]]),
                c=np.array([-wc / b0, -1.0 / b0]), d=np.zeros(4))
        l1, l2, l3 = 3.0 * wo, 3.0 * wo * wo, wo ** 3
        return LinearController(
            a=np.array([[-(wc + l1), 0.0, 0.0], [-l2, 0.0, 1.0], [-l3, 0.0, 0.0]]),
            b=np.array([[l1, 0.0, 0.0, 0.0], [l2, 0.0, 0.0, 0.0], [l3, 0.0, 0.0, 0.0]]),
            c=np.array([-wc / b0, -1.0 / b0, 0.0]), d=np.zeros(4))
