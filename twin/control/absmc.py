"""Adaptive backstepping sliding mode control (ABSMC), paper section 3, DESIGN.md's corrections.

Plant model (eq. 9): x1' = x2, x2' = x3, x3' = a1 x1 + a2 x2 + a3 x3 + b u + d, with u the motor
speed n [rev/s]. From eq. 8 (corrected): a1 = -k/M, a2 = r_2 = -(beta/M)(A_A^2/V_A + A_B^2/V_B),
a3 = r_1 = -B/M, b = b_0 = (beta/M)(A_A D_A eta_A/V_A + A_B D_B eta_B/V_B), d = -F/M.

    e1 = x1 - y_d,  e2 = x2 - y1,  e3 = x3 - y2                                   (eq. 10)
    y1 = -k1 e1 + y_d'                                                            (eq. 14)
    y2 = -k2 e2 + y1' - e1                                                        (eq. 18)
    s  = c1 e1 + c2 e2 + e3                                                       (eq. 20)
    u  = -c1 a4^ (x2 - y_d') - c2 a4^ (x3 - y1') - t1^ x1 - t2^ x2 - t3^ x3 - t4^
         + a4^ y2' - h1 s - h2 sgn(s)                                             (eq. 27)
    t1^' = s x1/l1, t2^' = s x2/l2, t3^' = s x3/l3, t4^' = s/l4,
    a4^' = s (c1 (x2 - y_d') + c2 (x3 - y1') - y2') / l5                          (eq. 29)

with tau_i = a_i/b, tau_4 = d/b and a4 = 1/b (eq. 24; a4 is never defined in the paper). The
derivatives of the virtual controls are exact, from the reference's analytic derivatives:

    y1'  = -k1 (x2 - y_d') + y_d''
    y1'' = -k1 (x3 - y_d'') + y_d'''
    y2'  = -k2 (x3 - y1') + y1'' - (x2 - y_d')

Corrections (DESIGN.md): eq. 23's c2/b x2 + c2/b x3 are a2/b x2 + a3/b x3; eq. 28's -h2 s^2 is
-h1 s^2; section 4.3's "k3, k4 = 0.01" are h1, h2. Options beyond the paper, as the adaptive
control literature robustifies such laws: a boundary layer sat(s/phi) in place of sgn(s),
projection of every estimate onto a stated range, and sigma-modification (Ioannou and Kokotovic
1984), a leak of every estimate towards its nominal value at the rate ``sigma_per_s``,

    t_i^' = (eq. 29) - sigma (t_i^ - t_i,nominal)

(0, the default, is the paper's law exactly; the tuner searches sigma over 1e-4-100 1/s, whose
low end, a time constant of about three hours, is off in effect). The estimates are integrated
by explicit Euler at the controller period.

Stability (eqs. 30-31): V' = -E^T Q E - h2 |s|; :func:`stability_check` tests Q positive definite
for the gains in use and reports it (a warning in the report, never a refusal).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from twin.control.base import (
    Channel,
    CompiledController,
    ControllerConfig,
    Layout,
    command_channel,
)
from twin.core.config import Tunable, choice, flag, num, numbers
from twin.core.errors import ConfigError
from twin.core.jit import njit
from twin.physics.params import PlantParams

ESTIMATES = ("tau1_hat", "tau2_hat", "tau3_hat", "tau4_hat", "a4_hat")


@dataclass(frozen=True)
class NominalModel:
    """Eq. 8 coefficients of a plant at a position, and the tau_i, a4 they imply (eq. 24)."""

    a1: float
    a2: float
    a3: float
    b: float
    d: float

    @classmethod
    def of(cls, params: PlantParams, x: float | None = None, load_N: float = 0.0
           ) -> NominalModel:
        cyl, pumps, beta = params.cylinder, params.pumps, params.fluid.bulk_modulus_Pa
        x = 0.5 * cyl.stroke_m if x is None else x
        va, vb, m = cyl.volume_a_m3(x), cyl.volume_b_m3(x), cyl.mass_kg
        aa, ab = cyl.area_a_m2, cyl.area_b_m2
        b = beta / m * (aa * pumps.displacement_a_m3_per_rev * pumps.efficiency_a / va
                        + ab * pumps.displacement_b_m3_per_rev * pumps.efficiency_b / vb)
        a2 = -beta / m * (aa**2 / va + ab**2 / vb)
        return cls(a1=-cyl.spring_N_per_m / m, a2=a2, a3=-cyl.damping_N_s_per_m / m, b=b,
                   d=-load_N / m)

    @property
    def estimates(self) -> tuple[float, float, float, float, float]:
        """(tau1, tau2, tau3, tau4, a4) = (a1/b, a2/b, a3/b, d/b, 1/b)."""
        return (self.a1 / self.b, self.a2 / self.b, self.a3 / self.b, self.d / self.b,
                1.0 / self.b)


#: The envelope the projection assumes the real machine lies in (relative to the nominal plant).
BULK_MODULUS_FACTORS = (0.5, 1.5)
MASS_FACTORS = (0.5, 2.0)
EFFICIENCY_RANGE = (0.7, 1.0)
DAMPING_FACTOR_MAX = 5.0
SPRING_MAX_N_PER_M = 1e4
LOAD_MAX_N = 2e4


@functools.lru_cache(maxsize=64)
def projection_ranges(params: PlantParams) -> tuple[tuple[float, float], ...]:
    """Ranges for projection, from the envelope above (the robustness envelope of the project:
    mass 50-200 kg, bulk modulus 0.7-2.1 GPa at the defaults), over the whole stroke. A pure
    function of the (frozen, hashable) parameters, kept for the last 64 plants: a sweep's
    runs share their nominal plant, and the 82 evaluations cost about 0.4 ms a run.

    tau2 = a2/b does not depend on beta or M, so its range is its range over x and eta; a4 = 1/b
    spans b's range; tau1 = -k/M a4, tau3 = -B/M a4 and tau4 = -F/M a4 follow from the largest
    a4 and the smallest mass.
    """
    cyl = params.cylinder
    b_vals, t2_vals = [], []
    for eta in EFFICIENCY_RANGE:
        p = replace(params, pumps=replace(params.pumps, efficiency_a=eta, efficiency_b=eta))
        for x in np.linspace(0.0, cyl.stroke_m, 41):
            nm = NominalModel.of(p, float(x))
            b_vals.append(nm.b)
            t2_vals.append(nm.a2 / nm.b)
    b_min = min(b_vals) * BULK_MODULUS_FACTORS[0] / MASS_FACTORS[1]
    b_max = max(b_vals) * BULK_MODULUS_FACTORS[1] / MASS_FACTORS[0]
    a4_max = 1.0 / b_min
    m_min = MASS_FACTORS[0] * cyl.mass_kg
    b_visc = DAMPING_FACTOR_MAX * max(cyl.damping_N_s_per_m, 1.0)
    return (
        (-SPRING_MAX_N_PER_M / m_min * a4_max, SPRING_MAX_N_PER_M / m_min * a4_max),   # tau1
        (min(t2_vals), max(t2_vals)),                                                  # tau2
        (-b_visc / m_min * a4_max, 0.0),                                               # tau3
        (-LOAD_MAX_N / m_min * a4_max, LOAD_MAX_N / m_min * a4_max),                   # tau4
        (1.0 / b_max, a4_max),                                                         # a4
    )


@dataclass(frozen=True)
class StabilityReport:
    q_eigenvalues: tuple[float, float, float]
    paper_conditions: tuple[bool, bool, bool]

    @property
    def q_positive_definite(self) -> bool:
        return min(self.q_eigenvalues) > 0.0

    def message(self) -> str:
        if self.q_positive_definite:
            return f"eq. 31 satisfied: Q positive definite (eigenvalues {self.eig_text})"
        return (f"warning: eq. 31 not satisfied: Q is not positive definite (eigenvalues "
                f"{self.eig_text}); the Lyapunov argument of the paper does not hold")

    @property
    def eig_text(self) -> str:
        return ", ".join(f"{v:.4g}" for v in self.q_eigenvalues)


def stability_check(k1: float, k2: float, c1: float, c2: float, h1: float, h2: float
                    ) -> StabilityReport:
    """Eq. 30's Q and its eigenvalues, and the paper's eq. 31 inequalities as printed."""
    q = np.array([[h1 * c1**2 + k1, h1 * c1 * c2, h1 * c1],
                  [h1 * c1 * c2, h1 * c2**2 + k2, h1 * c2 - 0.5],
                  [h1 * c1, h1 * c2 - 0.5, h1]])
    eig = tuple(float(v) for v in np.linalg.eigvalsh(q))
    conds = (min(k1, k2, h1, h2, c1, c2) > 0.0,
             k1 * k2 + k1 * h1 * c2**2 + k2 * h1 * c1**2 > 0.0,
             k1 * k2 * h1 + k1 * h1 * c2 - (k1 + h1 * c1**2) / 4.0 > 0.0)
    return StabilityReport(eig, conds)  # type: ignore[arg-type]


@dataclass(frozen=True, kw_only=True)
class ABSMCConfig(ControllerConfig):
    """ABSMC's settings; the defaults are the paper's gains (section 4.3, DESIGN.md)."""

    kind = "absmc"
    colour = (230, 60, 50)
    structural = ("initial_estimates", "switching", "projection")
    #: a tuning searches the paper's law and the law robustified (boundary layer, projection)
    variants = ({}, {"switching": "boundary-layer", "projection": True})
    k1: float = num(200.0, "1/s", "backstepping gain of e1 (eq. 14)", 0.0, math.inf,
                    tune=Tunable(1.0, 1e4, "log"))
    k2: float = num(200.0, "1/s", "backstepping gain of e2 (eq. 18)", 0.0, math.inf,
                    tune=Tunable(1.0, 1e4, "log"))
    c1: float = num(0.5, "1/s^2", "sliding surface weight of e1 (eq. 20)", 0.0, math.inf,
                    tune=Tunable(1e-3, 1e4, "log"))
    c2: float = num(0.5, "1/s", "sliding surface weight of e2 (eq. 20)", 0.0, math.inf,
                    tune=Tunable(1e-3, 1e3, "log"))
    h1: float = num(0.01, "rev/s per m/s^2", "gain of s in eq. 27", 0.0, math.inf, False,
                    tune=Tunable(1e-5, 1.0, "log"))
    h2: float = num(0.01, "rev/s", "switching gain of sgn(s) in eq. 27", 0.0, math.inf, False,
                    tune=Tunable(1e-5, 1.0, "log"))
    lam: tuple[float, float, float, float, float] = numbers(
        (1.0, 1.0, 0.5, 0.3, 100.0), 5, "", "adaptation weights lambda_1..5 (eq. 29)", 0.0,
        key="lambda", tune=Tunable(1e-3, 1e10, "log"))
    initial_estimates: str = choice("nominal", ("nominal", "zero"),
                                    "start of the estimates: the nominal model at mid-stroke, "
                                    "or zero")
    switching: str = choice("sign", ("sign", "boundary-layer"),
                            "sgn(s) (the paper) or sat(s / boundary_layer)")
    boundary_layer: float = num(1e-3, "m/s^2", "phi of the boundary layer (switching = "
                                "boundary-layer; searched by a tuning, inert with sgn)", 0.0,
                                math.inf, tune=Tunable(1e-4, 1e4, "log"))
    projection: bool = flag(False, "clamp every estimate to projection_ranges()")
    sigma_per_s: float = num(0.0, "1/s", "sigma-modification: every estimate leaks towards "
                             "its nominal value at this rate (0: the paper's law)", 0.0,
                             math.inf, False, tune=Tunable(1e-4, 100.0, "log"))

    def build(self, nominal: PlantParams) -> ABSMC:
        if nominal.circuit.topology == "valve":
            raise ConfigError("controller.kind: got 'absmc' with circuit.topology = 'valve'; "
                              "allowed: pid, p-ff, pi-ad, adrc (ABSMC's law is the DDH's: "
                              "its input is the pump speed, eqs. 5-6)")
        return ABSMC(self, nominal)


CHANNELS = (
    Channel("e1", "m", "errors"), Channel("e2", "m/s", "errors"),
    Channel("e3", "m/s^2", "errors"), Channel("y1", "m/s", "virtual"),
    Channel("y2", "m/s^2", "virtual"), Channel("s", "m/s^2", "s"), command_channel(),
) + tuple(Channel(n, unit, "estimates", estimate=True) for n, unit in zip(
    ESTIMATES, ("rev/s per m", "rev/s per m/s", "rev/s per m/s^2", "rev/s",
                "rev/s per m/s^3"), strict=True))
#: The law's arrays: the gains, the switching (sign 1: sgn, 0: sat(s/phi)), projection (1/0),
#: the rates dt/lambda_1..5 and the projection's bounds; the state is the estimates.
LAYOUT = Layout(
    params=("k1", "k2", "c1", "c2", "h1", "h2", "sign", "phi", "projection", "leak",
            *(f"rate{i}" for i in range(1, 6)), *(f"lo{i}" for i in range(1, 6)),
            *(f"hi{i}" for i in range(1, 6)), *(f"nom{i}" for i in range(1, 6))),
    state=ESTIMATES, channels=CHANNELS)
P, S, G = LAYOUT.p, LAYOUT.s, LAYOUT.g


@njit
def absmc_law(p: Any, est: Any, iv: Any, i: int, t: float, x1: float, x2: float, x3: float,
              p_a: float, p_b: float, yd: float, yd1: float, yd2: float, yd3: float) -> float:
    """One update of eqs. 10-29 (module doc) at x = x1, x' = x2, x'' = x3 and the reference
    (yd and its derivatives yd1, yd2, yd3): returns u (eq. 27), advances the estimates ``est``
    (tau1..4, a4) by eq. 29 and writes e1, e2, e3, y1, y2, s, u and the estimates used into
    ``sig`` (arrays as LAYOUT)."""
    k1, k2, c1, c2, h1, h2 = p[P.k1], p[P.k2], p[P.c1], p[P.c2], p[P.h1], p[P.h2]
    t1, t2, t3 = est[S.tau1_hat], est[S.tau2_hat], est[S.tau3_hat]
    t4, a4 = est[S.tau4_hat], est[S.a4_hat]
    e1 = x1 - yd                                        # eq. 10
    y1 = -k1 * e1 + yd1                                 # eq. 14
    e2 = x2 - y1                                        # eq. 10
    dy1 = -k1 * (x2 - yd1) + yd2                        # y1'
    ddy1 = -k1 * (x3 - yd2) + yd3                       # y1''
    y2 = -k2 * e2 + dy1 - e1                            # eq. 18
    e3 = x3 - y2                                        # eq. 10
    dy2 = -k2 * (x3 - dy1) + ddy1 - (x2 - yd1)          # y2'
    s = c1 * e1 + c2 * e2 + e3                          # eq. 20
    if p[P.sign] > 0.5:
        sw = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
    else:
        r = s / p[P.phi]
        sw = 1.0 if r > 1.0 else (-1.0 if r < -1.0 else r)
    g = c1 * (x2 - yd1) + c2 * (x3 - dy1)
    u = (-a4 * g - t1 * x1 - t2 * x2 - t3 * x3 - t4 + a4 * dy2
         - h1 * s - h2 * sw)                            # eq. 27
    # adaptive laws, eq. 29, explicit Euler over the controller period (rate_i = dt / lambda_i),
    # with the sigma-modification's leak towards the nominal estimates (leak = dt sigma)
    lk = p[P.leak]
    est[S.tau1_hat] = t1 + p[P.rate1] * s * x1 - lk * (t1 - p[P.nom1])
    est[S.tau2_hat] = t2 + p[P.rate2] * s * x2 - lk * (t2 - p[P.nom2])
    est[S.tau3_hat] = t3 + p[P.rate3] * s * x3 - lk * (t3 - p[P.nom3])
    est[S.tau4_hat] = t4 + p[P.rate4] * s - lk * (t4 - p[P.nom4])
    est[S.a4_hat] = a4 + p[P.rate5] * s * (g - dy2) - lk * (a4 - p[P.nom5])
    if p[P.projection] > 0.5:                           # projection onto [lo_i, hi_i]
        for j in range(5):
            lo, hi = p[P.lo1 + j], p[P.hi1 + j]
            v = est[j]
            est[j] = lo if v < lo else (hi if v > hi else v)
    iv[G.e1] = e1
    iv[G.e2] = e2
    iv[G.e3] = e3
    iv[G.y1] = y1
    iv[G.y2] = y2
    iv[G.s] = s
    iv[G.u] = u
    iv[G.tau1_hat] = t1
    iv[G.tau2_hat] = t2
    iv[G.tau3_hat] = t3
    iv[G.tau4_hat] = t4
    iv[G.a4_hat] = a4
    return float(u)


class ABSMC(CompiledController):
    """The controller. ``internals`` after each update: e1, e2, e3, y1, y2, s, u and the five
    estimates (ESTIMATES order) used for that u; ``meta`` holds their constant nominal values."""

    name = "absmc"
    channels = CHANNELS
    layout, law = LAYOUT, absmc_law
    reference_derivatives = 3

    def __init__(self, config: ABSMCConfig | None = None, nominal: PlantParams | None = None
                 ) -> None:
        cfg = config if config is not None else ABSMCConfig()
        self.config = cfg
        k1, k2, c1, c2, h1, h2 = cfg.k1, cfg.k2, cfg.c1, cfg.c2, cfg.h1, cfg.h2
        self.k1, self.k2, self.c1, self.c2, self.h1, self.h2 = k1, k2, c1, c2, h1, h2
        self.inv_lam = tuple(1.0 / v for v in cfg.lam)
        params = nominal if nominal is not None else PlantParams()
        self.nominal_values = NominalModel.of(params).estimates
        self.initial = (self.nominal_values if cfg.initial_estimates == "nominal"
                        else (0.0,) * 5)
        self.projection = cfg.projection
        self.ranges = projection_ranges(params)
        self._report = stability_check(k1, k2, c1, c2, h1, h2)
        self._setup(k1=k1, k2=k2, c1=c1, c2=c2, h1=h1, h2=h2,
                    sign=1.0 if cfg.switching == "sign" else 0.0, phi=cfg.boundary_layer,
                    projection=1.0 if cfg.projection else 0.0, leak=0.0,
                    **{f"rate{i + 1}": 0.0 for i in range(5)},
                    **{f"nom{i + 1}": v for i, v in enumerate(self.nominal_values)},
                    **{f"lo{i + 1}": lo for i, (lo, _) in enumerate(self.ranges)},
                    **{f"hi{i + 1}": hi for i, (_, hi) in enumerate(self.ranges)})
        self._st[:] = self.initial

    def reset(self, plant: object, period_s: float) -> None:
        """Start from the initial estimates; the adaptive laws integrate over ``period_s``."""
        self.period_s = period_s
        for i, il in enumerate(self.inv_lam):
            self._p[P.rate1 + i] = period_s * il              # dt * (1/lambda_i)
        self._p[P.leak] = period_s * self.config.sigma_per_s  # dt * sigma
        self._st[:] = self.initial
        self._iv[:] = 0.0

    @property
    def report(self) -> StabilityReport:
        return self._report

    @property
    def meta(self) -> dict[str, Any]:
        return {"nominal_estimates": dict(zip(ESTIMATES, self.nominal_values, strict=True)),
                "estimate_ranges": dict(zip(ESTIMATES, self.ranges, strict=True))}

    @property
    def est(self) -> tuple[float, ...]:
        """The estimates (tau1..4, a4) for the next update."""
        return tuple(self._st.tolist())
