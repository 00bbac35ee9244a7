"""The event log of a run: intervals of valves open, end stops, saturation (from the drive the
result says ran), the mechanism's executed events, eq. 31 and divergence."""

from __future__ import annotations

import numpy as np

from twin.record.series import drive_limits
from twin.simulation.runner import Result

# -- events ----------------------------------------------------------------------------------------

#: Switches closer than this [s] belong to one interval of an event (a chattering valve).
EVENT_MERGE_S = 0.01


def _intervals(t: np.ndarray, on: np.ndarray, what: str) -> list[tuple[float, str, str]]:
    """One event per interval in which ``on`` holds, at its start: "<what> from t0 to t1 s"
    with the number of switches when intervals closer than EVENT_MERGE_S were merged; every
    interval is listed (never capped)."""
    if not on.size or not on.any():
        return []
    x = on.astype(np.int8)
    starts = [int(i) for i in np.nonzero(np.diff(x) == 1)[0] + 1]
    ends = [int(i) for i in np.nonzero(np.diff(x) == -1)[0] + 1]
    if on[0]:
        starts.insert(0, 0)
    if on[-1]:
        ends.append(len(on) - 1)
    merged: list[list[float]] = []          # [t0, t1, switches]
    for a, b in zip(starts, ends, strict=True):
        t0, t1 = float(t[a]), float(t[b])
        if merged and t0 - merged[-1][1] < EVENT_MERGE_S:
            merged[-1][1] = t1
            merged[-1][2] += 1
        else:
            merged.append([t0, t1, 1])
    out = []
    for t0, t1, n in merged:
        count = f" ({int(n)} switches)" if n > 1 else ""
        out.append((t0, "INFO", f"{what} from {t0:.4f} s to {t1:.4f} s{count}"))
    return out


def events(result: Result, *, stability: str | None = None, diverged: str | None = None,
           diverged_at_s: float | None = None) -> list[tuple[float, str, str]]:
    """Events of a run: valves, end stops, saturation against the limits of the drive that ran,
    eq. 31, divergence, and the mechanism's events the runner carried out (a payload picked up,
    set down); sorted by time. Everything from the result."""
    t = result.t
    torque_limit_Nm, speed_limit_rev_per_s = drive_limits(result)
    ev: list[tuple[float, str, str]] = []
    open_flow = 1e-7        # m^3/s (0.006 L/min): a valve passing more than this is open
    for ch, label in (("q_check_a", "check valve A"), ("q_check_b", "check valve B"),
                      ("q_relief_a", "relief valve A"), ("q_relief_b", "relief valve B")):
        ev += _intervals(t, result[ch] > open_flow, f"{label} open")
    x = result["x"]
    stop = np.abs(result["force_end_stop"]) > 1.0
    ev += _intervals(t, stop & (x < 0.5 * np.max(x) + 1e-9), "on the retracted end stop")
    ev += _intervals(t, stop & (x >= 0.5 * np.max(x) + 1e-9), "on the extended end stop")
    if torque_limit_Nm is not None:
        ev += _intervals(t, np.abs(result["torque_motor"]) >= torque_limit_Nm * (1 - 1e-9),
                         "motor torque saturated")
    if speed_limit_rev_per_s is not None:
        ev += _intervals(t, np.abs(result["n_cmd"]) > speed_limit_rev_per_s,
                         "speed command saturated")
    kg = float((result.meta.get("mechanism") or {}).get("payload_kg", 0.0))
    for done in result.meta.get("events", ()):
        what = "picked up" if done["kind"] == "attach" else "set down"
        at = float(done["t_s"])
        ev.append((at, "INFO", f"payload ({kg:g} kg) {what} at {at:g} s"))
    if stability is not None:
        ev.append((0.0, "WARN" if stability.startswith("warning") else "INFO", stability))
    if diverged is not None:
        ev.append((float(diverged_at_s if diverged_at_s is not None else t[-1]), "ERROR",
                   diverged))
    ev.sort(key=lambda e: e[0])
    return ev


