"""The servo motor's electrical side and its winding temperature: what the drive pays for its
torque (issue 31). Pure functions over a run's per-step channels (torque T_m [N*m] and speed n
[rev/s] at every physics step); nothing here feeds back into the mechanics (the drive's torque
and speed are the mechanical model's, twin/physics/motor.py).

Per physics step, with omega = 2 pi n and the torque current i = T_m / k_t::

    P_cu  = R i^2 = R (T_m / k_t)^2                 copper loss (winding resistance R)
    P_fe  = c_h |omega| + c_e omega^2               iron (hysteresis, eddy) and bearing loss
    P_m   = T_m omega + P_cu + P_fe                 at the motor's terminals
    P_dc  = P_m / eta_inv          (P_m >= 0)       from the DC link (inverter efficiency)
          = P_m eta_inv eta_regen  (P_m < 0)        back into it when generating
    P_inv = P_dc - P_m                              inverter (and lost regeneration) loss, >= 0

The electrical input over a run is the mechanical balance's shaft input (twin/physics/energy.py,
exact) plus the copper, iron and inverter losses, so the extended balance closes as the
mechanical one does. The winding temperature is a first-order thermal model from the ambient,
exactly discretised over each step::

    theta_{k+1} = theta_k + (1 - exp(-dt / tau)) (theta_amb + R_th (P_cu + P_fe) - theta_k)

and its steady value for the run's duty repeated, theta_amb + R_th mean(P_cu + P_fe). A motor is
**overloaded** when its RMS torque exceeds the rated torque or that steady temperature exceeds
the winding's limit (the duty cannot be run continuously).

The defaults are a datasheet-like servo motor matching the paper's 4.5 N*m, 2500 rpm (its
Table 1): k_t 1 N*m/A (4.5 A rated), R 1 ohm (copper 20 W at rated torque), iron 7.9 W + 6.9 W
at rated speed, an inverter of 97 %, class F insulation (155 degC) in a 40 degC ambient, and the
thermal resistance at which rated torque at rated speed runs just inside the limit (3.25 K/W:
35.0 W make 153.6 degC), with a 10 min winding time constant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.core.config import Config, num
from twin.core.jit import njit


@dataclass(frozen=True, kw_only=True)
class Electrical(Config):
    """The servo motor's electrical and thermal data (module doc; datasheet units at the edge
    where the scenario file offers them)."""

    where = "electrical"
    winding_resistance_ohm: float = num(1.0, "ohm", "R: the copper loss is R (T / k_t)^2", 0.0,
                                        lo_open=False)
    torque_constant_Nm_per_A: float = num(1.0, "N*m/A", "k_t: torque per ampere", 0.0)
    iron_loss_W_per_rad_s: float = num(0.03, "W*s/rad", "c_h: speed-proportional loss "
                                       "(hysteresis, bearings)", 0.0, lo_open=False)
    iron_loss_W_per_rad2_s2: float = num(1e-4, "W*s^2/rad^2", "c_e: loss with the speed "
                                         "squared (eddy currents)", 0.0, lo_open=False)
    inverter_efficiency: float = num(0.97, "", "eta_inv of the drive's inverter", 0.0, 1.0,
                                     hi_open=False)
    regeneration_efficiency: float = num(1.0, "", "eta_regen: share of the generated power "
                                         "the DC link takes back (1: all of it)", 0.0, 1.0,
                                         lo_open=False, hi_open=False)
    thermal_resistance_K_per_W: float = num(3.25, "K/W", "R_th winding to ambient", 0.0)
    thermal_time_constant_s: float = num(600.0, "s", "tau of the winding temperature", 0.0)
    ambient_temperature_C: float = num(40.0, "degC", "ambient (and start) temperature",
                                       -273.15)
    winding_limit_C: float = num(155.0, "degC", "the winding's temperature limit (class F)",
                                 -273.15)


#: The run totals :func:`drive_add` keeps from slot ``b`` of a totals array, in order.
PASS = ("copper_J", "iron_J", "inverter_J", "sum_torque2", "temperature_max_C",
        "temperature_end_C")


def drive_params(el: Electrical, dt: float) -> np.ndarray:
    """The coefficients :func:`drive_add` reads: R, k_t, c_h, c_e, eta_inv, eta_regen, R_th,
    1 - exp(-dt/tau) (the exact discretisation's gain) and theta_amb."""
    return np.array([el.winding_resistance_ohm, el.torque_constant_Nm_per_A,
                     el.iron_loss_W_per_rad_s, el.iron_loss_W_per_rad2_s2,
                     el.inverter_efficiency, el.regeneration_efficiency,
                     el.thermal_resistance_K_per_W,
                     1.0 - math.exp(-dt / el.thermal_time_constant_s),
                     el.ambient_temperature_C])


@njit
def drive_start(o: Any, b: int, ep: Any) -> None:
    """Totals at the run's start: no losses yet, the winding at the ambient."""
    for j in range(4):
        o[b + j] = 0.0
    o[b + 4] = o[b + 5] = ep[8]


@njit
def drive_add(o: Any, b: int, t_m: float, n: float, dt: float, ep: Any) -> None:
    """One physics step of the module doc's losses into the totals o[b:b+6] (:data:`PASS`):
    the step's torque T_m [N*m] and speed n [rev/s] held over it (rectangles, as the shaft
    power of the balance), the torque squared summed, and the winding temperature advanced by
    its exact discretisation (``ep``: :func:`drive_params`)."""
    w = 2.0 * math.pi * n
    i = t_m / ep[1]
    p_cu = ep[0] * i * i
    p_fe = ep[2] * abs(w) + ep[3] * w * w
    p_m = t_m * w + p_cu + p_fe
    p_dc = p_m / ep[4] if p_m >= 0.0 else p_m * ep[4] * ep[5]
    o[b] += p_cu * dt
    o[b + 1] += p_fe * dt
    o[b + 2] += (p_dc - p_m) * dt
    o[b + 3] += t_m * t_m
    theta = o[b + 5] + ep[7] * (ep[8] + ep[6] * (p_cu + p_fe) - o[b + 5])
    o[b + 4] = max(o[b + 4], theta)
    o[b + 5] = theta


@njit
def drive_pass(steps: Any, c_torque: int, c_speed: int, dt: float, ep: Any) -> Any:
    """:func:`drive_add` over every row of ``steps`` (columns c_torque, c_speed) from the
    start: the totals of :data:`PASS` of a whole run held in one array."""
    o = np.zeros(6)
    drive_start(o, 0, ep)
    for k in range(steps.shape[0]):
        drive_add(o, 0, steps[k, c_torque], steps[k, c_speed], dt, ep)
    return o


def drive_metrics(steps: Any, torque_col: int, speed_col: int, dt: float, el: Electrical,
                  rated_torque_Nm: float, shaft_input_J: float | None) -> dict[str, float]:
    """The drive's metrics of the per-step channels ``steps`` (module doc); the runner's
    totals give the same through :func:`drive_summary`."""
    o = drive_pass(steps, torque_col, speed_col, dt, drive_params(el, dt))
    return drive_summary(dict(zip(PASS, o.tolist(), strict=True)), int(steps.shape[0]), dt, el,
                         rated_torque_Nm, shaft_input_J)


def drive_summary(o: dict[str, float], n: int, dt: float, el: Electrical,
                  rated_torque_Nm: float, shaft_input_J: float | None) -> dict[str, float]:
    """The drive's metrics of a run of ``n`` physics steps from its totals ``o``
    (:data:`PASS`): RMS torque against the rated, the losses, the electrical input (the
    balance's shaft input plus the losses, when the run has a balance), the winding
    temperatures and whether the motor is overloaded (1.0) or not (0.0)."""
    duration = n * dt
    rms = math.sqrt(o["sum_torque2"] / n)
    steady = el.ambient_temperature_C + el.thermal_resistance_K_per_W * (
        o["copper_J"] + o["iron_J"]) / duration
    out = {"rms_torque_Nm": rms,
           "rms_torque_over_rated": rms / rated_torque_Nm if rated_torque_Nm > 0 else math.nan,
           "energy_copper_J": o["copper_J"], "energy_iron_J": o["iron_J"],
           "energy_inverter_J": o["inverter_J"],
           "copper_loss_mean_W": o["copper_J"] / duration,
           "winding_temperature_max_C": o["temperature_max_C"],
           "winding_temperature_steady_C": steady,
           "motor_overloaded": float(rms > rated_torque_Nm or steady > el.winding_limit_C)}
    if shaft_input_J is not None:
        out["energy_electrical_J"] = (shaft_input_J + o["copper_J"] + o["iron_J"]
                                      + o["inverter_J"])
    return out


#: The keys :func:`drive_metrics` returns (the electrical input only with an energy balance).
DRIVE_KEYS = ("rms_torque_Nm", "rms_torque_over_rated", "energy_copper_J", "energy_iron_J",
              "energy_inverter_J", "copper_loss_mean_W", "winding_temperature_max_C",
              "winding_temperature_steady_C", "motor_overloaded", "energy_electrical_J")
