"""The compiled physics step: the MJCF mechanics (through mj_step) with the hydraulic and motor
steps, and the row and step layouts it records (twin/physics/plant.py owns the model and the state).

Coupling scheme (one physics step of length dt, from t_k to t_k+1):

1. motor: the drive torque T_m and the pump torque T_p(p_k) advance the shaft to n_k+1
   (ideal motor in ``paper`` fidelity: n_k+1 = command);
2. mechanics: the hydraulic force p_A,k A_A - p_B,k A_B and the load F_k are written to the two
   actuators' ctrl and ``mj_step`` advances (x, v) with MuJoCo's implicit-in-damping semi-implicit
   Euler (``implicitfast``): v_k+1 from the forces at t_k, x_k+1 from v_k+1; the joint limits are
   the end stops;
3. hydraulics: the chambers and the accumulator advance with (x_k+1, v_k+1, n_k+1) in one
   step consistent in oil (:func:`twin.physics.hydraulics.step`): linearly implicit
   (Rosenbrock-Euler)
   in the chamber pressures, every port flow taken at the implicit pressures, the accumulator's
   gas volume by exactly those flows. The valve and leakage conductances make the chambers
   stiff (time constants down to microseconds near the dead volumes), which this treats stably.

The row of step k (PLANT_CHANNELS, ``ROW``) is the state at t_k (x, v, x'', p, n_k, the torques
and T_m 2 pi n_k) beside the port flows used over [t_k, t_k+1].

The acceleration x'' = (p_A A_A - p_B A_B - B v - k x - F + F_stop) / M at t_k is evaluated with
the load F(t_k) of that same instant (:meth:`Plant.outputs` and the row of :meth:`Plant.step`),
never with the load of the step before: a controller that reads x'' under a moving load sees the
acceleration the equations have at that instant.

Velocity from the old pressures, then pressures from the new velocity: a symplectic (Stoermer-Verlet
like) splitting, so the almost undamped hydraulic mode neither gains nor loses energy numerically;
its frequency error is about (w dt)^2/24, 0.05 % at 170 Hz and dt = 1e-4 s. The suite checks the
scheme against a stiff scipy integration of the same equations (tests/physics/test_cross_check.py).
"""

from __future__ import annotations

import math
from collections import namedtuple
from typing import Any, NamedTuple

from twin.core import jit
from twin.core.jit import njit, njit_inline
from twin.physics import energy, hydraulics, motor, valve_drive
from twin.physics.energy import ENERGY_CHANNELS, N_ENERGY
from twin.physics.hydraulics import FLOW_NAMES, Circuit, pump_torque_Nm
from twin.physics.motor import TWO_PI, Drive
from twin.physics.servo_valve import spool_step
from twin.physics.valve_drive import VALVE_CHANNELS

#: Values the plant reports for each step, in this order (SI; docs/usage.md "Results and channels").
PLANT_CHANNELS = (
    "x", "v", "a", "p_a", "p_b", "p_acc", "n", "torque_motor", "torque_pumps", "power_shaft",
    "force_hydraulic", "force_end_stop", "force_friction", "constraint_gap",
) + FLOW_NAMES + VALVE_CHANNELS + ENERGY_CHANNELS

#: Indices of a plant row by channel name (``row[ROW.p_a]``; compile-time constants).
ROW: Any = namedtuple("Row", PLANT_CHANNELS)(*range(len(PLANT_CHANNELS)))

#: MuJoCo's mjtIntegrator values the step tells apart.
INTEGRATOR_EULER, INTEGRATOR_RK4 = 0, 1

#: A pressure beyond this magnitude [Pa] (100 000 bar) is taken as divergence.
PRESSURE_BOUND_PA = 1e10

#: The plant's state vector (``Plant.state``), by position: position [m], velocity [m/s],
#: pressures [Pa], accumulator gas volume [m^3], shaft speed [rev/s], speed-loop integral [rev],
#: the last step's end-stop and friction forces [N], the oil contents [m^3 at p0] (entrained-air
#: fluid), the values a step rejected as divergence (p_A, p_B [Pa], v [m/s]), 1 when a
#: mechanism's forward pass of now is done (:func:`acceleration`; the step then only
#: integrates), the valve drive's supply pressure [Pa] and spool position and velocity [1, 1/s]
#: (twin/physics/valve_drive.py), then from S_E0 the cumulative energies of
#: twin.physics.energy.ENERGY_CHANNELS [J] since the last reset.
(S_X, S_V, S_PA, S_PB, S_PACC, S_GAS, S_N, S_Z, S_FSTOP, S_FFRIC, S_SA, S_SB,
 S_BAD_PA, S_BAD_PB, S_BAD_V, S_FWD, S_PS, S_XV, S_VV) = range(19)
