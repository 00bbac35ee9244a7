"""The plant keys of a scenario file: ``[plant.<section>]`` tables read into a
:class:`twin.physics.params.PlantParams` (SI fields, or their datasheet spellings converted at
the edge: EDGE_UNITS), a key's value in its own spelling's unit, and the ``[perturb]`` factors
that make the real plant from the nominal one."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields, replace
from typing import Any

from twin.core.config import check_value, nearest
from twin.core.errors import ConfigError
from twin.physics.params import PlantParams

# -- plant tables of a scenario file, datasheet units at the edge -------------------------------

#: Datasheet units a plant key may be given in at the edge: a key ending in the first suffix
#: sets the SI field ending in the second, times the factor (``tank_pressure_bar = 1`` sets
#: ``tank_pressure_Pa = 1e5``). Longest suffixes first.
EDGE_UNITS = (
    ("_L_per_min_bar", "_m3_per_s_Pa", 1e-3 / 60.0 / 1e5, "L/(min*bar)"),   # leakage
    ("_cm3_per_rev", "_m3_per_rev", 1e-6, "cm^3/rev"),                      # displacement
    ("_bar", "_Pa", 1e5, "bar"),                                            # pressure
    ("_cm3", "_m3", 1e-6, "cm^3"),                                          # volume
    ("_L", "_m3", 1e-3, "L"),
    ("_mm", "_m", 1e-3, "mm"),                                              # length
)


def plant_field(names: set[str] | frozenset[str], key: str) -> tuple[str, float, str] | None:
    """The SI field a plant key sets, the factor to SI and the key's unit: (key, 1.0, "") for an
    SI name, the converted name for a datasheet unit (EDGE_UNITS), None when it is neither."""
    if key in names:
        return key, 1.0, ""
    for edge, si, factor, unit in EDGE_UNITS:
        if key.endswith(edge) and key[: -len(edge)] + si in names:
            return key[: -len(edge)] + si, factor, unit
    return None


def plant_key(params: PlantParams, section: str, key: str) -> str | None:
    """The SI field a plant key (``bore_mm`` or ``bore_m``) of ``section`` sets, or None."""
    part = getattr(params, section, None) if section in {f.name for f in fields(params)} \
        else None
    target = None if part is None else plant_field({f.name for f in fields(part)}, key)
    return None if target is None else target[0]


def plant_value(params: PlantParams, section: str, key: str) -> Any:
    """A plant key's value in that key's own unit (``bore_mm`` in mm), or None for no key."""
    name = plant_key(params, section, key)
    if name is None:
        return None
    value = getattr(getattr(params, section), name)
    factor = plant_field({name}, key)[1]                       # type: ignore[index]
    return value / factor if isinstance(value, float) else value


def _field(section: Any, name: str) -> Any:
    return next(f for f in fields(section) if f.name == name)


def _edge_keys(names: set[str]) -> list[str]:
    """Every key a section accepts: its SI fields and their datasheet-unit spellings."""
    out = set(names)
    for name in names:
        for edge, si, _, _ in EDGE_UNITS:
            if name.endswith(si):
                out.add(name[: -len(si)] + edge)
    return sorted(out)


def plant_table(table: object, where: str = "plant", base: PlantParams | None = None
                  ) -> PlantParams:
    """``base`` (default: the paper's machine) with the ``[plant.<section>]`` tables applied."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: got {table!r}; allowed: a table of parameter sections")
    base = base if base is not None else PlantParams()
    parts: dict[str, Any] = {}
    sections = {f.name: f for f in fields(PlantParams)}
    for sec, values in table.items():
        if sec not in sections:
            raise ConfigError(f"{where}.{sec}: unknown section{nearest(sec, sections)}; "
                              f"allowed: {', '.join(sections)}")
        if not isinstance(values, dict):
            raise ConfigError(f"{where}.{sec}: got {values!r}; allowed: a table")
        current = getattr(base, sec)
        names = {f.name for f in fields(current) if not f.name.startswith("_")}
        si_values: dict[str, Any] = {}
        given: dict[str, str] = {}
        for key, value in values.items():
            target = plant_field(names, key)
            if target is None:
                raise ConfigError(f"{where}.{sec}.{key}: unknown key"
                                  f"{nearest(key, _edge_keys(names))}; allowed: "
                                  f"{', '.join(_edge_keys(names))}")
            name, factor, unit = target
            if name in given:
                raise ConfigError(f"{where}.{sec}.{key}: {name} is already set by "
                                  f"{given[name]}; allowed: one of the two")
            given[name] = key
            if factor != 1.0:          # the range in the key's own unit
                lo, hi, lo_open, hi_open = _field(current, name).metadata["range"]
                value = check_value(f"{where}.{sec}.{key}", value, lo / factor, hi / factor,
                                    lo_open, hi_open, unit) * factor
            si_values[name] = value
        try:
            parts[sec] = replace(current, **si_values)
        except ConfigError as err:
            raise ConfigError(f"{where}.{err}") from None
    return replace(base, **parts)


def perturbed(params: PlantParams, factors: Mapping[str, float]) -> PlantParams:
    """``params`` with each "section.field" multiplied by its factor."""
    out = params
    for dotted, factor in factors.items():
        sec, _, name = dotted.partition(".")
        part = getattr(out, sec)
        try:
            out = replace(out, **{sec: replace(part, **{name: getattr(part, name) * factor})})
        except ConfigError as err:
            raise ConfigError(f"perturb.{dotted}: makes {err}") from None
    return out


def perturb_table(table: object, nominal: PlantParams) -> dict[str, float]:
    if not isinstance(table, dict):
        raise ConfigError(f"perturb: got {table!r}; allowed: a table of factors")
    out = {}
    for dotted, factor in table.items():
        sec, _, name = dotted.partition(".")
        part = getattr(nominal, sec, None) if sec in {f.name for f in fields(PlantParams)} \
            else None
        target = None if part is None else plant_field(
            {f.name for f in fields(part) if "range" in f.metadata}, name)
        if target is None:
            raise ConfigError(f"perturb.{dotted}: unknown parameter; allowed: section.field (a "
                              "number) of cylinder, fluid, pumps, accumulator, valves, motor, "
                              "circuit")
        out[f"{sec}.{target[0]}"] = check_value(f"perturb.{dotted}", factor, 0.0, math.inf,
                                                False, True)
    return out
