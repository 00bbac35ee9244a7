"""The MuJoCo coupling: the MJCF mechanics plus the hydraulic and motor steps, one step at a time.

Coupling scheme (one physics step of length dt, from t_k to t_k+1):

1. motor: the drive torque T_m and the pump torque T_p(p_k) advance the shaft to n_k+1
   (ideal motor in ``paper`` fidelity: n_k+1 = command);
2. mechanics: the hydraulic force p_A,k A_A - p_B,k A_B and the load F_k are written to the two
   actuators' ctrl and ``mj_step`` advances (x, v) with MuJoCo's implicit-in-damping semi-implicit
   Euler (``implicitfast``): v_k+1 from the forces at t_k, x_k+1 from v_k+1; the joint limits are
   the end stops;
3. hydraulics: the chamber pressures advance with (x_k+1, v_k+1, n_k+1), linearly implicit
   (Rosenbrock-Euler) in each chamber's own pressure, explicit in the rest, from the right-hand
   side of :func:`twin.hydraulics.evaluate`: ``p+ = p + dt f / (1 - dt j)``. The valve and
   leakage conductances make the chambers stiff (time constants down to microseconds near the
   dead volumes), which this treats stably; the accumulator gas volume is explicit.

The acceleration x'' = (p_A A_A - p_B A_B - B v - k x - F + F_stop) / M at t_k is evaluated with
the load F(t_k) of that same instant (:meth:`Plant.outputs` and the row of :meth:`Plant.step`),
never with the load of the step before: a controller that reads x'' under a moving load sees the
acceleration the equations have at that instant.

Velocity from the old pressures, then pressures from the new velocity: a symplectic (Stoermer-Verlet
like) splitting, so the almost undamped hydraulic mode neither gains nor loses energy numerically;
its frequency error is about (w dt)^2/24, 0.05 % at 170 Hz and dt = 1e-4 s. The suite checks the
scheme against a stiff scipy integration of the same equations (tests/test_cross_check.py).
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import mujoco

from twin import hydraulics, motor
from twin.errors import ConfigError, DivergenceError
from twin.hydraulics import DGAS, DP_A, DP_B, FLOW_NAMES, FLOWS, J_A, J_B, pump_torque_Nm
from twin.params import PlantParams, check_fidelity, check_value

#: Values the plant reports for each step, in this order (SI; docs/usage.md "Results and channels").
PLANT_CHANNELS = (
    "x", "v", "a", "p_a", "p_b", "p_acc", "n", "torque_motor", "torque_pumps", "power_shaft",
    "force_hydraulic", "force_end_stop", "force_friction",
) + FLOW_NAMES

#: A pressure beyond this magnitude [Pa] (100 000 bar) is taken as divergence.
PRESSURE_BOUND_PA = 1e10

DEFAULT_DT_S = 1e-4

_FRICTION_DOF = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)

_WARNINGS = tuple((name, int(getattr(mujoco.mjtWarning, name)))
                  for name in dir(mujoco.mjtWarning) if name.startswith("mjWARN_"))


def model_path(name: str = "ddh.xml") -> Path:
    """Path of a shipped MJCF file (``model/`` in the source tree, ``twin.model`` installed)."""
    p = Path(str(resources.files("twin.model") / name))
    if not p.is_file():
        raise ConfigError(f"model: {name} not found in the package (looked at {p})")
    return p


class Plant:
    """One DDH actuator: MuJoCo mechanics + hydraulic circuit + motor.

    ``step(n_cmd, load)`` applies a motor speed command [rev/s] and a load force [N] for one
    physics step and returns the row of :data:`PLANT_CHANNELS` for the start of that step: the
    state at t_k, and the speed, torques and flows used over [t_k, t_k+1].
    """

    def __init__(self, params: PlantParams | None = None, fidelity: str = "paper",
                 dt: float = DEFAULT_DT_S) -> None:
        self.params = params if params is not None else PlantParams()
        self.fidelity = check_fidelity(fidelity)
        self.dt = check_value("dt", dt, 0.0, 1e-2, True, False, "s")
        self.circuit = hydraulics.circuit(self.params, self.fidelity)
        self.drive = motor.Drive(self.params, self.fidelity)
        self.model = mujoco.MjModel.from_xml_path(str(model_path()))
        self._configure_model()
        self.data = mujoco.MjData(self.model)
        mujoco.mj_setConst(self.model, self.data)   # derived constants after the edits above
        self._cache_hot_path()
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._ctrl = self.data.ctrl
        self._qfrc_constraint = self.data.qfrc_constraint
        self.reset()

    def _configure_model(self) -> None:
        """Write the parameters into the compiled model: mass, damping, spring, stroke, dt."""
        m, cyl = self.model, self.params.cylinder
        m.opt.timestep = self.dt
        joint = m.joint("slide")
        self._dof = int(joint.dofadr[0])
        self._qpos_adr = int(joint.qposadr[0])
        moving = [i for i in range(m.nbody) if m.body_rootid[i] == m.body("barrel").id
                  and i != m.body("barrel").id]
        total = float(sum(m.body_mass[i] for i in moving))
        scale = cyl.mass_kg / total
        for i in moving:
            m.body_mass[i] *= scale
            m.body_inertia[i] *= scale
        m.dof_damping[self._dof] = cyl.damping_N_s_per_m
        # Seal friction: MuJoCo's frictionloss is the dry friction, an implicit constraint that
        # sticks; made nearly hard (impedance 0.99999, time constant 2 dt) so a held force below
        # break-away creeps by about F * 1e-10 m/(N*s). The Stribeck part is its level, set from
        # v at every step (step()): F_c + (F_s - F_c) exp(-(v/v_s)^2).
        self._friction = cyl.coulomb_friction_N > 0.0 or cyl.breakaway_friction_N > 0.0
        if self._friction:
            m.dof_frictionloss[self._dof] = cyl.friction_N(0.0)
            m.dof_solref[self._dof] = (2.0 * self.dt, 1.0)
            m.dof_solimp[self._dof] = (0.99999, 0.99999, 0.001, 0.5, 2.0)
        m.jnt_stiffness[joint.id] = cyl.spring_N_per_m
        m.qpos_spring[int(joint.qposadr[0])] = 0.0
        m.jnt_range[joint.id] = (0.0, cyl.stroke_m)
        self._act_hydraulic = m.actuator("hydraulic_force").id
        self._act_load = m.actuator("load_force").id
        self.moving_mass_kg = float(sum(m.body_mass[i] for i in moving))

    def reset(self, x0: float = 0.0, load0: float = 0.0, n0: float = 0.0,
              p_b0: float | None = None, p_a0: float | None = None) -> None:
        """Start at rest at x0, by default with the pressures balancing load0 (and the spring).

        p_B starts at ``p_b0`` (default: the accumulator's initial pressure) and p_A at ``p_a0``
        (default: (load0 + k x0 + p_B A_B) / A_A, so a held load does not move).
        """
        cyl = self.params.cylinder
        x0 = check_value("x0", x0, 0.0, cyl.stroke_m, False, False, "m")
        load0 = check_value("load0", load0, -math.inf, math.inf, True, True, "N")
        n0 = check_value("n0", n0, -math.inf, math.inf, True, True, "rev/s")
        if p_b0 is None:                  # the low side: accumulator, or the open circuit's tank
            p_b0 = (self.circuit.acc_p_fixed if self.params.circuit.topology == "open"
                    else self.params.accumulator.initial_pressure_Pa)
        p_b0 = check_value("p_b0", p_b0, -math.inf, math.inf, True, True, "Pa")
        mujoco.mj_resetData(self.model, self.data)
        self._qpos[self._qpos_adr] = x0
        mujoco.mj_forward(self.model, self.data)
        c = self.circuit
        self._x, self._v = x0, 0.0
        self._p_b = p_b0
        if p_a0 is None:
            self._p_a = (load0 + cyl.spring_N_per_m * x0 + p_b0 * c.area_b) / c.area_a
        else:
            self._p_a = check_value("p_a0", p_a0, -math.inf, math.inf, True, True, "Pa")
        if c.air:                       # the oil contents [m^3 at p0] are the chamber states
            for name, p0 in (("p_a0", self._p_a), ("p_b0", self._p_b)):
                if p0 < c.p_vapour:
                    raise ConfigError(f"{name}: got {p0:g} Pa below fluid.vapour_pressure_Pa "
                                      f"{c.p_vapour:g} Pa; allowed: at or above it")
            self._s_a = self._volume_a(x0) / hydraulics.specific_volume(c, self._p_a)
            self._s_b = self._volume_b(x0) / hydraulics.specific_volume(c, self._p_b)
        self._gas = self.params.accumulator.initial_gas_volume_m3
        self._p_acc = hydraulics.accumulator_pressure(c, self._gas)
        self._n = n0
        self._f_stop = 0.0
        self._f_friction = 0.0
        if self._friction:
            self.model.dof_frictionloss[self._dof] = self.params.cylinder.friction_N(0.0)
        # Preload the speed-loop integrator so the drive already holds the pumps' torque.
        t_p = hydraulics.pump_torque_Nm(c, self._p_a, self._p_b, self._p_acc)
        dr = self.drive
        self._z = 0.0 if dr.ideal else t_p / (motor.TWO_PI * dr.ki)

    # -- the hot path -----------------------------------------------------------------------
    def _cache_hot_path(self) -> None:
        """Everything step() reads, as plain floats and bound callables (decided once)."""
        c, cyl = self.circuit, self.params.cylinder
        self._c_area_a, self._c_area_b = c.area_a, c.area_b
        self._c_damping, self._c_spring = cyl.damping_N_s_per_m, cyl.spring_N_per_m
        self._c_mass = self.moving_mass_kg
        self._c_acc_dynamic = c.acc_dynamic
        self._c_ideal_motor = self.drive.ideal
        self._c_limited = self.drive.limited
        self._c_air = c.air
        self._mj_step = mujoco.mj_step
        self._frictionloss = self.model.dof_frictionloss

    def _volume_a(self, x: float) -> float:
        return self.circuit.v0_a + self.circuit.area_a * x

    def _volume_b(self, x: float) -> float:
        c = self.circuit
        return c.v0_b + c.area_b * (c.stroke - x)

    def step(self, n_cmd: float, load: float) -> tuple[float, ...]:
        """Advance one physics step under the command n_cmd [rev/s] and the load F(t_k) [N]."""
        c, dt = self.circuit, self.dt
        x, v = self._x, self._v
        p_a, p_b, p_acc = self._p_a, self._p_b, self._p_acc
        t_p = pump_torque_Nm(c, p_a, p_b, p_acc)
        if self._c_ideal_motor:                       # the ideal drive: n follows the command
            n = motor.ideal_speed(self.drive, dt, n_cmd, self._n) if self._c_limited else n_cmd
            t_m = t_p
        else:
            n, self._z, t_m = motor.step(self.drive, dt, n_cmd, self._n, self._z, t_p)
        f_hyd = p_a * self._c_area_a - p_b * self._c_area_b
        a = self._acceleration(load)                  # x'' at t_k with the load of t_k
        ctrl = self._ctrl
        ctrl[self._act_hydraulic] = f_hyd
        ctrl[self._act_load] = load
        if self._friction:                            # the Stribeck level at v_k
            self._frictionloss[self._dof] = self.params.cylinder.friction_N(v)
        self._mj_step(self.model, self.data)
        x1 = self._qpos.item(self._qpos_adr)
        v1 = self._qvel.item(self._dof)
        f_stop = self._qfrc_constraint.item(self._dof)
        f_friction = 0.0
        if self._friction:                            # split friction from the end stops
            d = self.data                             # (efc arrays are sized per step)
            for i in range(d.nefc):
                if d.efc_type[i] == _FRICTION_DOF:
                    f_friction += d.efc_force.item(i)
            f_stop -= f_friction
        # 3. pressures, linearly implicit in each chamber's own conductance (module doc)
        r = hydraulics.evaluate(c, x1, v1, p_a, p_b, p_acc, n)
        if self._c_air:      # oil contents, then pressures from them (twin/hydraulics.py)
            into_a, into_b, _ = hydraulics.net_port_flows(r[FLOWS:])
            s_a1 = self._s_a + dt * into_a / hydraulics.specific_volume(c, p_a) / (
                1.0 - dt * r[J_A])
            s_b1 = self._s_b + dt * into_b / hydraulics.specific_volume(c, p_b) / (
                1.0 - dt * r[J_B])
            p_a1 = hydraulics.pressure(c, self._volume_a(x1) / s_a1, p_a + dt * r[DP_A])
            p_b1 = hydraulics.pressure(c, self._volume_b(x1) / s_b1, p_b + dt * r[DP_B])
            self._s_a, self._s_b = s_a1, s_b1
        else:
            p_a1 = p_a + dt * r[DP_A] / (1.0 - dt * r[J_A])
            p_b1 = p_b + dt * r[DP_B] / (1.0 - dt * r[J_B])
        gas1 = self._gas + dt * r[DGAS]
        if not (-PRESSURE_BOUND_PA < p_a1 < PRESSURE_BOUND_PA
                and -PRESSURE_BOUND_PA < p_b1 < PRESSURE_BOUND_PA and -1e3 < v1 < 1e3):
            raise DivergenceError(float(self.data.time),
                                  f"p_A = {p_a1:.4g} Pa, p_B = {p_b1:.4g} Pa, v = {v1:.4g} m/s")
        self._x, self._v, self._p_a, self._p_b, self._gas = x1, v1, p_a1, p_b1, gas1
        self._f_stop, self._f_friction = f_stop, f_friction
        if self._c_acc_dynamic:
            self._p_acc = hydraulics.accumulator_pressure(c, gas1)
        self._n = n
        return (x, v, a, p_a, p_b, p_acc, n, t_m, t_p, t_m * motor.TWO_PI * n, f_hyd,
                f_stop, f_friction) + r[FLOWS:]

    # -- observers ------------------------------------------------------------------------------
    def outputs(self, load: float) -> tuple[float, float, float, float, float]:
        """(x [m], v [m/s], x'' [m/s^2], p_A [Pa], p_B [Pa]) now, x'' with the load ``load``
        acting now [N]: what an ideal sensor reads."""
        return self._x, self._v, self._acceleration(load), self._p_a, self._p_b

    def _acceleration(self, load: float) -> float:
        """Newton's law now: (p_A A_A - p_B A_B - B v - k x - F + F_stop + F_friction) / M
        [m/s^2], the constraint forces (end stops, seal friction) those of the last step."""
        return (self._p_a * self._c_area_a - self._p_b * self._c_area_b
                - self._c_damping * self._v - self._c_spring * self._x - load
                + self._f_stop + self._f_friction) / self._c_mass

    @property
    def pressures(self) -> tuple[float, float, float]:
        """(p_A, p_B, p_acc) [Pa] now."""
        return self._p_a, self._p_b, self._p_acc

    @property
    def oil_content_m3(self) -> tuple[float, float]:
        """Oil in chambers A and B as the volume it fills at fluid.air_reference_pressure_Pa
        [m^3] (its mass over the density there): the chambers' states in the entrained-air
        model; V / v(p) from the pressures in the linear model."""
        c = self.circuit
        if c.air:
            return self._s_a, self._s_b
        return (self._volume_a(self._x) * math.exp((self._p_a - c.air_p0) / c.beta),
                self._volume_b(self._x) * math.exp((self._p_b - c.air_p0) / c.beta))

    @property
    def circuit_state(self) -> tuple[float, float, float, float, float]:
        """(p_A [Pa], p_B [Pa], accumulator gas volume [m^3], n [rev/s], speed-loop integral
        [rev])."""
        return self._p_a, self._p_b, self._gas, self._n, self._z

    def mujoco_warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters that are not zero (instabilities are not raised by MuJoCo)."""
        out = {}
        for name, w in _WARNINGS:
            num = int(self.data.warning[w].number)
            if num:
                out[name] = num
        return out
