"""``ddh-twin analyze energy``: where a run's energy goes (twin/physics/energy.py), as a loss
table, per cycle of a periodic reference, as JSON and as a stacked-bar picture."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from twin.physics import energy
from twin.physics.energy import Balance

#: Above this share of the input the coupling's numerical work is reported as a warning.
SCHEME_WARNING = 0.01

#: The bar chart's segments: (label, lines of a balance summed into it).
SEGMENTS = energy.GROUPS


def cycle_table(result: Any, period_s: float) -> str:
    """The balance of every whole cycle of a periodic reference (the slide's run)."""
    t = result.t
    t_end = float(t[-1]) + (float(t[1] - t[0]) if len(t) > 1 else 0.0)   # the last row's end
    rows = [f"{'cycle [s]':<14} {'input [J]':>12} {'losses [J]':>12} {'stored [J]':>12} "
            f"{'load [J]':>12} {'scheme [J]':>12} {'closure':>9}"]
    k = 0
    while (k + 1) * period_s <= t_end + 1e-9:
        b = energy.between(result, k * period_s, (k + 1) * period_s)
        rows.append(f"{k * period_s:6.2f}-{(k + 1) * period_s:<7.2f} {b.input_J:12.5g} "
                    f"{b.total('loss'):12.5g} {b.total('stored'):12.5g} {b.total('work'):12.5g}"
                    f" {b.total('scheme'):12.3g} {b.closure_relative:9.1e}")
        k += 1
    if k == 0:
        rows.append(f"(the run, {t_end:g} s, holds no whole cycle of {period_s:g} s)")
    return "\n".join(rows)


def command(args: Any) -> str:
    """``ddh-twin analyze energy SCENARIO``: the CLI's arguments checked, the report."""
    from twin import scenario
    scn = scenario.load(args.scenario, args.set, controller=args.controller)
    if args.tuned:
        scn = scenario.with_changes(scn, {"controller.tuned": True})
    return analyze(scn, args.json, args.png, args.cycles, getattr(args, "recordings", ()))


def analyze(scn: Any, json_path: str | None = None, png: str | None = None,
            cycles: bool = False, recordings: Any = ()) -> str:
    """Run the scenario and report its energy per component (the CLI's body); the
    ``recordings`` ((path, None) a file, ("live", sink) a viewer) hold the run with the power
    of every component that took at least 1 % of the input beside the position, and the
    balance table under the scene."""
    from twin.core import files
    from twin.scenario import assembly
    for path, flag in ((json_path, "--json"), (png, "--png")):
        if path:
            files.check_writable(Path(path), flag)
    result, metrics = assembly.execute(scn)
    bal = result_balance(result)
    who = result.meta["controller"] + ("*" if scn.controller.tuned else "")
    text = [f"{scn.name}: {scn.fidelity} fidelity, {who}, {bal.duration_s:g} s", bal.table()]
    if math.isfinite(metrics.get("loss_share", math.nan)):
        text.append(f"losses {100 * metrics['loss_share']:.2f} % of the shaft input")
    share = abs(bal.lines["scheme"]) / max(abs(bal.input_J), 1e-300)
    if share > SCHEME_WARNING:
        text.append(f"warning: the coupling's numerical work is {100 * share:.3g} % of the "
                    "input: this run has motion too fast for its step, so its energies are "
                    "not converged (it is first order in dt: compare with --set "
                    f"dt_s={scn.dt_s / 2:g})")
    if cycles:
        period = getattr(scn.reference.build(), "period_s", math.inf)
        if not math.isfinite(period) or result.meta["energy_coefficients"]["general"]:
            from twin.core.errors import ConfigError
            raise ConfigError("--cycles: needs a periodic reference and the slide; this "
                              "scenario has " + ("a mechanism" if math.isfinite(period)
                                                 else "no periodic reference"))
        text.append(cycle_table(result, period))
    if json_path:
        import json
        Path(json_path).write_text(json.dumps(result.meta["energy"], indent=2) + "\n")
        text.append(f"balance written to {json_path}")
    if png:
        bars_png(png, {f"{scn.name} ({who})": bal})
        text.append(f"written to {png}")
    for target, sink in recordings:
        from twin import record
        doc = "\n".join(["```", *text[:2], "```"])
        record.write_scenario_run(target, result, scn, sink=sink,
                                  extra_panels=("signals/power_flows", "signals/power"),
                                  document=("Energy balance over the run", doc))
        if sink is None:
            text.append(f"recording written to {target}")
    return "\n".join(text)


def result_balance(result: Any) -> Balance:
    """A result's whole-run balance (``meta["energy"]``) as a :class:`Balance`."""
    return energy.from_dict(result.meta["energy"])


def segments(bal: Balance) -> dict[str, float]:
    """The bar chart's segments of a balance [J]."""
    return {label: sum(bal.lines[line] for line in lines) for label, lines in SEGMENTS}


def bars_png(path: str, balances: dict[str, Balance], title: str = "") -> None:
    """Stacked bars, one per run: where the shaft input went, in % of it (extra ``plots``)."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        from twin.core.errors import ConfigError
        raise ConfigError("--png: needs matplotlib (pip install 'ddh-twin[plots]')") from None
    labels = list(balances)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(labels) + 3.0), 4.8))
    bottom_pos = [0.0] * len(labels)
    bottom_neg = [0.0] * len(labels)
    for seg, _ in SEGMENTS:
        vals = []
        for b in balances.values():
            inp = b.input_J
            vals.append(100.0 * segments(b)[seg] / inp if inp else 0.0)
        if not any(abs(v) > 1e-3 for v in vals):
            continue
        base = [bottom_pos[i] if v >= 0 else bottom_neg[i] for i, v in enumerate(vals)]
        ax.bar(range(len(labels)), vals, bottom=base, label=seg)
        for i, v in enumerate(vals):
            if v >= 0:
                bottom_pos[i] += v
            else:
                bottom_neg[i] += v
    ax.set_xticks(range(len(labels)), labels, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("% of the shaft input")
    ax.axhline(100.0, color="0.5", lw=0.8, ls="--")
    ax.set_title(title or "Where the energy goes")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
