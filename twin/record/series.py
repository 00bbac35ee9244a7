"""What a result is drawn as: display units, the series of every panel (the plant's and each
controller's declared channels), their colours, the pressure colour scale and the decimation."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin.simulation.runner import Result

BAR = 1e-5             # Pa -> bar
MM = 1e3               # m -> mm
RPM = 60.0             # rev/s -> rpm
L_PER_MIN = 6e4        # m^3/s -> L/min
KN = 1e-3              # N -> kN

#: Fixed pressure colour scale of the oil columns [bar] and its colour stops.
PRESSURE_SCALE_BAR = (0.0, 200.0)
_STOPS = np.array([[40, 60, 200], [40, 180, 220], [60, 200, 80], [240, 220, 40], [220, 40, 40]],
                  dtype=float)

FLOW_LABELS = {
    "q_pump_a": "pump A -> A", "q_pump_b": "B -> pump B", "q_pump_leak_a": "pump A leakage",
    "q_pump_leak_b": "pump B leakage", "q_check_a": "check valve -> A",
    "q_check_b": "check valve -> B", "q_relief_a": "relief A ->", "q_relief_b": "relief B ->",
    "q_leak_internal": "leakage A -> B", "q_leak_external_a": "leakage A -> out",
    "q_leak_external_b": "leakage B -> out", "q_drain_a": "pump A case drain",
    "q_drain_b": "pump B case drain",
}

#: The power-flow panel: each component's mean power between recorded rows [W] (the rate of its
#: cumulative energy, twin/physics/energy.py), the input first.
POWER_LABELS = {
    "energy_input_J": "shaft input", "energy_motor_friction_J": "motor friction",
    "energy_pump_a_J": "pump A loss", "energy_pump_b_J": "pump B loss",
    "energy_drains_J": "case drains", "energy_check_valves_J": "check valves",
    "energy_relief_valves_J": "relief valves", "energy_cylinder_leakage_J": "cylinder leakage",
    "energy_seal_friction_J": "seal friction", "energy_damping_J": "damping",
    "energy_end_stops_J": "end stops", "energy_oil_J": "oil compression",
    "energy_accumulator_port_J": "into the accumulator", "energy_load_J": "work on the load",
}

#: Time-series entities: path -> [(series name, channel, factor)], in display units; the unit is
#: in the panel's title (:data:`PANEL_TITLES`), so the legends stay small.
#: The valve drive's (twin/physics/valve_drive.py) in place of the pumps' speed command.
VALVE_SERIES: dict[str, list[tuple[str, str, float]]] = {
    "signals/pressure": [("p_A", "p_a", BAR), ("p_B", "p_b", BAR), ("p_S", "p_supply", BAR),
                         ("p_T", "p_acc", BAR)],
    "signals/spool": [("u from the controller", "n_cmd", 1.0), ("x_spool", "x_spool", 1.0)],
    "signals/flows": [("P -> A", "q_valve_pa", L_PER_MIN), ("A -> T", "q_valve_at", L_PER_MIN),
                      ("P -> B", "q_valve_pb", L_PER_MIN), ("B -> T", "q_valve_bt", L_PER_MIN),
                      ("pump -> supply", "q_supply", L_PER_MIN),
                      ("supply relief", "q_relief_supply", L_PER_MIN)],
}
SERIES: dict[str, list[tuple[str, str, float]]] = {
    "signals/position": [("y_d", "y_d", MM), ("x", "x", MM)],     # x drawn over y_d
    "signals/error": [("e = x - y_d", "e", MM)],
    "signals/pressure": [("p_A", "p_a", BAR), ("p_B", "p_b", BAR), ("p_acc", "p_acc", BAR)],
    "signals/velocity": [("v", "v", MM)],
    "signals/motor/speed": [("n_cmd", "n_cmd", RPM), ("n", "n", RPM)],
    "signals/motor/torque": [("T_motor", "torque_motor", 1.0), ("T_pumps", "torque_pumps", 1.0)],
    "signals/power": [("P_shaft", "power_shaft", 1.0)],
    "signals/flows": [(label, ch, L_PER_MIN) for ch, label in FLOW_LABELS.items()],
    "signals/power_flows": [(label, f"rate:{ch}", 1.0) for ch, label in POWER_LABELS.items()],
    "signals/load": [("F", "load", KN), ("F_hydraulic", "force_hydraulic", KN),
                     ("F_end_stop", "force_end_stop", KN), ("F_friction", "force_friction", KN)],
    # the thermal twin's (twin/physics/thermal.py), when the plant has one
    "signals/temperatures": [("T_oil", "T_oil_C", 1.0), ("T_winding", "T_winding_C", 1.0)],
    # what the controller saw (only with a non-ideal sensor model)
    # (and in a replay what the rig logged): the measured value first, drawn under the twin's
    "signals/measured/position": [("x measured", "x_meas", MM), ("x", "x", MM)],
    "signals/measured/velocity": [("v estimated", "v_meas", MM), ("v", "v", MM)],
    "signals/measured/acceleration": [("a estimated", "a_meas", 1.0), ("a", "a", 1.0)],
    "signals/measured/pressure": [("p_A measured", "p_a_meas", BAR), ("p_A", "p_a", BAR),
                                  ("p_B measured", "p_b_meas", BAR), ("p_B", "p_b", BAR)],
    "signals/measured/difference/position": [("x - x measured", "diff:x", MM)],
    "signals/measured/difference/pressure": [("p_A - p_A measured", "diff:p_a", BAR),
                                             ("p_B - p_B measured", "diff:p_b", BAR)],
}

#: Each plant panel's title, with the unit its series share ({unit}: the error's, see
#: :func:`error_unit`).
PANEL_TITLES = {
    "signals/position": "Position [mm]", "signals/error": "Tracking error [{unit}]",
    "signals/pressure": "Pressures [bar]", "signals/velocity": "Velocity [mm/s]",
    "signals/spool": "Spool: command and position [-]",
    "signals/motor/speed": "Motor speed [rpm]", "signals/motor/command":
    "Raw command [rpm]", "signals/motor/torque": "Motor torque [N*m]",
    "signals/power": "Shaft power [W]", "signals/flows": "Flows [L/min]",
    "signals/power_flows": "Power per component [W]",
    "signals/load": "Load and forces [kN]",
    "signals/temperatures": "Oil and winding temperatures [degC]",
    "signals/measured/position": "x and x measured [mm]",
    "signals/measured/velocity": "v and v estimated [mm/s]",
    "signals/measured/acceleration": "a and a estimated [m/s^2]",
    "signals/measured/pressure": "p and p measured [bar]",
    "signals/measured/difference/position": "x minus measured [mm]",
    "signals/measured/difference/pressure": "p minus measured [bar]",
}


def channel_values(result: Result, channel: str) -> np.ndarray | None:
    """A result channel, or ``nominal:<estimate>``: the controller's constant nominal value
    (from ``result.meta``) as a column; None when the result has neither."""
    if channel.startswith("nominal:"):
        nominal = result.meta.get("nominal_estimates", {})
        name = channel[len("nominal:"):]
        return np.full(len(result), float(nominal[name])) if name in nominal else None
    if channel.startswith("rate:"):             # rate:<cumulative channel>, per recorded row
        name = channel[len("rate:"):]
        return rate(result, name) if name in result else None
    if channel.startswith("limited:"):          # limited:<limit>:<channel>, clipped to +-limit
        _, lim, name = channel.split(":", 2)
        return np.clip(result[name], -float(lim), float(lim)) if name in result else None
    if channel.startswith("diff:"):             # diff:<channel>: it minus its measured value
        name = channel[len("diff:"):]
        meas = f"{name}_meas"
        return (result[name] - result[meas] if name in result and _measured(result, meas)
                else None)
    if channel.endswith("_meas"):               # a measured channel nothing filled: none
        return result[channel] if _measured(result, channel) else None
    return result[channel] if channel in result else None


def _measured(result: Result, channel: str) -> bool:
    """A measured channel with at least one value (a replay's log may lack it: all NaN)."""
    return channel in result and bool(np.any(np.isfinite(result[channel])))


def rate(result: Result, name: str, rows: Any = slice(None)) -> np.ndarray:
    """The mean rate of a cumulative channel between each of the result's ``rows`` (all, or a
    stride's) and the next (the last repeats the one before; one row: 0)."""
    e, t = result[name][rows], result.t[rows]
    if len(e) < 2:
        return np.zeros(len(e))
    r = np.diff(e) / np.diff(t)
    return np.append(r, r[-1])


def has(result: Result, channel: str) -> bool:
    """Whether :func:`values` has this channel for the result (without computing it)."""
    if channel.startswith("rate:"):
        name = channel[len("rate:"):]
        if name not in result or len(result) == 0:
            return False
        col = result[name]
        return bool(col[-1] != 0.0 or np.any(col != 0.0))
    return channel_values(result, channel) is not None


def values(result: Result, channel: str, rows: Any = slice(None)) -> np.ndarray:
    """A channel (:func:`channel_values`) at the result's ``rows``; a rate between those rows."""
    if channel.startswith("rate:") and channel[len("rate:"):] in result:
        return rate(result, channel[len("rate:"):], rows)
    v = channel_values(result, channel)
    if v is None:
        raise KeyError(f"no channel {channel!r} in this result")
    return np.asarray(v[rows])


def error_unit(result: Result) -> tuple[str, float]:
    """The unit the tracking error reads in: um when it stays below 1 mm after the first
    second, mm otherwise."""
    if "e" not in result or len(result) == 0:
        return "mm", MM
    e = np.abs(result["e"][result.t >= min(1.0, float(result.t[-1]))])
    e = e[np.isfinite(e)]
    return ("um", 1e6) if e.size and e.max() < 1e-3 else ("mm", MM)


def drive_limits(result: Result) -> tuple[float | None, float | None]:
    """(torque limit [N*m], speed command limit [rev/s]) of the drive the result says ran
    (``meta["drive"]``, twin.physics.plant.Plant.drive_info); None where it has none."""
    drive = result.meta.get("drive") or {}
    return drive.get("torque_limit_Nm"), drive.get("speed_limit_rev_per_s")


def series_for(result: Result) -> dict[str, list[tuple[str, str, float]]]:
    """The series this result has: the plant's (a reference adds y_d and e, in um or mm as
    :func:`error_unit` decides), then whatever the controller declared
    (``result.meta["controller_channels"]``, each a :class:`twin.control.base.Channel`):
    one panel ``controller/<panel>`` per declared panel, and each estimate beside its nominal
    value in ``controller/estimates/<name>``. With a drive's speed limit (the drive the result
    says ran) the speed panel shows the command the drive receives (limited) and the
    controller's raw command gets its own."""
    speed_limit_rev_per_s = drive_limits(result)[1]
    out: dict[str, list[tuple[str, str, float]]] = {}
    factor = error_unit(result)[1]
    table = dict(SERIES)
    table["signals/error"] = [("e = x - y_d", "e", factor)]
    if speed_limit_rev_per_s is not None and math.isfinite(speed_limit_rev_per_s):
        table["signals/motor/speed"] = [
            ("n_cmd to the drive", f"limited:{speed_limit_rev_per_s!r}:n_cmd", RPM),
            ("n", "n", RPM)]
        table["signals/motor/command"] = [("n_cmd from the controller", "n_cmd", RPM)]
    if (result.meta.get("drive") or {}).get("command") == "spool":    # the valve drive
        table.update(VALVE_SERIES)
        table["signals/motor/speed"] = [("n", "n", RPM)]
        del table["signals/motor/command"]
    for path, items in table.items():
        have = [it for it in items if has(result, it[1])]     # (a rate: a part that worked)
        if path == "signals/power_flows":
            have = [it for it in have if _significant(result, it[1])]
        if any(it[1].endswith("_meas") for it in items) and not any(
                it[1].endswith("_meas") for it in have):
            continue                      # a measured-vs-true panel needs the measured value
        if have:
            out[path] = have
    for path, (_, items) in controller_panels(result).items():
        out[path] = items
    return out


#: The least share of the shaft input a component's energy over the run takes for its power
#: to be drawn (the rest are lines at zero that no reader can tell apart).
POWER_SHARE = 0.01


def _significant(result: Result, channel: str) -> bool:
    """A power-flow series whose component's energy over the run is at least
    :data:`POWER_SHARE` of the input's (the input always)."""
    name = channel[len("rate:"):]
    if name == "energy_input_J":
        return True
    col, inp = result[name], result["energy_input_J"]
    scale = abs(float(inp[-1] - inp[0]))
    return abs(float(col[-1] - col[0])) >= POWER_SHARE * scale if scale > 0 else False


def _unit_slug(unit: str) -> str:
    return unit.replace("/", "_per_").replace("*", "_").replace("^", "").replace(" ", "")


def controller_panels(result: Result) -> dict[str, tuple[str, list[tuple[str, str, float]]]]:
    """The controller's declared channels (``result.meta["controller_channels"]``, each a
    :class:`twin.control.base.Channel`) as panels: path -> (title with the unit, series).
    A declared panel whose channels share one display unit is ``controller/<panel>``; one that
    mixes units is split, one panel per unit (``controller/<panel>_<unit>``), so no axis
    carries two units; a panel of one series names it in the title (``errors: e3 [mm/s^2]``);
    each estimate is ``controller/estimates/<name>``, beside its nominal value."""
    chans = [ch for ch in result.meta.get("controller_channels", ()) if ch.name in result]
    units: dict[str, list[str]] = {}
    for ch in chans:
        if not ch.estimate and ch.display[0] not in units.setdefault(ch.panel, []):
            units[ch.panel].append(ch.display[0])
    out: dict[str, tuple[str, list[tuple[str, str, float]]]] = {}
    panel_of: dict[str, tuple[str, str]] = {}
    for ch in chans:
        unit, factor = ch.display
        if ch.estimate:
            label = ch.label or ch.name
            items = [(label, ch.name, factor)]
            key = ""
            if channel_values(result, f"nominal:{ch.name}") is not None:
                items.append(("nominal", f"nominal:{ch.name}", factor))
                key = ", grey = nominal"       # (its panel has no legend: the title keys it)
            title = f"{label}{key} [{unit}]"
            ranges = result.meta.get("estimate_ranges", {})
            if ch.name in ranges:          # the physical range it should stay in, in the title
                lo, hi = ranges[ch.name]
                title = (f"{label}{key} (physical range {lo * factor:.3g} to "
                         f"{hi * factor:.3g}) [{unit}]")
            out[f"controller/estimates/{ch.name}"] = (title, items)
            continue
        split = len(units[ch.panel]) > 1
        path = f"controller/{ch.panel}" + (f"_{_unit_slug(unit)}" if split else "")
        out.setdefault(path, (f"controller: {ch.panel} [{unit}]", []))[1].append(
            (ch.label or ch.name, ch.name, factor))
        panel_of[path] = (ch.panel, unit)
    for path, (panel, unit) in panel_of.items():       # one series: its name in the title
        items = out[path][1]
        if len(items) == 1:
            label = items[0][0]
            name = label if label.startswith(panel) else f"{panel}: {label}"
            out[path] = (f"{name} [{unit}]", items)
    return out


def pressure_scale_bar(result: Result) -> tuple[float, float]:
    """The oil colour scale of a run [bar]: its chamber pressures' range, widened to whole
    multiples of 5 bar (at least 5 bar wide); the fixed PRESSURE_SCALE_BAR without rows."""
    if len(result) == 0:
        return PRESSURE_SCALE_BAR
    p = np.concatenate([result["p_a"], result["p_b"]]) * BAR
    p = p[np.isfinite(p)]
    if p.size == 0:
        return PRESSURE_SCALE_BAR
    lo, hi = 5.0 * math.floor(p.min() / 5.0), 5.0 * math.ceil(p.max() / 5.0)
    return lo, max(hi, lo + 5.0)


def pressure_colors(p_Pa: np.ndarray, scale_bar: tuple[float, float] = PRESSURE_SCALE_BAR
                    ) -> np.ndarray:
    """RGBA uint8 colours of pressures on the scale [bar] (clipped at its ends)."""
    lo, hi = scale_bar
    u = np.clip((np.asarray(p_Pa) * BAR - lo) / (hi - lo), 0.0, 1.0) * (len(_STOPS) - 1)
    i = np.minimum(u.astype(int), len(_STOPS) - 2)
    f = (u - i)[:, None]
    rgb = _STOPS[i] * (1.0 - f) + _STOPS[i + 1] * f
    return np.column_stack([rgb, np.full(len(u), 230.0)]).astype(np.uint8)


def stride_for(result: Result, rate_hz: float) -> int:
    """Every how many result rows one sample at ``rate_hz`` is taken."""
    if len(result) < 2:
        return 1
    dt = float(result.t[1] - result.t[0])
    return max(1, int(round(1.0 / (rate_hz * dt))))


#: Fixed colours of the series that share a panel (RGB); the rest take the viewer's.
SERIES_COLORS = {"p_a": (220, 60, 50), "p_b": (60, 110, 220), "p_acc": (150, 150, 150),
                 "x": (60, 110, 220), "y_d": (150, 150, 150), "n": (60, 110, 220),
                 "torque_motor": (220, 60, 50), "torque_pumps": (60, 110, 220),
                 "diff:x": (60, 110, 220), "diff:p_a": (220, 60, 50),
                 "diff:p_b": (60, 110, 220), "T_oil_C": (230, 140, 30),
                 "T_winding_C": (220, 60, 50)}
ESTIMATE_COLOR, NOMINAL_COLOR, TRUE_COLOR = (230, 140, 30), (150, 150, 150), (60, 110, 220)
#: A constant line a layout adds beside a panel's series (the rated torque).
EXTRA_COLOR = (150, 150, 150)
SPARE_COLORS = [(80, 180, 80), (200, 120, 220), (230, 200, 60), (60, 200, 200),
                (230, 100, 160), (230, 140, 30)]


def _lighter(c: tuple[int, int, int]) -> tuple[int, int, int]:
    """Halfway to white: a measured value beside its true one in the same hue."""
    r, g, b = c
    return (r + (255 - r) // 2, g + (255 - g) // 2, b + (255 - b) // 2)


def series_colors(items: list[tuple[str, str, float]]) -> list[tuple[int, int, int]] | None:
    """The fixed colours of a panel's series (fixed so that a title can name them): the
    plant's own (:data:`SERIES_COLORS`); a measured or estimated value orange beside its true
    value (in the true value's colour alone); an adaptive estimate orange beside its nominal
    value in grey; the limited speed command red; the rest :data:`SPARE_COLORS` in turn.
    None (the viewer's own colours) for a panel with none of those and more series than
    there are spare colours (the flows)."""
    names = {ch for _, ch, _ in items}
    pairs = sum(1 for ch in names if ch.endswith("_meas") and ch[:-len("_meas")] in names)
    cols = []
    for _, ch, _ in items:
        if ch.startswith("nominal:"):
            cols.append(NOMINAL_COLOR)
        elif ch.endswith("_meas") and pairs > 1:       # several pairs: each its own hue, light
            cols.append(_lighter(SERIES_COLORS.get(ch[:-len("_meas")], ESTIMATE_COLOR)))
        elif ch.endswith("_meas"):
            true = ch[:-len("_meas")]
            cols.append(ESTIMATE_COLOR if true in names
                        else SERIES_COLORS.get(true, ESTIMATE_COLOR))
        elif f"{ch}_meas" in names and pairs > 1:
            cols.append(SERIES_COLORS.get(ch, TRUE_COLOR))
        elif f"{ch}_meas" in names:
            cols.append(TRUE_COLOR)
        elif ch in SERIES_COLORS:
            cols.append(SERIES_COLORS[ch])
        elif ch.startswith("limited:"):
            cols.append((220, 60, 50))
        else:
            cols.append(ESTIMATE_COLOR if f"nominal:{ch}" in names else (0, 0, 0))
    if all(c == (0, 0, 0) for c in cols) and len(cols) > len(SPARE_COLORS):
        return None
    spare = iter(SPARE_COLORS * len(cols))         # the rest of a panel with fixed colours
    return [next(spare) if c == (0, 0, 0) else c for c in cols]


