"""``ddh-twin compare-drives SCENARIO``: the DDH against the valve-controlled drive it replaces,
on the same cylinder, load, cycle and sensing (issue 33, docs/results.md "DDH against the valve
drive").

Both drives run in ``full`` fidelity (the valve drive exists only there). The DDH runs the
scenario's circuit; each valve drive (one per supply kind: a fixed pump with a relief valve,
a pressure-compensated pump, a load-sensing pump; twin/physics/valve_drive.py) runs the
scenario's cylinder and mechanics with ``circuit.topology = "valve"``, the scenario's
``[plant.supply]`` and ``[plant.servo_valve]``, and its motor sized to the supply
(valve_drive.sized_motor_keys: the same motor model and loss shares scaled to the supply's
torque and speed). Each drive runs its own controller kind, with the committed tuned values of
its own setting when ``--tuned`` is given (``full`` | ``full-valve``, ddh-twin tune); ABSMC's
law is the DDH's, so a valve drive runs ``--valve-controller`` (default pi-ad) in its place.

Reported per drive: tracking (RMS and largest error), effort (the command's activity over the
reference's, the share of time at a limit), the energy at the shaft and from the DC link
(the motor's copper, iron and inverter losses added), per cycle of a periodic reference, and
where it went: the balance's lines grouped (:data:`GROUPS`), the valve lands' throttling and
the relief valves as shares of the input; then DDH's saving against each valve drive,
1 - E_DDH / E_valve, from the DC link.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from twin.core.errors import ConfigError
from twin.physics import energy

#: The valve drives compared: (label, supply.pump).
VALVE_DRIVES = (("valve, fixed pump", "fixed"), ("valve, PC pump", "compensated"),
                ("valve, LS pump", "load-sensing"))

#: Where the energy goes, grouped for the table and the bars: (label, balance lines or
#: electrical metrics "@..."): the motor's electrical losses, then twin.physics.energy.GROUPS.
GROUPS = ((("motor (copper, iron, inverter)",
            ("@energy_copper_J", "@energy_iron_J", "@energy_inverter_J")),) + energy.GROUPS)


def variants(scn: Any, valve_controller: str) -> dict[str, Any]:
    """The DDH and the valve drives of a scenario, by label (module doc)."""
    from twin import scenario
    from twin.control.tuned import setting_sized
    if scn.nominal_plant.circuit.topology == "valve":
        raise ConfigError("compare-drives: the scenario is already a valve drive "
                          "(circuit.topology = 'valve'); allowed: a DDH scenario")
    ddh = scenario.with_changes(scn, {"fidelity": "full"})
    out = {"DDH": ddh}
    kind = valve_controller if ddh.controller.kind == "absmc" else ddh.controller.kind
    for label, supply in VALVE_DRIVES:
        v = scenario.with_changes(ddh, {"plant.circuit.topology": "valve",
                                        "plant.supply.pump": supply})
        changes: dict[str, Any] = dict(setting_sized(v))
        if kind != ddh.controller.kind:
            changes["controller.kind"] = kind
            changes["controller.tuned"] = ddh.controller.tuned
        out[label] = scenario.with_changes(v, changes)
    return out


def measure(scn: Any) -> dict[str, Any]:
    """One drive's run: its metrics, its balance's groups [J] and the period of its cycle."""
    from twin.physics.energy import from_dict
    from twin.scenario import assembly
    result, metrics = assembly.execute(scn)
    bal = from_dict(result.meta["energy"])
    groups = {}
    for label, lines in GROUPS:
        groups[label] = sum(float(metrics[ln[1:]]) if ln.startswith("@") else bal.lines[ln]
                            for ln in lines)
    period = getattr(scn.reference.build(), "period_s", math.inf)
    cycles = scn.duration_s / period if math.isfinite(period) and period > 0 else math.nan
    cycles = cycles if cycles >= 1.0 - 1e-9 else math.nan      # per cycle: whole ones only
    who = result.meta["controller"] + ("*" if scn.controller.tuned else "")
    return {"controller": who, "metrics": metrics, "groups": groups, "cycles": cycles,
            "shaft_J": bal.input_J, "electrical_J": float(metrics["energy_electrical_J"]),
            "closure_relative": bal.closure_relative,
            "throttling_share": groups["throttling (valve lands)"] / bal.input_J,
            "relief_share": groups["relief valves"] / bal.input_J}


def compare(scn: Any, valve_controller: str = "pi-ad") -> dict[str, dict[str, Any]]:
    """Every drive of :func:`variants` measured, with DDH's saving against each."""
    out = {label: measure(v) for label, v in variants(scn, valve_controller).items()}
    e_ddh = out["DDH"]["electrical_J"]
    for label, m in out.items():
        m["ddh_saving"] = math.nan if label == "DDH" else 1.0 - e_ddh / m["electrical_J"]
    return out


