"""What ``ddh-twin calibrate`` prints and writes: the estimates with their intervals and
correlations, the residuals in the training and held-out windows, the calibrated scenario as
TOML (twin/rig/calibrate.py fits)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from twin import scenario
from twin.core.errors import ConfigError
from twin.rig import log as rig_log
from twin.rig.calibrate import Calibration, calibrate, fit_keys


def report(cal: Calibration) -> str:
    lines = [f"{'key':40s} {'start':>11s} {'estimate':>11s} {'95 % interval':>25s}"]
    for e in cal.estimates:
        lo = "open" if e.lo95 is None else f"{e.lo95:.5g}"
        hi = "open" if e.hi95 is None else f"{e.hi95:.5g}"
        note = "" if e.identified else "  no interval: the model does not reach the log " \
            "(an effective value)" if cal.unreached else "  NOT IDENTIFIABLE from this log" + (
            "" if (e.lo95 is None and e.hi95 is None) else
            f" ({'below' if e.lo95 is None else 'above'} the estimate)") + (
            ": kept at its start")
        lines.append(f"{e.key:40s} {e.start:11.5g} {e.value:11.5g} {lo:>12s} .. {hi:<11s}{note}")
    if len(cal.estimates) > 1:
        lines.append("correlation (Gauss-Newton at the optimum; nan: a key without effect):")
        for e, row in zip(cal.estimates, cal.correlation, strict=True):
            lines.append(f"  {e.key:38s} " + " ".join(f"{v:6.3f}" for v in row))
    lines.append(f"cost |r|^2 = {cal.cost:.4g} over {cal.n} weighted residuals (misfit scale "
                 f"{cal.scale:.3g}; correlation time {cal.correlation_time:.3g} samples, "
                 f"{cal.n_effective:.0f} effective), {cal.runs} runs")
    if cal.unreached:
        lines.append(f"the model does not reach the log: the residual's RMS is "
                     f"{math.sqrt(cal.scale):.2g} x the noise the log shows (above 10 x), so no "
                     "interval is given; the estimates are this model's effective values")
    elif cal.model_error:
        lines.append(f"model error dominates: the residual's RMS is "
                     f"{math.sqrt(cal.scale):.2g} x the noise the log shows, correlated over "
                     f"{cal.correlation_time:.3g} samples; the intervals are widened by the "
                     "misfit, the correlation and the block jackknife")
    lines.append(f"training window {cal.train[0]:g}-{cal.train[1]:g} s:")
    lines.append(rig_log.report(cal.residuals_train))
    if cal.validate:
        lines.append(f"validation window {cal.validate[0]:g}-{cal.validate[1]:g} s "
                     "(held out):")
        lines.append(rig_log.report(cal.residuals_validate))
    return "\n".join(lines)


# -- the calibrated scenario as TOML ------------------------------------------------------------

def scenario_toml(base: str, sets: list[str], cal: Calibration, log_name: str) -> str:
    """The base scenario with the --set changes and the calibrated keys, written from its typed
    form (twin/scenario/writer.py: canonical SI keys, so ``ddh-twin run`` takes it whatever
    spelling the base used), the intervals in its header."""
    scn = scenario.load(base, sets)
    scn = scenario.with_changes(scn, {k: v for k, v in cal.values().items() if k != "delay_s"})
    scn = scenario.with_changes(scn, {"description":
                                      f"{scn.description or scn.name} (calibrated to {log_name})"})
    head = [f"{base} calibrated to the log {log_name} (ddh-twin calibrate)"]
    for e in cal.estimates:
        lo = "open" if e.lo95 is None else f"{e.lo95:.6g}"
        hi = "open" if e.hi95 is None else f"{e.hi95:.6g}"
        head.append(f"{e.key} = {e.value:.6g}, 95 % interval {lo} .. {hi}" if e.identified
                    else f"{e.key} = {e.value:.6g}: the model does not reach the log, an "
                    "effective value, no interval" if cal.unreached
                    else f"{e.key}: not identifiable from this log, kept at {e.start:.6g}")
    return scenario.write(scn, head)


def command(args: Any) -> str:
    """``ddh-twin calibrate LOG --scenario BASE --fit KEY[,KEY...]``: the CLI's body."""
    from twin.core import files

    def window(text: str | None, flag: str) -> tuple[float, float] | None:
        if text is None:
            return None
        try:
            a, b = (float(v) for v in text.split(":"))
        except ValueError:
            raise ConfigError(f"{flag} {text}: allowed: START:END in seconds from the log's "
                              "start (e.g. 0:3.5)") from None
        return a, b
    bounds: dict[str, tuple[float, float]] = {}
    for b in args.bounds:
        key, _, rng = b.partition("=")
        try:
            lo, hi = (float(v) for v in rng.split(":"))
        except ValueError:
            raise ConfigError(f"--bounds {b}: allowed: KEY=LO:HI (numbers in the key's "
                              "unit)") from None
        bounds[key] = (lo, hi)
    if args.out:
        files.check_writable(Path(args.out), "--out")
    mapping = dict(files.parse_assignment(m, "--map") for m in args.map)
    log = rig_log.read(args.log, {k: str(v) for k, v in mapping.items()})
    scn = scenario.load(args.scenario, args.set)
    keys = fit_keys(scn, [k for k in ",".join(args.fit).split(",") if k], bounds, log,
                    not args.keep_start)
    train = window(args.train, "--train")
    validate = window(args.validate, "--validate")
    cal = calibrate(log, scn, keys, args.drive, train, validate, args.workers)
    text = [report(cal)]
    if args.out:
        Path(args.out).write_text(scenario_toml(args.scenario, args.set, cal, log.name))
        text.append(f"calibrated scenario written to {args.out}")
    return "\n".join(text)
