"""Open loop: the motor speed follows a profile of time (constant, step, sine, table)."""

from __future__ import annotations

from collections.abc import Callable

from twin.control.base import Channel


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
