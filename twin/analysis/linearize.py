"""The twin linearised as it runs: a discrete-time state-space model of one physics step, by
central differences of the compiled plant step itself (MuJoCo's ``mj_step`` and the circuit's
``twin.physics.hydraulics.step`` included), so there is no second hand-written model.

At an operating point at rest (position x_0, load F_0, both chambers VALVE_MARGIN_PA above the
low-pressure side so every valve is shut and off its kink, ``Plant.reset``), the
step s_{k+1} = Phi(s_k, u_k) is differentiated (with leakage the point is not an equilibrium:
the pressures settle slowly, and that drift, kept in ``Linear.drift``, is the model's affine
part, which no frequency response sees):

    A = dPhi/ds,  B = dPhi/du,   s = (dq, q', p_A, p_B [, V_gas] [, n] [, z]),  u = n_cmd [rev/s]

(the valve drive, twin/physics/valve_drive.py: s adds the supply pressure and the spool's
position and velocity, and u is the spool command [-1, 1]; its rest point holds the spool at
the trimmed command)

with dq MuJoCo's position tangent (``mj_differentiatePos``: either mechanism), q' its velocities,
the chamber pressures (with the entrained-air fluid the oil contents follow the pressure as at
``reset``), the accumulator gas volume when it is dynamic, and the drive's speed and speed-loop
integral when it has them. Outputs y = C s: the cylinder position x, velocity, p_A, p_B and the
load pressure p_L = p_A - (A_B/A_A) p_B.

The response at a frequency f is H(e^{j 2 pi f dt}) = C (zI - A)^-1 B (:func:`frequency_response`);
the modes are the eigenvalues z_i mapped to s_i = ln(z_i)/dt (:func:`modes`): the hydraulic
natural frequency and damping against position come from the oscillating pair. The module needs
numpy only; :func:`to_control` gives the ``control`` package's ``ss`` (optional extra
``control``) for margins and Bode plots.

Limits: the operating point is at rest with the command 0, off the end stops. Dry seal friction
(full fidelity) sticks at rest, so there the model is the piston held by friction; set
``plant.cylinder.coulomb_friction_N = 0`` and ``breakaway_friction_N = 0`` for the sliding
dynamics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from twin.core.errors import ConfigError
from twin.physics import hydraulics
from twin.physics.coupling import (
    PLANT_CHANNELS,
    S_GAS,
    S_N,
    S_PA,
    S_PACC,
    S_PB,
    S_PS,
    S_SA,
    S_SB,
    S_V,
    S_VV,
    S_X,
    S_XV,
    S_Z,
)
from twin.physics.plant import Plant

#: How far above the low-pressure side (accumulator or tank) both chambers sit at the operating
#: point: a check valve's opening is a kink, and a central difference across it is no derivative.
VALVE_MARGIN_PA = 2e5

#: A valve passing more than this is open (0.006 L/min, as the recorder's events say).
OPEN_FLOW_M3_PER_S = 1e-7
ROW_INDEX = {name: i for i, name in enumerate(PLANT_CHANNELS)}
VALVES = (("q_check_a", "check valve A"), ("q_check_b", "check valve B"),
          ("q_relief_a", "relief valve A"), ("q_relief_b", "relief valve B"))

#: The outputs of the model, in the rows of C (x_spool: the valve drive's; 0 in a DDH).
OUTPUTS = ("x", "v", "p_a", "p_b", "p_l", "x_spool")


@dataclass(frozen=True)
class Linear:
    """x_{k+1} = A x_k + B u_k, y_k = C x_k (u = n_cmd [rev/s]; SI outputs, OUTPUTS order)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    dt: float
    states: tuple[str, ...]
    x0_m: float
    load_N: float
    drift: np.ndarray        # d(state)/dt at the operating point with u = 0 (leakage settling)
    scales: np.ndarray       # the states' typical sizes (the differences' steps are 1e-6 of them)
    point: Trim              # the operating point (u = point.n_cmd + the model's input)

    def output(self, name: str) -> int:
        if name not in OUTPUTS:
            raise ConfigError(f"output: got {name!r}; allowed: {', '.join(OUTPUTS)}")
        return OUTPUTS.index(name)


