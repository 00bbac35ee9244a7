"""A linear feedback policy improved by random search against the Gymnasium environment's
reward (twin/interfaces/gym.py), shown beside p-ff on the same episode (docs/usage.md "Gymnasium").

    python scripts/gym_random_search.py [--seconds 90] [--episode-s 4]

The policy: a = clip(theta . phi(obs)), phi = ((y_d - x) / 1 mm, y_d' / 0.1 m/s, x' / 0.1 m/s,
(p_A - (A_B/A_A) p_B) / 100 bar) -- the structure of p-ff plus velocity and load-pressure
feedback, starting from theta = 0. Basic random search (Mania, Guy, Recht 2018, "ARS V1"): each
iteration draws 4 directions, runs theta +- sigma delta on a short episode of the loaded simple
sine, and moves theta along the reward differences; the best policy seen is kept. Then both
the learnt policy and p-ff (its shipped law as the policy) run the full 20 s episode; their
RMS errors are printed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from twin import scenario
from twin.interfaces.gym import DDHEnv
from twin.scenario import assembly

SETS = ("controller.period_s=1e-3",)


def features(obs: np.ndarray, alpha: float) -> np.ndarray:
    x, v, _a, p_a, p_b, yd, yd1 = obs[:7]
    return np.array([(yd - x) / 1e-3, yd1 / 0.1, v / 0.1, (p_a - alpha * p_b) / 1e7])


def episode(env: DDHEnv, theta: np.ndarray, alpha: float) -> tuple[float, float]:
    obs, _ = env.reset()
    total = 0.0
    while True:
        a = float(np.clip(theta @ features(obs, alpha), -1.0, 1.0))
        obs, r, term, trunc, _ = env.step([a])
        total += r
        if term or trunc:
            return total, env.rms_error_m()


def pff_rms(duration: str) -> float:
    scn = scenario.load("simple-sine-f1", [*SETS, duration], controller="p-ff")
    env = DDHEnv("simple-sine-f1", (*SETS, duration))
    ctl = assembly.build_controller(scn)
    obs, _ = env.reset()
    ctl.reset(env.plant, env.period_s)
    while True:
        u = ctl.update(env.k * env.scn.dt_s, tuple(obs[:5].tolist()), tuple(obs[5:9].tolist()))
        obs, _, term, trunc, _ = env.step([u / env.n_max])
        if term or trunc:
            return env.rms_error_m()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=90.0, help="search budget [s]")
    ap.add_argument("--episode-s", type=float, default=4.0, help="training episode [s]")
    args = ap.parse_args()
    train = DDHEnv("simple-sine-f1", (*SETS, f"duration_s={args.episode_s}"))
    cyl = train.base.true_plant.cylinder
    alpha = cyl.area_b_m2 / cyl.area_a_m2
    rng = np.random.default_rng(0)
    theta = np.zeros(4)
    step, sigma, n_dir = 0.02, 0.05, 4
    t0 = time.perf_counter()
    best, _ = episode(train, theta, alpha)
    best_theta = theta.copy()
    it = 0
    while time.perf_counter() - t0 < args.seconds:
        deltas = rng.normal(size=(n_dir, 4))
        diffs = []
        for d in deltas:
            r_plus, _ = episode(train, theta + sigma * d, alpha)
            r_minus, _ = episode(train, theta - sigma * d, alpha)
            diffs.append((r_plus, r_minus))
        rs = np.array(diffs)
        spread = float(np.std(rs)) or 1.0
        theta = theta + step / (n_dir * spread) * ((rs[:, 0] - rs[:, 1]) @ deltas)
        it += 1
        if it % 5 == 0:
            reward, rms = episode(train, theta, alpha)
            if reward > best:
                best, best_theta = reward, theta.copy()
            print(f"{time.perf_counter() - t0:6.1f} s  iteration {it:3d}  reward {reward:11.4g}"
                  f"  RMS {rms * 1e3:.4g} mm  theta {np.array2string(theta, precision=3)}")
    full = DDHEnv("simple-sine-f1", SETS)
    theta = best_theta                   # the best policy the search saw on its episode
    _, rms = episode(full, theta, alpha)
    _, rms0 = episode(full, np.zeros(4), alpha)
    print(f"\nthe 20 s loaded simple sine, 1 kHz control: theta = 0 {rms0 * 1e3:.4g} mm, "
          f"random search ({it} iterations, {time.perf_counter() - t0:.0f} s) {rms * 1e3:.4g} mm,"
          f" p-ff {pff_rms('duration_s=20.0') * 1e3:.4g} mm RMS")


if __name__ == "__main__":
    main()
