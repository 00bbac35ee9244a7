"""The runner: owns time and the step count, drives plant, sensor and controller, fills the result.

Time is t_k = k dt (never accumulated). Per physics step k:

1. the load F(t_k) is evaluated;
2. at a control instant (every ``control_every`` steps; the controller period must be a whole
   number of physics steps) the plant's outputs at t_k, y = (x, v, x'', p_A, p_B) with x'' under
   F(t_k), go through the sensor model (ideal: unchanged) to the controller, whose command is held
   until the next instant;
3. the plant advances one step;
4. the row of t_k: y_d(t_k) from the reference itself (not the value of the last control instant)
   and e = x(t_k) - y_d(t_k).

Every step's e, x, v, commands, speeds, torques, pressures, power and force go into a compact
per-step array (``Result.steps``), from which the metrics are computed, so they do not depend on
``record_every``; every ``record_every``-th full row (the state at t_k, the command and load over
[t_k, t_k+1], the flows of that step, the controller's internal signals and, with a non-ideal
sensor, what the controller saw) goes into ``Result.data``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin.control.base import Controller
from twin.errors import ConfigError, DivergenceError
from twin.params import check_value
from twin.plant import PLANT_CHANNELS, Plant
from twin.sensing import MEASURED_CHANNELS

#: Channels kept at every physics step (``Result.steps``); the metrics are computed from these.
STEP_CHANNELS = ("e", "x", "v", "n_cmd", "n", "torque_motor", "p_a", "p_b", "p_acc",
                 "power_shaft", "force_hydraulic")
_PLANT_INDEX = {n: i for i, n in enumerate(PLANT_CHANNELS)}
_STEP_FROM_ROW = tuple(_PLANT_INDEX[n] for n in STEP_CHANNELS[4:])

#: How often MuJoCo's instability counters are polled [physics steps].
WARNING_POLL_STEPS = 1000


@dataclass
class Result:
    """Recorded channels of one run. ``result["p_a"]`` is a column; ``result.t`` the times [s].

    ``steps`` holds :data:`STEP_CHANNELS` at every physics step (``result.step("e")``), whatever
    ``record_every`` was; ``meta["dt"]`` is the physics step.
    """

    names: tuple[str, ...]
    data: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    steps: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._index = {n: i for i, n in enumerate(self.names)}

    def step(self, name: str) -> np.ndarray:
        """A channel of :data:`STEP_CHANNELS` at every physics step."""
        if self.steps is None:
            raise KeyError("this result has no per-step channels")
        try:
            return self.steps[:, STEP_CHANNELS.index(name)]
        except ValueError:
            raise KeyError(f"no per-step channel {name!r}; per-step channels: "
                           f"{', '.join(STEP_CHANNELS)}") from None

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
        return int(self.data.shape[0])


def steps_per(period_s: float, dt: float, name: str) -> int:
    """``period_s`` as a whole number of physics steps, or a ConfigError saying it is not one."""
    k = round(period_s / dt)
    if k < 1 or abs(k * dt - period_s) > 1e-9 * max(period_s, dt):
        raise ConfigError(f"{name}: got {period_s:g} s with physics step {dt:g} s; allowed: a "
                          "whole multiple of the physics step")
    return k


def simulate(plant: Plant, controller: Controller, load: Callable[[float], float],
             duration_s: float, *,
             reference: Any = None,
             control_period_s: float | None = None,
             record_every: int = 1,
             x0: float | None = None,
             sensor: Any = None,
             p_a0: float | None = None,
             p_b0: float | None = None,
             ) -> Result:
    """Run ``controller`` on ``plant`` for ``duration_s`` under the load force ``load(t)`` [N].

    ``reference`` (callable, with ``derivatives(t)``) is passed to the controller and recorded as
    y_d and e = x - y_d at every row. The run starts at rest at ``x0`` (default: y_d(0), else 0)
    with the pressures balancing load(0), unless ``p_a0`` / ``p_b0`` [Pa] are given (p_B's
    default: the accumulator's initial pressure). ``sensor`` (a :class:`twin.sensing.Sensor`;
    default: ideal) turns the plant's outputs into what the controller sees; the controller is
    reset with the control period, which the runner owns. Raises DivergenceError (with
    ``.partial`` holding the rows so far).
    """
    dt = plant.dt
    duration_s = check_value("duration_s", duration_s, 0.0, 1e5, True, False, "s")
    n_steps = round(duration_s / dt)
    if n_steps < 1 or abs(n_steps * dt - duration_s) > 1e-6 * dt:
        raise ConfigError(f"duration_s: got {duration_s:g} s; allowed: a whole number of physics "
                          f"steps of {dt:g} s")
    ctrl_every = 1 if control_period_s is None else steps_per(control_period_s, dt,
                                                              "control_period_s")
    period = ctrl_every * dt
    if not isinstance(record_every, int) or record_every < 1:
        raise ConfigError(f"record_every: got {record_every!r}; allowed: an integer >= 1")

    derivs = getattr(reference, "derivatives", None) if reference is not None else None
    if reference is not None and (derivs is None or not callable(reference)):
        raise ConfigError("reference: needs to be callable, with a derivatives(t) method")
    if x0 is None:
        x0 = min(max(derivs(0.0)[0], 0.0), plant.params.cylinder.stroke_m) if derivs else 0.0
    plant.reset(x0=x0, load0=load(0.0), p_a0=p_a0, p_b0=p_b0)
    controller.reset(plant, period)              # the runner owns the control period
    if sensor is not None:
        sensor.reset(plant.outputs(load(0.0)), period)

    ctl_names = tuple(c.name for c in controller.channels)
    ref_names = ("y_d", "e") if derivs else ()
    meas_names = MEASURED_CHANNELS if sensor is not None else ()
    names = ("t", "n_cmd", "load") + ref_names + PLANT_CHANNELS + meas_names + ctl_names
    n_rec = (n_steps + record_every - 1) // record_every
    out = np.full((n_rec, len(names)), np.nan)
    steps = np.full((n_steps, len(STEP_CHANNELS)), np.nan)
    i_n, i_tm, i_pa, i_pb, i_pacc, i_pw, i_f = _STEP_FROM_ROW

    step = plant.step
    outputs = plant.outputs
    update = controller.update
    u = 0.0
    sig: tuple[float, ...] = ()
    meas: tuple[float, ...] = ()
    ref = None
    y_d = math.nan
    j = 0
    k = 0
    try:
        for k in range(n_steps):
            t = k * dt
            f_load = load(t)
            control = k % ctrl_every == 0
            if control:
                y = outputs(f_load)
                if sensor is not None:
                    y = sensor(t, y)
                    meas = y
                if derivs is not None:
                    ref = derivs(t)
                u = update(t, y, ref)
                if not -1e9 < u < 1e9:
                    raise DivergenceError(t, f"controller command n = {u!r} rev/s")
                sig = controller.signals
            row = step(u, f_load)
            x = row[0]
            if derivs is not None:
                y_d = ref[0] if control else reference(t)     # type: ignore[index]
            e = x - y_d
            steps[k] = (e, x, row[1], u, row[i_n], row[i_tm], row[i_pa], row[i_pb], row[i_pacc],
                        row[i_pw], row[i_f])
            if k % record_every == 0:
                # one assignment of the whole row (cheaper than several slice writes)
                if derivs is not None:
                    out[j] = (t, u, f_load, y_d, e) + row + meas + sig
                else:
                    out[j] = (t, u, f_load) + row + meas + sig
                j += 1
            if k % WARNING_POLL_STEPS == 0:
                warn = plant.mujoco_warnings()
                if warn:
                    raise DivergenceError(t, f"MuJoCo warnings {warn}")
    except DivergenceError as err:
        err.partial = Result(names, out[:j].copy(),
                             {"dt": dt, "diverged_at_s": err.time_s,
                              "controller_channels": tuple(controller.channels),
                              **getattr(controller, "meta", {})},
                             steps[:k].copy())
        raise
    meta = {"dt": dt, "n_steps": n_steps, "control_every": ctrl_every,
            "record_every": record_every, "fidelity": plant.fidelity,
            "controller": controller.name, "mujoco_warnings": plant.mujoco_warnings(),
            "controller_channels": tuple(controller.channels),
            **getattr(controller, "meta", {})}
    return Result(names, out, meta, steps)