class Stepper:
    """Sets a plant to operating point + a state deviation, steps once, reads the deviation."""

    def __init__(self, plant: Plant, load_N: float, u0: float) -> None:
        self.plant, self.load, self.u0 = plant, load_N, u0
        m, d = plant.model, plant.data
        self.spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.saved = np.zeros(mujoco.mj_stateSize(m, self.spec))
        mujoco.mj_getState(m, d, self.saved, self.spec)
        self.state0 = plant.state.copy()
        self.qpos0 = d.qpos.copy()
        c, dr = plant.circuit, plant.drive
        extra = [("p_a", S_PA), ("p_b", S_PB)]
        if c.acc_dynamic:
            extra.append(("gas_volume", S_GAS))
        if c.valve:
            extra += [("p_supply", S_PS), ("x_spool", S_XV), ("v_spool", S_VV)]
        if not dr.ideal or dr.limited:
            extra.append(("n", S_N))
        if not dr.ideal:
            extra.append(("z", S_Z))
        self.extra = extra
        nv = m.nv
        self.names = tuple([f"dq{i}" for i in range(nv)] + [f"qvel{i}" for i in range(nv)]
                           + [name for name, _ in extra])
        self.nv = nv

    def restore(self, ds: np.ndarray) -> None:
        p, m, d = self.plant, self.plant.model, self.plant.data
        mujoco.mj_setState(m, d, self.saved, self.spec)
        nv = self.nv
        qpos = self.qpos0.copy()
        mujoco.mj_integratePos(m, qpos, ds[:nv], 1.0)
        d.qpos[:] = qpos
        d.qvel[:] = ds[nv:2 * nv]
        st = p.state
        st[:] = self.state0
        for j, (_, i) in enumerate(self.extra):
            st[i] += ds[2 * nv + j]
        c = p.circuit
        slide = p.model.joint("slide")
        st[S_X] = float(d.qpos[int(slide.qposadr[0])])
        st[S_V] = float(d.qvel[int(slide.dofadr[0])])
        if c.acc_dynamic:
            st[S_PACC] = hydraulics.accumulator_pressure(c, float(st[S_GAS]))
        if c.air:
            x = float(st[S_X])
            cyl = p.params.cylinder
            st[S_SA] = cyl.volume_a_m3(x) / hydraulics.specific_volume(c, float(st[S_PA]))
            st[S_SB] = cyl.volume_b_m3(x) / hydraulics.specific_volume(c, float(st[S_PB]))
        mujoco.mj_forward(m, d)

    def step(self, ds: np.ndarray, u: float) -> np.ndarray:
        """The deviation one physics step later."""
        self.restore(ds)
        p, m, d = self.plant, self.plant.model, self.plant.data
        p.step(self.u0 + u, self.load)
        nv = self.nv
        out = np.zeros(len(self.names))
        mujoco.mj_differentiatePos(m, out[:nv], 1.0, self.qpos0, d.qpos)
        out[nv:2 * nv] = d.qvel
        for j, (_, i) in enumerate(self.extra):
            out[2 * nv + j] = p.state[i] - self.state0[i]
        return out


def state_scales(stepper: Stepper) -> np.ndarray:
    """The central-difference step of each state: 1e-6 of its typical size."""
    sizes = {"p_a": 1e7, "p_b": 1e7, "gas_volume": 1e-3, "n": 50.0, "z": 1.0,
             "p_supply": 1e7, "x_spool": 1.0, "v_spool": 1e3}
    nv = stepper.nv
    scales: np.ndarray = 1e-6 * np.array([0.4] * nv + [0.1] * nv
                                         + [sizes[name] for name, _ in stepper.extra])
    return scales


def operating_pressures(plant: Plant, x0_m: float, load_N: float) -> tuple[float, float]:
    """(p_A, p_B) [Pa] at rest at x0_m under load_N with both chambers at least
    VALVE_MARGIN_PA above the low-pressure side (the plant is left reset at x0_m)."""
    plant.reset(x0_m, load_N)                       # poses a mechanism at x0 first
    c = plant.circuit
    if c.valve:                      # the valve drive's rest: the chambers between P and T
        return float(plant.state[S_PA]), float(plant.state[S_PB])
    p_low = plant.low_side_pressure_Pa()
    force = plant.force_at_rest_N(x0_m, load_N)
    p_b = p_low + VALVE_MARGIN_PA                   # both chambers clear of their check valves
    p_a = (force + p_b * c.area_b) / c.area_a
    if p_a < p_low + VALVE_MARGIN_PA:
        p_a = p_low + VALVE_MARGIN_PA
        p_b = (p_a * c.area_a - force) / c.area_b
    return p_a, p_b


