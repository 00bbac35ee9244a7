"""Tracking, effort and energy figures of one result (SI units; names carry the unit)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin.physics.electrical import DRIVE_KEYS, drive_summary
from twin.physics.electrical import PASS as DRIVE_PASS
from twin.physics.energy import LINE_KEYS as ENERGY_LINE_KEYS
from twin.physics.thermal import LEDGER_KEYS as THERMAL_KEYS
from twin.simulation.runner import Result

#: When only the metrics are wanted a run keeps every 100th row in its result (the metrics come
#: from every physics step whatever record_every is): ``run`` and ``paper`` without an output
#: that draws or writes rows, sweeps without recordings.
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
    "energy_losses_J", "energy_stored_J", "loss_share", "energy_closure_relative") + DRIVE_KEYS \
    + THERMAL_KEYS


def summarize(result: Result, *,
              reference_activity_rev_per_s2: float = math.nan) -> dict[str, float]:
    """Metrics of ``result`` from its totals (``result.totals``, twin/simulation/totals.py:
    every physics step, accumulated as the run went, with the run's rated torque, reference
    period, settling time and electrical data): tracking (when a reference was run), effort,
    pressures, energy, and the drive's electrical side and winding temperature.

    Effort: ``chattering_rev_per_s2`` is the command's total variation per second,
    sum |n_cmd(k) - n_cmd(k-1)| / T; ``rms_command_rate_rev_per_s2`` the RMS of dn_cmd/dt with
    the command held over its control period h, sqrt(sum (delta n_cmd)^2 / (h T));
    ``command_activity_ratio`` the total variation over the reference's own
    (``reference_activity_rev_per_s2``: that of the feed-forward command K_ff y_d', the least a
    tracking controller must do, :func:`reference_activity`);
    ``estimate_outside_range_share`` the largest share of the run an adaptive estimate spends
    outside its physical range (``meta["estimate_ranges"]``, ABSMC's). None depends on the row
    rate the run kept (``record_every``) or on how the run was cut into blocks.
    """
    tot = result.totals
    dt = float(result.meta["dt"])
    n_steps = 0 if tot is None else tot.steps_done
    duration = n_steps * dt
    out: dict[str, float] = {"duration_s": duration}
    if tot is None or n_steps == 0:
        return out
    o = tot.as_dict()
    if not math.isnan(o["sum_e2"]):
        n_after = n_steps - tot.k_settle
        out["rms_error_m"] = math.sqrt(o["sum_e2"] / n_steps)
        out["max_abs_error_m"] = o["max_e"]
        out["max_abs_error_after_settle_m"] = o["max_e_after"] if n_after > 0 else math.nan
        out["rms_error_after_settle_m"] = (math.sqrt(o["sum_e2_after"] / n_after)
                                           if n_after > 0 else math.nan)
        if tot.periodic and n_steps == tot.n_steps:
            out["max_abs_error_last_period_m"] = o["max_e_last"]
    out["final_x_m"] = o["x_last"]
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
    if len(tot.estimate_steps):  # an adaptive controller: the largest share of any estimate
        out["estimate_outside_range_share"] = float(np.max(tot.estimate_steps)) / n_steps
    out.update(energy_metrics(result.meta.get("energy")))
    out.update(drive_summary({k: o[k] for k in DRIVE_PASS}, n_steps, dt, tot.electrical,
                             tot.rated_torque_Nm, out.get("energy_input_J")))
    out.update(result.meta.get("thermal") or {})     # the thermal node's, when on
    return out


def reference_activity(reference: object, kff_rev_per_m: float, duration_s: float,
                       period_s: float) -> float:
    """The total variation per second [rev/s^2] of the feed-forward command K_ff y_d'(t) sampled
    at the control instants over the run: what any controller's command must at least vary by
    to follow the reference (nan without a reference)."""
    if reference is None or duration_s <= 0.0:
        return math.nan
    from twin.physics.signals import sample_derivatives
    n = round(duration_s / period_s)
    total, last = 0.0, math.nan
    for k0 in range(0, n, _CHUNK):           # in chunks: a long run's instants are many
        rate = sample_derivatives(reference, np.arange(k0, min(n, k0 + _CHUNK)) * period_s)[:, 1]
        if k0:
            total += abs(float(rate[0]) - last)
        total += float(np.sum(np.abs(np.diff(rate))))
        last = float(rate[-1])
    return float(kff_rev_per_m * total / duration_s)


_CHUNK = 1_000_000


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
