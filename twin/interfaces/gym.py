"""The twin as Gymnasium environments (extra ``gym``): ``ddh-twin/Track-v0`` (the slide,
default scenario simple-sine-f1) and ``ddh-twin/Boom-v0`` (the boom, boom-lift), or any
scenario file: ``gymnasium.make("ddh-twin/Track-v0", scenario="multi-sine-f2")``.

* **Step**: one control period (the scenario's ``controller.period_s``, else DEFAULT_PERIOD_S);
  the physics in between runs in the compiled plant (twin.physics.coupling.advance), exactly as the
  runner runs it (twin/simulation/runner.py), the command held.
* **Observation** (float64, SI, OBSERVATION order): what the scenario's sensor model hands a
  controller, (x, x', x'', p_A, p_B) (with realistic sensing: sampled, noisy, delayed, x' and
  x'' from the observer), then the reference y_d and its three derivatives at that instant;
  the space's bounds are the twin's divergence bounds (pressures +-1e10 Pa, |v| 1e3 m/s).
* **Action**: the motor speed command, normalised: a in [-1, 1] is a * n_max, n_max the drive's
  speed limit (``plant.motor.speed_limit_rev_per_s``); the drive keeps its own limits.
* **Reward** per step: -(mean of e^2 over the period's physics steps) / error_scale_m^2 -
  effort_weight * a^2, e = x - y_d (true, not measured); over an episode the first term is
  -RMS(e)^2 / scale^2 times the number of steps.
* **Termination**: divergence (info["diverged_at_s"]) or MuJoCo's instability warnings (read
  every WARNING_POLL_STEPS physics steps, as the runner reads them), and
  with ``end_stop_force_N`` a stop pressed harder than that; **truncation** at the scenario's
  duration.
* **Plants**: the scenario's, or with ``monte_carlo = "sweep-monte-carlo"`` each episode's
  drawn from that sweep's Monte-Carlo table with a seed from ``reset(seed=...)``
  (reproducible). The boom's scheduled events (pick, release) happen at their instants.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from twin import scenario
from twin.core.errors import ConfigError
from twin.core.jit import njit
from twin.physics.coupling import N_PLANT, REC_PLANT, S_FSTOP, STEP, STEP_CHANNELS
from twin.physics.plant import Plant
from twin.physics.signals import sample, sample_derivatives
from twin.scenario import assembly
from twin.simulation.blocks import align_setpoint
from twin.simulation.runner import WARNING_POLL_STEPS, event_steps, steps_per, whole_steps

#: The observation vector, in order (SI).
OBSERVATION = ("x_m", "v_m_per_s", "a_m_per_s2", "p_a_Pa", "p_b_Pa", "y_d_m",
               "y_d1_m_per_s", "y_d2_m_per_s2", "y_d3_m_per_s3")
#: The control period when the scenario gives none [s]: a 1 kHz loop.
DEFAULT_PERIOD_S = 1e-3
IDS = {"ddh-twin/Track-v0": "simple-sine-f1", "ddh-twin/Boom-v0": "boom-lift"}


class DDHEnv(gymnasium.Env):
    """One DDH actuator tracking its scenario's reference (module doc)."""

    metadata = {"render_modes": []}

    def __init__(self, scenario_name: str = "simple-sine-f1", sets: tuple[str, ...] = (),
                 control_period_s: float | None = None, monte_carlo: str | None = None,
                 error_scale_m: float = 1e-3, effort_weight: float = 1e-3,
                 end_stop_force_N: float | None = None) -> None:
        self.base = scenario.load(scenario_name, list(sets))
        if self.base.reference.kind == "none":
            raise ConfigError(f"scenario {scenario_name}: no reference to track; allowed: a "
                              "scenario with a reference")
        self.monte_carlo = monte_carlo
        if monte_carlo is not None:
            from twin.scenario.montecarlo import monte_carlo_draw
            monte_carlo_draw(monte_carlo, 0)          # checked now: a bad name fails here
        period = control_period_s or self.base.controller_period_s or DEFAULT_PERIOD_S
        self.ctrl_every = steps_per(period, self.base.dt_s, "control_period_s")
        self.period_s = self.ctrl_every * self.base.dt_s
        self.error_scale_m, self.effort_weight = error_scale_m, effort_weight
        self.end_stop_force_N = end_stop_force_N
        self.n_max = float(self.base.true_plant.motor.speed_limit_rev_per_s)
        stroke = float(self.base.true_plant.cylinder.stroke_m)
        high = np.array([2.0 * stroke, 1e3, 1e7, 1e10, 1e10, 2.0 * stroke, 1e3, 1e7, 1e11])
        low = -high
        low[0] = low[5] = -stroke
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float64)
        self.plant: Plant | None = None
        self.scn = self.base

    # -- an episode ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        scn = self.base
        if self.monte_carlo is not None:
            from twin.scenario.montecarlo import monte_carlo_draw
            draw = monte_carlo_draw(self.monte_carlo, int(self.np_random.integers(2**31)))
            scn = scenario.with_changes(scn, draw)
        same = self.plant is not None and scn is self.scn
        if scn.true_plant.thermal.enabled or scn.true_plant.circuit.topology == "valve":
            raise ConfigError("plant: thermal.enabled or circuit.topology = 'valve' in a "
                              "Gymnasium environment; allowed: neither (the thermal node "
                              "exchanges with the circuit in ddh-twin's runner only; the "
                              "action is the DDH's pump speed)")
        b = assembly.build(scn, controller=False, plant=self.plant if same else None)
        self.plant = b.plant
        self.scn = scn
        plant, dt = self.plant, scn.dt_s
        n = self.n_steps = whole_steps(scn.duration_s, dt)
        reference, load = b.reference, b.load
        times = np.arange(n) * dt
        self.loads = np.ascontiguousarray(sample(load, times))
        self.refs = sample_derivatives(reference, times[::self.ctrl_every])
        self.yd = np.ascontiguousarray(sample(reference, times))
        x0 = scn.x0_m if scn.x0_m is not None else min(max(float(self.refs[0, 0]), 0.0),
                                                        scn.true_plant.cylinder.stroke_m)
        plant.reset(x0=x0, load0=float(self.loads[0]), p_a0=scn.p_a0_Pa, p_b0=scn.p_b0_Pa)
        self.sensor = assembly.build_sensor(scn, seed)   # reset's seed, else the scenario's
        if self.sensor is not None:
            self.sensor.reset(plant.outputs(float(self.loads[0])), self.period_s)
        align_setpoint(self.refs, reference, times[::self.ctrl_every], self.sensor)
        self.steps = np.empty((n, len(STEP_CHANNELS)))
        self.out = np.empty((-(-n // self.ctrl_every), REC_PLANT + N_PLANT))
        self.row = np.zeros(N_PLANT)
        self.hot = plant.hot_args()
        self.events = event_steps(plant, dt, self.ctrl_every, n)
        self.k = 0
        return self._observe(), {"t_s": 0.0}

    def _observe(self) -> np.ndarray:
        k = min(self.k, self.n_steps - 1)
        while self.events and self.events[0][0] <= self.k < self.n_steps:
            assert self.plant is not None
            self.plant.event(self.events.pop(0)[1])
        assert self.plant is not None
        y = self.plant.outputs(float(self.loads[k]))
        if self.sensor is not None:
            y = self.sensor(self.k * self.scn.dt_s, y)
        ref = self.refs[min(self.k // self.ctrl_every, len(self.refs) - 1)]
        return np.array([*y, *ref.tolist()], dtype=np.float64)

    def _action(self, action: Any) -> float:
        a = float(np.asarray(action, dtype=float).reshape(-1)[0])
        if not math.isfinite(a):
            raise ConfigError(f"action: got {action!r}; allowed: a finite number in [-1, 1]")
        return min(max(a, -1.0), 1.0)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.plant is None:
            raise ConfigError("step: call reset() first")
        a = self._action(action)
        k0, m = self.k, min(self.ctrl_every, self.n_steps - self.k)
        done = self.plant._advance(*self.hot, a * self.n_max, self.loads, self.yd, k0, m, 0,
                                   self.row, self.steps, self.out, 0, self.ctrl_every,
                                   REC_PLANT)
        self.k = k0 + done
        info: dict[str, Any] = {"t_s": self.k * self.scn.dt_s}
        terminated = done < m or (self.polled(k0) and self.warned())
        reward = (-mean_square(self.steps, k0, self.k) / self.error_scale_m ** 2 if done
                  else 0.0) - self.effort_weight * a * a
        if terminated:
            info["diverged_at_s"] = self.k * self.scn.dt_s
            reward -= 1e3
        elif (self.end_stop_force_N is not None
              and abs(float(self.plant.state[S_FSTOP])) > self.end_stop_force_N):
            terminated = True
            info["end_stop_at_s"] = self.k * self.scn.dt_s
        truncated = not terminated and self.k >= self.n_steps
        obs = self._observe() if not terminated else np.zeros(len(OBSERVATION))
        return obs, reward, terminated, truncated, info

    def polled(self, k0: int) -> bool:
        """Whether MuJoCo's warning counters are read after the step from k0: every
        WARNING_POLL_STEPS physics steps, as the runner reads them, and at the episode's end."""
        return self.k >= self.n_steps or self.k // WARNING_POLL_STEPS != k0 // WARNING_POLL_STEPS

    def warned(self) -> bool:
        assert self.plant is not None
        return bool(self.plant.mujoco_warnings())

    def rms_error_m(self) -> float:
        """RMS of e = x - y_d over the physics steps so far (the runner's rms_error_m)."""
        e = self.steps[:self.k, STEP.e]
        return float(np.sqrt(np.mean(e * e))) if self.k else math.nan


@njit
def mean_square(steps: Any, k0: int, k1: int) -> float:
    """The mean of e^2 over the physics steps k0..k1-1 (k1 > k0): the reward's tracking term,
    summed in step order (the vector env's compiled step sums it the same way)."""
    s = 0.0
    for j in range(k0, k1):
        e = steps[j, STEP.e]
        s += e * e
    return s / (k1 - k0)


def register() -> None:
    """Register IDS with Gymnasium (done on import)."""
    for env_id, name in IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point="twin.interfaces.gym:DDHEnv",
                               kwargs={"scenario_name": name})


register()
