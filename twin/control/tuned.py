"""The committed tuned parameters (twin/control/tuned.json, written by twin/experiments/tune.py):
read once per version of the file; what a scenario's ``controller.tuned = true`` takes."""

from __future__ import annotations

import functools
import json
from importlib import resources
from pathlib import Path
from typing import Any

from twin.core.errors import ConfigError
from twin.physics.params import FIDELITIES

#: The committed tuned parameters, per "kind/fidelity/sensing".
TUNED_FILE = "tuned.json"

__all__ = ["SETTINGS", "TUNED_FILE", "read_tuned", "setting_changes", "setting_fidelity",
           "setting_key", "setting_sized", "tuned_params"]


#: The drive a setting's name may add to its fidelity: ``full-valve`` is full fidelity on the
#: valve-controlled drive (``circuit.topology = "valve"``, twin/physics/valve_drive.py).
VALVE_SUFFIX = "-valve"
#: The settings a controller is tuned for: each fidelity, and full fidelity on the valve drive.
SETTINGS = (*FIDELITIES, "full" + VALVE_SUFFIX)


def setting_key(kind: str, fidelity: str, sensing: str) -> str:
    return f"{kind}/{fidelity}/{sensing}"


def setting_fidelity(fidelity: str, topology: str) -> str:
    """The setting's fidelity label of a plant: its fidelity, ``-valve`` added for the valve
    drive (its tuned values are its own)."""
    return fidelity + VALVE_SUFFIX if topology == "valve" else fidelity


def setting_changes(setting: str) -> dict[str, str]:
    """The scenario changes a setting's fidelity label stands for: ``{"fidelity": ...}``, and
    the valve drive's topology for a ``-valve`` label."""
    if setting.endswith(VALVE_SUFFIX):
        return {"fidelity": setting.removesuffix(VALVE_SUFFIX),
                "plant.circuit.topology": "valve"}
    return {"fidelity": setting}


def setting_sized(scn: Any) -> dict[str, float]:
    """The changes that size a scenario's motor to its valve drive's supply
    (twin.physics.valve_drive.sized_motor_keys; none for a DDH)."""
    if scn.nominal_plant.circuit.topology != "valve":
        return {}
    from twin.physics.valve_drive import sized_motor_keys
    return sized_motor_keys(scn.nominal_plant)


def read_tuned(path: Path | None = None) -> dict[str, Any]:
    """The tuned parameters with their provenance, by :func:`setting_key` (the package's
    twin/control/tuned.json, or ``path``); read once per version of the file and shared:
    treat as read-only (twin.experiments.tune.record copies before it changes it)."""
    where = Path(str(resources.files("twin.control") / TUNED_FILE)) if path is None else path
    try:
        stamp = where.stat().st_mtime_ns
    except OSError as err:
        raise ConfigError(f"tuned file: cannot read {where}: {err.strerror}") from None
    return _read_tuned(str(where), stamp)


@functools.lru_cache(maxsize=8)
def _read_tuned(path: str, stamp: int) -> dict[str, Any]:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"tuned file: cannot read {path}: {err.strerror}") from None
    try:
        data = json.loads(text)
    except ValueError as err:
        raise ConfigError(f"tuned file: not JSON: {err}") from None
    return data if isinstance(data, dict) else {}


def tuned_params(kind: str, fidelity: str, sensing: str) -> dict[str, Any]:
    """The committed tuned parameters of a controller for a setting, or a ConfigError naming
    the settings that have some."""
    table = read_tuned()
    key = setting_key(kind, fidelity, sensing)
    if key not in table:
        have = sorted(table) or ["none"]
        raise ConfigError(f"controller.tuned: no tuned parameters for {key}; tuned: "
                          f"{', '.join(have)} (ddh-twin tune {kind} --fidelity {fidelity} "
                          f"--sensing {sensing})")
    return dict(table[key]["params"])
