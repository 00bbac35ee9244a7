"""The controller interface the runner drives, and what the controllers share.

A controller commands the motor speed n [rev/s]. The runner owns the control period: it calls
``reset(plant, period_s)`` once (``period_s`` is the period the controller's discrete laws
integrate over), then ``update(t, y, ref)`` at every control instant with what the sensor model
gives, ``y = (x [m], v [m/s], x'' [m/s^2], p_A [Pa], p_B [Pa])`` (every controller gets the same
y; each uses what its law needs), and, for tracking controllers, ``ref = (y_d, y_d', y_d'',
y_d''')`` with the derivatives above the controller's ``reference_derivatives`` set to zero
(None in open loop). After each update ``internals`` holds the controller's internal values, named
by ``channels`` (:class:`Channel`: name, unit, recording panel, display), for recording.

Everything the runner and the assembly use is on :class:`Controller`, with a default:
``kernel`` (None: the runner calls ``update`` from Python), ``report`` (None), ``meta`` ({}),
``reference_derivatives`` (3). What a kind is before it is built (whether it needs a reference,
its display colour, which fields a tuning may change and over which range) is on its config
class, :class:`ControllerConfig`.

Compiled controllers (all shipped ones) are :class:`CompiledController`: the law is one ``@njit``
function of :data:`KERNEL_SIGNATURE` over a parameter, a state and an internals array, whose layout
is declared once by a :class:`Layout` (names -> indices -> sizes; the law reads ``p[P.kp]``).
The same source is compiled twice: for arrays (``update``) and, as a numba ``cfunc``, for
pointers (``kernel``, which the compiled closed loop of twin/simulation/runner.py calls; a pointer
is indexed as an array is), so both paths give the same numbers.
"""

from __future__ import annotations

import json
import math
from collections import namedtuple
from collections.abc import Sequence
from dataclasses import dataclass, replace
from importlib import resources
from typing import Any, ClassVar, NamedTuple, Self

import numba
import numpy as np
from numba import types

from twin.core import jit
from twin.core.config import Config, Tunable, flag, num, tunable_fields
from twin.core.errors import ConfigError
from twin.core.jit import njit
from twin.physics.params import PlantParams

_F8 = types.float64
_PTR = types.CPointer(types.float64)  # type: ignore[no-untyped-call]

#: u [rev/s] = law(params, state, internals, i, t, x, v, a, p_A, p_B, y_d, y_d1, y_d2, y_d3):
#: i is the index of the control instant, t its time [s]; the rest as ``update``'s y and ref
#: (zeros without a reference). It updates state and internals in place.
KERNEL_SIGNATURE = _F8(_PTR, _PTR, _PTR, types.int64, _F8, _F8, _F8, _F8, _F8, _F8, _F8, _F8,
                       _F8, _F8)


class Kernel(NamedTuple):
    """A compiled control law and the arrays it works on (owned by the controller object, so
    its state after a compiled run is the controller's)."""

    function: Any            # a numba cfunc of KERNEL_SIGNATURE
    params: np.ndarray
    state: np.ndarray
    internals: np.ndarray      # len(channels) values, the controller's ``internals``


def kernel_function(law: Any) -> Any:
    """The cfunc of KERNEL_SIGNATURE (cached on disk) compiled from the source of ``law``, a
    function of that signature that indexes its three arrays; under NUMBA_DISABLE_JIT the law
    itself, which the closed loop then calls with the arrays (twin.core.jit.pointer)."""
    if jit.DISABLED:
        return law
    return numba.cfunc(KERNEL_SIGNATURE, cache=True)(getattr(law, "py_func", law))


#: How an SI unit is shown in recordings: (display unit, factor).
DISPLAY_UNITS = {"m": ("mm", 1e3), "m/s": ("mm/s", 1e3), "m/s^2": ("mm/s^2", 1e3),
                 "m*s": ("mm*s", 1e3), "Pa": ("bar", 1e-5),
                 # the adaptive gains' units, short enough for a panel title (the same value)
                 "rev/s per m": ("rev/(s*m)", 1.0), "rev/s per m/s": ("rev/m", 1.0),
                 "rev/s per m/s^2": ("rev*s/m", 1.0), "rev/s per m/s^3": ("rev*s^2/m", 1.0)}


