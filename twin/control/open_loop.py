"""Open loop: the motor speed follows a profile of time (constant, step, sine, table)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from twin.config import nested
from twin.control.base import Channel, ControllerConfig
from twin.params import PlantParams


def _speeds() -> Any:
    from twin.signal_configs import SPEEDS
    return SPEEDS


@dataclass(frozen=True, kw_only=True)
class OpenLoopConfig(ControllerConfig):
    kind = "open-loop"
    speed: Any = nested(_speeds, "controller.speed", "the speed profile: constant | step | "
                        "sine | table")

    def build(self, nominal: PlantParams) -> OpenLoop:
        return OpenLoop(self.speed.build())


class OpenLoop:
    name = "open-loop"
    channels: tuple[Channel, ...] = ()

    def __init__(self, speed_rev_per_s: Callable[[float], float]) -> None:
        self.profile = speed_rev_per_s
        self.signals: tuple[float, ...] = ()

    def reset(self, plant: object, period_s: float) -> None:
        pass

    def update(self, t: float, y: object, ref: object) -> float:
        return self.profile(t)
