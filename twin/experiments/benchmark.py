"""``ddh-twin benchmark``: controllers judged by the protocol (docs/protocol.md).

Every controller runs in every asked setting (fidelity x sensor preset) with the values it was
tuned with for that setting (twin/control/tuned.json, or ``--tuned FILE`` from ``ddh-twin
tune --out``), else with its own defaults (its design; marked "untuned"), on the same case
families, with the same information and actuator limits (the setpoint aligned to the sensors'
latency, the drive's speed and torque limits):

* ``judged``: the paper's references and loads clear of the end stops (twin/experiments/cases.py
  JUDGED), the scored family;
* ``end-stop``: the paper's own six cases, which start on the retracted stop and return to it,
  judged apart (reproduced as the paper has them);
* held-out families no tuning saw: ``loads`` (a 14 kN load step, a constant 12 kN, on the
  clear references), ``mid-stroke`` (a step 50 -> 250 mm), ``long`` (the clear F1 sine for
  120 s), ``monte-carlo`` (plants of the shipped sweep monte-carlo-tuned), ``latency`` (the
  sensors one sample slower and faster than the alignment assumes; settings with latency only),
  ``sample-rate`` (the sensors and controller at half and twice the setting's period, where
  that is a whole number of physics steps) and ``noise`` (twice the pressure noise, ten times
  the encoder step; settings with noise only).

Runs whose outcome depends on the sensor noise (a preset with noise) run once per noise seed
(``seeds``: 0, 1, ...); a deterministic setting runs once. The scorecard of a controller in a
setting (:func:`scorecard`) gives tracking (median and worst RMS of the judged cases, their
spread over seeds), the worst error, divergences per family, effort (command activity over the
reference's own, RMS dn_cmd/dt, share of time at a limit), energy with the motor's losses
(electrical energy, mean copper loss) and motor load (RMS torque over rated, overloaded runs).
"""

from __future__ import annotations

import json
import math
import statistics
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from twin import scenario
from twin.control.tuned import SETTINGS as TUNED_SETTINGS
from twin.control.tuned import read_tuned, setting_changes, setting_key, setting_sized
from twin.core.errors import ConfigError
from twin.experiments import cases
from twin.physics.sensing import PRESETS
from twin.scenario import assembly
from twin.simulation.metrics import METRICS_RECORD_EVERY

#: The four settings judged by default.
SETTINGS = tuple(f"{f}/{s}" for f in ("paper", "full") for s in ("ideal", "realistic"))
#: The controllers judged by default.
CONTROLLERS = ("absmc", "pid", "p-ff", "pi-ad", "adrc")
FAMILIES = ("judged", "end-stop", "loads", "mid-stroke", "long", "monte-carlo", "latency",
            "sample-rate", "noise")
#: Monte-Carlo plants in the held-out family.
MONTE_CARLO = 4
#: The metrics each run keeps.
KEPT = ("rms_error_m", "max_abs_error_after_settle_m", "command_activity_ratio",
        "rms_command_rate_rev_per_s2", "share_at_limit", "rms_torque_over_rated",
        "copper_loss_mean_W", "energy_electrical_J", "motor_overloaded",
        "winding_temperature_steady_C", "estimate_outside_range_share")


