"""The paper's experiments (section 4): six cases, ABSMC against three baselines, two sensings.

Every controller of a comparison gets the same reference (with its analytic derivatives), the
same sensor model and the same sample rate; the baselines are those of twin/control (``pid``
position only, ``p-ff`` P + velocity feed-forward, ``pi-ad`` PI + feed-forward + active damping).
The paper's claims are judged against the **best** baseline, case by case.

Sensings:
  * ``ideal`` -- the paper's case: x, x', x'' exact, every physics step (10 kHz), no delay;
  * ``realistic`` -- twin.physics.sensing.PRESETS["realistic"], as a DDH servo drive has it: a 2 kHz
    position loop (0.5 ms, the cycle of common motion controllers), a 1 um encoder (a
    magnetostrictive or incremental linear sensor), pressure transducers of 250 bar full scale
    with 0.1 % FS noise (sigma 25 kPa) and 1 kHz bandwidth, one sample of delay, and velocity and
    acceleration from the extended-state observer of twin/physics/sensing.py at 100 Hz.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from twin import scenario
from twin.core.errors import ConfigError
from twin.physics.sensing import PRESETS
from twin.scenario import assembly
from twin.simulation.metrics import METRICS_RECORD_EVERY

CASES = ("simple-sine", "simple-sine-f1", "simple-sine-f2",
         "multi-sine", "multi-sine-f1", "multi-sine-f2")
CONTROLLERS = ("absmc", "pid", "p-ff", "pi-ad")
BASELINES = CONTROLLERS[1:]
#: The paper's figures and the cases each shows (figs. 6 and 8 have an F1 and an F2 half).
FIGURES = {5: ("simple-sine",), 6: ("simple-sine-f1", "simple-sine-f2"),
           7: ("multi-sine",), 8: ("multi-sine-f1", "multi-sine-f2")}

#: The sensings the paper's cases run under: the presets of twin.physics.sensing.PRESETS, as typed
#: changes.
SENSINGS: dict[str, dict[str, Any]] = {name: {"sensing.preset": name} for name in PRESETS}
#: Keep every 100th physics step in the result when only the metrics are wanted: the metrics
#: come from every step whatever this is (twin.simulation.runner), and recording fewer rows is ~40
#: % faster.
METRICS_ONLY: dict[str, Any] = {"record_every": METRICS_RECORD_EVERY}

OnResult = Callable[[str, str, Any], None]

#: A controller name ending in this runs with its tuned values (twin/experiments/tune.py) for the
#: setting.
TUNED_MARK = "*"


def tuned_for(controllers: tuple[str, ...], fidelity: str, sensing: str) -> tuple[str, ...]:
    """The tuned rows (``kind*``) that exist for a setting, of the given kinds."""
    from twin.control.tuned import read_tuned, setting_key
    table = read_tuned()
    return tuple(f"{c}{TUNED_MARK}" for c in controllers
                 if setting_key(c, fidelity, sensing) in table)


def run_case(case: str, controller: str, fidelity: str = "paper",
             changes: Mapping[str, Any] | None = None, on_result: OnResult | None = None
             ) -> dict[str, Any]:
    """One shipped case's row (twin.scenario.assembly.run_case, the one case runner and status
    vocabulary): {"status": "ok", "diverged_at_s": None, ..., metrics} or
    {"status": "diverged", "diverged_at_s": t, "message": ...}.

    ``changes`` are typed values by dotted key (twin.scenario.with_changes), applied after the
    controller kind and the fidelity. ``on_result(case, controller, result)`` sees the full
    result (the partial one if it diverged) before it is dropped: that is how figures are made
    without keeping every run.
    """
    tuned = controller.endswith(TUNED_MARK)       # "pi-ad*": its tuned values for the setting

    def make() -> scenario.Scenario:
        return scenario.with_changes(scenario.load(case), {
            "controller.kind": controller.removesuffix(TUNED_MARK), "fidelity": fidelity,
            **(changes or {}), **({"controller.tuned": True} if tuned else {})})
    seen = None if on_result is None else (lambda _scn, result: on_result(case, controller,
                                                                          result))
    out = assembly.run_case(make, seen)
    if out["status"] == "refused":             # the paper's own cases: a bad change is the user's
        raise ConfigError(out["message"])
    return out


def _run_job(job: tuple[str, str, str, dict[str, Any], float | None]
             ) -> tuple[dict[str, Any], dict[str, Any] | None]:
    case, ctl, fidelity, changes, trace_hz = job
    traces = Traces(trace_hz) if trace_hz else None
    metrics = run_case(case, ctl, fidelity, changes, traces)
    return metrics, (traces.data.get((case, ctl)) if traces is not None else None)


def run_all(fidelity: str = "paper", changes: Mapping[str, Any] | None = None,
            on_result: OnResult | None = None, *, workers: int = 1,
            controllers: tuple[str, ...] = CONTROLLERS, trace_hz: float | None = None,
            traces_out: dict[tuple[str, str], dict[str, Any]] | None = None,
            progress: Callable[[int, int], None] | None = None,
            ) -> dict[str, dict[str, Any]]:
    """Every case with every controller: {case: {controller: metrics}}.

    ``workers`` > 1 runs them on that many threads (results identical to one); then
    ``on_result`` is not available: with ``trace_hz`` each run's decimated x, y_d, e (as
    :class:`Traces` keeps them) are put into ``traces_out`` instead.
    """
    jobs = [(case, c, fidelity, dict(changes or {}), trace_hz)
            for case in CASES for c in controllers]
    if workers > 1:
        if on_result is not None:
            raise ValueError("run_all: on_result needs workers = 1; use trace_hz")
        with ThreadPoolExecutor(max_workers=workers) as pool:    # the compiled loop is nogil
            outs = []
            for out in pool.map(_run_job, jobs):
                outs.append(out)
                if progress is not None:
                    progress(len(outs), len(jobs))
    else:
        outs = []
        for job in jobs:
            if on_result is not None:
                outs.append((run_case(job[0], job[1], fidelity, job[3], on_result), None))
            else:
                outs.append(_run_job(job))
            if progress is not None:
                progress(len(outs), len(jobs))
    results: dict[str, dict[str, Any]] = {case: {} for case in CASES}
    for (case, c, *_), (metrics, tr) in zip(jobs, outs, strict=True):
        results[case][c] = metrics
        if tr is not None and traces_out is not None:
            traces_out[(case, c)] = tr
    return results


class Traces:
    """Decimated x, y_d, e of each (case, controller), collected through ``on_result``; a
    diverged run's partial rows carry ``diverged_at_s`` too."""

    def __init__(self, rate_hz: float = 1000.0) -> None:
        self.rate_hz = rate_hz
        self.data: dict[tuple[str, str], dict[str, Any]] = {}

    def __call__(self, case: str, controller: str, result: Any) -> None:
        from twin.record import stride_for
        k = stride_for(result, self.rate_hz)
        self.data[(case, controller)] = {n: result[n][::k].copy() for n in ("t", "x", "y_d", "e")}
        if "diverged_at_s" in result.meta:
            self.data[(case, controller)]["diverged_at_s"] = result.meta["diverged_at_s"]