@dataclass(frozen=True)
class Channel:
    """One internal value of a controller, as the result and the recorder see it.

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


class Layout:
    """A compiled law's arrays declared once: the names of its parameters and its state, and its
    internals (the controller's channels). ``p``, ``s`` and ``g`` are named tuples of their
    indices, which the law reads as compile-time constants (``p[P.kp]``); ``params(**values)``
    builds the parameter array by name and refuses a missing or an unknown one."""

    def __init__(self, params: Sequence[str], state: Sequence[str],
                 channels: Sequence[Channel]) -> None:
        self.param_names, self.state_names = tuple(params), tuple(state)
        self.internal_names = tuple(c.name for c in channels)
        for what, names in (("params", self.param_names), ("state", self.state_names),
                            ("internals", self.internal_names)):
            if len(set(names)) != len(names) or not all(n.isidentifier() for n in names):
                raise ValueError(f"Layout {what}: {names!r}; allowed: distinct identifiers")
        self.p: Any = namedtuple("ParamIndex", self.param_names)(
            *range(len(self.param_names)))
        self.s: Any = namedtuple("StateIndex", self.state_names)(
            *range(len(self.state_names)))
        self.g: Any = namedtuple("InternalIndex", self.internal_names)(
            *range(len(self.internal_names)))

    def params(self, **values: float) -> np.ndarray:
        missing = [n for n in self.param_names if n not in values]
        extra = [n for n in values if n not in self.param_names]
        if missing or extra:
            raise ValueError(f"Layout params: missing {missing}, unknown {extra}; allowed: "
                             f"{', '.join(self.param_names)}")
        return np.array([float(values[n]) for n in self.param_names], dtype=float)


class Controller:
    """The interface the runner drives. A user's controller subclasses it and gives ``name``,
    ``channels``, ``reset``, ``update`` and ``internals`` (module doc); the rest has defaults."""

    name: ClassVar[str] = "controller"
    channels: ClassVar[tuple[Channel, ...]] = ()
    #: the highest derivative of y_d the law reads (0-3); the runner passes zeros above it
    reference_derivatives: ClassVar[int] = 3
    period_s: float = math.nan
    #: the values of ``channels`` after the last update
    internals: tuple[float, ...] = ()

    @property
    def signals(self) -> tuple[float, ...]:
        raise ConfigError(f"controller {self.name}: 'signals' is now called 'internals' "
                          "(the values of its channels); rename it")

    @signals.setter
    def signals(self, values: tuple[float, ...]) -> None:
        raise ConfigError(f"controller {self.name}: 'signals' is now called 'internals' "
                          "(the values of its channels); rename it")

    def reset(self, plant: object, period_s: float) -> None:
        self.period_s = period_s

    def update(self, t: float, y: tuple[float, ...],
               ref: tuple[float, float, float, float] | None) -> float:
        raise NotImplementedError

    def kernel(self, control_times: Any) -> Kernel | None:
        """The compiled law over its arrays (the runner then runs the loop compiled), or None."""
        return None

    @property
    def report(self) -> Any:
        """A check of the gains in use with a one-line ``message()`` (ABSMC's eq. 31), or None."""
        return None

    @property
    def meta(self) -> dict[str, Any]:
        """Constant values the result carries beside the internals (nominal estimates, ...)."""
        return {}


class CompiledController(Controller):
    """A controller with a compiled law: the class gives ``layout`` and ``law`` (an ``@njit``
    function of KERNEL_SIGNATURE); ``_setup(**params)`` makes the arrays; ``reset`` zeroes state
    and internals and writes the control period into the ``dt`` parameter (when the layout has
    one); ``update`` and ``kernel`` call the same law (module doc)."""

    layout: ClassVar[Layout]
    law: ClassVar[Any]
    _p: np.ndarray
    _st: np.ndarray
    _iv: np.ndarray
    _functions: ClassVar[dict[Any, Any]] = {}

    def _setup(self, **params: float) -> None:
        cls = type(self)
        if cls.layout.internal_names != tuple(c.name for c in self.channels):
            raise ValueError(f"{cls.__name__}: the layout's internals are not its channels")
        self._p = cls.layout.params(**params)
        self._st = np.zeros(len(cls.layout.state_names))
        self._iv = np.zeros(len(self.channels))
        self._law = jit.entry(cls.law, self._p, self._st, self._iv, 0, *(0.0,) * 10)

    def reset(self, plant: object, period_s: float) -> None:
        self.period_s = period_s
        if "dt" in self.layout.param_names:
            self._p[self.layout.p.dt] = period_s
        self._st[:] = 0.0
        self._iv[:] = 0.0

    @property
    def internals(self) -> tuple[float, ...]:
        return tuple(self._iv.tolist())

    @internals.setter
    def internals(self, values: tuple[float, ...]) -> None:
        self._iv[:] = values

    def kernel(self, control_times: Any) -> Kernel:
        law = type(self).law
        if law not in self._functions:                 # one cfunc per law, on first use
            self._functions[law] = kernel_function(law)
        return Kernel(self._functions[law], self._p, self._st, self._iv)

    def update(self, t: float, y: tuple[float, ...],
               ref: tuple[float, float, float, float] | None) -> float:
        r = (0.0, 0.0, 0.0, 0.0) if ref is None else ref
        return self._law(self._p, self._st, self._iv, 0, t, y[0], y[1],  # type: ignore[no-any-return]
                         y[2], y[3], y[4], r[0], r[1], r[2], r[3])


def velocity_feedforward_rev_per_m(nominal: PlantParams) -> float:
    """K_ff = A_A / (D_A eta_A) [rev/m]: the speed n_ff = K_ff y_d' at which pump A's flow fills
    chamber A as fast as the reference moves (100 % velocity feed-forward, nominal model).
    The valve drive (``circuit.topology = "valve"``), whose command is the spool's u: K_ff =
    A_A / K_q [1/(m/s)], K_q = k sqrt(p_S / 2) the flow gain of the land P->A at half the
    supply's drop (twin.physics.servo_valve.linear_coefficients at no load)."""
    cyl, pumps = nominal.cylinder, nominal.pumps
    if nominal.circuit.topology == "valve":
        k_q = nominal.servo_valve.k_m3_per_s_sqrt_Pa * math.sqrt(nominal.supply.pressure_Pa / 2.0)
        return cyl.area_a_m2 / k_q
    return cyl.area_a_m2 / (pumps.displacement_a_m3_per_rev * pumps.efficiency_a)


def command_limit_rpm(nominal: PlantParams) -> float:
    """The default limit of a baseline's command, in its ``limit_rpm`` field's unit: the
    drive's speed limit, or for the valve drive the spool's full stroke (u = 1 written as
    60, the "rpm" of 1 unit per second)."""
    return 60.0 if nominal.circuit.topology == "valve" else nominal.motor.speed_limit_rpm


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
    """What every controller's config has: its sample period, and as class facts whether it
    needs a reference, its display colour and (``tunables()``) the fields a tuning may change.
    Subclasses add their own keys and ``build(nominal)``, which makes the controller set up with
    the nominal plant."""

    where = "controller"
    #: False for a controller that runs without a reference (open loop)
    needs_reference: ClassVar[bool] = True
    #: its colour in recordings and figures (RGB)
    colour: ClassVar[tuple[int, int, int]] = (150, 150, 150)
    #: its structural options: fields a tuning leaves as the config gives them (a choice of
    #: structure, compared as separate rows, not a number to search)
    structural: ClassVar[tuple[str, ...]] = ()
    #: the structural variants a tuning searches when none is fixed (``--option``): each is
    #: its own search and the lowest training objective is kept (twin.experiments.tune)
    variants: ClassVar[tuple[dict[str, Any], ...]] = ({},)
    period_s: float | None = num(None, "s", "controller period, a whole number of physics steps "
                                 "(default: the physics step)", 0.0, math.inf, True, True,
                                 optional=True)
    tuned: bool = flag(False, "take the committed tuned values (twin/control/tuned.json, "
                       "ddh-twin tune) of the run's fidelity and sensing preset for the tunable "
                       "fields")

    def resolve(self, nominal: PlantParams) -> Self:
        """The config with every value decided elsewhere made explicit (default: itself)."""
        return self

    def build(self, nominal: PlantParams) -> Controller:
        raise NotImplementedError

    @classmethod
    def tunables(cls) -> dict[str, Tunable]:
        """The keys a tuning procedure may change, each with its range and scale."""
        return tunable_fields(cls)


def gain(unit: str, doc: str, tune: Tunable | None = None) -> Any:
    """A baseline's gain field: >= 0, or None for the committed tuned value; ``tune``: the
    range and scale a tuning searches."""
    return num(None, unit, doc, 0.0, math.inf, False, optional=True, tune=tune)


@dataclass(frozen=True, kw_only=True)
class BaselineConfig(ControllerConfig):
    """A baseline's keys left out (None) take the committed tuned gains
    (baseline_gains.json); its speed limit defaults to the drive's."""

    limit_rpm: float | None = num(None, "rpm", "speed command limit (default: "
                                  "motor.speed_limit_rpm)", 0.0, math.inf, True, True,
                                  optional=True)
    kp: float | None = gain("rev/s per m", "proportional position gain",
                            Tunable(1.0, 1e6, "log"))
    ki: float | None = gain("rev/s per m*s", "integral position gain (0: none)",
                            Tunable(1e-2, 1e8, "log"))

    def resolve(self, nominal: PlantParams) -> Self:
        tuned = tuned_gains(self.kind)
        changes: dict[str, Any] = {k: v for k, v in tuned.items() if getattr(self, k) is None}
        if self.limit_rpm is None:
            changes["limit_rpm"] = command_limit_rpm(nominal)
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
