"""The paper's claims, judged against the best baseline, and the golden metrics of its runs."""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

import pytest

from twin.experiments import paper

pytestmark = pytest.mark.slow          # 96 runs of 20 s: about 100 s on 2 cores

GOLDEN = json.loads((Path(__file__).resolve().parents[1] / "golden" / "paper_metrics.json")
                    .read_text())
#: An exact golden (a run that does not move with the noise seed, scripts/make_golden.py):
#: measured to agree to 1.5e-14 relative between two machines and to 1.1e-12 between MuJoCo
#: 4.0.1 and 4.1.0 (the end stop's constraint force differs in its last bits there).
EXACT_REL = 1e-10
#: A statistical golden (a run that moves with the seed: pi-ad reads the noisy pressures, ABSMC
#: diverges at a seed-dependent instant): the mean over the golden's seeds must lie within
#: t standard errors of the difference of two such means, sd * sqrt(2 / n), of the golden's
#: mean, t the Student quantile for the golden's n - 1 degrees of freedom (its sd is estimated
#: from n = 6 seeds, not known) at a family-wise level FAMILY_ALPHA over every statistical key
#: compared (Bonferroni). Measured between MuJoCo 4.0.1 and 4.1.0: the means moved by at most
#: 1.3 such standard errors; to 4.2.0: by 4.25 (pi-ad's peak torque on simple-sine-f1, a
#: maximum over the run), which the earlier fixed 4.0 (a 1 % test per key, 48 keys) refused.
FAMILY_ALPHA = 0.05


def t_critical(n_seeds: int, n_keys: int) -> float:
    """The two-sided Student quantile of n_seeds - 1 degrees of freedom at FAMILY_ALPHA / n_keys
    (6 seeds, the 48 keys of the realistic goldens: 6.8)."""
    from scipy.stats import t
    return float(t.ppf(1.0 - FAMILY_ALPHA / n_keys / 2.0, n_seeds - 1))


@pytest.fixture(scope="module")
def ideal() -> dict:
    return paper.run_all("paper", paper.METRICS_ONLY, workers=2)


@pytest.fixture(scope="module")
def realistic() -> dict:
    return paper.run_all("paper", {**paper.SENSINGS["realistic"], **paper.METRICS_ONLY}, workers=2)


def test_absmc_error_after_first_second(ideal) -> None:
    """ABSMC max |e| <= 0.1 mm after the first second where it runs to the end; free adaptation
    diverges on simple-sine-f2 (measured at 9.69 s: a4^ drifts to 12x its nominal value)."""
    for case in paper.CASES:
        m = ideal[case]["absmc"]
        if case == "simple-sine-f2":
            assert m["status"] == "diverged" and 9.0 < m["diverged_at_s"] < 10.5
            continue
        assert m["status"] == "ok" and m["max_abs_error_after_settle_m"] <= 1e-4, case


def test_position_only_pid_is_at_least_ten_times_worse(ideal) -> None:
    """The paper's claim holds against the position-only PID (measured: 600-24 000x)."""
    for case in paper.CASES:
        row = ideal[case]
        if row["absmc"]["status"] == "ok":
            assert row["pid"]["rms_error_m"] >= 10.0 * row["absmc"]["rms_error_m"], case


def test_the_best_baseline_is_pi_ad_and_beats_absmc(ideal) -> None:
    """Judged against the best baseline the claim fails: pi-ad is best in every case and its RMS
    error is below ABSMC's in every case (best/ABSMC measured 0.022-0.77); feed-forward alone
    (p-ff) is 16-27x better than the position-only PID."""
    for case in paper.CASES:
        row = ideal[case]
        best, v = paper.best_baseline(row)
        assert best == "pi-ad", case
        assert row["pid"]["rms_error_m"] > 15.0 * row["p-ff"]["rms_error_m"], case
        if row["absmc"]["status"] == "ok":
            assert v < row["absmc"]["rms_error_m"], case


def test_realistic_sensing(realistic) -> None:
    """2 kHz, 1 um, 0.1 % pressure noise, one sample delay, observer: ABSMC with the paper's
    gains diverges within 5 ms in every case; the baselines track (pi-ad <= 0.1 mm RMS)."""
    for case in paper.CASES:
        row = realistic[case]
        assert row["absmc"]["status"] == "diverged" and row["absmc"]["diverged_at_s"] < 5e-3
        for b in paper.BASELINES:
            assert row[b]["status"] == "ok", (case, b)
        assert row["pi-ad"]["rms_error_m"] < 1e-4