S_E0 = 19
N_STATE = S_E0 + N_ENERGY
N_PLANT = len(PLANT_CHANNELS)


class Mechanics(NamedTuple):
    """What the compiled step needs of the mechanics: Newton's law, the seal friction and where
    MuJoCo keeps the joint and the actuators."""

    area_a: float
    area_b: float
    damping: float
    spring: float
    mass: float
    stroke: float
    friction: bool
    coulomb: float
    static: float            # F_s = max(break-away, Coulomb)
    stribeck_v: float
    qpos_adr: int
    dof: int
    act_hydraulic: int
    act_load: int
    model_ptr: int           # mjModel*, mjData*: the MjModel / MjData must stay alive
    data_ptr: int
    general: bool            # a mechanism MJCF: x'' from MuJoCo (mj_forward), not one mass
    gap_a: int               # sites whose distance is the closed loop's gap (-1: none)
    gap_b: int
    limit_sensor: int        # a mechanism's jointlimitfrc sensor of the slide (-1: none)
    integrator: int          # MuJoCo's opt.integrator (mjtIntegrator); -1: always mj_step


@njit
def acceleration(m: Mechanics, ctrl: Any, qacc: Any, state: Any, load: float) -> float:
    """x'' now [m/s^2] under the load ``load`` acting now. The slide (model/ddh.xml): Newton's
    law (p_A A_A - p_B A_B - B v - k x - F + F_stop + F_friction) / M, the constraint forces
    (end stops, seal friction) those of the last step. A mechanism: MuJoCo's forward dynamics
    with the forces of now (mj_forward), the slide's qacc; the step that follows with the same
    forces then only integrates (:func:`plant_step`)."""
    if m.general:
        ctrl[m.act_hydraulic] = state[S_PA] * m.area_a - state[S_PB] * m.area_b
        ctrl[m.act_load] = load
        jit.mj_forward(m.model_ptr, m.data_ptr)
        state[S_FWD] = 1.0
        return float(qacc[m.dof])
    return float((state[S_PA] * m.area_a - state[S_PB] * m.area_b - m.damping * state[S_V]
                  - m.spring * state[S_X] - load + state[S_FSTOP] + state[S_FFRIC]) / m.mass)


