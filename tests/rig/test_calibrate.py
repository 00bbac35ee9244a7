"""Calibration against a measured log (issue 24, twin/rig/calibrate.py): logs made by the twin with
known parameters, sensor noise and delay, calibrated from a perturbed start; every identifiable
parameter inside its stated interval, the interval honest over seeds, an unidentifiable one
named, the truth's replay at the noise level, bad requests refused in one line."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from twin import scenario
from twin.rig import calibrate, calibrate_report
from twin.rig import log as rig_log
from twin.rig import residual_stats as calibrate_stats

SETS = ("fidelity=paper", "load.kind=constant", "load.force_N=3000.0", "x0_m=0.2")
TRUE = {"plant.fluid.bulk_modulus_Pa": 1.1e9, "plant.cylinder.damping_N_s_per_m": 400.0,
        "plant.cylinder.mass_kg": 150.0}
#: The widths of the 95 % intervals over the estimate, at most (measured below each).
WIDTH = {"plant.fluid.bulk_modulus_Pa": 0.02, "plant.cylinder.damping_N_s_per_m": 0.15,
         "plant.cylinder.mass_kg": 0.02}
#: The speed command: steps of +-300 rpm with 20 ms ramps [(s, rev/s)].
KNOTS = ((0.0, 0.0), (0.1, 0.0), (0.12, 5.0), (0.5, 5.0), (0.52, -5.0), (0.9, -5.0),
         (0.92, 3.0), (1.2, 3.0))


def _base():
    return scenario.load("open-loop-step", SETS)


def _log(seed: int, duration: float = 1.2, delay_s: float = 0.0, true=TRUE):
    t = np.arange(0.0, duration + 1e-9, 1e-3)
    n = np.interp(t, [k[0] for k in KNOTS], [k[1] for k in KNOTS])
    truth = scenario.with_changes(_base(), true)
    return rig_log.synthesize(truth, t, n, seed=seed, delay_s=delay_s)


def test_noise_level_of_a_smooth_signal_is_the_noise() -> None:
    """The third-difference estimate on a moving signal with white noise (measured 1.5 %)."""
    t = np.arange(0.0, 2.0, 1e-3)
    rng = np.random.default_rng(3)
    y = 0.1 * np.sin(2 * math.pi * 0.5 * t) + rng.normal(0.0, 1e-6, t.size)
    assert calibrate.noise_level(y) == pytest.approx(1e-6, rel=0.05)


def test_replay_of_the_truth_is_at_the_noise_level() -> None:
    """The true parameters replayed against their own noisy log, from the true start
    pressures: the residual RMS is the noise's (1 um, 0.25 bar) within 10 % (measured x 7 %:
    the replay's start x is the median of the first 11 noisy samples, a 0.3 um offset in
    quadrature; p 0.4-2 %)."""
    log = _log(1)
    truth = scenario.with_changes(_base(), TRUE)
    p0 = _rest_pressures_bar(truth)
    _, residuals = rig_log.replay(
        log, scenario.with_changes(truth, {"p_a0_bar": p0[0], "p_b0_bar": p0[1]}))
    got = {r.channel: r.rms for r in residuals}
    assert got["x"] == pytest.approx(1e-3, rel=0.1)           # mm
    assert got["p_a"] == pytest.approx(0.25, rel=0.1)         # bar
    assert got["p_b"] == pytest.approx(0.25, rel=0.1)


def _rest_pressures_bar(scn) -> tuple[float, float]:
    from twin.physics.plant import Plant
    plant = Plant(scn.true_plant, scn.fidelity, scn.dt_s)
    plant.reset(scn.x0_m, 3000.0)
    p = plant.pressures
    return p[0] * 1e-5, p[1] * 1e-5


@pytest.mark.slow
def test_known_parameters_are_recovered_inside_their_intervals() -> None:
    """Oil stiffness, damping and mass from a start 27 %, 4x and 1.5x off (nominal): each
    inside its 95 % interval, the intervals narrow (measured: beta 0.3 %, damping 1.3 %, mass
    0.3 % half-width), the fit at the noise level, the held-out window too."""
    log = _log(1)
    base = _base()
    keys = calibrate.fit_keys(base, list(TRUE), {}, log)
    assert [k.key for k in keys][3:] == ["p_a0_bar", "p_b0_bar"]      # nuisance, added
    cal = calibrate.calibrate(log, base, keys, workers=2,
                              intervals=set(TRUE))
    p0 = _rest_pressures_bar(scenario.with_changes(base, TRUE))
    true = {**TRUE, "p_a0_bar": p0[0], "p_b0_bar": p0[1]}
    for e in cal.estimates:
        if e.key in TRUE:
            assert e.identified and e.covers(true[e.key]), e
            print(e.key, e.value, (e.hi95 - e.lo95) / e.value)
            assert (e.hi95 - e.lo95) / e.value < WIDTH[e.key], e
    assert cal.scale == pytest.approx(1.0, abs=0.05)
    val = {r.channel: r.rms for r in cal.residuals_validate}
    assert val["x"] < 1.2e-3 and val["p_a"] < 0.3


COVERAGE_KEYS = ("plant.fluid.bulk_modulus_Pa", "plant.cylinder.damping_N_s_per_m")


def _covered(seed: int) -> list[bool]:
    """One seed of the coverage check: whether each COVERAGE_KEYS interval holds the truth."""
    true = {k: TRUE[k] for k in COVERAGE_KEYS}
    log = _log(100 + seed, duration=0.9, true={**true, "plant.cylinder.mass_kg": 100.0})
    base = _base()
    keys = calibrate.fit_keys(base, list(COVERAGE_KEYS), {}, log)
    cal = calibrate.calibrate(log, base, keys, workers=1, intervals=set(COVERAGE_KEYS),
                              starts=1)
    got = {e.key: e for e in cal.estimates}
    return [got[k].covers(true[k]) for k in COVERAGE_KEYS]


@pytest.mark.slow
def test_intervals_are_honest_over_seeds() -> None:
    """Twelve noise seeds, oil stiffness and damping fitted (start pressures as nuisance):
    each parameter's interval holds the truth in at least 10 of 12 (95 % nominal; measured
    12/12 and 11/12). The seeds run in two threads (the replays' compiled loop releases the
    GIL; two spawned processes cost their imports and first loads besides)."""
    with ThreadPoolExecutor(2) as pool:
        rows = list(pool.map(_covered, range(12)))
    hits = dict(zip(COVERAGE_KEYS, np.sum(rows, axis=0).tolist(), strict=True))
    print("coverage", hits)
    assert all(h >= 10 for h in hits.values()), hits


def test_a_sensor_delay_is_recovered() -> None:
    """The log's sensors 2 ms late: the delay is fitted with the oil stiffness, each inside its
    interval (measured 1.998 ms, 1.986 to 2.009)."""
    log = _log(6, duration=0.6, delay_s=2e-3, true={"plant.fluid.bulk_modulus_Pa": 1.1e9})
    base = _base()
    keys = calibrate.fit_keys(base, ["plant.fluid.bulk_modulus_Pa", "delay_s"], {}, log)
    cal = calibrate.calibrate(log, base, keys, workers=2, starts=1,
                              intervals={"plant.fluid.bulk_modulus_Pa", "delay_s"})
    got = {e.key: e for e in cal.estimates}
    print(got["delay_s"])
    assert got["delay_s"].covers(2e-3) and got["plant.fluid.bulk_modulus_Pa"].covers(1.1e9)
    assert got["delay_s"].hi95 - got["delay_s"].lo95 < 2e-4


@pytest.mark.slow
def test_a_parameter_the_log_cannot_see_is_named() -> None:
    """The relief valve's cracking pressure in paper fidelity (no valves): its profile is flat
    to both bounds, the report says NOT IDENTIFIABLE, its correlations are undefined; the oil
    stiffness beside it is still recovered."""
    log = _log(2, duration=0.6, true={"plant.fluid.bulk_modulus_Pa": 1.1e9})
    base = _base()
    keys = calibrate.fit_keys(base, ["plant.valves.relief_cracking_Pa",
                                     "plant.fluid.bulk_modulus_Pa"], {}, log)
    cal = calibrate.calibrate(log, base, keys, workers=2, starts=1, intervals={
        "plant.valves.relief_cracking_Pa", "plant.fluid.bulk_modulus_Pa"})
    relief, beta = cal.estimates[:2]
    assert relief.lo95 is None and relief.hi95 is None and not relief.identified
    assert "NOT IDENTIFIABLE" in calibrate_report.report(cal)
    assert np.isnan(cal.correlation[0]).all() and np.isnan(cal.correlation[:, 0]).all()
    assert cal.correlation[1, 1] == pytest.approx(1.0)
    assert cal.values()["plant.valves.relief_cracking_Pa"] == relief.start   # kept
    assert beta.identified and beta.covers(1.1e9)


@pytest.mark.slow
def test_cli_calibrates_and_writes_a_scenario(tmp_path: Path) -> None:
    log = _log(4, duration=0.9, true={"plant.fluid.bulk_modulus_Pa": 1.1e9})
    path = tmp_path / "rig.csv"
    rig_log.write_csv(log, path)
    out = tmp_path / "calibrated.toml"
    args = ["calibrate", str(path), "--scenario", "open-loop-step",
            *sum((["--set", s] for s in SETS), []),
            "--fit", "plant.fluid.bulk_modulus_Pa", "--workers", "2", "--out", str(out)]
    r = run_cli(*args)
    assert r.returncode == 0, r.stderr
    assert "95 % interval" in r.stdout and "validation window" in r.stdout
    scn = scenario.load(str(out))
    assert scn.nominal_plant.fluid.bulk_modulus_Pa == pytest.approx(1.1e9, rel=0.02)
    assert scn.fidelity == "paper" and scn.p_a0_bar is not None


@pytest.mark.parametrize("extra,key", [
    (["--fit", "plant.fluid.model"], "plant.fluid.model"),
    (["--fit", "plant.cylinder.colour_kg"], "plant.cylinder.colour_kg"),
    (["--fit", "controller.kp"], "controller.kp"),
    (["--fit", "plant.fluid.bulk_modulus_Pa", "--bounds",
      "plant.fluid.bulk_modulus_Pa=2e9:3e9"], "--bounds"),
    (["--fit", "plant.fluid.bulk_modulus_Pa", "--bounds", "plant.cylinder.mass_kg=1:2"],
     "--bounds"),
    (["--fit", "plant.fluid.bulk_modulus_Pa", "--train", "0:99"], "--train"),
    (["--fit", "plant.fluid.bulk_modulus_Pa", "--validate", "a:b"], "--validate"),
    (["--fit", "plant.cylinder.spring_N_per_m"], "plant.cylinder.spring_N_per_m"),
])
def test_cli_bad_requests_are_one_line(tmp_path: Path, extra: list[str], key: str) -> None:
    path = tmp_path / "rig.csv"
    rig_log.write_csv(_log(5, duration=0.3), path)
    r = run_cli("calibrate", str(path), "--scenario", "open-loop-step", *extra)
    assert r.returncode == 2 and key in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_the_residuals_correlation_time() -> None:
    """Geyer's initial positive sequence: white noise 1 (measured 0.99-1.07 over seeds),
    an AR(1) of coefficient phi (1 + phi) / (1 - phi) (9 at phi = 0.8; within 10 %), a
    concatenation of channels each its own."""
    rng = np.random.default_rng(11)
    white = [calibrate.correlation_time(rng.normal(size=20_000), 1) for _ in range(5)]
    assert all(0.9 < t < 1.1 for t in white), white
    x = np.zeros(50_000)
    e = rng.normal(size=x.size)
    for k in range(1, x.size):
        x[k] = 0.8 * x[k - 1] + e[k]
    assert calibrate.correlation_time(x, 1) == pytest.approx(9.0, rel=0.1)   # measured -4.4 %
    both = calibrate.correlation_time(np.concatenate([x, rng.normal(size=x.size) * x.std()]), 2)
    assert both == pytest.approx(5.0, rel=0.12)   # equal weights: (9 + 1) / 2; measured -4 %


def test_the_block_jackknife_against_its_closed_form() -> None:
    """One parameter that shifts every sample alike (a column of ones) and a residual constant
    on each of five blocks, v_b: leaving block b out moves the estimate by -(sum v - v_b)/4,
    so the jackknife's standard error is the standard error of the block means, sd(v)/sqrt(5),
    and the half-width t(0.975, 4) times it (exact; measured 1e-16)."""
    from scipy.stats import t as student
    v = np.array([0.3, -1.2, 0.8, 2.0, -0.4])
    r = np.repeat(v, 40)
    jac = np.ones((r.size, 1))
    want = student.ppf(0.975, 4) * np.std(v, ddof=1) / math.sqrt(5)
    got = calibrate_stats.block_jackknife(jac, r, 1, 5)
    assert got[0] == pytest.approx(want, rel=1e-12)
    two = calibrate_stats.block_jackknife(np.ones((2 * r.size, 1)), np.concatenate([r, r]), 2)
    assert two[0] == pytest.approx(want, rel=1e-12)          # the blocks cut every channel
    assert calibrate_stats.block_jackknife(jac[:6], r[:6], 1, 5)[0] == 0.0     # too short


@pytest.mark.slow
def test_model_error_is_named_and_widens_the_intervals() -> None:
    """A log of a plant with seal friction (60 N Coulomb, 80 N break-away) the fitted model
    lacks: the residual is correlated (tau measured 50 samples against 1 on the twin's own
    log) and above the noise (misfit 3.76 against 1.04): reported as model error. The
    friction biases the bulk modulus by 0.66 %; widening for the correlation alone gave a
    0.26 % half-width that missed it, the delete-a-block jackknife widens it to hold it (half-
    width measured 0.78 %, 13.6x the 0.057 % on the twin's own log, which it leaves as it
    was). A log of the full-fidelity circuit (check valves, accumulator, the PI speed loop)
    fitted with the paper model: the
    residual 100x the noise (misfit measured 1.1e4), no interval (the model does not reach
    the log), the estimate kept as an effective value."""
    t = np.arange(0.0, 0.9 + 1e-9, 1e-3)
    n = np.interp(t, [k[0] for k in KNOTS], [k[1] for k in KNOTS])
    true = {"plant.fluid.bulk_modulus_Pa": 1.1e9, "plant.cylinder.damping_N_s_per_m": 400.0}
    own = rig_log.synthesize(scenario.with_changes(_base(), true), t, n, seed=1)
    rub = rig_log.synthesize(scenario.with_changes(_base(), {
        **true, "plant.cylinder.coulomb_friction_N": 60.0,
        "plant.cylinder.breakaway_friction_N": 80.0}), t, n, seed=1)
    full = rig_log.synthesize(scenario.with_changes(_base(), {**true, "fidelity": "full"}), t, n,
                              seed=1)
    keys_wanted = list(true)
    cals = [calibrate.calibrate(log, _base(), calibrate.fit_keys(_base(), keys_wanted, {}, log),
                                workers=2, intervals={keys_wanted[0]}, starts=1)
            for log in (own, rub, full)]
    assert cals[0].correlation_time == pytest.approx(1.0, abs=0.05) and not cals[0].model_error
    assert cals[1].correlation_time > 25.0 and cals[1].model_error   # measured 1.004 and 50.3
    beta = [c.estimates[0] for c in cals]
    assert beta[0].covers(1.1e9) and beta[1].covers(1.1e9)
    w = [(b.hi95 - b.lo95) / b.value for b in beta[:2]]
    assert w[1] > 5.0 * w[0]                                  # measured 13.6x
    assert "model error dominates" in calibrate_report.report(cals[1])
    assert cals[2].unreached and beta[2].lo95 is None and beta[2].hi95 is None
    assert cals[2].values()[keys_wanted[0]] == beta[2].value != beta[2].start
    assert "does not reach the log" in calibrate_report.report(cals[2])
