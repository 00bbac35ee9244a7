"""Reading the project's TOML files (scenarios and sweeps, by path or shipped name) and the
command line's ``key=value`` assignments: one way each, with a one-line ConfigError naming the
file or the assignment."""

from __future__ import annotations

import os
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from twin.core.errors import ConfigError


def shipped() -> dict[str, Path]:
    """Scenario files shipped with the package, by name."""
    root = resources.files("twin.scenarios")
    return {Path(str(p)).stem: Path(str(p)) for p in root.iterdir()
            if str(p).endswith(".toml") and not Path(str(p)).stem.startswith("sweep-")}


def read_toml(source: str | Path) -> tuple[dict[str, Any], str, Path]:
    """Read a scenario by path or shipped name: (data, name, base_dir)."""
    path = Path(source)
    if not path.is_file():
        table = shipped()
        if str(source) in table:
            path = table[str(source)]
        else:
            raise ConfigError(f"scenario: {str(source)!r} is neither a file nor a shipped scenario;"
                              f" shipped: {', '.join(sorted(table))}")
    return read_toml_file(path, "scenario"), path.stem, path.parent


def read_toml_file(path: Path, what: str) -> dict[str, Any]:
    """The one way a TOML file (scenario or sweep) is read: a ConfigError naming ``what`` and
    the file when it cannot be read or is not TOML."""
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ConfigError(f"{what}: cannot read {path}: {err.strerror}") from None
    if len(raw) > 10_000_000:
        raise ConfigError(f"{what}: {path.name} is {len(raw) / 1e6:.0f} MB; allowed: a TOML "
                          "text file (at most 10 MB)")
    try:
        text = raw.decode("utf-8-sig")              # a byte-order mark is allowed
    except UnicodeDecodeError as err:
        kind = ("UTF-16 text" if raw[:2] in (b"\xff\xfe", b"\xfe\xff") else
                "not text" if b"\x00" in raw[:1024] else "not UTF-8")
        raise ConfigError(f"{what}: {path.name} is {kind} (byte {err.start}); allowed: a TOML "
                          "file in UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{what}: {path.name} is not valid TOML: {err}") from None


def parse_assignment(assignment: str, where: str = "--set") -> tuple[str, Any]:
    """``key.path=value`` -> (key, value): the value in TOML syntax, a bare word a string, a
    ``*.file`` path taken from the current folder."""
    key, sep, raw = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"{where}: got {assignment!r}; allowed: key.path=value")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    if key.endswith(".file") and isinstance(value, str):   # a table named on the command line:
        value = str(Path(value).resolve())                  #   from the current folder
    return key, value


def check_dir(path: Path, what: str) -> None:
    """A folder to write into: made if missing (its parent must exist), never a file."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{what}: {path} is a file; allowed: a folder")
    if not path.exists():
        if not path.parent.is_dir():
            raise ConfigError(f"{what}: cannot make {path}: no folder {path.parent}")
        try:
            path.mkdir()
        except OSError as err:
            raise ConfigError(f"{what}: cannot make {path}: {err.strerror}") from None
    if not os.access(path, os.W_OK):
        raise ConfigError(f"{what}: cannot write into {path} (read-only)")


def check_writable(path: Path, what: str) -> None:
    """A file to write after the run: its folder exists and it can be written (checked before
    the run, leaving nothing behind)."""
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir() or not parent.is_dir():
        raise ConfigError(f"{what}: cannot write {path} (no such folder, or it is a folder)")
    existed = path.exists()
    try:
        with open(path, "a", encoding="utf-8"):
            pass
    except OSError as err:
        raise ConfigError(f"{what}: cannot write {path}: {err.strerror}") from None
    if not existed:
        path.unlink()             # leave nothing behind: the file is written after the run


def json_safe(value: Any) -> Any:
    """``value`` with every NaN or infinity replaced by None (JSON has neither); the keys that
    held one are listed, with the reason, under "null_because" of each dictionary."""
    import math
    if isinstance(value, dict):
        out = {k: json_safe(v) for k, v in value.items()}
        nulls = {k: ("not defined for this run (e.g. a run shorter than the settling time, or "
                     "one that diverged)" if isinstance(v, float) and math.isnan(v)
                     else "infinite") for k, v in value.items()
                 if isinstance(v, float) and not math.isfinite(v)}
        if nulls:
            out["null_because"] = nulls
        return out
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dump_json(path: Path, value: Any) -> None:
    """The one way a JSON result is written: NaN and infinities as null (:func:`json_safe`)."""
    import json
    path.write_text(json.dumps(json_safe(value), indent=2, allow_nan=False, default=str) + "\n",
                    encoding="utf-8")
