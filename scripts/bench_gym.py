"""Benchmarks of the Gymnasium environment (twin/interfaces/gym.py): one env step against the
compiled runner's cost per control period, and vector environments' throughput.

    python scripts/bench_gym.py
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium
import numpy as np

from twin import scenario
from twin.interfaces.gym import DDHEnv
from twin.scenario import assembly

SETS = ("controller.period_s=1e-3", "duration_s=20.0")


def env_step_us(repeats: int = 3) -> float:
    env = DDHEnv("simple-sine-f1", SETS)
    best = np.inf
    for _ in range(repeats):
        env.reset()
        t0 = time.perf_counter()
        for _ in range(10_000):
            env.step([0.002])
        best = min(best, (time.perf_counter() - t0) / 10_000)
    return best * 1e6


def runner_period_us(repeats: int = 3) -> float:
    scn = scenario.load("simple-sine-f1", list(SETS), controller="p-ff")
    assembly.execute(scn)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        assembly.execute(scn)
        best = min(best, (time.perf_counter() - t0) / 20_000)
    return best * 1e6


def vector_steps_per_s(n: int, kind: str, workers: int = 2) -> float:
    """Env steps per second of a vector env of n: gymnasium's ``sync`` or ``async``, or
    ``compiled`` (twin.interfaces.gym_vector.VectorDDHEnv on ``workers`` threads)."""
    if kind == "compiled":
        from twin.interfaces.gym_vector import VectorDDHEnv
        v: Any = VectorDDHEnv(n, workers=workers, scenario_name="simple-sine-f1", sets=SETS)
    else:
        fns = [lambda: DDHEnv("simple-sine-f1", SETS) for _ in range(n)]
        v = (gymnasium.vector.SyncVectorEnv(fns) if kind == "sync"
             else gymnasium.vector.AsyncVectorEnv(fns))
    v.reset(seed=1)
    a = np.full((n, 1), 0.002)
    for _ in range(100):
        v.step(a)
    t0 = time.perf_counter()
    for _ in range(3000):
        v.step(a)
    rate = 3000 * n / (time.perf_counter() - t0)
    v.close()
    return rate


def main() -> None:
    env_us, run_us = env_step_us(), runner_period_us()
    print(f"one env step (1 ms control period = 10 physics steps): {env_us:.1f} us; the "
          f"compiled runner per control period (p-ff): {run_us:.1f} us; "
          f"ratio {env_us / run_us:.2f}")
    one = vector_steps_per_s(1, "sync")
    for kind in ("sync", "async"):
        for n in (2, 4):
            r = vector_steps_per_s(n, kind)
            print(f"{kind} vector env, {n} envs: {r:.0f} env steps/s ({r / one:.2f}x one env's "
                  f"{one:.0f})")
    for n in (2, 4, 8, 16):
        r1 = vector_steps_per_s(n, "compiled", 1)
        r2 = vector_steps_per_s(n, "compiled", 2)
        print(f"VectorDDHEnv, {n} envs: 1 thread {r1:.0f}, 2 threads {r2:.0f} env steps/s "
              f"({r2 / r1:.2f}x its 1 thread, {r2 / one:.2f}x one DDHEnv's {one:.0f})")


if __name__ == "__main__":
    main()