def _values(m: dict) -> dict:
    return ({k: m["diverged_at_s"] for k in ("diverged_at_s",)} if m["status"] != "ok" else m)


@pytest.mark.parametrize("sensing", ["ideal", "realistic"])
def test_golden_metrics(sensing, ideal, realistic) -> None:
    """Exact goldens tight, statistical ones as means over the golden's seeds (t_critical)."""
    results = ideal if sensing == "ideal" else realistic
    seeds = GOLDEN["seeds"]
    rows = GOLDEN[sensing]
    spread = sorted({c for row in rows.values() for c, w in row.items()
                     if w["kind"] == "statistical"})
    more = [paper.run_all("paper", {**paper.SENSINGS[sensing], **paper.METRICS_ONLY,
                                    "seed": s}, workers=2, controllers=tuple(spread))
            for s in seeds[1:]] if spread else []
    assert seeds[0] == 0                       # the fixtures' runs are seed 0
    n_keys = sum(len(w["mean"]) for row in rows.values() for w in row.values()
                 if w["kind"] == "statistical")
    sigmas = t_critical(len(seeds), max(n_keys, 1))
    n_exact = n_stat = 0
    for case, row in rows.items():
        for ctl, want in row.items():
            runs = [results[case][ctl]] + [r[case][ctl] for r in more if ctl in spread]
            assert all(m["status"] == want["status"] for m in runs), (case, ctl)
            if want["kind"] == "exact":
                n_exact += 1
                got = _values(runs[0])
                for key in want.keys() - {"kind", "status"}:
                    assert got[key] == pytest.approx(want[key], rel=EXACT_REL), (case, ctl, key)
                continue
            n_stat += 1
            assert len(runs) == len(seeds)
            for key, mean in want["mean"].items():
                got = statistics.fmean(_values(m)[key] for m in runs)
                tol = max(sigmas * want["sd"][key] * math.sqrt(2.0 / len(seeds)),
                          EXACT_REL * abs(mean))          # a key that did not move: exact
                assert abs(got - mean) <= tol, (case, ctl, key, got, mean, tol)
    assert n_exact + n_stat == 24 and n_exact >= 12     # pid and p-ff read no pressures


@pytest.fixture(scope="module")
def full_results() -> dict:
    return paper.run_all("full", paper.METRICS_ONLY, workers=2)


#: Full fidelity is tested for completion and bounds, not golden values (a last-bit change
#: moves its freely adapting loop): the worst RMS error of each controller over the six cases,
#: about 4x what is measured (absmc 0.049, pid 22.0, p-ff 16.8, pi-ad 0.41 mm).
FULL_RMS_BOUND_M = {"absmc": 2e-4, "pid": 0.09, "p-ff": 0.07, "pi-ad": 1.6e-3}


def test_full_fidelity_runs_complete(full_results) -> None:
    """Every controller runs the six cases to the end in full fidelity within its bound; no
    pressure goes negative; under F1 and F2 (6-14 kN) the pumps need more than the rated
    4.5 N*m for much of the run: pump A alone needs (F / A_A) D_A / 2 pi = 10.3 N*m at
    14 kN, so the drive's torque is above rated for over a tenth of it."""
    for case in paper.CASES:
        for ctl in paper.CONTROLLERS:
            m = full_results[case][ctl]
            assert m["status"] == "ok", (case, ctl, m)
            assert m["rms_error_m"] < FULL_RMS_BOUND_M[ctl], (case, ctl, m["rms_error_m"])
            assert m["min_p_a_Pa"] >= 0.0 and m["min_p_b_Pa"] >= 0.0
            if case.endswith(("-f1", "-f2")):
                assert m["share_above_rated_torque"] > 0.1, (case, ctl)
        assert not math.isnan(paper.best_baseline(full_results[case])[1])


def test_full_fidelity_projection_costs_accuracy_without_load() -> None:
    """Measured: started at rest (every valve shut), free adaptation tracks the unloaded simple
    sine in full fidelity to 0.013 mm RMS and never needs more than the rated torque; projection
    onto the known ranges costs accuracy there (0.69 mm RMS, 1.1 % of the time above rated).
    (Started with check valve A open, as before, free adaptation drifted to 34 mm.)"""
    free = paper.run_case("simple-sine", "absmc", "full")
    proj = paper.run_case("simple-sine", "absmc", "full", {"controller.projection": True})
    assert free["status"] == proj["status"] == "ok"
    assert free["rms_error_m"] < 5e-5 and free["share_above_rated_torque"] == 0.0
    assert 2e-4 < proj["rms_error_m"] < 3e-3 and proj["share_above_rated_torque"] < 0.05
