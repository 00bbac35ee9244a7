"""The baselines' tuning procedures, on a linear model of the plant.

``p-ff`` and ``pi-ad`` are designed in closed form from the linear model (cheap, deterministic);
``pid`` is found by a global search over simulated runs in ``scripts/tune_baselines.py``, which
uses :func:`pid_margin_ok` as its constraint. The committed results live in
twin/control/baseline_gains.json; the tests check them against these procedures.

The linear model is a ``margins`` object (:class:`Margins`): by default
:class:`AnalyticMargins`, the hand-derived ``paper`` plant of :mod:`twin.control.linear` (the
committed gains' model); :class:`twin.analysis.loop_design.TwinMargins` is the twin itself
linearised in any fidelity and circuit option (twin/analysis/linearize.py), so a design for the full
circuit is ``design_piad(params, TwinMargins(params, "full"))`` (``ddh-twin analyze frequency
--design``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, Protocol

from twin.control import linear
from twin.control.adrc import ADRC, OBSERVER_RATIO, ADRCConfig
from twin.control.pff import PFF, PFFConfig
from twin.control.piad import PIAD, PIADConfig
from twin.control.pid import PID, PIDConfig
from twin.physics.params import PlantParams

#: The gain margin every baseline is designed for: 6 dB, the controller output may double.
GAIN_MARGIN = 2.0
#: pi-ad's high-pass time constant [s]: its corner (3.2 Hz) lies above the loads' 0.8 Hz and
#: far below the 90-170 Hz hydraulic mode.
PIAD_TAU_HP_S = 0.05
#: pi-ad's PI corner a factor 5 below the position-loop crossover.
PIAD_PI_CORNER_RATIO = 5.0


class Margins(Protocol):
    """What a design procedure asks of its linear model of the plant."""

    def gain_margin(self, controller: Any, x0: float) -> float:
        """The factor on the controller's output that makes the loop unstable at x0 [m]."""

    def worst_margin(self, controller: Any) -> tuple[float, float]:
        """(smallest gain margin over the stroke, where it is [m])."""

    def lowest_frequency_position(self) -> float:
        """The position of the lowest hydraulic eigenfrequency [m]."""


class AnalyticMargins:
    """The hand-derived linear ``paper`` plant of :mod:`twin.control.linear` (continuous time,
    ideal motor, no pump leakage, no valves)."""

    def __init__(self, params: PlantParams) -> None:
        self.params = params

    def gain_margin(self, controller: Any, x0: float) -> float:
        return linear.gain_margin(self.params, x0, controller.linear())

    def worst_margin(self, controller: Any) -> tuple[float, float]:
        return linear.worst_margin(self.params, controller.linear())

    def lowest_frequency_position(self) -> float:
        return linear.lowest_frequency_position(self.params)


def plain_p_limit(params: PlantParams, margins: Margins | None = None) -> tuple[float, float]:
    """(Kp at which a plain P position loop goes unstable [rev/s per m], worst position [m])."""
    m = margins or AnalyticMargins(params)
    return m.worst_margin(PFF(PFFConfig(kp=1.0, ki=0.0), params))


def design_pff(params: PlantParams, margins: Margins | None = None) -> dict[str, float]:
    """Kp = plain-P limit / 2 over the stroke (6 dB), Ki = 0 (the industrial default)."""
    limit, _ = plain_p_limit(params, margins)
    return {"kp": limit / GAIN_MARGIN, "ki": 0.0}


def _piad(params: PlantParams, kp: float, kpl: float) -> PIAD:
    pumps, cyl = params.pumps, params.cylinder
    w_c = kp * pumps.displacement_a_m3_per_rev * pumps.efficiency_a / cyl.area_a_m2
    return PIAD(PIADConfig(kp=kp, ki=kp * w_c / PIAD_PI_CORNER_RATIO, kpl=kpl,
                           tau_hp_s=PIAD_TAU_HP_S), params)


def _largest(ok: Callable[[float], bool], lo: float, hi: float, rel: float = 1e-4) -> float:
    """Largest value in [lo, hi] for which ok(v) holds, ok monotone (bisection in log)."""
    if not ok(lo):
        return 0.0
    while hi / lo - 1.0 > rel:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def piad_kp_for_margin(params: PlantParams, kpl: float, x0: float,
                       margins: Margins | None = None) -> float:
    """Largest Kp whose loop (Ki by the corner rule) has the 6 dB gain margin at x0."""
    m = margins or AnalyticMargins(params)
    return _largest(lambda kp: m.gain_margin(_piad(params, kp, kpl), x0) >= GAIN_MARGIN,
                    1.0, 1e7)


def design_piad(params: PlantParams, margins: Margins | None = None) -> dict[str, float]:
    """At x* (lowest hydraulic eigenfrequency): the pressure gain K_L that lets the largest Kp
    keep the 6 dB margin (golden-section search in log K_L), that Kp, Ki by the corner rule;
    then Kp is lowered, if needed, until the margin holds at every position of the stroke."""
    from scipy.optimize import minimize_scalar
    m = margins or AnalyticMargins(params)
    x_star = m.lowest_frequency_position()
    res = minimize_scalar(lambda lk: -piad_kp_for_margin(params, 10.0 ** lk, x_star, m),
                          bounds=(-8.0, -3.0), method="bounded", options={"xatol": 1e-3})
    kpl = 10.0 ** float(res.x)
    kp = piad_kp_for_margin(params, kpl, x_star, m)
    while m.worst_margin(_piad(params, kp, kpl))[0] < GAIN_MARGIN:
        kp *= 0.99
    c = _piad(params, kp, kpl)
    return {"kp": c.kp, "ki": c.ki, "kpl": c.kpl, "tau_hp_s": c.tau}


def pid_margin_ok(params: PlantParams, kp: float, ki: float, kd: float, tf_s: float,
                  margins: Margins | None = None) -> bool:
    """The PID's constraint: the 6 dB gain margin at every position of the stroke."""
    m = margins or AnalyticMargins(params)
    ctl = PID(PIDConfig(kp=kp, ki=ki, kd=kd, tf_s=tf_s))
    return m.worst_margin(ctl)[0] >= GAIN_MARGIN


def design_adrc(params: PlantParams, margins: Margins | None = None) -> dict[str, float]:
    """adrc's design (twin/control/adrc.py): w_o = OBSERVER_RATIO w_c and the largest
    bandwidth_Hz with the 6 dB gain margin at the position of the lowest hydraulic
    eigenfrequency."""
    return dict(_design_adrc(params)) if margins is None else _adrc_for(params, margins)


@functools.lru_cache(maxsize=16)
def _design_adrc(params: PlantParams) -> tuple[tuple[str, float], ...]:
    return tuple(_adrc_for(params, AnalyticMargins(params)).items())


def _adrc_for(params: PlantParams, m: Margins) -> dict[str, float]:
    x0 = m.lowest_frequency_position()

    def ok(f_c: float) -> bool:
        ctl = ADRC(ADRCConfig(bandwidth_Hz=f_c, observer_ratio=OBSERVER_RATIO,
                              limit_rpm=params.motor.speed_limit_rpm), params)
        return m.gain_margin(ctl, x0) >= GAIN_MARGIN

    return {"bandwidth_Hz": _largest(ok, 1e-3, 1e3), "observer_ratio": OBSERVER_RATIO}