@njit_inline
def plant_step(m: Mechanics, c: Circuit, dr: Drive, dt: float, qpos: Any, qvel: Any, ctrl: Any,
               qfrc: Any, qacc: Any, site_xpos: Any, sensordata: Any, frictionloss: Any,
               state: Any,
               n_cmd: float, load: float, row: Any) -> bool:
    """One physics step from t_k (module doc): writes the row of PLANT_CHANNELS for t_k into
    ``row``, advances ``state``; False (and the rejected values in state[S_BAD_*]) when a
    pressure leaves +-PRESSURE_BOUND_PA or |v| exceeds 1e3 m/s.

    Seal friction: MuJoCo's frictionloss at the Stribeck level F_c + (F_s - F_c) exp(-(v/v_s)^2)
    of v_k. MuJoCo adds the joint-limit row only when x_k is beyond a limit; off the limits the
    whole constraint force is friction, at a limit it is reported as the end stop's.

    The valve drive (``c.valve``, twin/physics/valve_drive.py): ``n_cmd`` is the spool command
    u in [-1, 1]; the motor runs the supply pump at its constant speed command; the lands open
    with the spool at t_k, which u then moves over the step.
    """
    x, v = state[S_X], state[S_V]
    p_a, p_b, p_acc = state[S_PA], state[S_PB], state[S_PACC]
    n_old = state[S_N]
    if c.valve:
        t_p = valve_drive.pump_torque_Nm(c, p_a, p_b, state[S_PS])
        speed_cmd = c.n_supply
    else:
        t_p = pump_torque_Nm(c, p_a, p_b, p_acc)
        speed_cmd = n_cmd
    if dr.ideal:                                   # the ideal drive: n follows the command
        n = motor.ideal_speed(dr, dt, speed_cmd, n_old) if dr.limited else speed_cmd
        t_m = t_p
    else:
        n, z, t_m = motor.step(dr, dt, speed_cmd, n_old, state[S_Z], t_p)
        state[S_Z] = z
    f_hyd = p_a * m.area_a - p_b * m.area_b
    if m.general:                                  # x'' at t_k: what mj_step computes below
        a = 0.0
    else:
        a = acceleration(m, ctrl, qacc, state, load)   # x'' at t_k with the load of t_k
    # a mechanism's forward pass of now done by acceleration() with these very forces: the
    # step's own would repeat it to the bit (same state, controls and warm start), so only
    # mj_step's rest runs: the acceleration check and the integrator
    done = (m.general and state[S_FWD] == 1.0 and ctrl[m.act_hydraulic] == f_hyd
            and ctrl[m.act_load] == load and m.integrator >= 0
            and m.integrator != INTEGRATOR_RK4)
    state[S_FWD] = 0.0
    ctrl[m.act_hydraulic] = f_hyd
    ctrl[m.act_load] = load
    if m.friction:                                 # the Stribeck level at v_k
        r_v = v / m.stribeck_v
        level = m.coulomb + (m.static - m.coulomb) * math.exp(-r_v * r_v)
        done = done and frictionloss[m.dof] == level
        frictionloss[m.dof] = level
    if done:
        jit.mj_checkAcc(m.model_ptr, m.data_ptr)
        if m.integrator == INTEGRATOR_EULER:
            jit.mj_Euler(m.model_ptr, m.data_ptr)
        else:
            jit.mj_implicit(m.model_ptr, m.data_ptr)
    else:
        jit.mj_step(m.model_ptr, m.data_ptr)
    if m.general:
        a = qacc[m.dof]
    gap = 0.0
    if m.gap_a >= 0:         # the closed loop's gap at t_k (site positions of mj_step's forward)
        gx = site_xpos[m.gap_a, 0] - site_xpos[m.gap_b, 0]
        gy = site_xpos[m.gap_a, 1] - site_xpos[m.gap_b, 1]
        gz = site_xpos[m.gap_a, 2] - site_xpos[m.gap_b, 2]
        gap = math.sqrt(gx * gx + gy * gy + gz * gz)
    x1 = qpos[m.qpos_adr]
    v1 = qvel[m.dof]
    f_stop = qfrc[m.dof]
    if m.general and m.limit_sensor >= 0:   # the end stops alone, not the linkage's force
        f_stop = sensordata[m.limit_sensor] if x < 0.5 * m.stroke else \
            -sensordata[m.limit_sensor]
    f_friction = 0.0
    if m.friction and not m.general and 0.0 <= x <= m.stroke:   # no limit row: friction
        f_friction = f_stop
        f_stop = 0.0
    # 3. chambers and accumulator (or the valve drive's supply line), one consistent step
    p_s, x_v = state[S_PS], state[S_XV]
    if c.valve:
        p_a1, p_b1, p_s1 = valve_drive.step(c, dt, x1, v1, p_a, p_b, p_s, x_v, n, row,
                                            ROW.q_pump_a, ROW.displacement_fraction)
        gas1, s_a1, s_b1 = state[S_GAS], state[S_SA], state[S_SB]
    else:
        p_a1, p_b1, gas1, s_a1, s_b1 = hydraulics.step(c, dt, x1, v1, p_a, p_b, p_acc,
                                                       state[S_GAS], state[S_SA], state[S_SB],
                                                       n, row, ROW.q_pump_a)
        p_s1 = 0.0           # (a DDH leaves the valve channels of its zeroed row alone)
    if not (-PRESSURE_BOUND_PA < p_a1 < PRESSURE_BOUND_PA
            and -PRESSURE_BOUND_PA < p_b1 < PRESSURE_BOUND_PA and -1e3 < v1 < 1e3
            and -PRESSURE_BOUND_PA < p_s1 < PRESSURE_BOUND_PA):
        state[S_BAD_PA] = p_a1
        state[S_BAD_PB] = p_b1
        state[S_BAD_V] = v1
        return False
    row[ROW.x] = x                         # the state at t_k, the rest used over the step
    row[ROW.v] = v
    row[ROW.a] = a
    row[ROW.p_a] = p_a
    row[ROW.p_b] = p_b
    row[ROW.p_acc] = p_acc
    row[ROW.n] = n_old
    row[ROW.torque_motor] = t_m
    row[ROW.torque_pumps] = t_p
    row[ROW.power_shaft] = t_m * TWO_PI * n_old
    row[ROW.force_hydraulic] = f_hyd
    row[ROW.force_end_stop] = f_stop
    row[ROW.force_friction] = f_friction
    row[ROW.constraint_gap] = gap
    if c.valve:
        row[ROW.p_supply] = p_s
        row[ROW.x_spool] = x_v
    for j in range(N_ENERGY):       # the energies at t_k, then step k's (twin.physics.energy)
        row[ROW.energy_input_J + j] = state[S_E0 + j]
    p_acc1 = hydraulics.accumulator_pressure(c, gas1) if c.acc_dynamic else p_acc
    if c.valve:
        valve_drive.accumulate(m, c, dr, dt, state, S_E0, row, ROW.q_pump_a,
                               ROW.displacement_fraction, x, v, x1, v1, p_a, p_b, p_a1, p_b1,
                               p_s, p_s1, n_old, n, t_m, t_p, f_hyd, load, f_stop, f_friction)
        state[S_PS] = p_s1
        state[S_XV], state[S_VV] = spool_step(c.spool, x_v, state[S_VV], n_cmd)
    else:
        energy.accumulate(m, c, dr, dt, state, S_E0, row, ROW.q_pump_a, x, v, x1, v1, p_a,
                          p_b, p_a1, p_b1, p_acc, p_acc1, n_old, n, t_m, t_p, f_hyd, load,
                          f_stop, f_friction)
    state[S_SA] = s_a1
    state[S_SB] = s_b1
    state[S_X] = x1
    state[S_V] = v1
    state[S_PA] = p_a1
    state[S_PB] = p_b1
    state[S_GAS] = gas1
    state[S_FSTOP] = f_stop
    state[S_FFRIC] = f_friction
    state[S_PACC] = p_acc1
    state[S_N] = n
    return True


