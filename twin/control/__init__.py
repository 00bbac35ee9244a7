"""The controllers. Adding one: a file with its config (a ControllerConfig with ``build``), its
``update`` and its ``channels``, and one line in :data:`CONTROLLERS`."""

from __future__ import annotations

from twin.control.absmc import ABSMCConfig
from twin.control.adrc import ADRCConfig
from twin.control.base import ControllerConfig
from twin.control.open_loop import OpenLoopConfig
from twin.control.pff import PFFConfig
from twin.control.piad import PIADConfig
from twin.control.pid import PIDConfig

#: kind -> config class (whose ``build(nominal)`` makes the controller).
CONTROLLERS: dict[str, type[ControllerConfig]] = {
    "absmc": ABSMCConfig,
    "pid": PIDConfig,
    "p-ff": PFFConfig,
    "pi-ad": PIADConfig,
    "adrc": ADRCConfig,
    "open-loop": OpenLoopConfig,
}
