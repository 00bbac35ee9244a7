"""A run's totals, accumulated block by block from every physics step (issue 32): every sum and
extreme the metrics are made of, so a run keeps neither its per-step channels nor all of its
rows for its figures, and the figures are the same whatever the row rate or the block size.

The runner hands each block's per-step channels (:data:`twin.physics.coupling.STEP_CHANNELS`,
the block's rows of a small buffer) to :func:`accumulate` in order; the sums are added in the
order of the steps, so the totals are those of one pass over the whole run to the last bit.
What is accumulated, per step k with t_k = k dt (the metrics' definitions,
twin/simulation/metrics.py)::

    sum e^2, max |e|                         (and from k_settle on, and from k_last on: max |e|)
    max |n|, max |T_m|, steps with |T_m| > T_rated, min/max of p_A, p_B, p_acc
    E_motoring += (max(P_k-1, 0) + max(P_k, 0)) dt / 2          (trapezoid, from k = 1)
    TV += |n_cmd,k - n_cmd,k-1|,  S2 += (n_cmd,k - n_cmd,k-1)^2  (from k = 1)
    steps at a drive limit: |n_cmd| >= n_max (1 - 1e-9) or |T_m| >= T_max (1 - 1e-9)
    the drive's losses and winding temperature (twin.physics.electrical.drive_add)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin.core.jit import njit
from twin.physics.coupling import STEP
from twin.physics.electrical import PASS as DRIVE_PASS
from twin.physics.electrical import Electrical, drive_add, drive_params, drive_start

#: The settling time the "after settle" figures start at [s].
SETTLE_S = 1.0

#: The slots of a totals array, in order: the sums and extremes, what the next step needs
#: (x, n_cmd and shaft power of the last step), the steps counted, then the drive's totals.
SLOTS = ("sum_e2", "max_e", "sum_e2_after", "max_e_after", "max_e_last", "max_n",
         "max_torque", "above_rated", "min_p_a", "max_p_a", "min_p_b", "max_p_b", "min_p_acc",
         "max_p_acc", "energy_positive", "chatter", "at_limit", "chatter2", "x_last",
         "u_last", "power_last", "n") + DRIVE_PASS
_DRIVE = SLOTS.index(DRIVE_PASS[0])
N_SLOTS = len(SLOTS)


def first_step_at(t_s: float, dt: float, n: int) -> int:
    """The first step k (0..n) with k dt >= t_s - 1e-9 dt."""
    thr = t_s - 1e-9 * dt
    k = max(0, min(n, math.ceil(thr / dt)))
    while k > 0 and (k - 1) * dt >= thr:
        k -= 1
    while k < n and k * dt < thr:
        k += 1
    return k


@dataclass
class Totals:
    """The totals of one run (``values``, :data:`SLOTS`) and what they were accumulated with:
    the run's steps, the settling and reference period the windows start from, the rated
    torque and drive limits, the motor's electrical data."""

    dt: float
    n_steps: int
    rated_torque_Nm: float
    electrical: Electrical
    reference_period_s: float = math.inf
    speed_limit_rev_per_s: float = math.inf
    torque_limit_Nm: float = math.inf
    settle_s: float = SETTLE_S
    values: np.ndarray = field(default_factory=lambda: np.zeros(N_SLOTS))
    #: The controller's estimates with physical ranges: rows of (internals column, low, high),
    #: and the physics steps each was held outside its range.
    estimates: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    estimate_steps: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        self.k_settle = first_step_at(self.settle_s, self.dt, self.n_steps)
        duration = self.n_steps * self.dt
        self.periodic = (math.isfinite(self.reference_period_s)
                         and self.reference_period_s <= duration + 1e-9 * self.dt)
        self.k_last = (first_step_at(duration - self.reference_period_s, self.dt, self.n_steps)
                       if self.periodic else self.n_steps)
        self.params = np.array([self.dt, float(self.k_settle), float(self.k_last),
                                self.rated_torque_Nm, self.speed_limit_rev_per_s * (1.0 - 1e-9),
                                self.torque_limit_Nm * (1.0 - 1e-9)])
        self.drive = drive_params(self.electrical, self.dt)
        start(self.values, self.drive)

    def add(self, steps: np.ndarray, j0: int, j1: int, k0: int) -> None:
        """Rows j0..j1-1 of ``steps``, the physics steps k0, k0+1, ..., in order."""
        if j1 > j0:
            accumulate(self.values, steps, j0, j1, k0, self.params, self.drive)

    def copy(self) -> Totals:
        """The totals so far, apart from the run that goes on (a diverged run's partial)."""
        out = object.__new__(Totals)
        out.__dict__.update({k: v.copy() if isinstance(v, np.ndarray) else v
                             for k, v in self.__dict__.items()})
        return out

    def as_dict(self) -> dict[str, float]:
        return dict(zip(SLOTS, self.values.tolist(), strict=True))

    @property
    def steps_done(self) -> int:
        return int(self.values[SLOTS.index("n")])


@njit
def start(o: Any, ep: Any) -> None:
    """The totals before the first step."""
    for j in range(o.shape[0]):
        o[j] = 0.0
    o[8] = o[10] = o[12] = math.inf
    o[9] = o[11] = o[13] = -math.inf
    drive_start(o, _DRIVE, ep)


@njit
def accumulate(o: Any, steps: Any, j0: int, j1: int, k0: int, mp: Any, ep: Any) -> None:
    """The module doc's sums and extremes over rows j0..j1-1 of ``steps`` (physics steps
    k0 + j - j0), into ``o`` (:data:`SLOTS`); ``mp``: dt, k_settle, k_last, T_rated and the
    speed and torque limits already lowered by 1e-9 (inf: none)."""
    dt, k_settle, k_last, rated, n_lim, t_lim = mp[0], mp[1], mp[2], mp[3], mp[4], mp[5]
    for j in range(j0, j1):
        k = k0 + j - j0
        e = steps[j, STEP.e]
        ae = abs(e)
        o[0] += e * e
        o[1] = max(o[1], ae)
        if k >= k_settle:
            o[2] += e * e
            o[3] = max(o[3], ae)
        if k >= k_last:
            o[4] = max(o[4], ae)
        o[5] = max(o[5], abs(steps[j, STEP.n]))
        tq = abs(steps[j, STEP.torque_motor])
        o[6] = max(o[6], tq)
        if tq > rated:
            o[7] += 1.0
        for s, c in ((8, STEP.p_a), (10, STEP.p_b), (12, STEP.p_acc)):
            v = steps[j, c]
            o[s] = min(o[s], v)
            o[s + 1] = max(o[s + 1], v)
        u = steps[j, STEP.n_cmd]
        if abs(u) >= n_lim or tq >= t_lim:
            o[16] += 1.0
        p1 = steps[j, STEP.power_shaft]
        if k > 0:
            o[14] += 0.5 * (max(o[20], 0.0) + max(p1, 0.0)) * dt
            du = u - o[19]
            o[15] += abs(du)
            o[17] += du * du
        o[18] = steps[j, STEP.x]
        o[19] = u
        o[20] = p1
        o[21] += 1.0
        drive_add(o, _DRIVE, steps[j, STEP.torque_motor], steps[j, STEP.n], dt, ep)
