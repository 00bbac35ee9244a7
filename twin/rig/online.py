"""Online estimation beside a running drive (issue 34, item 3): the state and the pumps' leakage
by an extended Kalman filter built on the twin's own compiled step, and an alarm when the
leakage passes a stated multiple of its calibrated value.

**State.** s = (x, v, p_A, p_B[, V_gas][, n, z], theta_A, theta_B): the slide's position and
velocity, the chamber pressures, the accumulator's gas volume (when it is dynamic), the drive's
speed and speed-loop integral (the PI drive), and the logarithms of the two pumps' leakage
multipliers, c_x = c_x,0 exp(theta_x) (c_x,0 the plant's calibrated coefficient, so theta = 0 is
"as calibrated" and the multiple is exp(theta), always positive).

**Prediction.** Over a sample interval the state advances by the plant's physics steps under
the held command (twin/rig/stream.py's convention): s_k+1 = f(s_k), the twin's own
``Plant.advance`` (MuJoCo's step and the circuit's, nothing written twice); theta is a random
walk. The Jacobian F = df/ds is taken by forward differences of that same step (one advance per
state, steps of 1e-6 of each state's size), every ``jacobian_every`` samples (the covariance
propagated with the last one between); P_k+1 = F P F^T + Q dt.

**Update.** The measured channels of the sample (any of x, p_A, p_B, v, n) with their noise
R: the standard EKF update, Joseph form. The estimate of a leakage multiple is exp(theta) with
its 95 % band exp(theta +- 1.96 sigma).

**Alarm.** When the lower end of a multiple's band stays above ``alarm_multiple`` for
``alarm_hold_s`` (the event then says which pump, the time and the estimate), once per pump;
a lower bound, not the estimate, so noise alone does not raise it.

Limits: the slide (model/ddh.xml), the linear fluid, no seal friction (its stick is not
differentiable); the DDH circuit in full fidelity (the leakage is a coefficient of the pumps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from twin.core.errors import ConfigError
from twin.physics import hydraulics
from twin.physics.coupling import S_GAS, S_N, S_PA, S_PACC, S_PB, S_V, S_X, S_Z

#: Typical sizes of the states (for the difference steps and the start covariance).
SIZES = {"x": 0.4, "v": 0.1, "p_a": 1e7, "p_b": 1e7, "gas": 1e-3, "n": 50.0, "z": 1.0,
         "theta_a": 1.0, "theta_b": 1.0}
#: Default measurement noise (standard deviations, SI) of what a sample may measure.
NOISE = {"x": 1e-6, "v": 1e-3, "p_a": 2e4, "p_b": 2e4, "n": 0.05}


@dataclass(frozen=True)
class Settings:
    """The filter's tuning (module doc): the random walk of theta [1/sqrt(s)], the physical
    states' model error (relative to their sizes, per sqrt(s)), the start uncertainty of theta,
    the Jacobian's refresh, the alarm."""

    theta_walk: float = 0.05
    model_error: float = 1e-4
    theta0_sigma: float = 0.5
    jacobian_every: int = 10
    alarm_multiple: float = 2.0
    alarm_hold_s: float = 0.1
    noise: dict[str, float] = field(default_factory=lambda: dict(NOISE))


