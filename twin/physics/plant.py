"""The plant: one DDH actuator as a MuJoCo model (the shipped MJCF, configured from the
parameters), its circuit and drive coefficients, its state, the start at rest, and the observers
a runner or an environment reads. The compiled physics step it advances with, and the coupling
scheme, are coupling.py; the circuit is hydraulics.py, the drive motor.py, the boom boom.py.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from twin.core import jit
from twin.core.config import check_value
from twin.core.errors import ConfigError, DivergenceError
from twin.physics import energy, hydraulics, motor, physics_model, thermal, valve_drive
from twin.physics.boom import Boom
from twin.physics.coupling import (
    N_PLANT,
    N_STATE,
    REC_PLANT_NO_REF,
    S_BAD_PA,
    S_BAD_PB,
    S_BAD_V,
    S_E0,
    S_GAS,
    S_N,
    S_PA,
    S_PACC,
    S_PB,
    S_PS,
    S_SA,
    S_SB,
    S_V,
    S_X,
    S_Z,
    STEP_CHANNELS,
    Mechanics,
    acceleration,
    advance,
)
from twin.physics.params import PlantParams, preset_of, with_fidelity

DEFAULT_DT_S = 1e-4

_WARNINGS = tuple((name, int(getattr(mujoco.mjtWarning, name)))
                  for name in dir(mujoco.mjtWarning) if name.startswith("mjWARN_"))


#: A mechanism's step reuses the forward pass its x'' was read from (coupling.plant_step);
#: False: every step runs mj_step whole (a test compares the two, bit for bit).
REUSE_FORWARD = True


class Plant:
    """One DDH actuator: MuJoCo mechanics + hydraulic circuit + motor.

    ``step(n_cmd, load)`` applies a motor speed command [rev/s] and a load force [N] for one
    physics step and returns the row of :data:`PLANT_CHANNELS` for the start of that step: the
    state at t_k, and the speed, torques and flows used over [t_k, t_k+1]. The runner calls the
    compiled :func:`advance` for many steps at once (:meth:`hot_args`).
    """

    def __init__(self, params: PlantParams | None = None, fidelity: str | None = "paper",
                 dt: float = DEFAULT_DT_S, mjcf: str | Path | None = None,
                 physics_only: bool = True) -> None:
        """``mjcf``: any MJCF in which the cylinder is the slide joint "slide" driven by the
        force actuators "hydraulic_force" (and "load_force"); default: the mechanism's shipped
        model (``params.mechanism.model``: model/ddh.xml or model/boom.xml). ``physics_only``:
        run on the physics-only model derived from it (twin/physics/physics_model.py; False: the
        file as written, e.g. to render ``plant.model``). ``fidelity``: the preset that sets
        the fields saying "auto" (twin.physics.params.with_fidelity; a scenario's plant comes
        resolved, None); the plant is then built from its parameters and dt alone."""
        params = params if params is not None else PlantParams()
        self.params = with_fidelity(params, fidelity) if fidelity is not None else params
        self.fidelity = preset_of(self.params)      # a label: paper | full | custom
        self.dt = check_value("dt", dt, 0.0, 1e-2, True, False, "s")
        self.circuit = hydraulics.circuit(self.params)
        self.circuit = valve_drive.with_spool(self.circuit, self.params, self.dt)
        self.drive = motor.drive(self.params)
        if mjcf is None:
            mjcf = physics_model.shipped_model(self.params)
        jit.settle_mujoco_timer()          # MuJoCo's clock callback off (twin.core.jit)
        self._key, self.model, data = physics_model.lease(mjcf, physics_only)
        # recognised by its elements: a mechanism (x'' from MuJoCo's forward dynamics) unless
        # the slide is the model's only joint (model/ddh.xml: one moving mass)
        self.general = self.model.njnt > 1
        self._configure_model()
        self.data = data if data is not None else mujoco.MjData(self.model)
        mujoco.mj_setConst(self.model, self.data)   # derived constants after the edits above
        self._site_xpos = self.data.site_xpos
        self._warning_numbers = self.data.warning.number
        self.boom: Boom | None = (Boom(self.model, self.data, self.params.mechanism)
                                  if Boom.present(self.model) else None)
        self.geometry = None if self.boom is None else self.boom.geometry
        gap = (self._site_id("rod_end"), self._site_id("rod_pin"))
        if min(gap) < 0:
            gap = (-1, -1)
        cyl = self.params.cylinder
        self.mechanics = Mechanics(
            area_a=self.circuit.area_a, area_b=self.circuit.area_b,
            damping=cyl.damping_N_s_per_m, spring=cyl.spring_N_per_m, mass=self.moving_mass_kg,
            stroke=cyl.stroke_m, friction=self._friction, coulomb=cyl.coulomb_friction_N,
            static=max(cyl.breakaway_friction_N, cyl.coulomb_friction_N),
            stribeck_v=cyl.stribeck_velocity_m_per_s, qpos_adr=self._qpos_adr, dof=self._dof,
            act_hydraulic=self._act_hydraulic, act_load=self._act_load,
            model_ptr=int(self.model._address), data_ptr=int(self.data._address),
            general=self.general, gap_a=gap[0], gap_b=gap[1],
            limit_sensor=self._limit_sensor(),
            integrator=int(self.model.opt.integrator) if REUSE_FORWARD else -1)
        self.thermal = (thermal.Node(self.params.thermal, self.circuit, self.mechanics)
                        if self.params.thermal.enabled else None)   # twin/physics/thermal.py
        self.state, self._row = np.zeros(N_STATE), np.zeros(N_PLANT)
        self._one_load, self._no_ref = np.zeros(1), np.full(1, math.nan)
        self._one_step = np.zeros((1, len(STEP_CHANNELS)))
        self._one_out = np.zeros((1, REC_PLANT_NO_REF + N_PLANT))
        self.reset()

    @functools.cached_property
    def _advance(self) -> Any:
        """The compiled :func:`advance` for this plant's arguments (:meth:`step`,
        :meth:`advance`), found on first use: a run of the compiled loop needs neither entry
        point, which took 0.1-0.2 ms of every plant's set-up."""
        return jit.entry(advance, *self.hot_args(), 0.0, self._one_load, self._no_ref, 0, 1, 0,
                         self._row, self._one_step, self._one_out, 0, 1, REC_PLANT_NO_REF)

    @functools.cached_property
    def _acceleration(self) -> Any:
        """The compiled :func:`acceleration` (:meth:`outputs`), found on first use."""
        return jit.entry(acceleration, self.mechanics, self.data.ctrl, self.data.qacc,
                         self.state, 0.0)

    def hot_args(self) -> tuple[Any, ...]:
        """The first arguments of :func:`advance` and :func:`plant_step`: the coefficients,
        MuJoCo's arrays and the state vector (all live views)."""
        d = self.data
        return (self.mechanics, self.circuit, self.drive, self.dt, d.qpos, d.qvel, d.ctrl,
                d.qfrc_constraint, d.qacc, self._site_xpos, d.sensordata,
                self.model.dof_frictionloss, self.state)

    def release(self) -> None:
        """Hand this plant's MuJoCo model and data to the next plant of its MJCF file
        (physics_model.give_back), by the owner of a plant nobody else holds, its run over
        (twin.scenario.assembly.execute). The plant is unusable after: its model and data go."""
        key, model, data = self._key, self.model, self.data
        for name in ("model", "data", "boom", "_site_xpos", "_warning_numbers", "_advance",
                     "_acceleration"):
            self.__dict__.pop(name, None)
        physics_model.give_back(key, model, data)

    def set_coefficients(self, circuit: Any, mechanics: Any) -> None:
        """Run on with these coefficients (the thermal node's, at the oil's temperature)."""
        self.circuit, self.mechanics = circuit, mechanics
        self.model.dof_damping[self._dof] = mechanics.damping

    def _has(self, kind: Any, name: str) -> bool:
        return int(mujoco.mj_name2id(self.model, kind, name)) >= 0

    def _limit_sensor(self) -> int:
        """sensordata address of the slide's jointlimitfrc sensor, or -1."""
        m = self.model
        for i in range(m.nsensor):
            if (int(m.sensor_type[i]) == int(mujoco.mjtSensor.mjSENS_JOINTLIMITFRC)
                    and int(m.sensor_objid[i]) == m.joint("slide").id):
                return int(m.sensor_adr[i])
        return -1

    def _site_id(self, name: str) -> int:
        return int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name))

    def _configure_model(self) -> None:
        """Write the parameters into the compiled model: dt, the slide's damping, spring and
        stroke; for model/ddh.xml the moving mass, for a mechanism its payload's mass."""
        m, cyl = self.model, self.params.cylinder
        m.opt.timestep = self.dt
        if not (m.geom_contype.any() or m.geom_conaffinity.any()):
            # no geom can collide (all visual): skip collision detection, 15 % of mj_step
            m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        # (island discovery stays on: off, the boom's step is 4.1 -> 3.5 us, but with the parked
        # payload a second island and the solver's rounding moves x by 1e-11 m from 0.08 s)
        for kind, name in ((mujoco.mjtObj.mjOBJ_JOINT, "slide"),
                           (mujoco.mjtObj.mjOBJ_ACTUATOR, "hydraulic_force"),
                           (mujoco.mjtObj.mjOBJ_ACTUATOR, "load_force")):
            if int(mujoco.mj_name2id(m, kind, name)) < 0:
                raise ConfigError(f"mjcf: the model has no {name!r}; allowed: a model whose "
                                  "cylinder is the slide joint 'slide' with the force actuators"
                                  " 'hydraulic_force' and 'load_force'")
        joint = m.joint("slide")
        self._dof = int(joint.dofadr[0])
        self._qpos_adr = int(joint.qposadr[0])
        if self.general:
            self.moving_mass_kg = cyl.mass_kg        # (unused: x'' comes from MuJoCo)
            m.eq_solref[:] = (2.0 * self.dt, 1.0)    # the loop closed as hard as dt allows
            pay = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "payload"))
            if pay >= 0:
                kg = self.params.mechanism.payload_kg
                m.body_inertia[pay] *= kg / m.body_mass[pay]
                m.body_mass[pay] = kg
        else:
            moving = physics_model.moved_bodies(m, joint.id)
            total = float(sum(m.body_mass[i] for i in moving))
            scale = cyl.mass_kg / total
            for i in moving:
                m.body_mass[i] *= scale
                m.body_inertia[i] *= scale
            self.moving_mass_kg = float(sum(m.body_mass[i] for i in moving))
        m.dof_damping[self._dof] = cyl.damping_N_s_per_m
        # Seal friction: MuJoCo's frictionloss is the dry friction, an implicit constraint that
        # sticks; made nearly hard (impedance 0.99999, time constant 2 dt) so a held force below
        # break-away creeps by about F * 1e-10 m/(N*s). The Stribeck part is its level, set from
        # v at every step (plant_step): F_c + (F_s - F_c) exp(-(v/v_s)^2).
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

    def reset(self, x0: float = 0.0, load0: float = 0.0, n0: float = 0.0,
              p_b0: float | None = None, p_a0: float | None = None) -> None:
        """Start at rest at x0 (the oil at its start temperature), by default with the pressures
        balancing load0 (and the spring, or the mechanism's weight) and every valve shut: p_B at
        ``p_b0`` (default: the low side's pressure, or the nearest at which p_A too keeps its
        valves shut, hydraulics.rest_pressures), p_A at ``p_a0`` (default: (F + p_B A_B) / A_A)."""
        cyl = self.params.cylinder
        x0 = check_value("x0", x0, 0.0, cyl.stroke_m, False, False, "m")
        load0 = check_value("load0", load0, -math.inf, math.inf, True, True, "N")
        n0 = check_value("n0", n0, -math.inf, math.inf, True, True, "rev/s")
        if p_b0 is not None:
            p_b0 = check_value("p_b0", p_b0, -math.inf, math.inf, True, True, "Pa")
        if p_a0 is not None:
            p_a0 = check_value("p_a0", p_a0, -math.inf, math.inf, True, True, "Pa")
        if self.thermal is not None:                  # the oil at its start temperature
            self.thermal.reset()
            self.set_coefficients(*self.thermal.coefficients()[:2])
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._qpos_adr] = x0
        if self.boom is not None:
            self.boom.pose(x0)
        mujoco.mj_forward(self.model, self.data)
        c, st = self.circuit, self.state
        st[:] = 0.0
        st[S_X] = x0
        p_low = self.low_side_pressure_Pa()
        force = self.force_at_rest_N(x0, load0)
        if c.valve:                  # the supply running, the spool centred
            p_a0, p_b0, st[S_PS] = valve_drive.at_rest(c, force, p_b0, p_a0)
            n0 = c.n_supply
        elif p_b0 is None and p_a0 is None:
            p_a0, p_b0 = hydraulics.rest_pressures(c, force, p_low)
        elif p_b0 is None:
            p_b0 = p_low
        if p_a0 is None:
            p_a0 = (force + p_b0 * c.area_b) / c.area_a
        st[S_PA], st[S_PB] = p_a0, p_b0
        if c.air:                       # the oil contents [m^3 at p0] are the chamber states
            for name, p0 in (("p_a0", float(st[S_PA])), ("p_b0", float(st[S_PB]))):
                if p0 < c.p_vapour:
                    raise ConfigError(f"{name}: got {p0:g} Pa below fluid.vapour_pressure_Pa "
                                      f"{c.p_vapour:g} Pa; allowed: at or above it")
            st[S_SA] = self._volume_a(x0) / hydraulics.specific_volume(c, float(st[S_PA]))
            st[S_SB] = self._volume_b(x0) / hydraulics.specific_volume(c, float(st[S_PB]))
        st[S_GAS] = self.params.accumulator.initial_gas_volume_m3
        st[S_PACC] = hydraulics.accumulator_pressure(c, float(st[S_GAS]))
        st[S_N] = n0
        if self._friction:
            self.model.dof_frictionloss[self._dof] = self.params.cylinder.friction_N(0.0)
        # Preload the speed-loop integrator so the drive already holds the pumps' torque.
        t_p = (valve_drive.pump_torque_Nm if c.valve else hydraulics.pump_torque_Nm)(
            c, float(st[S_PA]), float(st[S_PB]), float(st[S_PS] if c.valve else st[S_PACC]))
        dr = self.drive
        st[S_Z] = 0.0 if dr.ideal else t_p / (motor.TWO_PI * dr.ki)
        self._stored0 = self.stored()
        self._t0 = float(self.data.time)

    # -- energy (twin/physics/energy.py) -----------------------------------------------------------
    def stored(self) -> energy.Stored:
        """The energies the state holds now [J] (twin.physics.energy.Stored)."""
        st, c, dr = self.state, self.circuit, self.drive
        v, x = float(st[S_V]), float(st[S_X])
        w = motor.TWO_PI * float(st[S_N])
        mech = 0.0
        if self.general:          # MuJoCo's kinetic + potential energy of the mechanism now
            m, d = self.model, self.data
            mujoco.mj_forward(m, d)
            mujoco.mj_energyPos(m, d)
            mujoco.mj_energyVel(m, d)
            mech = float(d.energy[0] + d.energy[1])
        gas = (energy.gas_energy_J(c.acc_p0, c.acc_v0, c.acc_kappa, float(st[S_GAS]))
               if c.acc_dynamic else 0.0)
        return energy.Stored(
            shaft=0.0 if dr.ideal else 0.5 * dr.inertia * w * w,
            moving_mass=0.0 if self.general else 0.5 * self.moving_mass_kg * v * v,
            spring=0.0 if self.general else 0.5 * self.mechanics.spring * x * x,
            gas=gas, mechanism=mech)

    def energy_coefficients(self) -> dict[str, Any]:
        """What :func:`twin.physics.energy.stored_at` needs to find the stored energies of a
        recorded row (a result's ``meta["energy_coefficients"]``)."""
        c, dr = self.circuit, self.drive
        return {"inertia": 0.0 if dr.ideal else dr.inertia, "mass": self.moving_mass_kg,
                "spring": self.mechanics.spring, "acc_dynamic": c.acc_dynamic,
                "acc_p0": c.acc_p0, "acc_v0": c.acc_v0, "acc_kappa": c.acc_kappa,
                "general": self.general}

    def energy_balance(self) -> energy.Balance:
        """Energy per component since the last :meth:`reset` (twin.physics.energy.Balance)."""
        n = len(energy.ENERGY_CHANNELS)
        return energy.balance(self.state[S_E0:S_E0 + n], np.zeros(n), self.stored(),
                              self._stored0, float(self.data.time) - self._t0,
                              self.circuit.acc_dynamic, self.general)

    def low_side_pressure_Pa(self) -> float:
        """The circuit's low side at the start: the accumulator's, or the tank (open, valve)."""
        return float(self.circuit.acc_p_fixed if self.params.circuit.topology != "closed"
                     else self.params.accumulator.initial_pressure_Pa)

    def force_at_rest_N(self, x0: float, load0: float) -> float:
        """The piston force that holds the plant at rest at x0 under load0 (a mechanism's weight
        through its linkage, at the pose :meth:`reset` set)."""
        return (self.holding_force_N(load0) if self.general
                else load0 + self.params.cylinder.spring_N_per_m * x0)

    def drive_info(self) -> dict[str, Any]:
        """The drive that runs, as a result reports it (twin.physics.motor.info)."""
        return motor.info(self.drive, self.circuit.valve)

    def mechanism_info(self) -> dict[str, Any] | None:
        """The mechanism a result's scene is drawn with: None for the slide; for the boom its
        model and payload (mass, and the pick angle at which it waits on its stand)."""
        mech = self.params.mechanism
        return None if self.boom is None else {
            "model": "boom", "payload_kg": mech.payload_kg if self.boom.has_payload else 0.0,
            "pick_angle_deg": mech.pick_angle_deg, "attached_at_start": mech.attach_s == 0.0}

    # -- the mechanism (twin.physics.boom.Boom) ----------------------------------------------------
    def events(self) -> list[tuple[float, str]]:
        """The mechanism's scheduled events: (time [s], "attach" | "release")."""
        return [] if self.boom is None else self.boom.events()

    def event(self, kind: str) -> None:
        """Carry out a scheduled event of the mechanism now."""
        assert self.boom is not None
        self.boom.event(kind)

    def holding_force_N(self, load: float = 0.0) -> float:
        """The hydraulic force [N] that holds the mechanism at rest now under ``load``: the
        boom's by virtual work (twin.physics.boom.Boom), else the force at which the slide's
        acceleration, affine in it, is zero (two forward evaluations)."""
        m, d = self.model, self.data
        if self.boom is not None:
            return self.boom.holding_force_N(float(d.qpos[self._qpos_adr]), load)
        d.qvel[:] = 0.0
        d.ctrl[self._act_load] = load
        acc = []
        for f in (0.0, 1e4):
            d.ctrl[self._act_hydraulic] = f
            mujoco.mj_forward(m, d)
            acc.append(float(d.qacc[self._dof]))
        d.ctrl[:] = 0.0
        return -acc[0] * 1e4 / (acc[1] - acc[0])

    def _volume_a(self, x: float) -> float:
        return self.circuit.v0_a + self.circuit.area_a * x

    def _volume_b(self, x: float) -> float:
        c = self.circuit
        return c.v0_b + c.area_b * (c.stroke - x)

    # -- the hot path: twin.physics.coupling.advance; these are for one step at a time from Python -
    def step(self, n_cmd: float, load: float) -> tuple[float, ...]:
        """Advance one physics step under the command n_cmd [rev/s] and the load F(t_k) [N];
        the row of PLANT_CHANNELS for t_k."""
        self._one_load[0] = load
        if self._advance(*self.hot_args(), n_cmd, self._one_load, self._no_ref, 0, 1, 0,
                         self._row, self._one_step, self._one_out, 0, 1, REC_PLANT_NO_REF) < 1:
            raise self.divergence()
        return tuple(self._row.tolist())

    def advance(self, n_cmd: float, load: Any, n_steps: int = 1) -> np.ndarray:
        """Hold the command n_cmd [rev/s] for ``n_steps`` physics steps under ``load`` [N] (one
        value, or one per step) in one compiled call: the step-by-step use from Python (an
        environment loop calling the plant every control period). Returns the rows of
        PLANT_CHANNELS, shape (n_steps, len(PLANT_CHANNELS)); raises DivergenceError."""
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
            raise ConfigError(f"n_steps: got {n_steps!r}; allowed: an integer >= 1")
        loads = np.asarray(load, dtype=float)
        if loads.ndim == 0:
            loads = np.full(n_steps, float(loads))
        elif loads.shape != (n_steps,) or not np.isfinite(loads).all():
            raise ConfigError(f"load: got shape {loads.shape}; allowed: one finite number or "
                              f"{n_steps} of them (one per physics step)")
        loads = np.ascontiguousarray(loads)
        out = np.empty((n_steps, REC_PLANT_NO_REF + N_PLANT))
        steps = np.empty((n_steps, len(STEP_CHANNELS)))
        yd = np.full(n_steps, math.nan)
        done = self._advance(*self.hot_args(), float(n_cmd), loads, yd, 0, n_steps, 0,
                             self._row, steps, out, 0, 1, REC_PLANT_NO_REF)
        if done < n_steps:
            raise self.divergence()
        return out[:, REC_PLANT_NO_REF:]

    def divergence(self) -> DivergenceError:
        """The error for the step :func:`advance` rejected (its values are in the state)."""
        st = self.state
        return DivergenceError(float(self.data.time), f"p_A = {st[S_BAD_PA]:.4g} Pa, p_B = "
                               f"{st[S_BAD_PB]:.4g} Pa, v = {st[S_BAD_V]:.4g} m/s")

    # -- observers ------------------------------------------------------------------------------
    def outputs(self, load: float) -> tuple[float, float, float, float, float]:
        """(x [m], v [m/s], x'' [m/s^2], p_A [Pa], p_B [Pa]) now, x'' with the load ``load``
        acting now [N]: what an ideal sensor reads."""
        st = self.state
        a = self._acceleration(self.mechanics, self.data.ctrl, self.data.qacc, st, load)
        return float(st[S_X]), float(st[S_V]), float(a), float(st[S_PA]), float(st[S_PB])

    @property
    def pressures(self) -> tuple[float, float, float]:
        """(p_A, p_B, p_acc) [Pa] now."""
        return float(self.state[S_PA]), float(self.state[S_PB]), float(self.state[S_PACC])

    @property
    def oil_content_m3(self) -> tuple[float, float]:
        """Oil in chambers A and B as the volume it fills at fluid.air_reference_pressure_Pa
        [m^3] (its mass over the density there): the chambers' states in the entrained-air
        model; V / v(p) from the pressures in the linear model."""
        c, st, x = self.circuit, self.state, float(self.state[S_X])
        if c.air:
            return float(st[S_SA]), float(st[S_SB])
        return (self._volume_a(x) * math.exp((st[S_PA] - c.air_p0) / c.beta),
                self._volume_b(x) * math.exp((st[S_PB] - c.air_p0) / c.beta))

    @property
    def circuit_state(self) -> tuple[float, float, float, float, float]:
        """(p_A [Pa], p_B [Pa], accumulator gas volume [m^3], n [rev/s], speed-loop integral)."""
        return tuple(float(self.state[i]) for i in (S_PA, S_PB, S_GAS, S_N, S_Z))  # type: ignore

    def mujoco_warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters that are not zero (instabilities are not raised by MuJoCo)."""
        numbers = self._warning_numbers          # a live view of MjData.warning[:].number
        return {name: int(numbers[w]) for name, w in _WARNINGS if numbers[w]}
