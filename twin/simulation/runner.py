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
from twin.core import jit
from twin.core.config import check_value
from twin.core.errors import ConfigError, DivergenceError
from twin.core.jit import njit
from twin.physics.coupling import (
    PLANT_CHANNELS,
    S_PA,
    S_PB,
    S_V,
    S_X,
    STEP_CHANNELS,
    acceleration,
    advance,
)
from twin.physics.plant import Plant
from twin.physics.sensing import MEASURED_CHANNELS, N_SENSOR_PARAMS, N_SENSOR_STATE, sense
from twin.physics.signals import sample, sample_derivatives
from twin.simulation.totals import Totals

#: How often MuJoCo's instability counters are polled [physics steps].
WARNING_POLL_STEPS = 1000

#: How the result arrays are allocated: uninitialised, as the loop writes every cell of the
#: rows it reaches and a result holds only those (a test fills them with a sentinel instead and
#: finds none left).
allocate = np.empty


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


@njit
def compiled_loop(law: Any, cp: Any, cs: Any, csig: Any, m: Any, c: Any, dr: Any, dt: float,
                  qpos: Any, qvel: Any, ctrl: Any, qfrc: Any, qacc: Any, site_xpos: Any,
                  sensordata: Any, frictionloss: Any, state: Any,
                  loads: Any, refs: Any, yd: Any, k0: int, k1: int, n_steps: int,
                  ctrl_every: int, s0: int, row: Any, steps: Any, out: Any, r0: int,
                  record_every: int, col_plant: int, col_sig: int, sensed: bool, sp: Any,
                  ss: Any, noise: Any, col_meas: int, est: Any, est_steps: Any,
                  status: Any) -> int:
    """Steps k0 to k1 of the run, compiled: at every control instant k (a multiple of
    ctrl_every) the plant's y = (x, v, x'' under F(t_k), p_A, p_B) goes, when ``sensed``,
    through the sensor law (twin.physics.sensing.sense, with the draws of its instant) and then
    with the reference's values of its instant to the controller's ``law`` (a cfunc of
    KERNEL_SIGNATURE, twin/control/base.py), whose command is held for ctrl_every physics steps
    (:func:`twin.physics.coupling.advance`, which records); the rows recorded in that period get
    what the controller saw from column col_meas and its signals from col_sig. The per-step
    inputs (loads, yd) and the per-step channels (steps) are windows from step s0, the
    per-instant ones (refs, noise) from instant s0 // ctrl_every, the rows from row r0. Each
    estimate q (est[q] = signal column, low, high) counts in est_steps[q] the physics steps it
    is held outside [low, high]. Returns the step reached; status[0] = 1 when the command left
    +-1e9 rev/s (status[1]: the command), 2 when the plant diverged."""
    k = k0
    i0 = s0 // ctrl_every
    while k < k1:
        i = k // ctrl_every
        x, v = state[S_X], state[S_V]
        a = acceleration(m, ctrl, qacc, state, loads[k - s0])
        p_a, p_b = state[S_PA], state[S_PB]
        if sensed:
            x, v, a, p_a, p_b = sense(sp, ss, noise[i - i0, 0], noise[i - i0, 1],
                                      noise[i - i0, 2], x, v, a, p_a, p_b)
        j = i - i0
        u = law(jit.pointer(cp), jit.pointer(cs), jit.pointer(csig), i, k * dt, x, v, a, p_a, p_b,
                refs[j, 0], refs[j, 1], refs[j, 2], refs[j, 3])
        if not -1e9 < u < 1e9:
            status[0] = 1.0
            status[1] = u
            return k
        n = min(ctrl_every, n_steps - k)
        done = advance(m, c, dr, dt, qpos, qvel, ctrl, qfrc, qacc, site_xpos, sensordata,
                       frictionloss, state, u, loads, yd, k, n, s0, row, steps, out, r0,
                       record_every, col_plant)
        for j in range((k + record_every - 1) // record_every - r0,
                       (k + done + record_every - 1) // record_every - r0):
            if sensed:
                out[j, col_meas] = x
                out[j, col_meas + 1] = v
                out[j, col_meas + 2] = a
                out[j, col_meas + 3] = p_a
                out[j, col_meas + 4] = p_b
            for q in range(len(csig)):
                out[j, col_sig + q] = csig[q]
        for q in range(est.shape[0]):
            value = csig[int(est[q, 0])]
            if value < est[q, 1] or value > est[q, 2]:
                est_steps[q] += done
        if done < n:
            status[0] = 2.0
            return int(k + done)
        k += n
    return int(k)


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


def align_setpoint(refs: np.ndarray, reference: Any, control_times: np.ndarray,
                   sensor: Any) -> None:
    """With a sensor that aligns the setpoint (``sensing.align_setpoint``), the position column
    of ``refs`` becomes y_d(t - tau) at each control instant t (y_d(0) before tau): the
    feedback compares a measurement tau old with the setpoint of its own instant, while the
    derivatives (the feed-forward) stay at t. The same for every controller, outside its law;
    the recorded error stays x(t) - y_d(t)."""
    shift = sensor.setpoint_delay_s if sensor is not None else 0.0
    if shift > 0.0 and reference is not None:
        refs[:, 0] = sample(reference, np.maximum(control_times - shift, 0.0))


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
    (``Result.steps``), and ``rows_to`` (an object with ``write(rows)``, e.g.
    :class:`twin.record.rowfile.RowFile`) takes the rows block by block instead of the result
    holding them (its ``data`` then has none; no ``observer`` then).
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
    names = ("t", "n_cmd", "load") + ref_names + PLANT_CHANNELS + meas_names + ctl_names
    per_block = ctrl_every * max(1, -(-WARNING_POLL_STEPS // ctrl_every))
    n_rec = (n_steps + record_every - 1) // record_every
    rows_held = n_rec if rows_to is None else per_block // record_every + 1
    out = allocate((rows_held, len(names)))       # every cell is written before it is read
    col_plant = 3 + len(ref_names)
    col_meas = col_plant + len(PLANT_CHANNELS)
    col_sig = col_meas + len(meas_names)
    control_times = np.arange(0, n_steps, ctrl_every) * dt
    inputs = Inputs(load, reference, sensor, dt, ctrl_every, controller.reference_derivatives,
                    n_steps if keep_steps else per_block)
    kept = allocate((n_steps, len(STEP_CHANNELS))) if keep_steps else None
    totals = _totals(plant, reference, n_steps, controller, ctl_names)
    status = np.zeros(2)
    kernel = controller.kernel(control_times)
    hot = plant.hot_args()
    if kernel is not None and (sensor is None or hasattr(sensor, "noise")):
        block = _compiled_block(controller, kernel, hot, inputs, n_steps, ctrl_every,
                                record_every, out, col_plant, col_sig, col_meas, sensor,
                                totals, status)
    else:
        block = _python_block(plant, controller, hot, inputs, n_steps, ctrl_every,
                              record_every, out, col_plant, col_sig, col_meas, sensor,
                              derivs is not None, totals, status)
    rows = Rows(out, record_every, rows_to)
    return _run(plant, controller, block, status, n_steps, ctrl_every, per_block, names, rows,
                inputs, kept, totals, progress, observer)


class Inputs:
    """A run's inputs over a window of steps (:meth:`fill`): the load F(t_k) and y_d(t_k) at
    every physics step, the reference's values (y_d aligned by the sensor's latency, its
    derivatives as far as the controller reads them) and the sensor's noise draws at every
    control instant, and the window's per-step channels, into which the steps are recorded
    before they are totalled. t_k = k dt, never accumulated; each value is the same whatever
    window it is made in (the noise is drawn in order)."""

    def __init__(self, load: Any, reference: Any, sensor: Any, dt: float, ctrl_every: int,
                 derivatives: int, size: int) -> None:
        self.load, self.reference, self.sensor = load, reference, sensor
        self.dt, self.ctrl_every, self.derivatives = dt, ctrl_every, derivatives
        self.steps = allocate((size, len(STEP_CHANNELS)))
        self.s0 = -1
        self.k1 = -1
        self.draw_noise = False      # the compiled loop's sensor law takes its draws from here

    def fill(self, k0: int, k1: int) -> None:
        """The inputs of steps k0..k1-1 (k0 a control instant), from index 0 of each array."""
        dt, every, reference = self.dt, self.ctrl_every, self.reference
        times = np.arange(k0, k1) * dt
        self.loads = np.ascontiguousarray(sample(self.load, times))
        control_times = np.arange(k0, k1, every) * dt
        refs = (sample_derivatives(reference, control_times) if reference is not None
                else np.zeros((len(control_times), 4)))
        if reference is None:
            self.yd = np.full(k1 - k0, math.nan)
        elif every == 1:                  # every step is a control instant: y_d is refs' first
            self.yd = np.ascontiguousarray(refs[:, 0])
        else:
            self.yd = np.ascontiguousarray(sample(reference, times))
        refs[:, 1 + self.derivatives:] = 0.0      # only what the controller reads
        align_setpoint(refs, reference, control_times, self.sensor)
        self.refs = np.ascontiguousarray(refs)
        self.noise = (np.ascontiguousarray(self.sensor.noise(len(control_times)))
                      if self.draw_noise else np.zeros((1, 3)))
        self.s0, self.k1 = k0, k1

    def window(self, k0: int, k1: int) -> None:
        """Make sure steps k0..k1-1 are in the window: a new window of exactly those steps
        unless the one made covers them (a whole run's, made once)."""
        if not self.s0 <= k0 < k1 <= self.k1:
            self.fill(k0, k1 if self.steps.shape[0] < self.n_total else self.n_total)

    n_total = 0


class Rows:
    """Where a run's rows go: held in ``out`` (row j at j), or, with a ``sink``, written to it
    block by block (``out`` holds one block's rows from its first, row r0)."""

    def __init__(self, out: np.ndarray, record_every: int, sink: Any) -> None:
        self.out, self.record_every, self.sink = out, record_every, sink
        self.r0 = 0
        self.written = 0

    def start(self, k0: int) -> int:
        """The first row index of ``out`` for a block from step k0."""
        if self.sink is not None:
            self.r0 = -(-k0 // self.record_every)
        return self.r0

    def end(self, k: int) -> None:
        """The block reached step k: its rows to the sink."""
        if self.sink is not None:
            j1 = -(-k // self.record_every)
            if j1 > self.r0:
                self.sink.write(self.out[:j1 - self.r0])
                self.written = j1

    def held(self, k: int) -> np.ndarray:
        return self.out[:-(-k // self.record_every)] if self.sink is None else self.out[:0]


Block = Callable[[int, int, int, int], int]


def _totals(plant: Plant, reference: Any, n_steps: int, controller: Controller,
            ctl_names: tuple[str, ...]) -> Totals:
    """The run's totals, with the rated torque and electrical data of the plant that runs, the
    drive's limits, the reference's period and the controller's estimates with their ranges."""
    drive = plant.drive_info()
    n_max, t_max = drive.get("speed_limit_rev_per_s"), drive.get("torque_limit_Nm")
    tot = Totals(plant.dt, n_steps, plant.params.motor.rated_torque_Nm, plant.params.electrical,
                 float(getattr(reference, "period_s", math.inf)) if reference is not None
                 else math.inf,
                 math.inf if n_max is None else float(n_max),
                 math.inf if t_max is None else float(t_max))
    ranges = controller.meta.get("estimate_ranges") or {}
    tot.estimates = np.array([[ctl_names.index(n), lo, hi] for n, (lo, hi) in ranges.items()
                              if n in ctl_names], dtype=float).reshape(-1, 3)
    tot.estimate_steps = np.zeros(len(tot.estimates))
    return tot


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
    inputs.n_total = n_steps
    k = 0
    try:
        while k < n_steps:
            while events and events[0][0] <= k:        # a mechanism event at this instant
                kind = events.pop(0)[1]
                plant.event(kind)
                done.append({"t_s": k * dt, "kind": kind})
            k1 = min(k + per_block, n_steps, events[0][0] if events else n_steps)
            inputs.window(k, k1)
            k0 = k
            k = block(k0, k1, inputs.s0, rows.start(k0))
            totals.add(inputs.steps, k0 - inputs.s0, k - inputs.s0, k0)
            if kept is not None:
                kept[k0:k] = inputs.steps[k0 - inputs.s0:k - inputs.s0]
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
    meta["mujoco_warnings"] = plant.mujoco_warnings()
    meta["energy"] = plant.energy_balance().as_dict()      # twin/physics/energy.py
    if rows.sink is not None:
        meta["rows_written"] = rows.written
    return Result(names, rows.held(n_steps), meta, kept, totals)


def _compiled_block(controller: Controller, kernel: Any, hot: tuple[Any, ...], inputs: Inputs,
                    n_steps: int, ctrl_every: int, record_every: int, out: np.ndarray,
                    col_plant: int, col_sig: int, col_meas: int, sensor: Any, totals: Totals,
                    status: np.ndarray) -> Block:
    """Blocks of the run in the compiled :func:`compiled_loop` (law and sensor compiled too)."""
    for name, a in (("params", kernel.params), ("state", kernel.state),
                    ("signals", kernel.signals)):
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous):
            raise ConfigError(f"controller {controller.name}: kernel {name} must be a "
                              "C-contiguous float64 numpy array (the cfunc reads it by pointer)")
    if len(kernel.signals) != len(controller.channels):
        raise ConfigError(f"controller {controller.name}: kernel signals has "
                          f"{len(kernel.signals)} values for {len(controller.channels)} channels")
    if sensor is None:
        sp, ss = np.zeros(N_SENSOR_PARAMS), np.zeros(N_SENSOR_STATE)
    else:
        sp, ss = sensor.sp, sensor.ss
    row = np.zeros(len(PLANT_CHANNELS))
    head = (kernel.function, kernel.params, kernel.state, kernel.signals, *hot)
    est, est_steps = totals.estimates, totals.estimate_steps
    inputs.draw_noise = sensor is not None
    run = jit.entry(compiled_loop, *head, np.zeros(1), np.zeros((1, 4)), np.zeros(1), 0, 0,
                    n_steps, ctrl_every, 0, row, inputs.steps, out, 0, record_every, col_plant,
                    col_sig, sensor is not None, sp, ss, np.zeros((1, 3)), col_meas, est,
                    est_steps, status)       # typed with arrays of the windows' kinds

    def block(k0: int, k1: int, s0: int, r0: int) -> int:
        return int(run(*head, inputs.loads, inputs.refs, inputs.yd, k0, k1, n_steps,
                       ctrl_every, s0, row, inputs.steps, out, r0, record_every, col_plant,
                       col_sig, sensor is not None, sp, ss, inputs.noise, col_meas, est,
                       est_steps, status))
    return block


def _python_block(plant: Plant, controller: Controller, hot: tuple[Any, ...], inputs: Inputs,
                  n_steps: int, ctrl_every: int, record_every: int, out: np.ndarray,
                  col_plant: int, col_sig: int, col_meas: int, sensor: Any, has_ref: bool,
                  totals: Totals, status: np.ndarray) -> Block:
    """Blocks of the run with the controller (and the sensor) called from Python at every
    control instant, the compiled plant (:func:`twin.physics.coupling.advance`) in between: what
    :func:`compiled_loop` does, step for step."""
    advance, outputs, update = plant._advance, plant.outputs, controller.update
    dt = plant.dt
    row = np.zeros(len(PLANT_CHANNELS))
    sig_cols = len(controller.channels)
    est = [(int(c), lo, hi) for c, lo, hi in totals.estimates.tolist()]

    def block(k: int, k1: int, s0: int, r0: int) -> int:
        i0 = s0 // ctrl_every
        while k < k1:
            t = k * dt
            y = outputs(float(inputs.loads[k - s0]))         # x'' under F(t_k)
            if sensor is not None:
                y = sensor(t, y)
            ref = tuple(inputs.refs[k // ctrl_every - i0].tolist()) if has_ref else None
            u = update(t, y, ref)
            if not -1e9 < u < 1e9:
                status[0], status[1] = 1.0, u
                return k
            m = min(ctrl_every, n_steps - k)
            done = advance(*hot, u, inputs.loads, inputs.yd, k, m, s0, row, inputs.steps, out,
                           r0, record_every, col_plant)
            j0, j1 = -(-k // record_every) - r0, -(-(k + done) // record_every) - r0
            if j1 > j0:                                   # the rows recorded in this period
                if sensor is not None:
                    out[j0:j1, col_meas:col_sig] = y
                if sig_cols:
                    out[j0:j1, col_sig:] = controller.signals
            for q, (c, lo, hi) in enumerate(est):
                value = float(controller.signals[c])
                if value < lo or value > hi:
                    totals.estimate_steps[q] += done
            if done < m:
                status[0] = 2.0
                return int(k + done)
            k += m
        return k
    return block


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