def family_cases(family: str, sensing: str) -> tuple[cases.Case, ...]:
    """The cases of one family for a sensor preset (module doc)."""
    clear_sine, clear_multi = cases.CLEAR_OF_STOPS["simple-sine"], cases.CLEAR_OF_STOPS[
        "multi-sine"]
    preset = PRESETS[sensing]
    if family == "judged":
        return cases.JUDGED
    if family == "end-stop":
        return cases.HELD_OUT
    if family == "loads":
        return (cases.Case("clear sine, load step 14 kN at 5 s", "simple-sine",
                           {**clear_sine, "load.kind": "step", "load.after_N": 14000.0,
                            "load.t0_s": 5.0, "load.rise_time_s": 0.2}),
                cases.Case("clear multi-sine, constant 12 kN", "multi-sine",
                           {**clear_multi, "load.kind": "constant", "load.force_N": 12000.0}))
    if family == "mid-stroke":
        return tuple(c for c in cases.BEYOND if c.name.startswith("step 50"))
    if family == "long":
        return (cases.Case("clear sine F1 120 s", "simple-sine-f1",
                           {**clear_sine, "duration_s": 120.0}),)
    if family == "monte-carlo":
        return tuple(cases.Case(c.name, c.scenario, {**c.changes, **clear_sine})
                     for c in cases.monte_carlo(MONTE_CARLO))
    base = cases.JUDGED[1]                              # the clear F1 sine
    if family == "latency":
        d = int(preset.get("delay_samples", 0))
        if d == 0:
            return ()
        return tuple(cases.Case(f"{base.name}, latency {lag} samples (aligned to {d})",
                                base.scenario, {**base.changes, "sensing.delay_samples": lag,
                                                "sensing.assumed_delay_samples": d})
                     for lag in (d + 1, d - 1))
    if family == "sample-rate":
        period = float(preset.get("sample_period_s", 1e-4))
        out = []
        for factor in (0.5, 2.0):
            p = period * factor
            if p >= 1e-4 - 1e-15 and abs(round(p / 1e-4) * 1e-4 - p) < 1e-12:
                out.append(cases.Case(f"{base.name}, sample period {p * 1e3:g} ms",
                                      base.scenario, {**base.changes,
                                                      "sensing.sample_period_s": p}))
        return tuple(out)
    if family == "noise":
        if not (preset.get("pressure_noise_Pa") or preset.get("position_resolution_m")):
            return ()
        return (cases.Case(f"{base.name}, 2x pressure noise, 10x encoder step", base.scenario,
                           {**base.changes,
                            "sensing.pressure_noise_Pa": 2.0 * preset.get("pressure_noise_Pa",
                                                                          0.0),
                            "sensing.position_resolution_m": 10.0 * preset.get(
                                "position_resolution_m", 0.0)}),)
    raise ConfigError(f"--families: got {family!r}; allowed: {', '.join(FAMILIES)}")


@dataclass(frozen=True)
class Job:
    controller: str
    setting: str
    family: str
    case: cases.Case
    seed: int
    params: dict[str, Any] | None          # None: the controller's defaults


def check_settings(settings: Sequence[str]) -> None:
    for s in settings:
        fid, _, sens = s.partition("/")
        if fid not in TUNED_SETTINGS or sens not in PRESETS:
            raise ConfigError(f"--setting: got {s!r}; allowed: FIDELITY/SENSING with "
                              f"FIDELITY one of {', '.join(TUNED_SETTINGS)} and SENSING one of "
                              f"{', '.join(PRESETS)}")


def gains_of(kind: str, setting: str, tuned: dict[str, Any]) -> tuple[dict[str, Any] | None,
                                                                     str]:
    """(the values a controller runs with in a setting, how they were found: "untuned" (its
    defaults), "tuned (protocol N)", with the structural options the tuning kept (their
    values, or the names of options switched on: "ramp", "boundary-layer, projection") and
    ", infeasible" where no candidate met the tuning's constraints and the least infeasible
    one was kept)."""
    fid, _, sens = setting.partition("/")
    entry = tuned.get(setting_key(kind, fid, sens))
    if entry is None:
        return None, "untuned"
    options = [v if isinstance(v, str) else k
               for k, v in sorted((entry.get("options") or {}).items()) if v is not False]
    extra = "".join(f", {o}" for o in options)
    infeasible = ", infeasible" if float(entry.get("objective_m", 0.0)) >= 0.5 else ""
    return dict(entry["params"]), (f"tuned (protocol {entry.get('protocol', 1)}{extra}"
                                   f"{infeasible})")


def noisy(sensing: str) -> bool:
    p = PRESETS[sensing]
    return bool(p.get("pressure_noise_Pa") or p.get("position_noise_m"))


def jobs(controllers: Sequence[str], settings: Sequence[str], families: Sequence[str],
         seeds: int, tuned: dict[str, Any]) -> list[Job]:
    out = []
    for kind in controllers:
        for setting in settings:
            sens = setting.partition("/")[2]
            params, _ = gains_of(kind, setting, tuned)
            for family in families:
                for case in family_cases(family, sens):
                    for seed in range(seeds if noisy(sens) else 1):
                        out.append(Job(kind, setting, family, case, seed, params))
    return out