def table(name: str, runs: dict[str, dict[str, Any]]) -> str:
    """The side-by-side table of :func:`compare`."""
    labels = list(runs)
    w = 18

    def row(title: str, values: list[str]) -> str:
        return f"{title:<46}" + "".join(f"{v:>{w}}" for v in values)
    m = [runs[k]["metrics"] for k in labels]
    cyc = runs["DDH"]["cycles"]
    lines = [f"{name}: DDH against the valve drive (full fidelity, "
             f"{runs['DDH']['metrics'].get('duration_s', 0):g} s"
             + (f", {cyc:g} cycles)" if math.isfinite(cyc) else ")"),
             row("", labels), row("controller", [runs[k]["controller"] for k in labels]),
             row("RMS error [mm]", [f"{1e3 * x['rms_error_m']:.4g}" for x in m]),
             row("max |error| [mm]", [f"{1e3 * x['max_abs_error_m']:.4g}" for x in m]),
             row("command activity / reference's",
                 [f"{x.get('command_activity_ratio', math.nan):.3g}" for x in m]),
             row("share of time at a limit", [f"{x['share_at_limit']:.3g}" for x in m]),
             row("energy at the shaft [J]", [f"{runs[k]['shaft_J']:.5g}" for k in labels]),
             row("energy from the DC link [J]",
                 [f"{runs[k]['electrical_J']:.5g}" for k in labels])]
    if math.isfinite(cyc):
        lines.append(row("  per cycle [J]", [f"{runs[k]['electrical_J'] / runs[k]['cycles']:.5g}"
                                             for k in labels]))
    for g, _ in GROUPS:
        lines.append(row(f"  {g} [J]", [f"{runs[k]['groups'][g]:.4g}" for k in labels]))
    lines += [row("throttling, share of the shaft input",
                  [f"{100 * runs[k]['throttling_share']:.1f} %" for k in labels]),
              row("relief, share of the shaft input",
                  [f"{100 * runs[k]['relief_share']:.1f} %" for k in labels]),
              row("energy closure (of the scale)",
                  [f"{runs[k]['closure_relative']:.1e}" for k in labels]),
              row("DDH's saving (1 - E_DDH / E_valve, DC link)",
                  ["" if k == "DDH" else f"{100 * runs[k]['ddh_saving']:.1f} %"
                   for k in labels])]
    return "\n".join(lines)


def bars_png(path: str, title: str, runs: dict[str, dict[str, Any]]) -> None:
    """Stacked horizontal bars, one per drive: where each joule from the DC link went [kJ]
    (extra ``plots``)."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ConfigError("--png: needs matplotlib (pip install 'ddh-twin[plots]')") from None
    labels = list(runs)
    fig, ax = plt.subplots(figsize=(10.0, 1.2 + 0.8 * len(labels)))
    left = [0.0] * len(labels)
    colours = plt.get_cmap("tab10").colors   # type: ignore[attr-defined]
    biggest = max(runs[k]["electrical_J"] for k in labels) / 1e3
    for j, (g, _) in enumerate(GROUPS):
        vals = [max(runs[k]["groups"][g], 0.0) / 1e3 for k in labels]
        if not any(v > 2e-3 * biggest for v in vals):     # invisible at this scale
            continue
        ax.barh(range(len(labels)), vals, left=left, label=g, color=colours[j % 10])
        left = [a + b for a, b in zip(left, vals, strict=True)]
    for i, k in enumerate(labels):
        saving = runs[k]["ddh_saving"]
        note = "" if k == "DDH" else f"  DDH saves {100 * saving:.0f} %"
        ax.text(left[i], i, f" {runs[k]['electrical_J'] / 1e3:.3g} kJ{note}", va="center",
                fontsize=8)
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("energy from the DC link [kJ] (negative lines, energy returned, left out)")
    ax.set_xlim(0.0, max(left) * 1.35)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def command(args: Any) -> str:
    """The CLI's body: arguments checked, the drives run, the table (and JSON, picture)."""
    from twin import scenario
    from twin.control import CONTROLLERS
    from twin.core import files
    for path, flag in ((args.json, "--json"), (args.png, "--png")):
        if path:
            files.check_writable(Path(path), flag)
    if args.valve_controller not in CONTROLLERS or args.valve_controller == "absmc":
        allowed = [k for k in CONTROLLERS if k not in ("absmc", "open-loop")]
        raise ConfigError(f"--valve-controller: got {args.valve_controller!r}; allowed: "
                          f"{', '.join(allowed)}")
    scn = scenario.load(args.scenario, args.set or [], controller=args.controller,
                        sensing=args.sensing)
    if args.tuned:
        scn = scenario.with_changes(scn, {"controller.tuned": True})
    runs = compare(scn, args.valve_controller)
    text = table(scn.name, runs)
    if args.json:
        files.dump_json(Path(args.json), {k: {kk: vv for kk, vv in v.items()}
                                          for k, v in runs.items()})
        text += f"\nwritten to {args.json}"
    if args.png:
        bars_png(args.png, f"{scn.name}: where the energy goes", runs)
        text += f"\nwritten to {args.png}"
    return text
