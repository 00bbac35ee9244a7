"""Tracking, effort and energy figures of one result (SI units; names carry the unit)."""

from __future__ import annotations

import math

import numpy as np

from twin.runner import Result


def _trapz(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if len(t) > 1 else 0.0


#: When only the metrics are wanted a run keeps every 100th row in its result (the metrics come
#: from every physics step whatever record_every is): ``paper`` without figures, sweeps without
#: recordings.
METRICS_RECORD_EVERY = 100

#: Every key summarize() can return, in a fixed order (sweep tables use it as their columns).
METRIC_KEYS = (
    "duration_s", "rms_error_m", "max_abs_error_m", "max_abs_error_after_settle_m",
    "rms_error_after_settle_m", "max_abs_error_last_period_m", "final_x_m", "peak_speed_rpm",
    "peak_torque_Nm", "share_above_rated_torque", "min_p_a_Pa", "max_p_a_Pa", "min_p_b_Pa",
    "max_p_b_Pa", "min_p_acc_Pa", "max_p_acc_Pa", "shaft_energy_J", "shaft_energy_positive_J",
    "piston_work_J", "chattering_rev_per_s2", "share_at_limit",
)


def summarize(result: Result, *, rated_torque_Nm: float, reference_period_s: float = math.inf,
              settle_s: float = 1.0) -> dict[str, float]:
    """Metrics of ``result``: tracking (when a reference was run), effort, pressures, energy.

    Computed from the per-step channels (``result.steps``: every physics step), so they are the
    same whatever ``record_every`` the run was recorded with.
    """
    dt = float(result.meta["dt"])
    e = result.step("e")
    n_steps = len(e)
    t = np.arange(n_steps) * dt
    duration = n_steps * dt
    out: dict[str, float] = {"duration_s": duration}
    if n_steps == 0:
        return out
    if not np.isnan(e[0]):
        out["rms_error_m"] = float(np.sqrt(np.mean(e**2)))
        out["max_abs_error_m"] = float(np.max(np.abs(e)))
        after = t >= settle_s - 1e-9 * dt
        out["max_abs_error_after_settle_m"] = float(np.max(np.abs(e[after]))) if after.any() \
            else math.nan
        out["rms_error_after_settle_m"] = float(np.sqrt(np.mean(e[after] ** 2))) if after.any() \
            else math.nan
        if math.isfinite(reference_period_s) and reference_period_s <= duration + 1e-9 * dt:
            last = t >= duration - reference_period_s - 1e-9 * dt
            out["max_abs_error_last_period_m"] = float(np.max(np.abs(e[last])))
    n, torque = result.step("n"), result.step("torque_motor")
    out["final_x_m"] = float(result.step("x")[-1])
    out["peak_speed_rpm"] = float(np.max(np.abs(n)) * 60.0)
    out["peak_torque_Nm"] = float(np.max(np.abs(torque)))
    out["share_above_rated_torque"] = float(np.mean(np.abs(torque) > rated_torque_Nm))
    for name in ("p_a", "p_b", "p_acc"):
        out[f"min_{name}_Pa"] = float(np.min(result.step(name)))
        out[f"max_{name}_Pa"] = float(np.max(result.step(name)))
    power = result.step("power_shaft")
    out["shaft_energy_J"] = _trapz(power, t)
    out["shaft_energy_positive_J"] = _trapz(np.maximum(power, 0.0), t)
    out["piston_work_J"] = _trapz(result.step("force_hydraulic") * result.step("v"), t)
    u = result.step("n_cmd")
    out["chattering_rev_per_s2"] = float(np.sum(np.abs(np.diff(u))) / duration)
    out["share_at_limit"] = share_at_limit(result)
    return out


def share_at_limit(result: Result) -> float:
    """The share of physics steps at a limit of the drive that ran (``meta["drive"]``): the
    command at or beyond its speed limit, or the motor torque at its torque limit (0 for the
    paper's ideal motor, which has none). A loop oscillating against a limit is not tracking."""
    drive = result.meta.get("drive") or {}
    n_max, t_max = drive.get("speed_limit_rev_per_s"), drive.get("torque_limit_Nm")
    at = np.zeros(len(result.step("e")), dtype=bool)
    if n_max is not None:
        at |= np.abs(result.step("n_cmd")) >= n_max * (1.0 - 1e-9)
    if t_max is not None:
        at |= np.abs(result.step("torque_motor")) >= t_max * (1.0 - 1e-9)
    return float(np.mean(at)) if at.size else 0.0