class Estimator:
    """The EKF of the module doc on a plant (``Plant``) of the slide."""

    def __init__(self, plant: Any, settings: Settings | None = None) -> None:
        self.plant, self.cfg = plant, settings or Settings()
        c = plant.circuit
        if plant.general or c.air or c.valve or plant.mechanics.friction:
            raise ConfigError("estimate: needs the slide with the linear fluid, the DDH "
                              "circuit and no seal friction; allowed: such a scenario")
        if c.c_pump_a <= 0.0 or c.c_pump_b <= 0.0:
            raise ConfigError("estimate: the pumps have no leakage to estimate (paper "
                              "fidelity); allowed: fidelity = 'full' or leakage coefficients")
        if not (self.cfg.alarm_multiple > 1.0 and self.cfg.jacobian_every >= 1):
            raise ConfigError(f"estimate: got alarm multiple {self.cfg.alarm_multiple!r}, "
                              f"jacobian_every {self.cfg.jacobian_every!r}; allowed: > 1, >= 1")
        self.c0 = c
        names = ["x", "v", "p_a", "p_b"] + (["gas"] if c.acc_dynamic else []) \
            + ([] if plant.drive.ideal else ["n", "z"]) + ["theta_a", "theta_b"]
        self.names = tuple(names)
        self.slots = {"x": S_X, "v": S_V, "p_a": S_PA, "p_b": S_PB, "gas": S_GAS, "n": S_N,
                      "z": S_Z}
        self.size = np.array([SIZES[n] for n in names])
        #: the plant's state slots of s's physical part, and the slide's MuJoCo addresses
        self._phys = np.array([self.slots[n] for n in names[:-2]], dtype=np.int64)
        slide = plant.model.joint("slide")
        self._qadr, self._vadr = int(slide.qposadr[0]), int(slide.dofadr[0])
        #: per set of measured channels: their indices in s, H and R (update's matrices)
        self._measure: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._q: dict[int, np.ndarray] = {}       # per sample interval: the diagonal Q dt
        self.spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.saved = np.zeros(mujoco.mj_stateSize(plant.model, self.spec))
        self.s = np.zeros(len(names))
        self.P = np.zeros((len(names), len(names)))
        self.F = np.eye(len(names))
        self.k = 0
        self.alarms: list[tuple[float, str, float]] = []
        self._above: dict[str, float] = {}

    # -- the state to and from the plant ------------------------------------------------------
    def _put(self, s: np.ndarray) -> None:
        p, st = self.plant, self.plant.state
        mujoco.mj_setState(p.model, p.data, self.saved, self.spec)
        st[:] = self._state0
        st[self._phys] = s[:-2]
        p.data.qpos[self._qadr] = s[0]
        p.data.qvel[self._vadr] = s[1]
        c = self.c0._replace(c_pump_a=self.c0.c_pump_a * math.exp(s[-2]),
                             c_pump_b=self.c0.c_pump_b * math.exp(s[-1]))
        if c.acc_dynamic:
            st[S_PACC] = hydraulics.accumulator_pressure(c, float(st[S_GAS]))
        p.set_coefficients(c, p.mechanics)

    def _get(self, theta: np.ndarray) -> np.ndarray:
        return np.concatenate((self.plant.state[self._phys], theta))

    def _save(self) -> None:
        p = self.plant
        mujoco.mj_getState(p.model, p.data, self.saved, self.spec)
        self._state0 = p.state.copy()

    def start(self, theta0: tuple[float, float] = (0.0, 0.0)) -> None:
        """Take the plant's present state (as ``Plant.reset`` left it) as the first estimate,
        with the leakage multiples exp(theta0) and the start covariance."""
        self._save()
        self.s = self._get(np.array(theta0, dtype=float))
        sig = 1e-3 * self.size
        sig[-2:] = self.cfg.theta0_sigma
        self.P = np.diag(sig * sig)
        self._put(self.s)

    # -- the filter --------------------------------------------------------------------------
    def _f(self, s: np.ndarray, cmd: float, load: float, n_steps: int) -> np.ndarray:
        self._put(s)
        self.plant.advance(cmd, load, n_steps)
        return self._get(s[-2:])

    def predict(self, cmd: float, load: float, n_steps: int) -> None:
        """The estimate and its covariance one sample interval (n_steps physics steps) on."""
        if n_steps < 1:
            return
        self._save()
        s1 = self._f(self.s, cmd, load, n_steps)
        if self.k % self.cfg.jacobian_every == 0:
            F = np.empty((len(self.s), len(self.s)))
            for j in range(len(self.s)):
                h = 1e-6 * self.size[j]
                e = self.s.copy()
                e[j] += h
                F[:, j] = (self._f(e, cmd, load, n_steps) - s1) / h
            self.F = F
        self.k += 1
        q = self._q.get(n_steps)
        if q is None:
            dt = n_steps * self.plant.dt
            diag = (self.cfg.model_error * self.size) ** 2 * dt
            diag[-2:] = self.cfg.theta_walk ** 2 * dt
            q = self._q[n_steps] = np.diag(diag)
        self.P = self.F @ self.P @ self.F.T + q
        self.s = s1
        self._put(self.s)
        self._save()

    def update(self, measured: dict[str, float], t: float) -> None:
        """Correct the estimate by a sample's measured channels (SI); check the alarm."""
        chans = tuple(ch for ch, v in measured.items()
                      if ch in self.names and ch in self.cfg.noise and math.isfinite(v))
        if chans:
            if chans not in self._measure:
                idx = np.array([self.names.index(ch) for ch in chans], dtype=np.int64)
                H = np.zeros((len(chans), len(self.s)))
                H[np.arange(len(chans)), idx] = 1.0
                R = np.diag([self.cfg.noise[ch] ** 2 for ch in chans])
                self._measure[chans] = (idx, H, R)
            idx, H, R = self._measure[chans]
            innov = np.array([measured[ch] for ch in chans], dtype=float) - self.s[idx]
            S = H @ self.P @ H.T + R
            K = np.linalg.solve(S, H @ self.P).T
            self.s = self.s + K @ innov
            ikh = np.eye(len(self.s)) - K @ H
            self.P = ikh @ self.P @ ikh.T + K @ R @ K.T
            self._put(self.s)
            self._save()
        for pump, i in (("A", -2), ("B", -1)):
            lo = math.exp(self.s[i] - 1.96 * math.sqrt(max(self.P[i, i], 0.0)))
            if lo > self.cfg.alarm_multiple:
                since = self._above.setdefault(pump, t)
                if t - since >= self.cfg.alarm_hold_s and pump not in {a[1] for a in
                                                                       self.alarms}:
                    self.alarms.append((t, pump, self.multiple(pump)[0]))
            else:
                self._above.pop(pump, None)

    def multiple(self, pump: str) -> tuple[float, float, float]:
        """(estimate, 95 % low, 95 % high) of a pump's leakage multiple exp(theta)."""
        i = -2 if pump == "A" else -1
        sd = math.sqrt(max(self.P[i, i], 0.0))
        return (math.exp(self.s[i]), math.exp(self.s[i] - 1.96 * sd),
                math.exp(self.s[i] + 1.96 * sd))

    def value(self, name: str) -> float:
        return float(self.s[self.names.index(name)])