@dataclass(frozen=True)
class Trim:
    """An operating point: the chamber pressures [Pa] and the speed command [rev/s] that hold
    the piston at rest (the pumps turning just enough to make up their leakage)."""

    p_a: float
    p_b: float
    n_cmd: float
    residual: float          # the largest remaining |dp/dt| [Pa/s]
    valves_open: tuple[str, ...] = ()    # valves passing flow there (a kink: see report)


def trim(plant: Plant, x0_m: float, load_N: float = 0.0) -> Trim:
    """The rest point at x0_m under load_N: Newton's method on (p_A, p_B, n) until one physics
    step changes neither pressure nor the piston's velocity (from :func:`operating_pressures`,
    the drive at speed n with its speed loop preloaded, as ``Plant.reset`` does). Without
    leakage that is n = 0 and the starting pressures."""
    p_a, p_b = operating_pressures(plant, x0_m, load_N)
    slide = plant.model.joint("slide")
    dof = int(slide.dofadr[0])
    valve = plant.circuit.valve          # also the supply pressure, the spool at the command
    scale = np.array([1e5, 1e5, 1e-2] + ([1e5] if valve else []))

    def start(z: np.ndarray) -> None:
        plant.reset(x0_m, load_N, float(z[2]), p_a0=float(z[0]), p_b0=float(z[1]))
        if valve:
            plant.state[S_PS], plant.state[S_XV] = z[3], z[2]

    def residual(z: np.ndarray) -> np.ndarray:
        start(z)
        plant.step(float(z[2]), load_N)
        st = plant.state
        r = [(st[S_PA] - z[0]) / plant.dt, (st[S_PB] - z[1]) / plant.dt,
             float(plant.data.qvel[dof]) / plant.dt * 1e5]
        return np.array(r + ([(st[S_PS] - z[3]) / plant.dt] if valve else []))

    z = np.array([p_a, p_b, 0.0] + ([float(plant.state[S_PS])] if valve else []))
    r = residual(z)
    for _ in range(20):
        if np.max(np.abs(r)) < 1.0:
            break
        jac = np.column_stack([(residual(z + dz) - residual(z - dz)) / (2.0 * dz[j])
                               for j, dz in enumerate(np.diag(scale * 1e-3))])
        z = z - np.linalg.lstsq(jac, r, rcond=None)[0]
        r = residual(z)
    start(z)
    row = plant.step(float(z[2]), load_N)
    open_ = tuple(label for name, label in VALVES
                  if abs(row[ROW_INDEX[name]]) > OPEN_FLOW_M3_PER_S)
    start(z)
    return Trim(float(z[0]), float(z[1]), float(z[2]), float(np.max(np.abs(r[:2]))), open_)


