"""Open loop: the motor speed follows a profile of time (constant, step, sine, table)."""

from __future__ import annotations

from collections.abc import Callable


class OpenLoop:
    name = "open-loop"
    channels: tuple[str, ...] = ()

    def __init__(self, speed_rev_per_s: Callable[[float], float]) -> None:
        self.profile = speed_rev_per_s
        self.signals: tuple[float, ...] = ()

    def reset(self, plant: object) -> None:
        pass

    def update(self, t: float, y: object, ref: object) -> float:
        return self.profile(t)
