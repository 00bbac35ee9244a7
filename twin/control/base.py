"""The controller interface the runner drives, and what the controllers share.

A controller commands the motor speed n [rev/s]. The runner owns the control period: it calls
``reset(plant, period_s)`` once (``period_s`` is the period the controller's discrete laws
integrate over), then
``update(t, y, ref)`` at every control instant with what the sensor model gives,
``y = (x [m], v [m/s], x'' [m/s^2], p_A [Pa], p_B [Pa])`` (every controller gets the same y; each
uses what its law needs), and, for tracking controllers, ``ref = (y_d, y_d', y_d'', y_d''')``
(None in open loop). After each update ``signals`` holds the controller's internal values, named
by ``channels`` (:class:`Channel`: name, unit, recording panel, display), for recording; the
runner never reads anything else from it, and the recorder draws whatever a controller declares.

Compiled controllers (all shipped ones) also give ``kernel(control_times)`` after ``reset``: a
:class:`Kernel`, the same control law as a numba ``cfunc`` of :data:`KERNEL_SIGNATURE` over its
own parameter, state and signal arrays. With an ideal sensor the runner then runs the whole loop
compiled (twin/runner.py, ``closed_loop``); ``update`` calls the same law from Python, so both
paths give the same numbers. A user's controller needs only ``reset`` and ``update`` (the
runner calls it at every control instant around the compiled plant); one written as a cfunc of
this signature and returned by ``kernel`` runs at compiled speed.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from importlib import resources
from typing import Any, NamedTuple, Protocol, Self

import numba
import numpy as np
from numba import types

from twin import jit
from twin.config import Config, num
from twin.jit import njit
from twin.params import PlantParams

_F8 = types.float64
_PTR = types.CPointer(types.float64)  # type: ignore[no-untyped-call]

#: u [rev/s] = kernel(params*, state*, signals*, i, t, x, v, a, p_A, p_B, y_d, y_d1, y_d2,
#: y_d3): y_d and its derivatives; i is the index of the control instant, t its time [s]; the
#: rest as ``update``'s y and ref (zeros without a reference). It updates state and signals in
#: place.
KERNEL_SIGNATURE = _F8(_PTR, _PTR, _PTR, types.int64, _F8, _F8, _F8, _F8, _F8, _F8, _F8, _F8,
                       _F8, _F8)


class Kernel(NamedTuple):
    """A compiled control law and the arrays it works on (owned by the controller object, so
    its state after a compiled run is the controller's)."""

    function: Any            # a numba cfunc of KERNEL_SIGNATURE
    params: np.ndarray
    state: np.ndarray
    signals: np.ndarray      # len(channels) values, the controller's ``signals``


def kernel_function(law: Any) -> Any:
    """The cfunc of KERNEL_SIGNATURE (cached on disk) for a law written as a Python function
    of the same arguments, pointers read as arrays (``numba.carray``); the law itself under
    NUMBA_DISABLE_JIT."""
    if jit.DISABLED:
        return law
    return numba.cfunc(KERNEL_SIGNATURE, cache=True)(law)

#: How an SI unit is shown in recordings: (display unit, factor).
DISPLAY_UNITS = {"m": ("mm", 1e3), "m/s": ("mm/s", 1e3), "m/s^2": ("mm/s^2", 1e3),
                 "m*s": ("mm*s", 1e3), "Pa": ("bar", 1e-5),
                 # the adaptive gains' units, short enough for a panel title (the same value)
                 "rev/s per m": ("rev/(s*m)", 1.0), "rev/s per m/s": ("rev/m", 1.0),
                 "rev/s per m/s^2": ("rev*s/m", 1.0), "rev/s per m/s^3": ("rev*s^2/m", 1.0)}


@dataclass(frozen=True)
class Channel:
    """One internal signal of a controller, as the result and the recorder see it.

    ``name`` is the result channel, ``unit`` its SI unit, ``panel`` the recording panel it is drawn
    in (beside the other channels of that panel); ``estimate`` marks an adaptive estimate whose
    nominal value the controller puts in ``meta["nominal_estimates"][name]`` (drawn beside it).
    """

    name: str
    unit: str
    panel: str
    label: str = ""
    estimate: bool = False

    @property
    def display(self) -> tuple[str, float]:
        """(unit shown, factor from SI)."""
        return DISPLAY_UNITS.get(self.unit, (self.unit, 1.0))

    @property
    def title(self) -> str:
        return f"{self.label or self.name} [{self.display[0]}]"


def command_channel() -> Channel:
    return Channel("u", "rev/s", "u", "u = n_cmd")


class Controller(Protocol):
    name: str
    channels: tuple[Channel, ...]
    signals: tuple[float, ...]

    def reset(self, plant: object, period_s: float) -> None: ...

    def update(self, t: float, y: tuple[float, float, float, float, float],
               ref: tuple[float, float, float, float] | None) -> float: ...


class CompiledController:
    """What a baseline with a compiled law shares: its parameter, state and signal arrays, its
    ``reset`` (state zero, the control period into its parameters), ``signals``, ``kernel`` and
    an ``update`` that calls the same law from Python."""

    channels: tuple[Channel, ...]
    _p: np.ndarray
    _st: np.ndarray
    _sig: np.ndarray
    _kernel_fn: Any
    _law: Any
    _period_at: int

    def _setup(self, params: list[float], n_state: int, kernel_fn: Any, law: Any,
               period_at: int) -> None:
        """The law's parameters (``params[period_at]`` is the control period, set by reset),
        ``n_state`` state values, one signal per channel; ``law(p, st, sig, x, v, a, p_A, p_B,
        y_d, y_d')`` compiled for Python and ``kernel_fn`` its cfunc."""
        self._p = np.array(params, dtype=float)
        self._st = np.zeros(n_state)
        self._sig = np.zeros(len(self.channels))
        self._kernel_fn, self._period_at = kernel_fn, period_at
        self._law = jit.entry(law, self._p, self._st, self._sig, *(0.0,) * 7)

    def reset(self, plant: object, period_s: float) -> None:
        self.period_s = period_s
        self._p[self._period_at] = period_s
        self._st[:] = 0.0
        self._sig[:] = 0.0

    @property
    def signals(self) -> tuple[float, ...]:
        return tuple(self._sig.tolist())

    def kernel(self, control_times: Any) -> Kernel:
        return Kernel(self._kernel_fn, self._p, self._st, self._sig)

    def update(self, t: float, y: tuple[float, ...],
               ref: tuple[float, float, float, float] | None) -> float:
        r0, r1 = (0.0, 0.0) if ref is None else (ref[0], ref[1])
        return self._law(self._p, self._st, self._sig, y[0], y[1], y[2],  # type: ignore[no-any-return]
                         y[3], y[4], r0, r1)


def velocity_feedforward_rev_per_m(nominal: PlantParams) -> float:
    """K_ff = A_A / (D_A eta_A) [rev/m]: the speed n_ff = K_ff y_d' at which pump A's flow fills
    chamber A as fast as the reference moves (100 % velocity feed-forward, nominal model)."""
    cyl, pumps = nominal.cylinder, nominal.pumps
    return cyl.area_a_m2 / (pumps.displacement_a_m3_per_rev * pumps.efficiency_a)


def tuned_gains(kind: str) -> dict[str, float]:
    """The committed gains of a baseline (twin/control/baseline_gains.json, written by
    scripts/tune_baselines.py): only the controller's own keys, as floats."""
    text = (resources.files("twin.control") / "baseline_gains.json").read_text(encoding="utf-8")
    entry = json.loads(text)[kind]
    return {k: float(v) for k, v in entry["gains"].items()}


@njit
def limit_and_integrate(u_free: float, e: float, z: float, dt: float, lim: float
                        ) -> tuple[float, float]:
    """(u, z+): the command limited to +-lim, and the error integral z advanced by e dt unless
    the command is limited and e would drive it further (conditional-integration anti-windup)."""
    u = lim if u_free > lim else (-lim if u_free < -lim else u_free)
    if u == u_free or (u_free > 0.0) != (e > 0.0):
        z += dt * e
    return u, z


@dataclass(frozen=True, kw_only=True)
class ControllerConfig(Config):
    """What every controller's config has: its sample period. Subclasses add their own keys and
    ``build(nominal)``, which makes the controller set up with the nominal plant."""

    where = "controller"
    period_s: float | None = num(None, "s", "controller period, a whole number of physics steps "
                                 "(default: the physics step)", 0.0, math.inf, True, True,
                                 optional=True)

    def resolve(self, nominal: PlantParams) -> Self:
        """The config with every value decided elsewhere made explicit (default: itself)."""
        return self

    def build(self, nominal: PlantParams) -> Any:
        raise NotImplementedError


def gain(unit: str, doc: str) -> Any:
    """A baseline's gain field: >= 0, or None for the committed tuned value."""
    return num(None, unit, doc, 0.0, math.inf, False, optional=True)


@dataclass(frozen=True, kw_only=True)
class BaselineConfig(ControllerConfig):
    """A baseline's keys left out (None) take the committed tuned gains
    (baseline_gains.json); its speed limit defaults to the drive's."""

    limit_rpm: float | None = num(None, "rpm", "speed command limit (default: "
                                  "motor.speed_limit_rpm)", 0.0, math.inf, True, True,
                                  optional=True)
    kp: float | None = gain("rev/s per m", "proportional position gain")
    ki: float | None = gain("rev/s per m*s", "integral position gain (0: none)")

    def resolve(self, nominal: PlantParams) -> Self:
        tuned = tuned_gains(self.kind)
        changes: dict[str, float] = {k: v for k, v in tuned.items() if getattr(self, k) is None}
        if self.limit_rpm is None:
            changes["limit_rpm"] = nominal.motor.speed_limit_rpm
        return replace(self, **changes) if changes else self

    def gains(self, *names: str) -> tuple[float, ...]:
        """The named gains as floats; a gain still left to the committed ones is an error (a
        controller is built from a config as given; ``build`` resolves it first)."""
        out = []
        for n in names:
            v = getattr(self, n)
            if v is None:
                raise ValueError(f"{self.kind}.{n}: resolve() the config before building")
            out.append(float(v))
        return tuple(out)

    @property
    def limit_rev_per_s(self) -> float:
        """The speed command limit [rev/s]; none (inf) while limit_rpm is None, which ``build``
        (through ``resolve``) replaces by the drive's limit."""
        return math.inf if self.limit_rpm is None else self.limit_rpm / 60.0
