"""The runner: owns time and the step count, drives plant and controller, fills the result.

Time is t_k = k dt (never accumulated). The controller runs every ``control_every`` physics steps
(its period must be a whole number of physics steps) and its command is held in between. Every
``record_every``-th step one row goes into preallocated arrays: the state at t_k, the command and
load applied over [t_k, t_k+1], the flows over that step, and the controller's internal signals.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from twin.control.base import Controller
from twin.errors import ConfigError, DivergenceError
from twin.params import check_value
from twin.plant import PLANT_CHANNELS, Plant

#: How often MuJoCo's instability counters are polled [physics steps].
WARNING_POLL_STEPS = 1000


@dataclass
class Result:
    """Recorded channels of one run. ``result["p_a"]`` is a column; ``result.t`` the times [s]."""

    names: tuple[str, ...]
    data: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._index = {n: i for i, n in enumerate(self.names)}

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            raise KeyError(f"no channel {name!r}; channels: {', '.join(self.names)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._index

    @property
    def t(self) -> np.ndarray:
        return self["t"]

    def __len__(self) -> int:
        return self.data.shape[0]


def steps_per(period_s: float, dt: float, name: str) -> int:
    """``period_s`` as a whole number of physics steps, or a ConfigError saying it is not one."""
    k = round(period_s / dt)
    if k < 1 or abs(k * dt - period_s) > 1e-9 * max(period_s, dt):
        raise ConfigError(f"{name}: got {period_s:g} s with physics step {dt:g} s; allowed: a "
                          "whole multiple of the physics step")
    return k


def simulate(plant: Plant, controller: Controller, load: Callable[[float], float],
             duration_s: float, *,
             reference: object | None = None,
             control_period_s: float | None = None,
             record_every: int = 1,
             x0: float | None = None,
             sensor: Callable[[float, float, float], tuple[float, float, float]] | None = None,
             ) -> Result:
    """Run ``controller`` on ``plant`` for ``duration_s`` under the load force ``load(t)`` [N].

    ``reference`` (with ``derivatives(t)``) is passed to the controller and recorded as y_d and
    e = x - y_d. The run starts at rest at ``x0`` (default: y_d(0), else 0) with the pressures
    balancing load(0). ``sensor(x, v, a)`` (default: ideal) is what the controller sees.
    Raises DivergenceError (with ``.partial`` holding the rows so far).
    """
    dt = plant.dt
    duration_s = check_value("duration_s", duration_s, 0.0, 1e5, True, False, "s")
    n_steps = round(duration_s / dt)
    if n_steps < 1 or abs(n_steps * dt - duration_s) > 1e-6 * dt:
        raise ConfigError(f"duration_s: got {duration_s:g} s; allowed: a whole number of physics "
                          f"steps of {dt:g} s")
    ctrl_every = 1 if control_period_s is None else steps_per(control_period_s, dt,
                                                              "control_period_s")
    if not isinstance(record_every, int) or record_every < 1:
        raise ConfigError(f"record_every: got {record_every!r}; allowed: an integer >= 1")

    derivs = getattr(reference, "derivatives", None) if reference is not None else None
    if reference is not None and derivs is None:
        raise ConfigError("reference: needs a derivatives(t) method")
    if x0 is None:
        x0 = min(max(derivs(0.0)[0], 0.0), plant.params.cylinder.stroke_m) if derivs else 0.0
    plant.reset(x0=x0, load0=load(0.0))
    controller.reset(plant)

    ctl_names = tuple(controller.channels)
    ref_names = ("y_d", "e") if derivs else ()
    names = ("t", "n_cmd", "load") + ref_names + PLANT_CHANNELS + ctl_names
    n_rec = (n_steps + record_every - 1) // record_every
    out = np.full((n_rec, len(names)), np.nan)

    step = plant.step
    update = controller.update
    state = type(plant).state.fget         # the property's getter, looked up once
    u = 0.0
    sig: tuple[float, ...] = ()
    ref = None
    y_d = math.nan
    j = 0
    k = 0
    try:
        for k in range(n_steps):
            t = k * dt
            if k % ctrl_every == 0:
                x, v, a = state(plant)
                if sensor is not None:
                    x, v, a = sensor(x, v, a)
                if derivs is not None:
                    ref = derivs(t)
                    y_d = ref[0]
                u = update(t, x, v, a, ref)
                if not -1e9 < u < 1e9:
                    raise DivergenceError(t, f"controller command n = {u!r} rev/s")
                sig = controller.signals
            f_load = load(t)
            row = step(u, f_load)
            if k % record_every == 0:
                # one assignment of the whole row (cheaper than several slice writes)
                if derivs is not None:
                    out[j] = (t, u, f_load, y_d, row[0] - y_d) + row + sig
                else:
                    out[j] = (t, u, f_load) + row + sig
                j += 1
            if k % WARNING_POLL_STEPS == 0:
                warn = plant.mujoco_warnings()
                if warn:
                    raise DivergenceError(t, f"MuJoCo warnings {warn}")
    except DivergenceError as err:
        err.partial = Result(names, out[:j].copy(),
                             {"diverged_at_s": err.time_s, **getattr(controller, "meta", {})})
        raise
    meta = {"dt": dt, "n_steps": n_steps, "control_every": ctrl_every,
            "record_every": record_every, "fidelity": plant.fidelity,
            "controller": controller.name, "mujoco_warnings": plant.mujoco_warnings(),
            **getattr(controller, "meta", {})}
    return Result(names, out, meta)
