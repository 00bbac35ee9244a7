"""Open loop: the motor speed follows a profile of time (constant, step, sine, table)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.control.base import Controller, ControllerConfig, Kernel, kernel_function
from twin.core.config import nested
from twin.core.jit import njit
from twin.physics.params import PlantParams
from twin.physics.signals import sample


def _speeds() -> Any:
    from twin.physics.signal_configs import SPEEDS
    return SPEEDS


@dataclass(frozen=True, kw_only=True)
class OpenLoopConfig(ControllerConfig):
    kind = "open-loop"
    needs_reference = False
    speed: Any = nested(_speeds, "controller.speed", "the speed profile: constant | step | "
                        "sine | table")

    def build(self, nominal: PlantParams) -> OpenLoop:
        return OpenLoop(self.speed.build())


class OpenLoop(Controller):
    name = "open-loop"
    reference_derivatives = 0

    def __init__(self, speed_rev_per_s: Callable[[float], float]) -> None:
        self.profile = speed_rev_per_s

    def update(self, t: float, y: object, ref: object) -> float:
        return self.profile(t)

    def kernel(self, control_times: Any) -> Kernel:
        """The profile sampled at the control instants, played back by index."""
        return Kernel(OPEN_LOOP_KERNEL, sample(self.profile, control_times), np.zeros(0),
                      np.zeros(0))


@njit
def open_loop_law(p: Any, st: Any, iv: Any, i: int, t: float, x: float, v: float, a: float,
                  p_a: float, p_b: float, yd: float, yd1: float, yd2: float, yd3: float
                  ) -> float:
    """The i-th sample of the profile."""
    return float(p[i])


OPEN_LOOP_KERNEL = kernel_function(open_loop_law)
