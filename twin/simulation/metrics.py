"""Tracking, effort and energy figures of one result (SI units; names carry the unit)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin.core.jit import njit
from twin.physics.coupling import STEP_CHANNELS
from twin.physics.electrical import DRIVE_KEYS, Electrical, drive_metrics
from twin.physics.energy import LINE_KEYS as ENERGY_LINE_KEYS
from twin.simulation.runner import Result

#: When only the metrics are wanted a run keeps every 100th row in its result (the metrics come
#: from every physics step whatever record_every is): ``paper`` without figures, sweeps without
#: recordings.
METRICS_RECORD_EVERY = 100

#: Every key summarize() can return, in a fixed order (sweep tables use it as their columns).
METRIC_KEYS = (
    "duration_s", "rms_error_m", "max_abs_error_m", "max_abs_error_after_settle_m",
    "rms_error_after_settle_m", "max_abs_error_last_period_m", "final_x_m", "peak_speed_rpm",
    "peak_torque_Nm", "share_above_rated_torque", "min_p_a_Pa", "max_p_a_Pa", "min_p_b_Pa",
    "max_p_b_Pa", "min_p_acc_Pa", "max_p_acc_Pa", "shaft_energy_positive_J",
    "chattering_rev_per_s2", "rms_command_rate_rev_per_s2", "share_at_limit",
    "reference_activity_rev_per_s2", "command_activity_ratio", "estimate_outside_range_share",
) + tuple(f"energy_{key}_J" for key in ENERGY_LINE_KEYS) + (
    "energy_losses_J", "energy_stored_J", "loss_share", "energy_closure_relative") + DRIVE_KEYS


def _first_step_at(t_s: float, dt: float, n: int) -> int:
    """The first step k (0..n) with k dt >= t_s - 1e-9 dt."""
    thr = t_s - 1e-9 * dt
    k = max(0, min(n, math.ceil(thr / dt)))
    while k > 0 and (k - 1) * dt >= thr:
        k -= 1
    while k < n and k * dt < thr:
        k += 1
    return k


#: The metrics computed from the recorded rows (the rest from every physics step).
ROW_METRICS = ("estimate_outside_range_share",)

#: The sums and extremes :func:`_one_pass` returns, in order.
_PASS = ("sum_e2", "max_e", "sum_e2_after", "max_e_after", "max_e_last", "max_n", "max_torque",
         "above_rated", "min_p_a", "max_p_a", "min_p_b", "max_p_b", "min_p_acc", "max_p_acc",
         "energy_positive", "chatter", "at_limit", "chatter2")


@njit
def _one_pass(steps: Any, cols: Any, dt: float, k_settle: int, k_last: int, rated: float,
              n_max: float, t_max: float) -> Any:
    """Every sum and extreme of :func:`summarize` in one pass over the per-step channels
    (``cols``: the columns of e, n, torque_motor, p_a, p_b, p_acc, power_shaft, n_cmd). The
    energy drawn while motoring is a trapezoid on the uniform grid t_k = k dt (every other
    energy is the run's balance, twin/physics/energy.py); a limit is reached at |n_cmd| >= n_max
    (1 - 1e-9) or |torque| >= t_max (1 - 1e-9) (inf: none)."""
    ce, cn, ct, ca, cb, cc, cp, cu = (cols[0], cols[1], cols[2], cols[3], cols[4], cols[5],
                                      cols[6], cols[7])
    o = np.zeros(18)
    o[8] = o[10] = o[12] = math.inf
    o[9] = o[11] = o[13] = -math.inf
    n_lim, t_lim = n_max * (1.0 - 1e-9), t_max * (1.0 - 1e-9)
    n = steps.shape[0]
    for k in range(n):
        e = steps[k, ce]
        ae = abs(e)
        o[0] += e * e
        o[1] = max(o[1], ae)
        if k >= k_settle:
            o[2] += e * e
            o[3] = max(o[3], ae)
        if k >= k_last:
            o[4] = max(o[4], ae)
        o[5] = max(o[5], abs(steps[k, cn]))
        tq = abs(steps[k, ct])
        o[6] = max(o[6], tq)
        if tq > rated:
            o[7] += 1.0
        for j, c in ((8, ca), (10, cb), (12, cc)):
            v = steps[k, c]
            o[j] = min(o[j], v)
            o[j + 1] = max(o[j + 1], v)
        u = steps[k, cu]
        if abs(u) >= n_lim or tq >= t_lim:
            o[16] += 1.0
        if k > 0:
            p0, p1 = steps[k - 1, cp], steps[k, cp]
            o[14] += 0.5 * (max(p0, 0.0) + max(p1, 0.0)) * dt
            du = u - steps[k - 1, cu]
            o[15] += abs(du)
            o[17] += du * du
    return o


def summarize(result: Result, *, rated_torque_Nm: float, reference_period_s: float = math.inf,
              settle_s: float = 1.0, electrical: Electrical | None = None,
              reference_activity_rev_per_s2: float = math.nan) -> dict[str, float]:
    """Metrics of ``result``: tracking (when a reference was run), effort, pressures, energy,
    and the drive's electrical side and winding temperature (``electrical``, default the
    datasheet-like motor of twin/physics/electrical.py).

    Effort: ``chattering_rev_per_s2`` is the command's total variation per second,
    sum |n_cmd(k) - n_cmd(k-1)| / T; ``rms_command_rate_rev_per_s2`` the RMS of dn_cmd/dt with
    the command held over its control period h, sqrt(sum (delta n_cmd)^2 / (h T));
    ``command_activity_ratio`` the total variation over the reference's own
    (``reference_activity_rev_per_s2``: that of the feed-forward command K_ff y_d', the least a
    tracking controller must do, :func:`reference_activity`).

    Computed from the per-step channels (``result.steps``: every physics step), so they are the
    same whatever ``record_every`` the run was recorded with; one exception, from the recorded
    rows: ``estimate_outside_range_share``, the largest share of rows an adaptive estimate
    spends outside its physical range (``meta["estimate_ranges"]``, ABSMC's).
    """
    dt = float(result.meta["dt"])
    steps = result.steps
    n_steps = 0 if steps is None else int(steps.shape[0])
    duration = n_steps * dt
    out: dict[str, float] = {"duration_s": duration}
    if steps is None or n_steps == 0:
        return out
    cols = np.array([STEP_CHANNELS.index(c) for c in (
        "e", "n", "torque_motor", "p_a", "p_b", "p_acc", "power_shaft", "n_cmd")],
        dtype=np.int64)
    n_max, t_max = _limits(result)
    k_settle = _first_step_at(settle_s, dt, n_steps)
    periodic = math.isfinite(reference_period_s) and reference_period_s <= duration + 1e-9 * dt
    k_last = _first_step_at(duration - reference_period_s, dt, n_steps) if periodic else n_steps
    o = dict(zip(_PASS, _one_pass(steps, cols, dt, k_settle, k_last, rated_torque_Nm, n_max,
                                  t_max).tolist(), strict=True))
    if not math.isnan(float(steps[0, cols[0]])):
        n_after = n_steps - k_settle
        out["rms_error_m"] = math.sqrt(o["sum_e2"] / n_steps)
        out["max_abs_error_m"] = o["max_e"]
        out["max_abs_error_after_settle_m"] = o["max_e_after"] if n_after else math.nan
        out["rms_error_after_settle_m"] = (math.sqrt(o["sum_e2_after"] / n_after) if n_after
                                           else math.nan)
        if periodic:
            out["max_abs_error_last_period_m"] = o["max_e_last"]
    out["final_x_m"] = float(result.step("x")[-1])
    out["peak_speed_rpm"] = o["max_n"] * 60.0
    out["peak_torque_Nm"] = o["max_torque"]
    out["share_above_rated_torque"] = o["above_rated"] / n_steps
    for name in ("p_a", "p_b", "p_acc"):
        out[f"min_{name}_Pa"] = o[f"min_{name}"]
        out[f"max_{name}_Pa"] = o[f"max_{name}"]
    out["shaft_energy_positive_J"] = o["energy_positive"]
    out["chattering_rev_per_s2"] = o["chatter"] / duration
    period = dt * float(result.meta.get("control_every", 1))
    out["rms_command_rate_rev_per_s2"] = math.sqrt(o["chatter2"] / (period * duration))
    if math.isfinite(reference_activity_rev_per_s2):
        out["reference_activity_rev_per_s2"] = reference_activity_rev_per_s2
        out["command_activity_ratio"] = (
            out["chattering_rev_per_s2"] / reference_activity_rev_per_s2
            if reference_activity_rev_per_s2 > 0.0 else math.nan)
    out["share_at_limit"] = o["at_limit"] / n_steps
    ranges = result.meta.get("estimate_ranges") or {}
    shares = [float(np.mean((result[n] < lo) | (result[n] > hi)))
              for n, (lo, hi) in ranges.items() if n in result and len(result)]
    if shares:      # an adaptive controller: the largest share of rows any estimate is outside
        out["estimate_outside_range_share"] = max(shares)
    out.update(energy_metrics(result.meta.get("energy")))
    out.update(drive_metrics(steps, STEP_CHANNELS.index("torque_motor"), STEP_CHANNELS.index("n"),
                             dt, electrical if electrical is not None else Electrical(),
                             rated_torque_Nm, out.get("energy_input_J")))
    return out


def reference_activity(reference: object, kff_rev_per_m: float, duration_s: float,
                       period_s: float) -> float:
    """The total variation per second [rev/s^2] of the feed-forward command K_ff y_d'(t) sampled
    at the control instants over the run: what any controller's command must at least vary by
    to follow the reference (nan without a reference)."""
    if reference is None or duration_s <= 0.0:
        return math.nan
    from twin.physics.signals import sample_derivatives
    t = np.arange(round(duration_s / period_s)) * period_s
    rate = sample_derivatives(reference, t)[:, 1]
    return float(kff_rev_per_m * np.sum(np.abs(np.diff(rate))) / duration_s)


def energy_metrics(balance: dict[str, Any] | None) -> dict[str, float]:
    """The energy columns of a run's balance (``meta["energy"]``,
    twin.physics.energy.Balance.as_dict):
    every line, the losses and what was stored in total, and the losses' share of the input."""
    if not balance:
        return {}
    out = {f"energy_{key}_J": float(balance[f"{key}_J"]) for key in ENERGY_LINE_KEYS}
    out["energy_losses_J"] = float(balance["total_loss_J"])
    out["energy_stored_J"] = float(balance["total_stored_J"])
    inp = out["energy_input_J"]
    out["loss_share"] = out["energy_losses_J"] / inp if inp > 0.0 else math.nan
    out["energy_closure_relative"] = float(balance["closure_relative"])
    return out


def _limits(result: Result) -> tuple[float, float]:
    """The speed and torque limits of the drive that ran (``meta["drive"]``; inf: none)."""
    drive = result.meta.get("drive") or {}
    n_max, t_max = drive.get("speed_limit_rev_per_s"), drive.get("torque_limit_Nm")
    return (math.inf if n_max is None else float(n_max),
            math.inf if t_max is None else float(t_max))