def best_baseline(row: dict[str, Any], key: str = "rms_error_m") -> tuple[str | None, float]:
    """(name, value) of the baseline (every controller but ABSMC) with the smallest ``key`` that
    ran to the end."""
    ok = [(m[key], b) for b, m in row.items()
          if not b.startswith("absmc") and m["status"] == "ok"]
    if not ok:
        return None, math.nan
    v, b = min(ok)
    return b, v


def _mm(m: dict[str, Any], key: str) -> str:
    if m["status"] != "ok":
        return f"div@{m['diverged_at_s']:.3g}s"
    v = m[key] * 1e3
    return f"{v:.4f}" if v >= 1e-3 or v == 0.0 else f"{v:.3g}"      # nanometres stay visible


def table(results: dict[str, dict[str, Any]]) -> str:
    """Per case: RMS error of every controller [mm] (``kind*``: tuned for the setting), ABSMC's
    and the best baseline's max |e| after 1 s [mm], the ratio best baseline RMS / ABSMC RMS
    (< 1: the baseline is better; against tuned ABSMC too where it ran), and the best
    baseline's share of time at a drive limit."""
    ctls = list(dict.fromkeys(c for row in results.values() for c in row))
    star = any(c == "absmc" + TUNED_MARK for c in ctls)
    head = (f"{'case':15s}" + "".join(f" {c + ' rms':>12s}" for c in ctls)
            + f" {'absmc max>1s':>12s} {'best':>7s} {'best max>1s':>11s} {'best/absmc':>10s}"
            + (f" {'best/absmc*':>11s}" if star else "") + f" {'best lim':>8s}")
    lines = [head + "   [mm]", "-" * len(head)]

    def ratio(v: float, a: dict[str, Any] | None) -> float:
        return v / a["rms_error_m"] if a is not None and a["status"] == "ok" else math.nan

    for case, row in results.items():
        b, v = best_baseline(row)
        a = row.get("absmc")
        cells = "".join(f" {_mm(row[c], 'rms_error_m'):>12s}" for c in ctls)
        best_max = _mm(row[b], "max_abs_error_after_settle_m") if b is not None else "-"
        lim = f"{row[b].get('share_at_limit', math.nan):.1%}" if b is not None else "-"
        lines.append(f"{case:15s}{cells} "
                     f"{_mm(a, 'max_abs_error_after_settle_m') if a else '-':>12s} "
                     f"{b or '-':>7s} {best_max:>11s} {ratio(v, a):10.3g}"
                     + (f" {ratio(v, row.get('absmc' + TUNED_MARK)):11.3g}" if star else "")
                     + f" {lim:>8s}")
    return "\n".join(lines)


