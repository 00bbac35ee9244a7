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

The run goes in blocks of about WARNING_POLL_STEPS steps (twin/simulation/blocks.py): each
block's inputs are made, its steps run (compiled, or with a Python controller), every step's e,
x, v, commands, speeds, torques, pressures, power and force go into a block-sized per-step array
and from there into the run's totals (``Result.totals``, twin/simulation/totals.py), from which
the metrics are computed, so they depend neither on ``record_every`` nor on the blocks; every
``record_every``-th full row (the state at t_k, the command and load over [t_k, t_k+1], the flows
of that step, the controller's internal values and, with a non-ideal sensor, what the controller
saw) goes into ``Result.data`` or, with ``rows_to``, to a file. Between blocks: a mechanism's
events, the divergence checks, MuJoCo's warnings, progress, the observer, and the thermal node's
exchange with the circuit (at fixed instants).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin.control.base import Controller
from twin.core.config import check_value
from twin.core.errors import ConfigError, DivergenceError
from twin.physics.coupling import PLANT_CHANNELS, STEP_CHANNELS
from twin.physics.plant import Plant
from twin.physics.sensing import MEASURED_CHANNELS
from twin.simulation import blocks
from twin.simulation.blocks import (
    THERMAL_CHANNELS,
    THERMAL_EXCHANGE_S,
    Block,
    ControlTimes,
    Heat,
    Inputs,
    Rows,
    compiled_block,
    make_totals,
    python_block,
)
from twin.simulation.totals import Totals

#: How often MuJoCo's instability counters are polled [physics steps].
WARNING_POLL_STEPS = 1000


@dataclass
class Result:
    """Recorded channels of one run. ``result["p_a"]`` is a column; ``result.t`` the times [s].

    ``totals`` are the sums and extremes of every physics step the metrics are made of
    (twin/simulation/totals.py), whatever ``record_every`` was; ``steps`` holds
    :data:`STEP_CHANNELS` at every physics step (``result.step("e")``) only when the run was
    asked to keep them (``simulate(keep_steps=True)``); ``meta["dt"]`` is the physics step.
    """

    names: tuple[str, ...]
    data: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    steps: np.ndarray | None = None
    totals: Totals | None = None

    def __post_init__(self) -> None:
        self._index = {n: i for i, n in enumerate(self.names)}

    def step(self, name: str) -> np.ndarray:
        """A channel of :data:`STEP_CHANNELS` at every physics step."""
        if self.steps is None:
            raise KeyError("this result has no per-step channels (keep them with "
                           "simulate(..., keep_steps=True))")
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


#: The largest result a run may allocate [bytes]; a longer run needs a larger record_every
#: (or its rows written away, ``rows_to``) or a shorter duration.
MAX_RESULT_BYTES = 4 * 2**30
_ROW_VALUES = 80            # about the values of one recorded row (plant, controller, sensor)


