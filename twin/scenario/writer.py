"""A scenario written back as a file, from its typed form: ``load(write(s))`` is ``s``.

The one writer of scenario files (a calibrated scenario, the plant baked into an FMU, a sweep's
run written out). What it writes is canonical, whatever spelling the source used:

* top-level keys as :data:`twin.scenario.format.TOP_KEYS` spells them, only those that differ
  from their defaults (``name``, ``description``, ``duration_s`` always);
* ``[plant.<section>]`` in SI keys only (a datasheet spelling such as ``bore_mm`` or
  ``leakage_coefficient_a_L_per_min_bar`` becomes its SI field), only the fields that differ
  from the paper's machine, floats written exactly (``repr``);
* ``[perturb]`` as quoted dotted keys (``"cylinder.mass_kg" = 2.0``), SI field names;
* ``[controller]``, ``[reference]``, ``[load]`` as their kind and the fields that differ from
  that kind's defaults (nested configs, such as an open loop's speed profile, as subtables); a
  controller with ``tuned = true`` keeps the flag, not the values it stands for;
* ``[sensing]`` as its preset and the fields that differ from it.

Files a signal reads (``reference.file``) are written as the absolute paths the scenario holds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, Field, fields
from pathlib import Path
from typing import Any

from twin.core.config import Config, file_key
from twin.core.errors import ConfigError
from twin.physics.params import PlantParams
from twin.physics.sensing import sensing_table
from twin.scenario.format import TOP_KEYS, Scenario

#: Top-level keys written even when they hold their defaults.
_ALWAYS = ("name", "description", "duration_s")


def _default(f: Field[Any]) -> Any:
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    return MISSING


def config_table(cfg: Config, against: Config | None = None) -> dict[str, Any]:
    """``cfg`` as a file table: its kind (if it has one), then every field that differs from
    ``against`` (default: the field's own default); nested configs as subtables."""
    kind = getattr(type(cfg), "source", None) or cfg.kind   # a user's controller: its spelling
    out: dict[str, Any] = {"kind": kind} if kind else {}
    for f in fields(cfg):
        value = getattr(cfg, f.name)
        ref = getattr(against, f.name) if against is not None else _default(f)
        if isinstance(value, Config):
            if ref is MISSING or not isinstance(ref, Config) or type(ref) is not type(value) \
                    or value != ref:
                out[file_key(f)] = config_table(value)
            continue
        if ref is not MISSING and value == ref and type(value) is type(ref):
            continue
        if value is None:
            raise ConfigError(f"{cfg.where}.{file_key(f)}: None where the default is {ref!r}; "
                              "allowed: a value a file can hold")
        out[file_key(f)] = list(value) if isinstance(value, tuple) else value
    return out


def scenario_table(scn: Scenario) -> dict[str, Any]:
    """The scenario as the nested table a file holds (what :func:`twin.scenario.parse` reads)."""
    out: dict[str, Any] = {}
    by_name = {f.name: f for f in fields(scn)}
    for key in TOP_KEYS:
        f, value = by_name[key], getattr(scn, key)
        if key in _ALWAYS or value != _default(f):
            if value is None:
                continue
            out[key] = value
    plant: dict[str, Any] = {}
    paper = PlantParams()
    for f in fields(scn.nominal_plant):
        section = config_table(getattr(scn.nominal_plant, f.name), getattr(paper, f.name))
        section.pop("kind", None)
        if section:
            plant[f.name] = section
    if plant:
        out["plant"] = plant
    if scn.perturb:
        out["perturb"] = dict(scn.perturb)
    out["controller"] = config_table(scn.controller)
    for name in ("reference", "load"):
        cfg = getattr(scn, name)
        if cfg.kind != "none":
            out[name] = config_table(cfg)
    preset = scn.sensing.preset
    sensing = {"preset": preset, **config_table(scn.sensing, sensing_table({"preset": preset}))}
    if sensing != {"preset": "ideal"}:
        out["sensing"] = sensing
    return out


def _value(v: Any, where: str) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if v != v or v in (float("inf"), float("-inf")):
            return "nan" if v != v else ("inf" if v > 0 else "-inf")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x, where) for x in v) + "]"
    raise ConfigError(f"{where}: cannot write {v!r} to a scenario file; allowed: numbers, "
                      "strings, booleans and lists of them")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _value(k, k)


def toml_text(table: Mapping[str, Any], header: list[str] | tuple[str, ...] = ()) -> str:
    """A nested table as TOML: scalars first, then each subtable under its dotted header."""
    lines = [f"# {h}" for h in header]

    def emit(node: Mapping[str, Any], prefix: str) -> None:
        scalars = [(k, v) for k, v in node.items() if not isinstance(v, Mapping)]
        tables = [(k, v) for k, v in node.items() if isinstance(v, Mapping)]
        if prefix and (scalars or not tables):
            lines.append(f"\n[{prefix}]")
        lines.extend(f"{_key(k)} = {_value(v, f'{prefix}.{k}' if prefix else k)}"
                     for k, v in scalars)
        for k, v in tables:
            emit(v, f"{prefix}.{_key(k)}" if prefix else _key(k))

    emit(table, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def write(scn: Scenario, header: list[str] | tuple[str, ...] = ()) -> str:
    """The scenario as the text of a scenario file (module doc), ``header`` lines as comments
    at its top. ``twin.scenario.parse(tomllib.loads(write(s)), name=s.name)`` equals ``s``
    (up to ``base_dir``, the folder the file is read from)."""
    return toml_text(scenario_table(scn), header)


def save(scn: Scenario, path: Path, header: list[str] | tuple[str, ...] = ()) -> Path:
    """:func:`write` to ``path`` (its folder must exist); returns the path."""
    from twin.core.files import check_writable
    check_writable(path, "scenario file")
    path.write_text(write(scn, header), encoding="utf-8")
    return path