def _per_case(results: dict[str, dict[str, Any]], label: str, units: str, needs: str,
              cell: Callable[[dict[str, Any]], str]) -> list[str]:
    """A table of one cell per case and controller (``cell(metrics)``, 17 characters; "-"
    where the run did not finish or has no ``needs`` metric)."""
    ctls = list(dict.fromkeys(c for row in results.values() for c in row))
    head = f"{'case':15s}" + "".join(f" {c + ' ' + label:>17s}" for c in ctls)
    lines = [head + f"   [{units}]", "-" * len(head)]
    for case, row in results.items():
        lines.append(f"{case:15s}" + "".join(
            cell(row[c]) if row[c]["status"] == "ok" and needs in row[c] else f" {'-':>17s}"
            for c in ctls))
    return lines


def effort_table(results: dict[str, dict[str, Any]]) -> str:
    """Per case and controller the command's activity over the reference's own (its total
    variation over that of the feed-forward K_ff y_d', docs/protocol.md) and the share of time
    at a drive limit."""
    return "\n".join(_per_case(
        results, "act, lim", "x ref, %", "command_activity_ratio",
        lambda m: f" {m['command_activity_ratio']:8.3g} {100 * m['share_at_limit']:7.1f} "))


def drive_table(results: dict[str, dict[str, Any]]) -> str:
    """Per case and controller what the motor pays (twin/physics/electrical.py): RMS torque over
    the rated torque, the mean copper loss [W] and ``!`` where the motor is overloaded (RMS
    torque above rated, or the duty's steady winding temperature above its limit)."""
    lines = _per_case(results, "T/Tr, Pcu", "-, W", "rms_torque_over_rated",
                      lambda m: f" {m['rms_torque_over_rated']:7.2f} "
                                f"{m['copper_loss_mean_W']:8.1f}"
                                f"{'!' if m['motor_overloaded'] else ' '}")
    done = [m for row in results.values() for m in row.values()
            if m["status"] == "ok" and "rms_torque_over_rated" in m]
    over = sum(int(bool(m["motor_overloaded"])) for m in done)
    lines.append(f"! the motor overloaded (RMS torque above rated or its winding over the limit "
                 f"for this duty): {over} of {len(done)} runs")
    return "\n".join(lines)