def run_job(job: Job) -> dict[str, Any]:
    """One run of the benchmark: its identity, status and the kept metrics."""
    fid, _, sens = job.setting.partition("/")
    changes: dict[str, Any] = {"controller.kind": job.controller, **setting_changes(fid),
                               "sensing.preset": sens}
    changes.update({f"controller.{k}": v for k, v in (job.params or {}).items()})
    changes.update({**job.case.changes, "seed": job.seed, "record_every": METRICS_RECORD_EVERY})

    def make() -> scenario.Scenario:
        scn = scenario.with_changes(scenario.load(job.case.scenario), changes)
        return scenario.with_changes(scn, setting_sized(scn))   # a valve drive's motor

    out = assembly.run_case(make)
    row = {"controller": job.controller, "setting": job.setting, "family": job.family,
           "case": job.case.name, "seed": job.seed, "status": out["status"],
           "diverged_at_s": out.get("diverged_at_s")}
    if out["status"] == "ok":
        row.update({k: float(out.get(k, math.nan)) for k in KEPT})
    else:
        row["message"] = out.get("message", "")
    return row


def run(controllers: Sequence[str], settings: Sequence[str] = SETTINGS,
        families: Sequence[str] = FAMILIES, *, seeds: int = 3, workers: int = 2,
        tuned_file: Path | None = None,
        progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """The benchmark (module doc): every run's row and the scorecards."""
    check_settings(settings)
    if seeds < 1:
        raise ConfigError(f"--seeds: got {seeds}; allowed: an integer >= 1")
    tuned = read_tuned(tuned_file)
    todo = jobs(controllers, settings, families, seeds, tuned)
    start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    with ThreadPoolExecutor(max(1, workers)) as pool:      # the compiled loop is nogil
        for row in pool.map(run_job, todo):
            rows.append(row)
            if progress is not None:
                progress(len(rows), len(todo))
    cards = [scorecard(kind, setting, [r for r in rows if r["controller"] == kind
                                       and r["setting"] == setting],
                       gains_of(kind, setting, tuned)[1])
             for kind in controllers for setting in settings]
    return {"protocol": {"families": list(families), "seeds": seeds,
                         "setpoint": "aligned to the sensors' latency (align_setpoint default)",
                         "judged_clearance_m": cases.CLEARANCE_M},
            "wall_s": round(time.perf_counter() - start, 1), "scorecards": cards, "runs": rows}


def _case_means(rows: Sequence[dict[str, Any]], key: str) -> list[float]:
    """Per case, the mean of ``key`` over its seeds (ok runs)."""
    by_case: dict[str, list[float]] = {}
    for r in rows:
        if r["status"] == "ok" and math.isfinite(r.get(key, math.nan)):
            by_case.setdefault(r["case"], []).append(r[key])
    return [statistics.fmean(v) for v in by_case.values()]


def scorecard(kind: str, setting: str, rows: Sequence[dict[str, Any]], gains: str
              ) -> dict[str, Any]:
    """One controller in one setting, in brief (module doc)."""
    judged = [r for r in rows if r["family"] == "judged"]
    ok = [r for r in judged if r["status"] == "ok"]
    rms = _case_means(judged, "rms_error_m")
    def spread(key: str) -> float:
        """The largest seed-to-seed standard deviation of ``key`` over the judged cases."""
        out = []
        for name in {r["case"] for r in ok}:
            v = [r[key] for r in ok if r["case"] == name]
            if len(v) > 1:
                out.append(statistics.stdev(v))
        return max(out) if out else 0.0

    fam: dict[str, Any] = {}
    for f in FAMILIES:
        part = [r for r in rows if r["family"] == f]
        if part:
            fam[f] = {"runs": len(part),
                      "diverged": sum(r["status"] == "diverged" for r in part),
                      "refused": sum(r["status"] == "refused" for r in part),
                      "rms_max_m": max(_case_means(part, "rms_error_m"), default=math.nan)}
    held = [r for r in rows if r["family"] not in ("judged", "end-stop")]

    def worst(key: str, part: Sequence[dict[str, Any]] = ok) -> float:
        vals = [r[key] for r in part if r["status"] == "ok" and math.isfinite(r[key])]
        return max(vals) if vals else math.nan

    def median(key: str) -> float:
        vals = _case_means(judged, key)
        return statistics.median(vals) if vals else math.nan

    return {
        "controller": kind, "setting": setting, "gains": gains,
        "judged_cases": len(rms), "judged_runs": len(judged),
        "judged_diverged": sum(r["status"] == "diverged" for r in judged),
        "judged_refused": sum(r["status"] == "refused" for r in judged),
        "judged_rms_median_m": statistics.median(rms) if rms else math.nan,
        "judged_rms_max_m": max(rms) if rms else math.nan,
        "judged_rms_seed_sd_max_m": spread("rms_error_m"),
        "judged_worst_abs_error_m": worst("max_abs_error_after_settle_m"),
        "held_out_runs": len(held),
        "held_out_diverged": sum(r["status"] == "diverged" for r in held),
        "activity_ratio_median": median("command_activity_ratio"),
        "rms_command_rate_median_rev_per_s2": median("rms_command_rate_rev_per_s2"),
        "share_at_limit_max": worst("share_at_limit"),
        "rms_torque_over_rated_max": worst("rms_torque_over_rated"),
        "copper_loss_mean_W": median("copper_loss_mean_W"),
        "copper_loss_seed_sd_max_W": spread("copper_loss_mean_W"),
        "energy_electrical_median_J": median("energy_electrical_J"),
        "estimate_outside_range_share_max": worst("estimate_outside_range_share"),
        "motor_overloaded_runs": sum(1 for r in rows if r["status"] == "ok"
                                     and r.get("motor_overloaded", 0.0) > 0.5),
        "families": fam,
    }


def table(result: dict[str, Any]) -> str:
    """The scorecards as a table (mm, W; one line per controller and setting)."""
    w = max([32, *(len(c["gains"]) for c in result["scorecards"])])     # the gains' column
    head = (f"{'setting':17s} {'controller':10s} {'gains':{w}s} {'RMS med':>9s} {'RMS max':>9s} "
            f"{'seed sd':>8s} {'worst':>8s} {'div':>7s} {'activity':>8s} {'dn/dt':>7s} "
            f"{'at lim':>6s} {'T/rated':>7s} {'copper':>7s} {'E_el':>8s}")
    lines = [head, f"{'':17s} {'':10s} {'':{w}s} {'[mm]':>9s} {'[mm]':>9s} {'[mm]':>8s} "
             f"{'[mm]':>8s} {'held':>7s} {'x ref':>8s} {'rev/s2':>7s} {'':>6s} {'max':>7s} "
             f"{'[W]':>7s} {'[kJ]':>8s}"]
    for c in sorted(result["scorecards"], key=lambda c: (c["setting"], c["controller"])):
        def mm(v: float) -> str:
            return "-" if not math.isfinite(v) else f"{v * 1e3:.4g}"
        div = f"{c['held_out_diverged'] + c['judged_diverged']}/" \
              f"{c['held_out_runs'] + c['judged_runs']}"
        lines.append(
            f"{c['setting']:17s} {c['controller']:10s} {c['gains']:{w}s} "
            f"{mm(c['judged_rms_median_m']):>9s} {mm(c['judged_rms_max_m']):>9s} "
            f"{mm(c['judged_rms_seed_sd_max_m']):>8s} {mm(c['judged_worst_abs_error_m']):>8s} "
            f"{div:>7s} {c['activity_ratio_median']:>8.3g} "
            f"{c['rms_command_rate_median_rev_per_s2']:>7.3g} "
            f"{c['share_at_limit_max']:>6.1%} {c['rms_torque_over_rated_max']:>7.2f} "
            f"{c['copper_loss_mean_W']:>7.1f} {c['energy_electrical_median_J'] / 1e3:>8.3g}")
    for c in sorted(result["scorecards"], key=lambda c: (c["setting"], c["controller"])):
        parts = [f"{f} {v['diverged']}/{v['runs']}" for f, v in c["families"].items()
                 if v["diverged"]]
        if parts:
            lines.append(f"diverged: {c['controller']} {c['setting']}: {', '.join(parts)}")
    refused = sorted({f"{r['controller']} {r['setting']}: {r['message']}"
                      for r in result["runs"] if r["status"] == "refused"})
    lines += [f"refused: {m}" for m in refused[:5]]
    lines.append("RMS med/max: over the judged cases (clear of the stops), each the mean over "
                 "its seeds; div: diverged runs over all runs; activity: command variation / "
                 "the reference's own (median); at lim: worst share of time at a drive limit; "
                 "T/rated: worst RMS torque / rated; copper, E_el: medians over the judged cases")
    return "\n".join(lines)


def write_json(result: dict[str, Any], path: Path) -> None:
    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list):
            return [clean(x) for x in v]
        return v
    path.write_text(json.dumps(clean(result), indent=1) + "\n", encoding="utf-8")


