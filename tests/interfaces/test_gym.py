"""The Gymnasium environments (issue 25, twin/interfaces/gym.py): registered ids pass Gymnasium's
own checker, a policy equal to a shipped controller's law gives that controller's tracking error,
seeded episodes repeat, the Monte-Carlo plants differ per seed, bad actions are refused."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import twin.interfaces.gym as tg
from twin import scenario
from twin.core.errors import ConfigError
from twin.scenario import assembly


@pytest.mark.parametrize("env_id", sorted(tg.IDS))
def test_every_registered_id_passes_check_env(env_id: str) -> None:
    env = gymnasium.make(env_id)
    check_env(env.unwrapped)
    assert env.observation_space.shape == (len(tg.OBSERVATION),)
    assert env.action_space.low[0] == -1.0 and env.action_space.high[0] == 1.0


def _run_policy(env: tg.DDHEnv, controller) -> float:
    obs, _ = env.reset()
    controller.reset(env.plant, env.period_s)
    nd = controller.reference_derivatives
    total = 0.0
    while True:
        ref = tuple(obs[5:6 + nd].tolist()) + (0.0,) * (3 - nd)
        u = controller.update(env.k * env.scn.dt_s, tuple(obs[:5].tolist()), ref)
        obs, r, term, trunc, _ = env.step([u / env.n_max])
        total += r
        if term or trunc:
            return total


@pytest.mark.parametrize("kind,sensing", [("p-ff", "ideal"), ("pi-ad", "realistic")])
def test_a_shipped_controllers_law_as_the_policy_gives_its_tracking_error(
        kind: str, sensing: str) -> None:
    """The env driven by p-ff's (ideal sensing) or pi-ad's law (realistic sensing: the
    observation is the sensor model's) tracks as the runner runs that controller: the same
    RMS error (measured 9e-14 relative with ideal sensing over 5 s). With realistic sensing
    the action's division by n_max and back, one ulp, is amplified by the run's excursion of
    chamber A to 0.4 bar after 0.71 s (1.6e-6 over 5 s on MuJoCo 4.0.1, 5e-5 on 4.1.0: a
    chaotic run), so it is compared over the first 0.7 s, where the two are bit-identical."""
    sets = (f"controller.period_s={1e-3 if sensing == 'ideal' else 5e-4}",
            f"duration_s={5.0 if sensing == 'ideal' else 0.7}")
    scn = scenario.load("simple-sine-f1", sets, controller=kind, sensing=sensing)
    _, metrics = assembly.execute(scn)
    env = tg.DDHEnv("simple-sine-f1", (*sets, f"sensing.preset={sensing}"))
    total = _run_policy(env, assembly.build_controller(scn))
    tol = 1e-12                    # measured 9e-14 (ideal), identical (realistic, 0.7 s)
    assert env.rms_error_m() == pytest.approx(metrics["rms_error_m"], rel=tol, abs=0.0)
    # the reward's tracking term is -mean(e^2)/scale^2 per step
    n_periods = env.n_steps // env.ctrl_every
    assert -total >= env.rms_error_m() ** 2 / 1e-6 * n_periods * 0.999


def test_seeded_monte_carlo_episodes_repeat_and_differ() -> None:
    env = tg.DDHEnv("simple-sine-f1", ("duration_s=0.2",), monte_carlo="monte-carlo")
    masses, trajectories = [], []
    for seed in (1, 1, 2):
        obs, _ = env.reset(seed=seed)
        masses.append(env.scn.true_plant.cylinder.mass_kg)
        xs = []
        for _ in range(50):
            obs, *_ = env.step([0.05])
            xs.append(obs[0])
        trajectories.append(xs)
    assert masses[0] == masses[1] != masses[2]
    assert trajectories[0] == trajectories[1] != trajectories[2]


def test_truncation_at_the_duration_and_termination_on_divergence() -> None:
    env = tg.DDHEnv("simple-sine-f1", ("duration_s=0.05",))
    env.reset()
    steps = 0
    while True:
        _, _, term, trunc, info = env.step([0.0])
        steps += 1
        if term or trunc:
            break
    assert trunc and not term and steps == 50 and info["t_s"] == pytest.approx(0.05)
    env = tg.DDHEnv("simple-sine-f1", ("duration_s=6.0",), end_stop_force_N=1e3)
    env.reset()
    for _ in range(6000):                 # full speed into the extended stop
        _, _, term, trunc, info = env.step([1.0])
        if term or trunc:
            break
    assert term and ("end_stop_at_s" in info or "diverged_at_s" in info)


def test_bad_actions_and_scenarios_are_refused() -> None:
    env = tg.DDHEnv("simple-sine-f1", ("duration_s=0.05",))
    with pytest.raises(ConfigError, match="reset"):
        env.step([0.0])
    env.reset()
    with pytest.raises(ConfigError, match="action"):
        env.step([math.nan])
    with pytest.raises(ConfigError, match="reference"):
        tg.DDHEnv("open-loop-step")
    obs, *_ = env.step([5.0])                 # clipped to the drive's limit, not refused
    assert np.all(np.isfinite(obs))


@pytest.mark.slow
@pytest.mark.parametrize("sensing", ["ideal", "realistic"])
def test_the_vector_env_is_its_lone_envs(sensing: str) -> None:
    """VectorDDHEnv (three plants, numba's threads) against three lone DDHEnv with the same
    seeded resets and random actions over 1200 steps, through two autoresets (NEXT_STEP):
    observations, rewards, terminations and truncations bit for bit."""
    from twin.interfaces.gym_vector import VectorDDHEnv
    sets = ("duration_s=0.5", f"sensing.preset={sensing}") + (
        ("controller.period_s=5e-4",) if sensing == "realistic" else ())
    n = 3
    vec = VectorDDHEnv(n, workers=2, scenario_name="simple-sine-f1", sets=sets)
    lone = [tg.DDHEnv("simple-sine-f1", sets) for _ in range(n)]
    ov, _ = vec.reset(seed=5)
    assert np.array_equal(ov, [e.reset(seed=5 + i)[0] for i, e in enumerate(lone)])
    rng = np.random.default_rng(0)
    was_done = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(1200):
        a = rng.uniform(-0.05, 0.05, (n, 1))
        ov, rv, tv, trv, _ = vec.step(a)
        for i, e in enumerate(lone):
            if was_done[i]:
                o, r, t_, tr = (*e.reset()[:1], 0.0, False, False)
                resets += 1
            else:
                o, r, t_, tr, _ = e.step(a[i])
            assert np.array_equal(ov[i], o) and rv[i] == r and tv[i] == t_ and trv[i] == tr
        was_done = tv | trv
    assert resets >= n                  # every env truncated at 0.5 s and was reset


def test_the_vector_env_refuses_scheduled_events() -> None:
    from twin.interfaces.gym_vector import VectorDDHEnv
    vec = VectorDDHEnv(2, scenario_name="boom-pick")
    with pytest.raises(ConfigError, match="events"):
        vec.reset()
