"""N environments of one scenario stepped together (extra ``gym``): ``VectorDDHEnv``, a
``gymnasium.vector.VectorEnv`` whose step runs each plant's physics, observation (the sensor
model's law, its noise drawn ahead as the compiled runner draws it) and tracking reward in one
compiled call whose loop over the plants runs on numba's threads (``workers``), without the
GIL; MuJoCo's warnings, termination and autoreset (gymnasium's NEXT_STEP) in Python. A
scenario with scheduled events (the boom's pick and release) is refused: step it with DDHEnv.
Each environment gives exactly what a lone :class:`twin.interfaces.gym.DDHEnv` of it gives for the
same actions (tested).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector.utils import batch_space
from numba import prange

from twin.core import jit
from twin.core.jit import njit, njit_parallel
from twin.interfaces.gym import OBSERVATION, DDHEnv, mean_square
from twin.physics.coupling import REC_PLANT, S_PA, S_PB, S_V, S_X, acceleration, advance
from twin.physics.sensing import sense


@njit_parallel
def batch_step(hots: Any, loads: Any, yds: Any, rows: Any, steps: Any, outs: Any, refs: Any,
               sps: Any, sss: Any, noises: Any, acts: Any, ks: Any, ms: Any, obs: Any,
               rewards: Any, dones: Any, n_max: float, ctrl_every: int, n_steps: int,
               sensed: bool, scale2: float, effort: float, i0: int, i1: int) -> None:
    """Plants i0..i1-1 one control period on (twin.interfaces.gym.DDHEnv.step, compiled): the
    command acts[i] * n_max held over ms[i] physics steps from ks[i]
    (twin.physics.coupling.advance), the steps done into dones[i], the reward into rewards[i], the
    next observation into obs[i]."""
    for i in prange(i0, i1):
        k0, m, a_i = ks[i], ms[i], acts[i]
        if m > 0:                          # (0: resetting this step, autoreset)
            _one(hots[i], loads[i], yds[i], rows[i], steps[i], outs[i], refs[i], sps[i],
                 sss[i], noises[i], a_i, k0, m, obs[i], rewards, dones, i, n_max,
                 ctrl_every, n_steps, sensed, scale2, effort)
        else:
            dones[i] = 0
            rewards[i] = 0.0


@njit
def _one(h: Any, load: Any, yd: Any, row: Any, st: Any, out: Any, ref: Any, sp: Any, ss: Any,
         noise: Any, a_i: float, k0: int, m: int, o: Any, rewards: Any, dones: Any, i: int,
         n_max: float, ctrl_every: int, n_steps: int, sensed: bool, scale2: float,
         effort: float) -> None:
    """Plant i of :func:`batch_step` (h: its Plant.hot_args)."""
    done = advance(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8], h[9], h[10], h[11],
                   h[12], a_i * n_max, load, yd, k0, m, 0, row, st, out, 0, ctrl_every,
                   REC_PLANT)
    dones[i] = done
    rewards[i] = (-mean_square(st, k0, k0 + done) / scale2 if done > 0 else 0.0) \
        - effort * a_i * a_i
    if done < m:
        return
    k = k0 + done
    kk = k if k < n_steps else n_steps - 1
    state = h[12]
    acc = acceleration(h[0], h[6], h[8], state, load[kk])
    x, v, p_a, p_b = state[S_X], state[S_V], state[S_PA], state[S_PB]
    if sensed:
        nz = noise[k // ctrl_every - 1]
        y = sense(sp, ss, nz[0], nz[1], nz[2], x, v, acc, p_a, p_b)
        o[0], o[1], o[2], o[3], o[4] = y[0], y[1], y[2], y[3], y[4]
    else:
        o[0], o[1], o[2], o[3], o[4] = x, v, acc, p_a, p_b
    j = k // ctrl_every
    if j >= ref.shape[0]:
        j = ref.shape[0] - 1
    o[5], o[6], o[7], o[8] = ref[j, 0], ref[j, 1], ref[j, 2], ref[j, 3]


class VectorDDHEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` copies of :class:`twin.interfaces.gym.DDHEnv` (same keyword arguments), stepped
    by :func:`batch_step` on ``workers`` of numba's threads (module doc)."""

    def __init__(self, num_envs: int, workers: int = 2, **kwargs: Any) -> None:
        self.envs = [DDHEnv(**kwargs) for _ in range(num_envs)]
        self.num_envs = num_envs
        first = self.envs[0]
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, num_envs)
        self.action_space = batch_space(first.action_space, num_envs)
        self.metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP}
        self.workers = max(1, min(workers, num_envs))
        self._obs = np.zeros((num_envs, len(OBSERVATION)))
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._entry: Any = None
        self._noise: list[np.ndarray] = [np.zeros((1, 3))] * num_envs

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        seeds = (seed if isinstance(seed, list) else
                 [None if seed is None else seed + i for i in range(self.num_envs)])
        for i, env in enumerate(self.envs):
            self._obs[i], _ = env.reset(seed=seeds[i], options=options)
            if env.events:
                from twin.core.errors import ConfigError
                raise ConfigError(f"VectorDDHEnv: scenario {env.scn.name} has scheduled events "
                                  "(a payload picked or set down); allowed: a scenario without "
                                  "(step such a mechanism with twin.interfaces.gym.DDHEnv)")
            self._prepare(i)
        self._autoreset[:] = False
        self._arrays()
        return self._obs.copy(), {}

    def _prepare(self, i: int) -> None:
        """After env i's reset: its sensor's noise for the rest of the episode, drawn now in
        the order the lone env draws it (the reset's observation took the first)."""
        env = self.envs[i]
        n_control = -(-env.n_steps // env.ctrl_every)
        self._noise[i] = (env.sensor.noise(n_control) if env.sensor is not None
                          else np.zeros((1, 3)))

    def _arrays(self) -> None:
        from numba import typed
        envs = self.envs
        self._sensed = envs[0].sensor is not None
        dummy = np.zeros(16)

        def lst(items: list[Any]) -> Any:
            out = typed.List()
            for it in items:
                out.append(it)
            return out
        self._lists = (
            lst([e.hot for e in envs]), lst([e.loads for e in envs]), lst([e.yd for e in envs]),
            lst([e.row for e in envs]), lst([e.steps for e in envs]),
            lst([e.out for e in envs]), lst([np.ascontiguousarray(e.refs) for e in envs]),
            lst([dummy if e.sensor is None else e.sensor.sp for e in envs]),
            lst([dummy if e.sensor is None else e.sensor.ss for e in envs]),
            lst(list(self._noise)))

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        n = self.num_envs
        acts = np.asarray(actions, dtype=float).reshape(n, -1)[:, 0]
        if not np.isfinite(acts).all():
            from twin.core.errors import ConfigError
            raise ConfigError(f"actions: got {actions!r}; allowed: finite numbers in [-1, 1]")
        acts = np.clip(acts, -1.0, 1.0)
        reset_now = np.nonzero(self._autoreset)[0]
        for i in reset_now.tolist():              # NEXT_STEP autoreset: this step resets
            self._obs[i], _ = self.envs[i].reset()
            self._prepare(i)
        if reset_now.size:
            self._arrays()
        first = self.envs[0]
        ks = np.fromiter((e.k for e in self.envs), dtype=np.int64, count=n)
        ms = np.minimum(first.ctrl_every, first.n_steps - ks)
        ms[self._autoreset] = 0
        rewards, dones = np.zeros(n), np.zeros(n, dtype=np.int64)
        args = (*self._lists, acts, ks, ms, self._obs, rewards, dones, first.n_max,
                first.ctrl_every, first.n_steps, self._sensed, first.error_scale_m ** 2,
                first.effort_weight)
        if self._entry is None:
            self._entry = jit.entry(batch_step, *args, 0, n)
        import numba
        numba.set_num_threads(self.workers)
        self._entry(*args, 0, n)
        new_k = ks + dones
        terms = dones < ms
        for j, env in enumerate(self.envs):
            env.k = int(new_k[j])
            if not terms[j] and env.polled(int(ks[j])):   # MuJoCo's warnings, as DDHEnv
                terms[j] = bool(env.warned())
        rewards[terms] -= 1e3
        self._obs[terms] = 0.0
        truncs = ~terms & (new_k >= first.n_steps)
        rewards[self._autoreset] = 0.0
        truncs[self._autoreset] = terms[self._autoreset] = False
        self._autoreset = terms | truncs
        return self._obs.copy(), rewards, terms, truncs, {}

    def close_extras(self, **kwargs: Any) -> None:
        pass
