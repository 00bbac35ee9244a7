"""The controller interface the runner drives.

A controller commands the motor speed n [rev/s]. The runner calls ``reset(plant)`` once, then
``update(t, x, v, a, ref)`` at every control instant with the sensed position, velocity and
acceleration and, for tracking controllers, ``ref = (y_d, y_d', y_d'', y_d''')`` (None in open
loop). After each update ``signals`` holds the controller's internal values, named by
``channels``, for recording; the runner never reads anything else from it.
"""

from __future__ import annotations

from typing import Protocol


class Controller(Protocol):
    name: str
    channels: tuple[str, ...]
    signals: tuple[float, ...]

    def reset(self, plant: object) -> None: ...

    def update(self, t: float, x: float, v: float, a: float,
               ref: tuple[float, float, float, float] | None) -> float: ...
