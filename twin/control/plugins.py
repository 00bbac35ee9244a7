"""A user's own controller, without editing the project (docs/controllers.md).

Wherever a controller kind is accepted (``[controller] kind`` in a scenario, ``--controller`` of
``run``, ``tune KIND``, ``paper --controllers``, a sweep's ``controller.kind`` values,
``benchmark``), three spellings name a controller that is not shipped:

* ``path/to/my_ctrl.py:MyController``: a Python file (absolute, or relative to the current
  folder) and the config class in it;
* ``my_package.my_module:MyController``: an importable module and the class;
* ``NAME``: an entry point of the group :data:`ENTRY_POINT_GROUP` (``ddh_twin.controllers``)
  that an installed package declares (``[project.entry-points."ddh_twin.controllers"]
  my-ctrl = "my_package.my_module:MyController"``).

The class is a :class:`twin.control.base.ControllerConfig` subclass with a ``kind`` (a name no
shipped controller has) and ``build(nominal)``; it is registered in
:data:`twin.control.CONTROLLERS` under its ``kind`` on first use, and from then on takes part as
the shipped ones do (its tunable fields are what ``tune`` searches). The spelling it was loaded
by is kept on the class (``source``), so a scenario written back names it the same way.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from importlib import metadata
from pathlib import Path

from twin.control import CONTROLLERS
from twin.control.base import ControllerConfig
from twin.core.errors import ConfigError

#: The entry-point group an installed package declares its controllers in.
ENTRY_POINT_GROUP = "ddh_twin.controllers"

#: spelling -> kind of what was loaded (each spelling loaded once per process)
_LOADED: dict[str, str] = {}


def kind_of(name: object, where: str = "controller.kind") -> str:
    """The registered kind that ``name`` means: a shipped or already loaded kind as it is, a
    FILE.py:CLASS / module:CLASS / entry-point name loaded and registered (module doc); any
    other name as it is (the registry then refuses it with its list of kinds)."""
    if not isinstance(name, str):
        raise ConfigError(f"{where}: got {name!r}; allowed: a controller kind, FILE.py:CLASS, "
                          "module:CLASS or an entry point name")
    if name in CONTROLLERS:
        return name
    if name in _LOADED:
        return _LOADED[name]
    if ":" in name:
        cls = _from_spec(name, where)
    else:
        points = {e.name: e for e in metadata.entry_points(group=ENTRY_POINT_GROUP)}
        if name not in points:
            return name             # not a controller: the registry's own message says so
        try:
            cls = points[name].load()
        except Exception as err:  # noqa: BLE001 - a user's package: say what failed, in one line
            raise ConfigError(f"{where}: the entry point {name!r} of {ENTRY_POINT_GROUP} does "
                              f"not load: {type(err).__name__}: {err}") from None
    kind = _register(cls, name, where)
    _LOADED[name] = kind
    return kind


def _from_spec(spec: str, where: str) -> type:
    target, _, attr = spec.rpartition(":")
    if not target or not attr.isidentifier():
        raise ConfigError(f"{where}: got {spec!r}; allowed: FILE.py:CLASS or module:CLASS")
    try:
        if target.endswith(".py"):
            path = Path(target).resolve()
            if not path.is_file():
                raise ConfigError(f"{where}: {target!r} not found (looked at {path})")
            name = f"ddh_twin_user_{abs(hash(str(path)))}"
            module_spec = importlib.util.spec_from_file_location(name, path)
            if module_spec is None or module_spec.loader is None:
                raise ConfigError(f"{where}: {target!r} is not a Python file")
            module = importlib.util.module_from_spec(module_spec)
            sys.modules[name] = module
            module_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(target)
    except ConfigError:
        raise
    except Exception as err:  # noqa: BLE001 - a user's file: say what failed, in one line
        raise ConfigError(f"{where}: {target!r} does not import: {type(err).__name__}: "
                          f"{err}") from None
    if not hasattr(module, attr):
        raise ConfigError(f"{where}: {target!r} has no {attr!r}")
    return getattr(module, attr)  # type: ignore[no-any-return]


def _register(cls: object, spec: str, where: str) -> str:
    if not isinstance(cls, type) or not issubclass(cls, ControllerConfig):
        raise ConfigError(f"{where}: {spec!r} is {cls!r}; allowed: a subclass of "
                          "twin.control.base.ControllerConfig")
    kind = cls.kind
    if not isinstance(kind, str) or not kind or ":" in kind:
        raise ConfigError(f"{where}: {spec!r} has kind {kind!r}; allowed: a name without ':'")
    if kind in CONTROLLERS and CONTROLLERS[kind] is not cls:
        raise ConfigError(f"{where}: {spec!r} has kind {kind!r}, which is already "
                          f"{CONTROLLERS[kind].__module__}.{CONTROLLERS[kind].__name__}; "
                          "allowed: a kind of its own")
    if CONTROLLERS.get(kind) is cls:     # already registered (a shipped one): named by kind
        return kind
    cls.source = spec  # type: ignore[attr-defined]
    CONTROLLERS[kind] = cls
    return kind