def drifting_log(scn: Any, t: Any, n_cmd: Any, multiple_a: Any, multiple_b: Any = None,
                 load_N: float = 0.0, noise: dict[str, float] | None = None,
                 seed: int = 0, hold_m: float | None = None, kp: float = 500.0) -> Any:
    """A log made by the twin whose pumps' leakage drifts: at each sample time t_k [s] pump A
    leaks ``multiple_a[k]`` times its calibrated coefficient (B ``multiple_b[k]``, default 1)
    over the interval to t_k+1, driven by the command n_cmd[k] [rev/s] held likewise (the
    stream's convention), under a constant load; x, p_A, p_B logged at t_k with Gaussian
    noise (``noise``, default :data:`NOISE`'s x, p_A, p_B), seeded. ``hold_m``: the machine
    holds that position as it runs, the command n_cmd[k] + kp (hold_m - x_k) [rev/s per m]
    from its true position (what it logs as n_cmd)."""
    from twin.rig.log import RigLog
    from twin.scenario import assembly
    t = np.asarray(t, dtype=float)
    ma = np.asarray(multiple_a, dtype=float)
    mb = np.ones(len(t)) if multiple_b is None else np.asarray(multiple_b, dtype=float)
    sd = noise if noise is not None else {k: NOISE[k] for k in ("x", "p_a", "p_b")}
    plant = assembly.build(scn, controller=False).plant
    c0 = plant.circuit
    plant.reset(x0=scn.x0_m or 0.0, load0=load_N)
    rng = np.random.default_rng(seed)
    clean = {ch: np.empty(len(t)) for ch in sd}
    cmd = np.array(n_cmd, dtype=float)
    for k in range(len(t)):
        x, _, _, p_a, p_b = plant.outputs(load_N)
        for ch, v in (("x", x), ("p_a", p_a), ("p_b", p_b)):
            if ch in clean:
                clean[ch][k] = v
        if hold_m is not None:
            cmd[k] += kp * (hold_m - x)
        if k + 1 < len(t):
            plant.set_coefficients(c0._replace(c_pump_a=c0.c_pump_a * ma[k],
                                               c_pump_b=c0.c_pump_b * mb[k]), plant.mechanics)
            plant.advance(float(cmd[k]), load_N, int(round((t[k + 1] - t[k]) / plant.dt)))
    channels = {"n_cmd": cmd, "load": np.full(len(t), load_N)}
    channels.update({ch: v + rng.normal(0.0, sd[ch], len(t)) for ch, v in clean.items()})
    return RigLog("drifting leakage", t, channels)