#: Channels kept at every physics step (``Result.steps``); the metrics are computed from these.
STEP_CHANNELS = ("e", "x", "v", "n_cmd", "n", "torque_motor", "p_a", "p_b", "p_acc",
                 "power_shaft", "force_hydraulic")
STEP: Any = namedtuple("Step", STEP_CHANNELS)(*range(len(STEP_CHANNELS)))
#: The leading columns of a result row: time, command and load, then y_d and e with a reference.
#: The plant row follows them (from REC_PLANT, or REC_PLANT_NO_REF without a reference).
REC_T, REC_N_CMD, REC_LOAD, REC_YD, REC_E = range(5)
REC_PLANT, REC_PLANT_NO_REF = 5, 3


@njit_inline
def advance(m: Mechanics, c: Circuit, dr: Drive, dt: float, qpos: Any, qvel: Any, ctrl: Any,
            qfrc: Any, qacc: Any, site_xpos: Any, sensordata: Any, frictionloss: Any,
            state: Any, n_cmd: float,
            loads: Any, yd: Any,
            k0: int, n_steps: int, s0: int, row: Any, steps: Any, out: Any, r0: int,
            record_every: int, col_plant: int) -> int:
    """``n_steps`` physics steps from step k0 under the command n_cmd and the loads [N],
    recording as the runner does (twin/simulation/runner.py): every step's STEP_CHANNELS into
    ``steps`` (e = x - y_d); every ``record_every``-th step's (t, n_cmd, F[, y_d, e]) and plant
    row into a row of ``out``, the plant row from column ``col_plant`` (REC_PLANT with a
    reference, REC_PLANT_NO_REF without). ``loads``, ``yd`` and ``steps`` are windows that start
    at step s0 (step k at index k - s0; 0 for whole-run arrays), ``out`` one whose first row is
    row r0 (step k's row at k // record_every - r0). ``row`` is scratch for one plant row.
    Returns the steps done: fewer than n_steps when one diverged (its rejected values in
    state[S_BAD_*])."""
    for i in range(n_steps):
        k = k0 + i
        if not plant_step(m, c, dr, dt, qpos, qvel, ctrl, qfrc, qacc, site_xpos, sensordata,
                          frictionloss, state, n_cmd, loads[k - s0], row):
            return i
        x = row[ROW.x]
        e = x - yd[k - s0]
        st = steps[k - s0]
        st[STEP.e] = e
        st[STEP.x] = x
        st[STEP.v] = row[ROW.v]
        st[STEP.n_cmd] = n_cmd
        st[STEP.n] = row[ROW.n]
        st[STEP.torque_motor] = row[ROW.torque_motor]
        st[STEP.p_a] = row[ROW.p_a]
        st[STEP.p_b] = row[ROW.p_b]
        st[STEP.p_acc] = row[ROW.p_acc]
        st[STEP.power_shaft] = row[ROW.power_shaft]
        st[STEP.force_hydraulic] = row[ROW.force_hydraulic]
        if k % record_every == 0:
            rec = out[k // record_every - r0]
            rec[REC_T] = k * dt
            rec[REC_N_CMD] = n_cmd
            rec[REC_LOAD] = loads[k - s0]
            if col_plant == REC_PLANT:
                rec[REC_YD] = yd[k - s0]
                rec[REC_E] = e
            for j in range(N_PLANT):
                rec[col_plant + j] = row[j]
    return n_steps