def linearize(plant: Plant, x0_m: float, load_N: float = 0.0) -> Linear:
    """The plant linearised at rest at x0_m under load_N (module doc). The plant is reset to the
    operating point and left there."""
    stroke = plant.params.cylinder.stroke_m
    if not 0.0 < x0_m < stroke:
        raise ConfigError(f"--at: x = {x0_m:g} m; allowed: off the end stops, 0 < x < "
                          f"{stroke:g} m")
    op = trim(plant, x0_m, load_N)                  # leaves the plant at the point
    stepper = Stepper(plant, load_N, op.n_cmd)
    n = len(stepper.names)
    h = state_scales(stepper)
    zero = np.zeros(n)
    drift = stepper.step(zero, 0.0)                 # the affine part: leakage settling
    A = np.zeros((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h[j]
        A[:, j] = (stepper.step(e, 0.0) - stepper.step(-e, 0.0)) / (2.0 * h[j])
    du = 1e-4
    B = ((stepper.step(zero, du) - stepper.step(zero, -du)) / (2.0 * du)).reshape(n, 1)
    stepper.restore(zero)
    C = np.zeros((len(OUTPUTS), n))
    slide = plant.model.joint("slide")
    dof = int(slide.dofadr[0])
    nv = stepper.nv
    C[0, dof] = 1.0
    C[1, nv + dof] = 1.0
    ia = 2 * nv + [k for k, _ in stepper.extra].index("p_a")
    ib = 2 * nv + [k for k, _ in stepper.extra].index("p_b")
    C[2, ia] = 1.0
    C[3, ib] = 1.0
    C[4, ia], C[4, ib] = 1.0, -plant.circuit.area_b / plant.circuit.area_a
    if plant.circuit.valve:
        C[5, 2 * nv + [k for k, _ in stepper.extra].index("x_spool")] = 1.0
    return Linear(A, B, C, plant.dt, stepper.names, x0_m, load_N, drift / plant.dt, h / 1e-6,
                  op)


def frequency_response(lin: Linear, freqs_Hz: Any, output: str = "x") -> np.ndarray:
    """H(e^{j 2 pi f dt}) from n_cmd [rev/s] to the output (SI units per rev/s), per frequency."""
    c = lin.C[lin.output(output)]
    n = lin.A.shape[0]
    out = np.empty(len(freqs_Hz), dtype=complex)
    for i, f in enumerate(np.asarray(freqs_Hz, dtype=float)):
        z = np.exp(2j * math.pi * f * lin.dt)
        out[i] = c @ np.linalg.solve(z * np.eye(n) - lin.A, lin.B[:, 0])
    return out


@dataclass(frozen=True)
class Mode:
    frequency_Hz: float      # undamped natural frequency |s| / 2 pi
    damping: float           # -Re(s) / |s|


def modes(lin: Linear) -> list[Mode]:
    """The oscillating modes (complex pairs, counted once), slowest first: s = ln(z) / dt."""
    out = []
    for z in np.linalg.eigvals(lin.A):
        if abs(z) < 1e-12 or z.imag <= 1e-12:
            continue
        s = np.log(z) / lin.dt
        out.append(Mode(float(abs(s)) / (2.0 * math.pi), float(-s.real / abs(s))))
    return sorted(out, key=lambda m: m.frequency_Hz)


def hydraulic_mode(lin: Linear) -> Mode:
    """The oscillating mode the cylinder's velocity takes part in most (the load mass on the
    oil springs of the two chambers), of the modes above 1 Hz: each eigenvector is scaled by
    the states' typical sizes and the slide velocity's share of it compared."""
    z_all, vecs = np.linalg.eig(lin.A)
    size = lin.scales
    vel = int(np.nonzero(lin.C[OUTPUTS.index("v")])[0][0])
    best: tuple[float, Mode] | None = None
    for z, vec in zip(z_all, vecs.T, strict=True):
        if abs(z) < 1e-12 or z.imag <= 1e-12:
            continue
        s = np.log(z) / lin.dt
        if abs(s) < 2.0 * math.pi:
            continue
        w = np.abs(vec) / size
        share = float(w[vel] / np.linalg.norm(w))
        if best is None or share > best[0]:
            best = (share, Mode(float(abs(s)) / (2.0 * math.pi), float(-s.real / abs(s))))
    if best is None:
        raise ConfigError(f"--at: no oscillating mode at x = {lin.x0_m:g} m")
    return best[1]


def analytic_natural_frequency_Hz(plant: Plant, x0_m: float) -> float:
    """sqrt(beta / M (A_A^2 / V_A + A_B^2 / V_B)) / 2 pi (docs/model.md; the slide, linear
    fluid, the moving mass M of the plant)."""
    cyl, beta = plant.params.cylinder, plant.params.fluid.bulk_modulus_Pa
    k = beta * (cyl.area_a_m2 ** 2 / cyl.volume_a_m3(x0_m)
                + cyl.area_b_m2 ** 2 / cyl.volume_b_m3(x0_m))
    return math.sqrt(k / plant.moving_mass_kg) / (2.0 * math.pi)


def to_control(lin: Linear, output: str = "x") -> Any:
    """The model as a ``control.ss`` (discrete, dt), one output: needs the extra ``control``."""
    try:
        import control
    except ImportError:
        raise ConfigError("frequency analysis: needs python-control; allowed after "
                          "pip install 'ddh-twin[control]'") from None
    i = lin.output(output)
    return control.ss(lin.A, lin.B, lin.C[i:i + 1], np.zeros((1, 1)), lin.dt)
