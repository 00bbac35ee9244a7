"""A controller defined outside the package (docs/controllers.md, "Your own controller").

    ddh-twin run simple-sine-f1 --controller docs/examples/my_controller.py:MyPConfig
    ddh-twin benchmark docs/examples/my_controller.py:MyPConfig --setting paper/ideal

P position control with 100 % velocity feed-forward, in plain Python (no compilation: the
runner calls ``update`` at every control instant, about 5 times slower than a compiled law). The
config is a ControllerConfig subclass with a ``kind``, its keys
(``gain`` is tunable, so ``ddh-twin tune`` can search it) and ``build``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from twin.control.base import (
    Channel,
    Controller,
    ControllerConfig,
    command_channel,
    velocity_feedforward_rev_per_m,
)
from twin.core.config import Tunable, num
from twin.physics.params import PlantParams


@dataclass(frozen=True, kw_only=True)
class MyPConfig(ControllerConfig):
    kind = "my-p"
    gain: float = num(1000.0, "rev/s per m", "position gain", 0.0, math.inf, False,
                      tune=Tunable(10.0, 1e5, "log"))

    def build(self, nominal: PlantParams) -> MyP:
        return MyP(self.gain, velocity_feedforward_rev_per_m(nominal),
                   nominal.motor.speed_limit_rpm / 60.0)


class MyP(Controller):
    name = "my-p"
    channels = (Channel("my_error", "m", "my-p", "error"), command_channel())
    reference_derivatives = 1

    def __init__(self, gain: float, kff: float, limit_rev_per_s: float) -> None:
        self.gain, self.kff, self.limit = gain, kff, limit_rev_per_s
        self.internals = (0.0, 0.0)

    def update(self, t: float, y: tuple[float, ...],
               ref: tuple[float, float, float, float] | None) -> float:
        assert ref is not None
        e = ref[0] - y[0]
        u = max(-self.limit, min(self.limit, self.kff * ref[1] + self.gain * e))
        self.internals = (e, u)
        return u