def picture(result: dict[str, Any], path: Path) -> None:
    """Tracking against effort and against robustness, one point per controller and setting
    (needs the extra ``plots``: matplotlib)."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ConfigError("--png: needs matplotlib; allowed after pip install "
                          "'ddh-twin[plots]'") from None
    from twin.control import CONTROLLERS as REGISTRY
    markers = dict(zip(SETTINGS, ("o", "s", "^", "D"), strict=True))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
    for c in result["scorecards"]:
        rms = c["judged_rms_max_m"]
        if not math.isfinite(rms):
            continue
        cfg = REGISTRY.get(c["controller"])
        colour = tuple(v / 255 for v in (cfg.colour if cfg is not None else (90, 90, 90)))
        style = {"color": colour, "marker": markers.get(c["setting"], "x"), "ms": 8,
                 "ls": "none", "label": f"{c['controller']} {c['setting']}"}
        ax1.plot(c["activity_ratio_median"], rms * 1e3, **style)
        runs = max(1, c["held_out_runs"] + c["judged_runs"])
        share = (c["held_out_diverged"] + c["judged_diverged"]) / runs
        ax2.plot(100.0 * share, rms * 1e3, **style)
    for ax, xlabel in ((ax1, "command activity / the reference's own (median, judged)"),
                       (ax2, "diverged runs [% of judged + held-out]")):
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("worst judged RMS error [mm]")
        ax.grid(True, which="both", alpha=0.3)
    ax1.set_xscale("log")
    ax2.set_xlim(-1.0, max(10.0, ax2.get_xlim()[1]))  # a readable axis when none diverged
    from twin.experiments.tune import ACTIVITY_LIMIT
    ax1.axvline(ACTIVITY_LIMIT, color="0.4", ls="--", lw=1.0)
    ax1.annotate(f"the tuning's limit, {ACTIVITY_LIMIT:g}x", (ACTIVITY_LIMIT, 1.0),
                 xycoords=("data", "axes fraction"), xytext=(4, -14),
                 textcoords="offset points", fontsize=8, color="0.3")
    ax2.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.suptitle("ddh-twin benchmark: tracking against effort and robustness")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def command(args: Any) -> int:
    """``ddh-twin benchmark``: the scorecards as a table, and --json / --png."""
    import sys

    from twin.control import CONTROLLERS as REGISTRY
    from twin.control.plugins import kind_of
    from twin.core.files import check_writable
    kinds = tuple(kind_of(k, "benchmark") for k in (args.controllers or CONTROLLERS))
    bad = [k for k in kinds if k not in REGISTRY or not REGISTRY[k].needs_reference]
    if bad:
        allowed = [k for k, c in REGISTRY.items() if c.needs_reference]
        raise ConfigError(f"benchmark: got controller {bad[0]!r}; allowed: "
                          f"{', '.join(allowed)}, or a user's FILE.py:CLASS")
    settings = tuple(args.setting or SETTINGS)
    check_settings(settings)
    families = tuple(f.strip() for f in args.families.split(",")) if args.families else FAMILIES
    for f in families:
        if f not in FAMILIES:
            raise ConfigError(f"--families: got {f!r}; allowed: {', '.join(FAMILIES)}")
    if args.workers < 1:
        raise ConfigError(f"--workers: got {args.workers}; allowed: an integer >= 1")
    outs = [Path(p) for p in (args.json, args.png) if p]
    for p, what in zip(outs, ("--json", "--png"), strict=False):
        check_writable(p, what)
    tuned_file = Path(args.tuned) if args.tuned else None
    if tuned_file is not None and not tuned_file.is_file():
        raise ConfigError(f"--tuned: {args.tuned!r} not found; allowed: a tuned file written "
                          "by ddh-twin tune --out")

    def say(done: int, total: int) -> None:
        if done == total or done % 20 == 0:
            print(f"  {done}/{total} runs", file=sys.stderr, flush=True)

    result = run(kinds, settings, families, seeds=args.seeds, workers=args.workers,
                 tuned_file=tuned_file, progress=say)
    print(table(result))
    print(f"{len(result['runs'])} runs in {result['wall_s']:.0f} s")
    if args.json:
        write_json(result, Path(args.json))
        print(f"written to {args.json}")
    if args.png:
        picture(result, Path(args.png))
        print(f"written to {args.png}")
    return 0
