"""Typed configurations: frozen dataclasses whose fields carry their unit, doc and check.

Every controller, reference, load, speed profile and the sensor model owns one such config (the
plant's parameters in twin/physics/params.py use the same idea). A field is declared with
:func:`num`, :func:`integer`, :func:`choice`, :func:`flag`, :func:`text`, :func:`numbers` or
:func:`nested`; :class:`Config` validates every field on construction, so a bad value is a
ConfigError whose one line names ``<where>.<field>`` and what is allowed, and :func:`from_table`
turns a TOML table into the config of its ``kind`` through a registry (kind -> config class).
Variants are made with :func:`dataclasses.replace`, which validates again.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterable, Mapping
from dataclasses import MISSING, Field, dataclass, field, fields, is_dataclass
from typing import Any, ClassVar, TypeVar

from twin.core.errors import ConfigError

Check = Callable[[str, Any], Any]


def range_text(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    left = "(" if lo_open else "["
    right = ")" if hi_open or math.isinf(hi) else "]"
    hi_s = "inf" if math.isinf(hi) else f"{hi:g}"
    return f"{left}{lo:g}, {hi_s}{right}"


def nearest(name: str, options: Iterable[str]) -> str:
    """`` (did you mean X?)`` for the option closest to a misspelt ``name``, else ``""``."""
    import difflib
    best = difflib.get_close_matches(name, list(options), n=1, cutoff=0.6)
    return f" (did you mean {best[0]}?)" if best else ""


def check_value(name: str, value: object, lo: float, hi: float, lo_open: bool, hi_open: bool,
                unit: str = "") -> float:
    """Return ``value`` as float if it is a finite real number in the range, else ConfigError."""
    allowed = (f"a finite number in {range_text(lo, hi, lo_open, hi_open)}"
               + (f" {unit}" if unit else ""))
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name}: got {value!r} ({type(value).__name__}); allowed: {allowed}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{name}: got {v!r}; allowed: {allowed}")
    below = v <= lo if lo_open else v < lo
    above = v >= hi if hi_open else v > hi
    if below or above:
        raise ConfigError(f"{name}: got {v:g}; allowed: {allowed}")
    return v


def _meta(check: Check, unit: str, doc: str, **extra: Any) -> dict[str, Any]:
    return {"check": check, "unit": unit, "doc": doc, **extra}


@dataclass(frozen=True)
class Tunable:
    """The range a tuning procedure searches for a field, and its scale: ``log`` (search
    log10 of the value) or ``linear``. A list field (ABSMC's lambda) is tuned per element."""

    lo: float
    hi: float
    scale: str = "log"

    def __post_init__(self) -> None:
        if self.scale not in ("log", "linear") or not self.lo < self.hi or (
                self.scale == "log" and self.lo <= 0.0):
            raise ValueError(f"Tunable: got {self}; allowed: lo < hi, scale log (lo > 0) or "
                             "linear")


def tunable_fields(cls: type[Config]) -> dict[str, Tunable]:
    """key -> Tunable of every field of ``cls`` declared with ``tune=``."""
    return {file_key(f): f.metadata["tune"] for f in fields(cls)
            if f.metadata.get("tune") is not None}


def num(default: Any = MISSING, unit: str = "", doc: str = "", lo: float = -math.inf,
        hi: float = math.inf, lo_open: bool = True, hi_open: bool = True,
        optional: bool = False, allow_inf: bool = False, tune: Tunable | None = None) -> Any:
    """A real number in a range; ``optional``: None allowed (meaning: decided elsewhere, as the
    doc says); ``allow_inf``: +inf allowed (meaning: none, as the doc says); ``tune``: the range
    and scale a tuning searches (``ControllerConfig.tunables``)."""
    def check(key: str, v: Any) -> Any:
        if v is None and optional:
            return None
        if allow_inf and isinstance(v, float) and v == math.inf:
            return v
        return check_value(key, v, lo, hi, lo_open, hi_open, unit)
    return field(default=default, metadata=_meta(check, unit, doc, tune=tune,
                                                  range=(lo, hi, lo_open, hi_open)))


def integer(default: Any = MISSING, doc: str = "", lo: int = 0, hi: int | None = None,
            optional: bool = False) -> Any:
    """An integer in [lo, hi]; ``optional``: None allowed (decided elsewhere)."""
    def check(key: str, v: Any) -> int | None:
        if v is None and optional:
            return None
        if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
            rng = f">= {lo}" if hi is None else f"{lo}-{hi}"
            raise ConfigError(f"{key}: got {v!r}; allowed: an integer {rng}")
        return v
    return field(default=default, metadata=_meta(check, "", doc))


def choice(default: Any, options: tuple[str, ...], doc: str = "") -> Any:
    def check(key: str, v: Any) -> str:
        if v not in options:
            raise ConfigError(f"{key}: got {v!r}; allowed: {', '.join(options)}")
        return str(v)
    return field(default=default, metadata=_meta(check, "", doc))


def flag(default: bool | None, doc: str = "", optional: bool = False) -> Any:
    """true or false; ``optional``: None allowed (decided elsewhere)."""
    def check(key: str, v: Any) -> bool | None:
        if v is None and optional:
            return None
        if not isinstance(v, bool):
            raise ConfigError(f"{key}: got {v!r}; allowed: true or false")
        return v
    return field(default=default, metadata=_meta(check, "", doc))


def text(default: Any = MISSING, doc: str = "") -> Any:
    def check(key: str, v: Any) -> str:
        if not isinstance(v, str):
            raise ConfigError(f"{key}: got {v!r}; allowed: a string")
        return v
    return field(default=default, metadata=_meta(check, "", doc))


def numbers(default: tuple[float, ...], length: int, unit: str = "", doc: str = "",
            lo: float = -math.inf, lo_open: bool = True, key: str | None = None,
            tune: Tunable | None = None) -> Any:
    """A fixed-length list of numbers; ``key``: its name in files when that is not a Python
    name (``lambda``)."""
    def check(name: str, v: Any) -> tuple[float, ...]:
        if not isinstance(v, (list, tuple)) or len(v) != length:
            raise ConfigError(f"{name}: got {v!r}; allowed: a list of {length} numbers")
        return tuple(check_value(f"{name}[{i}]", x, lo, math.inf, lo_open, True, unit)
                     for i, x in enumerate(v))
    extra: dict[str, Any] = {"key": key} if key else {}
    extra["tune"] = tune
    return field(default=default, metadata=_meta(check, unit, doc, **extra))


def nested(registry: Callable[[], Mapping[str, type[Config]]], where: str, doc: str = "",
           default: Any = MISSING) -> Any:
    """A field that is itself a config of one of several kinds (e.g. an open-loop speed
    profile); from a TOML table it is built through ``registry()``."""
    def check(key: str, v: Any) -> Any:
        if v is None and default is None:
            return None
        if isinstance(v, Mapping):
            return from_table(registry(), v, where)
        if not isinstance(v, tuple(registry().values())):
            raise ConfigError(f"{key}: got {v!r}; allowed: a table with a kind key")
        return v
    return field(default=default, metadata=_meta(check, "", doc, registry=registry))


@dataclass(frozen=True, kw_only=True)
class Config:
    """Base of every config: validates each field by its metadata; ``where`` is the prefix of the
    keys in messages (``controller``, ``reference``, ``load``, ``controller.speed``, ...)."""

    where: ClassVar[str] = "config"
    kind: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in fields(self):
            check = f.metadata.get("check")
            if check is not None:
                prefix = f"{self.where}." if self.where else ""
                object.__setattr__(self, f.name, check(f"{prefix}{file_key(f)}",
                                                       getattr(self, f.name)))
        if not _DEFERRED.on:
            self.check_relations()

    def check_relations(self) -> None:
        """Constraints between fields; overridden where there are some."""

    def as_table(self) -> dict[str, Any]:
        """The config as a TOML-like table (kind first), for metadata and result tables."""
        out: dict[str, Any] = {"kind": self.kind} if self.kind else {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[file_key(f)] = v.as_table() if isinstance(v, Config) else (
                list(v) if isinstance(v, tuple) else v)
        return out


class _Deferred(threading.local):
    """Per thread (a sweep's runs change their scenarios on several threads at once)."""

    on = False


_DEFERRED = _Deferred()


def set_relations_deferred(on: bool) -> bool:
    """While on, a config made on this thread skips its relations between fields (rod below
    bore, oil thinner at 100 degC than at 40 degC, ...), so that a change of several keys is
    checked once, on the result, whatever the order the keys came in
    (:func:`check_relations_of`). Returns the state before."""
    before = _DEFERRED.on
    _DEFERRED.on = on
    return before


def check_relations_of(value: Any) -> None:
    """Every relation between fields in ``value``: of each config nested in it (a field's
    value, or an item of a field's mapping or tuple) innermost first, then its own."""
    if not is_dataclass(value) or isinstance(value, type):
        return
    for f in fields(value):
        v = getattr(value, f.name)
        items = (v.values() if isinstance(v, Mapping) else v if isinstance(v, tuple)
                 else (v,))
        for item in items:
            if is_dataclass(item):
                check_relations_of(item)
    if isinstance(value, Config):
        value.check_relations()


C = TypeVar("C", bound=Config)


def file_key(f: Field[Any]) -> str:
    """A field's key in files (its name, or the ``key`` it declares)."""
    return str(f.metadata.get("key", f.name))


def keys_of(cls: type[Config]) -> dict[str, Field[Any]]:
    """The keys a config takes in files, mapped to their fields."""
    return {file_key(f): f for f in fields(cls)}


def from_table(registry: Mapping[str, type[C]], table: object, where: str,
               default_kind: str | None = None, kind_key: str = "kind") -> C:
    """The config of ``table[kind_key]`` (or ``default_kind``) from a TOML table: unknown keys,
    missing required keys and bad values are ConfigErrors naming ``<where>.<key>``."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: got {table!r}; allowed: a table with a {kind_key} key")
    kind = table.get(kind_key, default_kind)
    if not isinstance(kind, str) or kind not in registry:
        hint = nearest(kind, registry) if isinstance(kind, str) else ""
        raise ConfigError(f"{where}.{kind_key}: got {kind!r}{hint}; allowed: "
                          f"{', '.join(registry)}")
    rest = {k: v for k, v in table.items() if k != kind_key}
    return from_fields(registry[kind], rest, where, f" for {kind_key} {kind!r}")


def from_fields(cls: type[C], table: object, where: str, what: str = "") -> C:
    """``cls`` from a TOML table of its keys (no kind): unknown keys, missing required keys and
    bad values are ConfigErrors naming ``<where>.<key>``."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: got {table!r}; allowed: a table")
    known = keys_of(cls)
    for key in table:
        if key not in known:
            allowed = ", ".join(sorted(known)) or "none"
            raise ConfigError(f"{where}.{key}: unknown key{what}{nearest(str(key), known)}; "
                              f"allowed: {allowed}")
    for name, f in known.items():
        if name not in table and f.default is MISSING and f.default_factory is MISSING:
            raise ConfigError(f"{where}.{name}: missing; it is required{what}")
    return cls(**{known[k].name: v for k, v in table.items()})


def describe(cls: type[Config]) -> list[tuple[str, str, str, Any]]:
    """(key, unit, doc, default) of every field of a config, for documentation and --help."""
    out = []
    for f in fields(cls):
        default = "required" if f.default is MISSING else f.default
        out.append((file_key(f), f.metadata.get("unit", ""), f.metadata.get("doc", ""), default))
    return out
