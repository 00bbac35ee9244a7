"""The parts of a run the runner (twin/simulation/runner.py) drives block by block: the
compiled closed loop (:func:`compiled_loop`) and its Python twin (:func:`python_block`), the
run's inputs made per window of steps (:class:`Inputs`), where the rows go (:class:`Rows`), the
totals the metrics come from (:func:`make_totals`, twin/simulation/totals.py), and the thermal
node's schedule (:class:`Heat`). Nothing here owns time: the runner hands each part the steps
of a block."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from twin.control.base import Controller
from twin.core import jit
from twin.core.errors import ConfigError
from twin.core.jit import njit
from twin.physics.coupling import (
    PLANT_CHANNELS,
    S_E0,
    S_PA,
    S_PB,
    S_V,
    S_X,
    STEP_CHANNELS,
    acceleration,
    advance,
)
from twin.physics.energy import N_ENERGY
from twin.physics.plant import Plant
from twin.physics.sensing import N_SENSOR_PARAMS, N_SENSOR_STATE, sense
from twin.physics.signals import sample, sample_derivatives
from twin.simulation.totals import SLOTS, Totals

#: How the result arrays are allocated: uninitialised, as the loop writes every cell of the
#: rows it reaches and a result holds only those (a test fills them with a sentinel instead and
#: finds none left).
allocate = np.empty

@njit
def compiled_loop(law: Any, cp: Any, cs: Any, cint: Any, m: Any, c: Any, dr: Any, dt: float,
                  qpos: Any, qvel: Any, ctrl: Any, qfrc: Any, qacc: Any, site_xpos: Any,
                  sensordata: Any, frictionloss: Any, state: Any,
                  loads: Any, refs: Any, yd: Any, k0: int, k1: int, n_steps: int,
                  ctrl_every: int, s0: int, row: Any, steps: Any, out: Any, r0: int,
                  record_every: int, col_plant: int, col_int: int, sensed: bool, sp: Any,
                  ss: Any, noise: Any, col_meas: int, est: Any, est_steps: Any,
                  status: Any) -> int:
    """Steps k0 to k1 of the run, compiled: at every control instant k (a multiple of
    ctrl_every) the plant's y = (x, v, x'' under F(t_k), p_A, p_B) goes, when ``sensed``,
    through the sensor law (twin.physics.sensing.sense, with the draws of its instant) and then
    with the reference's values of its instant to the controller's ``law`` (a cfunc of
    KERNEL_SIGNATURE, twin/control/base.py), whose command is held for ctrl_every physics steps
    (:func:`twin.physics.coupling.advance`, which records); the rows recorded in that period get
    what the controller saw from column col_meas and its internals from col_int. The per-step
    inputs (loads, yd) and the per-step channels (steps) are windows from step s0, the
    per-instant ones (refs, noise) from instant s0 // ctrl_every, the rows from row r0. Each
    estimate q (est[q] = internals column, low, high) counts in est_steps[q] the physics steps it
    is held outside [low, high]. Returns the step reached; status[0] = 1 when the command left
    +-1e9 rev/s (status[1]: the command), 2 when the plant diverged."""
    # views that own no reference (jit.borrowed): numba counts none in the steps below; the
    # caller holds the arrays for the run
    qpos, qvel, ctrl = jit.borrowed(qpos), jit.borrowed(qvel), jit.borrowed(ctrl)
    qfrc, qacc, sensordata = jit.borrowed(qfrc), jit.borrowed(qacc), jit.borrowed(sensordata)
    site_xpos, frictionloss = jit.borrowed(site_xpos), jit.borrowed(frictionloss)
    state, loads, yd = jit.borrowed(state), jit.borrowed(loads), jit.borrowed(yd)
    row, steps, out = jit.borrowed(row), jit.borrowed(steps), jit.borrowed(out)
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
        u = law(jit.pointer(cp), jit.pointer(cs), jit.pointer(cint), i, k * dt, x, v, a, p_a, p_b,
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
            for q in range(len(cint)):
                out[j, col_int + q] = cint[q]
        for q in range(est.shape[0]):
            value = cint[int(est[q, 0])]
            if value < est[q, 1] or value > est[q, 2]:
                est_steps[q] += done
        if done < n:
            status[0] = 2.0
            return int(k + done)
        k += n
    return int(k)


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


class ControlTimes:
    """The control instants k dt (k = 0, ctrl_every, ... < n_steps) a controller's ``kernel``
    gets, made only when it reads them (``numpy.asarray``; an open-loop profile does, a
    feedback law does not): a long run's instants are many."""

    def __init__(self, n_steps: int, ctrl_every: int, dt: float) -> None:
        self.n_steps, self.every, self.dt = n_steps, ctrl_every, dt

    def __len__(self) -> int:
        return -(-self.n_steps // self.every)

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        times = np.arange(0, self.n_steps, self.every) * self.dt
        return times if dtype is None else times.astype(dtype)

    def __getitem__(self, index: Any) -> Any:
        return np.asarray(self)[index]


class Inputs:
    """A run's inputs over a window of steps (:meth:`fill`): the load F(t_k) and y_d(t_k) at
    every physics step, the reference's values (y_d aligned by the sensor's latency, its
    derivatives as far as the controller reads them) and the sensor's noise draws at every
    control instant, and the window's per-step channels, into which the steps are recorded
    before they are totalled. t_k = k dt, never accumulated; each value is the same whatever
    window it is made in (the noise is drawn in order)."""

    def __init__(self, load: Any, reference: Any, sensor: Any, dt: float, ctrl_every: int,
                 derivatives: int, size: int, n_steps: int) -> None:
        """``size`` steps per window: the run's ``n_steps`` (one window, made once) or a
        block's."""
        self.load, self.reference, self.sensor = load, reference, sensor
        self.dt, self.ctrl_every, self.derivatives = dt, ctrl_every, derivatives
        self.whole = n_steps if size >= n_steps else 0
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
            self.fill(k0, self.whole or k1)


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

    def fill(self, k0: int, k1: int, col: int, values: tuple[float, ...]) -> None:
        """The rows of steps k0..k1-1 get ``values`` from column ``col`` on."""
        j0, j1 = -(-k0 // self.record_every) - self.r0, -(-k1 // self.record_every) - self.r0
        self.out[j0:j1, col:col + len(values)] = values

    def held(self, k: int) -> np.ndarray:
        return self.out[:-(-k // self.record_every)] if self.sink is None else self.out[:0]


Block = Callable[[int, int, int, int, tuple[Any, ...]], int]

#: The thermal node's channels in the rows when the plant has one (twin/physics/thermal.py):
#: the oil's and the motor winding's temperature [degC], each that of its block's start.
THERMAL_CHANNELS = ("T_oil_C", "T_winding_C")


#: How often the thermal node exchanges with the circuit [s]: its heat in, its temperature
#: advanced and the circuit's viscosity-dependent coefficients changed, at fixed multiples of
#: this period (whole control periods), whatever the blocks of the run.
THERMAL_EXCHANGE_S = 0.1


#: The winding temperature's slot in a run's totals (twin/simulation/totals.py).
_WINDING = SLOTS.index("temperature_end_C")


class Heat:
    """The thermal node's schedule in a run: exchanges every ``every`` physics steps (the
    last at the run's end); ``shown`` the oil's and the winding's temperature [degC] at the
    last exchange, which the rows until the next carry."""

    def __init__(self, plant: Plant, totals: Totals, every: int, n_steps: int) -> None:
        self.every, self.last = every, 0
        self.next = min(every, n_steps)
        self.shown = self._now(plant, totals)

    @staticmethod
    def _now(plant: Plant, totals: Totals) -> tuple[float, float]:
        assert plant.thermal is not None
        return plant.thermal.temperature_C, float(totals.values[_WINDING])

    def exchange(self, plant: Plant, totals: Totals, k: int, n_steps: int) -> None:
        node = plant.thermal
        assert node is not None
        energies = plant.state[S_E0:S_E0 + N_ENERGY]
        plant.set_coefficients(*node.exchange(energies, (k - self.last) * plant.dt)[:2])
        self.last, self.next = k, min(k + self.every, n_steps)
        self.shown = self._now(plant, totals)


def make_totals(plant: Plant, reference: Any, n_steps: int, controller: Controller,
            ctl_names: tuple[str, ...]) -> Totals:
    """The run's totals, with the rated torque and electrical data of the plant that runs, the
    drive's limits, the reference's period and the controller's estimates with their ranges."""
    drive = plant.drive_info()
    n_max, t_max = drive.get("command_limit"), drive.get("torque_limit_Nm")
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


def compiled_block(controller: Controller, kernel: Any, hot: tuple[Any, ...], inputs: Inputs,
                    n_steps: int, ctrl_every: int, record_every: int, out: np.ndarray,
                    col_plant: int, col_int: int, col_meas: int, sensor: Any, totals: Totals,
                    status: np.ndarray) -> Block:
    """Blocks of the run in the compiled :func:`compiled_loop` (law and sensor compiled too)."""
    for name, a in (("params", kernel.params), ("state", kernel.state),
                    ("internals", kernel.internals)):
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous):
            raise ConfigError(f"controller {controller.name}: kernel {name} must be a "
                              "C-contiguous float64 numpy array (the cfunc reads it by pointer)")
    if len(kernel.internals) != len(controller.channels):
        raise ConfigError(f"controller {controller.name}: kernel internals has "
                          f"{len(kernel.internals)} values for {len(controller.channels)} channels")
    if sensor is None:
        sp, ss = np.zeros(N_SENSOR_PARAMS), np.zeros(N_SENSOR_STATE)
    else:
        sp, ss = sensor.sp, sensor.ss
    row = np.zeros(len(PLANT_CHANNELS))
    law = (kernel.function, kernel.params, kernel.state, kernel.internals)
    est, est_steps = totals.estimates, totals.estimate_steps
    inputs.draw_noise = sensor is not None
    run = jit.entry(compiled_loop, *law, *hot, np.zeros(1), np.zeros((1, 4)), np.zeros(1), 0, 0,
                    n_steps, ctrl_every, 0, row, inputs.steps, out, 0, record_every, col_plant,
                    col_int, sensor is not None, sp, ss, np.zeros((1, 3)), col_meas, est,
                    est_steps, status)       # typed with arrays of the windows' kinds

    def block(k0: int, k1: int, s0: int, r0: int, hot: tuple[Any, ...]) -> int:
        return int(run(*law, *hot, inputs.loads, inputs.refs, inputs.yd, k0, k1, n_steps,
                       ctrl_every, s0, row, inputs.steps, out, r0, record_every, col_plant,
                       col_int, sensor is not None, sp, ss, inputs.noise, col_meas, est,
                       est_steps, status))
    return block


def python_block(plant: Plant, controller: Controller, inputs: Inputs,
                  n_steps: int, ctrl_every: int, record_every: int, out: np.ndarray,
                  col_plant: int, col_int: int, col_meas: int, sensor: Any, has_ref: bool,
                  totals: Totals, status: np.ndarray) -> Block:
    """Blocks of the run with the controller (and the sensor) called from Python at every
    control instant, the compiled plant (:func:`twin.physics.coupling.advance`) in between: what
    :func:`compiled_loop` does, step for step."""
    advance, outputs, update = plant._advance, plant.outputs, controller.update
    dt = plant.dt
    row = np.zeros(len(PLANT_CHANNELS))
    sig_cols = len(controller.channels)
    est = [(int(c), lo, hi) for c, lo, hi in totals.estimates.tolist()]

    def block(k: int, k1: int, s0: int, r0: int, hot: tuple[Any, ...]) -> int:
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
                    out[j0:j1, col_meas:col_int] = y
                if sig_cols:
                    out[j0:j1, col_int:] = controller.internals
            for q, (c, lo, hi) in enumerate(est):
                value = float(controller.internals[c])
                if value < lo or value > hi:
                    totals.estimate_steps[q] += done
            if done < m:
                status[0] = 2.0
                return int(k + done)
            k += m
        return k
    return block