def check_size(n_steps: int, record_every: int, keep_steps: bool = False,
               rows_held: bool = True) -> None:
    """ConfigError when a run's result arrays (its rows, and its per-step channels when it
    keeps them) would exceed MAX_RESULT_BYTES or record_every is longer than the run; before
    anything is allocated."""
    if record_every > n_steps:
        raise ConfigError(f"record_every: got {record_every} for a run of {n_steps} physics "
                          f"steps; allowed: at most {n_steps}")
    need = 8 * (n_steps * len(STEP_CHANNELS) * keep_steps
                + -(-n_steps // record_every) * _ROW_VALUES * rows_held)
    if need > MAX_RESULT_BYTES:
        raise ConfigError(f"duration_s: the run of {n_steps} physics steps would need "
                          f"{need / 2**30:.1f} GiB of results; allowed: at most "
                          f"{MAX_RESULT_BYTES / 2**30:.0f} GiB (a larger record_every, a "
                          "shorter duration or a larger dt_s)")


def event_steps(plant: Plant, dt: float, ctrl_every: int, n_steps: int
                ) -> list[tuple[int, str]]:
    """The plant's scheduled events (a payload picked up or set down) as physics steps, each
    at the first control instant at or after its time, in order; those after the run dropped."""
    out = []
    for t, kind in plant.events():
        k = -(-round(t / dt) // ctrl_every) * ctrl_every
        if k < n_steps:
            out.append((k, kind))
    return sorted(out)


def whole_steps(duration_s: float, dt: float) -> int:
    """A run's length as a whole number of physics steps, or a ConfigError naming duration_s."""
    n_steps = round(duration_s / dt)
    if n_steps < 1 or abs(n_steps * dt - duration_s) > 1e-6 * dt:
        raise ConfigError(f"duration_s: got {duration_s:g} s; allowed: a whole number of physics "
                          f"steps of {dt:g} s")
    return n_steps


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
             progress: Callable[[int, int], None] | None = None,
             observer: Callable[[Result], None] | None = None,
             keep_steps: bool = False,
             rows_to: Any = None,
             ) -> Result:
    """Run ``controller`` on ``plant`` for ``duration_s`` under the load force ``load(t)`` [N].

    ``reference`` (callable, with ``derivatives(t)``) is passed to the controller and recorded as
    y_d and e = x - y_d at every row. The run starts at rest at ``x0`` (default: y_d(0), else 0)
    with the pressures balancing load(0), unless ``p_a0`` / ``p_b0`` [Pa] are given (p_B's
    default: the accumulator's initial pressure). ``progress(steps_done, n_steps)``, when given,
    is called about every WARNING_POLL_STEPS steps, and ``observer(partial)`` with the rows
    recorded so far (a live recording; both only observe). ``sensor`` (a
    :class:`twin.physics.sensing.Sensor`; default: ideal) turns the plant's outputs into what
    the controller sees; the controller is reset with the control period, which the runner
    owns. Raises DivergenceError (with ``.partial`` holding the rows so far).

    Memory: the run's inputs (load, reference, noise) are made and its per-step channels
    accumulated block by block (``Result.totals``), so a run holds only its rows, every
    ``record_every``-th step; ``keep_steps`` keeps every step's channels too
    (``Result.steps``), and ``rows_to`` (an object with ``open(names, n_rows)``,
    ``write(rows)`` and ``close()``, e.g. :class:`twin.record.rowfile.RowFile`) takes the rows
    block by block instead of the result holding them (its ``data`` then has none; no
    ``observer`` then; closed also when the run diverges).
    """
    dt = plant.dt
    duration_s = check_value("duration_s", duration_s, 0.0, 1e5, True, False, "s")
    n_steps = whole_steps(duration_s, dt)
    ctrl_every = 1 if control_period_s is None else steps_per(control_period_s, dt,
                                                              "control_period_s")
    period = ctrl_every * dt
    if not isinstance(record_every, int) or record_every < 1:
        raise ConfigError(f"record_every: got {record_every!r}; allowed: an integer >= 1")
    if rows_to is not None and observer is not None:
        raise ConfigError("rows_to: a run that writes its rows away has none for an observer; "
                          "allowed: one of rows_to and observer")
    check_size(n_steps, record_every, keep_steps, rows_to is None)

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
    heat_names = THERMAL_CHANNELS if plant.thermal is not None else ()
    names = ("t", "n_cmd", "load") + ref_names + PLANT_CHANNELS + meas_names + ctl_names + \
        heat_names
    per_block = ctrl_every * max(1, -(-WARNING_POLL_STEPS // ctrl_every))
    n_rec = (n_steps + record_every - 1) // record_every
    rows_held = n_rec if rows_to is None else per_block // record_every + 1
    out = blocks.allocate((rows_held, len(names)))       # every cell is written before it is read
    col_plant = 3 + len(ref_names)
    col_meas = col_plant + len(PLANT_CHANNELS)
    col_int = col_meas + len(meas_names)
    control_times = ControlTimes(n_steps, ctrl_every, dt)
    inputs = Inputs(load, reference, sensor, dt, ctrl_every, controller.reference_derivatives,
                    n_steps if keep_steps else per_block, n_steps)
    kept = blocks.allocate((n_steps, len(STEP_CHANNELS))) if keep_steps else None
    totals = make_totals(plant, reference, n_steps, controller, ctl_names)
    status = np.zeros(2)
    kernel = controller.kernel(control_times)
    hot = plant.hot_args()
    if kernel is not None and (sensor is None or hasattr(sensor, "noise")):
        block = compiled_block(controller, kernel, hot, inputs, n_steps, ctrl_every,
                                record_every, out, col_plant, col_int, col_meas, sensor,
                                totals, status)
    else:
        block = python_block(plant, controller, inputs, n_steps, ctrl_every,
                              record_every, out, col_plant, col_int, col_meas, sensor,
                              derivs is not None, totals, status)
    rows = Rows(out, record_every, rows_to)
    if rows_to is not None:
        rows_to.open(names, n_rec)
    return _run(plant, controller, block, status, n_steps, ctrl_every, per_block, names, rows,
                inputs, kept, totals, progress, observer)


def _run(plant: Plant, controller: Controller, block: Block, status: np.ndarray, n_steps: int,
         ctrl_every: int, per_block: int, names: tuple[str, ...], rows: Rows, inputs: Inputs,
         kept: np.ndarray | None, totals: Totals,
         progress: Callable[[int, int], None] | None,
         observer: Callable[[Result], None] | None) -> Result:
    """The one orchestration loop, for compiled and Python controllers alike: blocks of about
    WARNING_POLL_STEPS physics steps (``block(k0, k1, s0, r0)`` runs the closed loop from k0
    to k1 and returns the step reached, ``status`` saying why it stopped early), each block's
    inputs made and its steps totalled, a mechanism's event carried out at the control instant
    it falls on, and between blocks the divergence checks, MuJoCo's warning counters,
    ``progress`` and ``observer``."""
    dt = plant.dt
    events = event_steps(plant, dt, ctrl_every, n_steps)
    done: list[dict[str, Any]] = []
    meta = _meta(plant, controller, n_steps, ctrl_every, rows.record_every, done)
    heat = (Heat(plant, totals, ctrl_every * max(1, -(-round(THERMAL_EXCHANGE_S / dt)
                                                       // ctrl_every)), n_steps)
            if plant.thermal is not None else None)
    k = 0
    try:
        while k < n_steps:
            while events and events[0][0] <= k:        # a mechanism event at this instant
                kind = events.pop(0)[1]
                plant.event(kind)
                done.append({"t_s": k * dt, "kind": kind})
            k1 = min(k + per_block, n_steps, events[0][0] if events else n_steps,
                     heat.next if heat is not None else n_steps)
            inputs.window(k, k1)
            k0 = k
            r0 = rows.start(k0)
            k = block(k0, k1, inputs.s0, r0, plant.hot_args())
            totals.add(inputs.steps, k0 - inputs.s0, k - inputs.s0, k0)
            if kept is not None:
                kept[k0:k] = inputs.steps[k0 - inputs.s0:k - inputs.s0]
            if heat is not None:
                rows.fill(k0, k, len(names) - len(THERMAL_CHANNELS), heat.shown)
                if k == heat.next and status[0] == 0.0:
                    heat.exchange(plant, totals, k, n_steps)
            rows.end(k)
            if status[0] == 1.0:
                raise DivergenceError(k * dt, f"controller command n = {float(status[1])!r} "
                                      "rev/s")
            if status[0] == 2.0:
                raise plant.divergence()
            warn = plant.mujoco_warnings()
            if warn:
                raise DivergenceError(k * dt, f"MuJoCo warnings {warn}")
            if progress is not None:
                progress(k, n_steps)
            if observer is not None:
                observer(_partial(names, rows, kept, totals, k, meta))
    except DivergenceError as err:
        meta["mujoco_warnings"] = plant.mujoco_warnings()
        err.partial = _partial(names, rows, kept, totals, k, meta, copy=True)
        err.partial.meta["diverged_at_s"] = err.time_s
        raise
    finally:
        if rows.sink is not None:
            rows.sink.close()
    meta["mujoco_warnings"] = plant.mujoco_warnings()
    meta["energy"] = plant.energy_balance().as_dict()      # twin/physics/energy.py
    if plant.thermal is not None:
        meta["thermal"] = plant.thermal.ledger()           # twin/physics/thermal.py
    if rows.sink is not None:
        meta["rows_written"] = rows.written
    return Result(names, rows.held(n_steps), meta, kept, totals)


def _partial(names: tuple[str, ...], rows: Rows, kept: np.ndarray | None, totals: Totals,
             k: int, meta: dict[str, Any], copy: bool = False) -> Result:
    """The rows of the first k steps: views for an observer, copies for a diverged run's
    partial result."""
    held, per_step = rows.held(k), (kept[:k] if kept is not None else None)
    if copy:
        held = held.copy()
        per_step = per_step.copy() if per_step is not None else None
        return Result(names, held, dict(meta), per_step, totals.copy())
    return Result(names, held, dict(meta), per_step, totals)


def _meta(plant: Plant, controller: Controller, n_steps: int, ctrl_every: int,
          record_every: int, events: list[dict[str, Any]]) -> dict[str, Any]:
    """What a result says about its run, for the metrics and the recorder (which read nothing
    else): the steps, the controller and its channels, the drive that ran with its limits
    (twin.physics.plant.Plant.drive_info), the mechanism and the events carried out."""
    return {"dt": plant.dt, "n_steps": n_steps, "control_every": ctrl_every,
            "record_every": record_every, "fidelity": plant.fidelity,
            "controller": controller.name, "mujoco_warnings": plant.mujoco_warnings(),
            "controller_channels": tuple(controller.channels),
            "drive": plant.drive_info(), "mechanism": plant.mechanism_info(),
            "energy_coefficients": plant.energy_coefficients(),
            "events": events, **controller.meta}
