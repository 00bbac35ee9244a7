"""One tuning procedure for every controller (twin/experiments/tune.py): disjoint training and
held-out sets, a reproducible and resumable search, tuned parameters that satisfy their own
constraints when re-run, and ``--tuned`` picking the values of the run's setting."""

from __future__ import annotations

import json
import math
import os
import statistics
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from conftest import run_cli

from twin import scenario
from twin.control import tuned
from twin.core.errors import ConfigError
from twin.experiments import cases, tune
from twin.scenario import assembly

#: Two short cases: what a test can afford (the shipped training set runs 6 x 10 s).
SHORT = (cases.Case("sine F1 0.3 s, mass x 2", "simple-sine-f1",
                   {"duration_s": 0.3, "perturb.cylinder.mass_kg": 2.0}),
         cases.Case("sine F1 0.3 s, bulk modulus x 0.7", "simple-sine-f1",
                   {"duration_s": 0.3, "perturb.fluid.bulk_modulus_Pa": 0.7}))


def test_training_and_held_out_sets_are_disjoint() -> None:
    train = {c.key for c in cases.TRAINING}
    judged = {c.key for c in cases.EVALUATION}
    assert not train & judged
    assert len(train) == len(cases.TRAINING) and len(judged) == len(cases.EVALUATION)
    assert {c.key for c in cases.HELD_OUT} <= judged and len(cases.HELD_OUT) == 6
    for c in cases.TRAINING:                    # perturbed plants, never the nominal one
        assert any(k.startswith("perturb.") for k in c.changes), c.name
    # no evaluation case is a training case in disguise: the same scenario, duration and plant
    for c in cases.EVALUATION:
        for t in cases.TRAINING:
            assert not (c.scenario == t.scenario and c.changes.get("duration_s", 20.0) == 10.0
                        and all(c.changes.get(k) == v for k, v in t.changes.items())), c.name


def test_the_training_set_brackets_every_perturbed_parameter() -> None:
    """Each uncertain parameter the training set perturbs is seen on both sides of nominal
    (a one-sided set let the tuner put ABSMC at the edge of stability on the other side)."""
    seen: dict[str, set[bool]] = {}
    for c in cases.TRAINING:
        for k, v in c.changes.items():
            if k.startswith("perturb."):
                seen.setdefault(k, set()).add(v > 1.0)
    assert seen and all(sides == {True, False} for sides in seen.values()), seen


def test_the_monte_carlo_cases_are_the_sweeps_own_samples() -> None:
    """One way to draw a plant: the evaluation's Monte-Carlo cases are the first samples of the
    shipped sweep monte-carlo-tuned, as its runs carry them."""
    from twin.experiments.sweep import spec
    sweep = spec.load("monte-carlo-tuned")
    mc = cases.monte_carlo(3)
    want = [{k: r.inputs[k] for k in sweep.mc_keys} for r in sweep.runs[:3]]
    assert [dict(c.changes) for c in mc] == want
    assert all(c.scenario == sweep.base_name for c in mc)
    assert len({json.dumps(d, sort_keys=True) for d in want}) == 3


def test_a_tiny_tuning_is_reproducible_and_resumes(tmp_path: Path) -> None:
    """Two generations of pi-ad on two short cases: the same seed gives the same parameters
    and objective; started again on its journal it replays every candidate and ends the same."""
    journal = tmp_path / "j.jsonl"
    a = tune.tune("pi-ad", "paper", "ideal", generations=2, seed=3, workers=2, training=SHORT,
                  journal=journal)
    b = tune.tune("pi-ad", "paper", "ideal", generations=2, seed=3, workers=2, training=SHORT)
    assert a.params == b.params and a.objective == b.objective
    assert a.runs == 128 and a.objective < 1.0            # feasible: both cases survive
    lines = journal.read_text().splitlines()
    assert len(lines) == 64
    said: list[str] = []
    c = tune.tune("pi-ad", "paper", "ideal", generations=2, seed=3, workers=2, training=SHORT,
                  journal=journal, say=said.append)
    assert c.params == a.params and ", 64 replayed)" in said[-1]
    assert len(journal.read_text().splitlines()) == 64     # nothing was simulated again
    for key, (lo, hi, scale) in a.provenance["search_space"].items():
        v = a.params[key]
        assert lo <= v <= hi and scale == "log", (key, v)


def test_the_tuning_chooses_between_the_declared_structural_variants(tmp_path: Path) -> None:
    """ADRC declares two disturbance models (ADRCConfig.variants): without --option both are
    searched alike, each with its own journal, and the lower training objective is kept with
    its option; a fixed option searches that variant alone, the same search as before."""
    journal = tmp_path / "j.jsonl"
    said: list[str] = []
    best = tune.tune_variants("adrc", "paper", "ideal", generations=1, seed=3, workers=2,
                              training=SHORT[:1], journal=journal, say=said.append)
    found = best.provenance["variants"]
    assert [v["options"] for v in found] == [{}, {"disturbance": "ramp"}]
    assert best.objective == min(v["objective_m"] for v in found)
    assert best.provenance["options"] == found[[v["objective_m"] for v in found].index(
        best.objective)]["options"]
    assert best.params.get("disturbance", "constant") == best.provenance["options"].get(
        "disturbance", "constant")
    assert journal.exists() and (tmp_path / "j.disturbance=ramp.jsonl").exists()
    assert "variant as configured" in said and "variant disturbance=ramp" in said
    fixed = tmp_path / "fixed.jsonl"
    ramp = tune.tune_variants("adrc", "paper", "ideal", generations=1, seed=3, workers=2,
                              training=SHORT[:1], options={"disturbance": "ramp"},
                              journal=fixed)
    assert "variants" not in ramp.provenance and fixed.exists()
    assert ramp.objective == found[1]["objective_m"]


def test_racing_takes_the_same_search_in_fewer_runs(tmp_path: Path) -> None:
    """Racing (twin/experiments/tune_search.py) stops a losing candidate's cases once they cost
    more than its target: the same seed with and without it ends on the same parameters,
    objective and best candidate's cases, with the same candidates in every generation (their
    best J said alike), in fewer runs (without it every case of every candidate with a stable
    loop runs); a journal of the raced search replays it exactly, and
    against a search without racing its cut rows are completed, not trusted."""
    three = (*SHORT, cases.Case("sine F1 0.3 s, leakage", "simple-sine-f1", {
        "duration_s": 0.3, "plant.cylinder.internal_leakage_m3_per_s_Pa": 2e-12}))
    said_raced: list[str] = []
    said_full: list[str] = []
    journal = tmp_path / "raced.jsonl"
    raced = tune.tune("pi-ad", "paper", "ideal", generations=4, seed=5, workers=2,
                      training=three, journal=journal, say=said_raced.append)
    full = tune.tune("pi-ad", "paper", "ideal", generations=4, seed=5, workers=2,
                     training=three, race=False, say=said_full.append,
                     journal=tmp_path / "full.jsonl")
    assert raced.params == full.params and raced.objective == full.objective
    assert raced.training == full.training
    best = [line.split(",")[0] for line in said_raced]
    assert best == [line.split(",")[0] for line in said_full]         # "generation k: best J"
    made, planned = raced.provenance["runs_made"], full.provenance["runs_made"]
    assert raced.runs == 32 * 4 * 3
    stable = [json.loads(line)["loop"]["cost"] == 0.0
              for line in (tmp_path / "full.jsonl").read_text().splitlines()]
    assert planned == 3 * sum(stable) and 0 < sum(stable) < 32 * 4  # an unstable loop: no run
    print(f"runs: raced {made}, without racing {planned}")
    assert made < 0.9 * planned
    rows = [json.loads(line) for line in journal.read_text().splitlines()]
    cut = [r for r in rows if r.get("complete") is False]
    assert cut and all(any(c is None for c in r["cases"]) for r in cut)
    again = tune.tune("pi-ad", "paper", "ideal", generations=4, seed=5, workers=2,
                      training=three, journal=journal)
    assert again.params == raced.params and again.provenance["runs_made"] == 0
    unraced = tune.tune("pi-ad", "paper", "ideal", generations=4, seed=5, workers=2,
                        training=three, journal=journal, race=False)
    assert unraced.params == full.params
    assert unraced.provenance["runs_made"] == sum(
        sum(c is None for c in r["cases"]) for r in cut
        if r["loop"]["cost"] == 0.0)                   # only what racing cut, nothing unstable


def test_a_journal_of_another_training_set_is_refused(tmp_path: Path) -> None:
    """A journal row's cost holds only for its setting and training set: resuming with another
    one must not replay it."""
    journal = tmp_path / "j.jsonl"
    tune.tune("pi-ad", "paper", "ideal", generations=2, seed=3, workers=2, training=SHORT,
              journal=journal)
    with pytest.raises(ConfigError, match=r"^--journal: j\.jsonl line 1 was written for "
                                          r"pi-ad/paper/ideal with 2 other training cases"):
        tune.tune("pi-ad", "paper", "ideal", generations=1, seed=3, training=SHORT[:1],
                  journal=journal)
    with pytest.raises(ConfigError, match=r"^--journal: j\.jsonl line 1 was written for "
                                          r"pi-ad/paper/ideal .*allowed: a journal of "
                                          r"pi-ad/full/ideal"):
        tune.tune("pi-ad", "full", "ideal", generations=2, seed=3, training=SHORT,
                  journal=journal)


def test_the_search_effort_and_the_setting_are_checked() -> None:
    with pytest.raises(ConfigError, match=r"^--generations: got 0; allowed: an integer >= 1"):
        tune.plan(len(tune.dimensions("pi-ad")), 4, 0)
    # equal effort: the same generations and candidates per dimension for every controller
    assert tune.plan(len(tune.dimensions("pi-ad")), 8, 12) == (32, 32 * 8 * 12)
    assert tune.plan(len(tune.dimensions("adrc")), 8, 12) == (16, 16 * 8 * 12)
    with pytest.raises(ConfigError, match=r"^tune: got controller 'open-loop'"):
        tune.check_setting("open-loop", "paper", "ideal")
    with pytest.raises(ConfigError, match=r"^--sensing: got 'lab'"):
        tune.check_setting("pi-ad", "paper", "lab")
    r = run_cli("tune", "pi-ad", "--budget", "5")
    assert r.returncode == 2 and "--budget" in r.stderr
    r = run_cli("tune", "adrc", "--option", "disturbance=foo", "--journal", os.devnull)
    assert r.returncode == 2 and "disturbance: got 'foo'" in r.stderr and "tuning" not in r.stdout


def test_an_infeasible_candidate_costs_more_than_any_feasible_one() -> None:
    """ABSMC with the paper's gains under realistic sensing diverges within milliseconds: its
    cost is 1 + the share of the run it did not survive; pi-ad in full fidelity with its shipped
    gains sits at the torque limit: 0.5 + half that share; a refused value costs 2."""
    case = SHORT[0]
    div = tune.run_case(case, "absmc", "paper", "realistic", {})
    assert div["status"] == "diverged" and 1.9 < div["cost"] <= 2.0
    sat = tune.run_case(cases.Case("sine F1 5 s", "simple-sine-f1", {"duration_s": 5.0}),
                        "pi-ad", "full", "ideal", {})
    # the run is ok (one status vocabulary); the tuning's limit constraint is its own verdict
    assert sat["status"] == "ok" and sat["at_limit"] and 0.5 < sat["cost"] < 1.0
    ok = tune.run_case(case, "pi-ad", "paper", "ideal", {})
    assert ok["status"] == "ok" and not ok["at_limit"] and ok["cost"] == ok["rms_error_m"] < 1e-3
    bad = tune.run_case(case, "pi-ad", "paper", "ideal", {"controller.kp": -1.0})
    assert bad["status"] == "refused" and bad["cost"] == 2.0


@pytest.mark.slow
def test_the_committed_tuned_values_meet_their_constraints_when_re_run() -> None:
    """Every committed setting: its training cases re-run with its values survive, are at a limit
    at most 5 % of the time, and reach the costs it records: to 1e-6 (bit for bit on the machine
    that tuned), or, for a run that moved, within the spread of that case over four more noise
    seeds (4 sqrt(2) sd: a chaotic run, where one ulp moves it as a new seed does; measured on
    MuJoCo 4.1.0: only ABSMC's realistic settings move, six cases by 1.7e-6 to 8.3e-5 of their
    cost, against seed spreads of 0.08-1.2 %; its paper-fidelity mass x 2 case diverges on three
    of the four other seeds, issue 31's overfitting to one noise draw)."""
    table = tuned.read_tuned()
    assert table, "no committed tuned parameters"
    trainings = {}
    for key, entry in table.items():
        # a tuning is re-run by the protocol it was made by (protocol 1: setpoint not aligned)
        old = entry.get("protocol", 1) == 1
        trainings[key] = [cases.Case(c["name"], c["scenario"], {
            **c["changes"], **({"sensing.align_setpoint": False} if old else {})},
            survival_only=c.get("survival_only", False)) for c in entry["training"]]
        want = cases.PROTOCOL_1_TRAINING if old else tune.training_set(
            key.split("/")[2], seeds_per_case=entry.get("seeds_per_case", 1))
        assert [c["name"] for c in entry["training"]] == [c.name for c in want], key
    jobs = [(key, case) for key, training in trainings.items() for case in training]

    def rerun(job: tuple[str, cases.Case]) -> dict:     # every setting's cases in one pool
        key, case = job
        kind, fidelity, sensing = key.split("/")
        changes = {f"controller.{k}": v for k, v in table[key]["params"].items()}
        return tune.run_case(case, kind, fidelity, sensing, changes,
                             table[key].get("protocol", 1))
    with ThreadPoolExecutor(2) as pool:
        done = list(pool.map(rerun, jobs))
    for key, entry in table.items():
        kind, fidelity, sensing = key.split("/")
        training, protocol = trainings[key], entry.get("protocol", 1)
        runs = [r for (k, _), r in zip(jobs, done, strict=True) if k == key]
        assert all(c["status"] == "ok" for c in runs), (key, runs)
        assert max(c["cost"] for c in entry["training_results"]) == entry["objective_m"], key
        for got, want, case in zip(runs, entry["training_results"], training, strict=True):
            assert got["status"] == want["status"], key
            if got["cost"] == pytest.approx(want["cost"], rel=1e-6):
                continue
            more = [cases.Case(case.name, case.scenario, {**case.changes, "seed": s})
                    for s in (11, 12, 13, 14)]
            costs = [r["cost"] for r in tune.evaluate(kind, fidelity, sensing, entry["params"],
                                                      more, workers=2, protocol=protocol)]
            spread = statistics.stdev(costs)
            assert abs(got["cost"] - want["cost"]) <= 4.0 * math.sqrt(2.0) * spread, \
                (key, case.name, got["cost"], want["cost"], spread)


def test_tuned_picks_the_values_of_the_runs_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    table = {"pi-ad/full/ideal": {"params": {"kp": 1000.0, "ki": 2000.0, "kpl": 1e-6,
                                             "tau_hp_s": 0.1}},
             "pi-ad/paper/realistic": {"params": {"kp": 500.0, "ki": 400.0, "kpl": 2e-6,
                                                  "tau_hp_s": 0.2}}}
    monkeypatch.setattr(tuned, "read_tuned", lambda path=None: table)
    full = scenario.load("simple-sine-f1", ["controller.kind=pi-ad", "controller.tuned=true",
                                            "fidelity=full"])
    ctl = assembly.build_controller(full)
    assert (ctl.kp, ctl.ki, ctl.kpl, ctl.tau) == (1000.0, 2000.0, 1e-6, 0.1)
    real = scenario.load("simple-sine-f1", ["controller.kind=pi-ad"], sensing="realistic")
    real = scenario.with_changes(real, {"controller.tuned": True})
    assert assembly.build_controller(real).kp == 500.0
    with pytest.raises(ConfigError, match=r"^controller\.tuned: no tuned parameters for "
                                          r"pi-ad/paper/ideal; tuned: pi-ad/full/ideal, "
                                          r"pi-ad/paper/realistic"):
        scenario.load("simple-sine-f1", ["controller.kind=pi-ad", "controller.tuned=true"])
    r = run_cli("run", "simple-sine", "--controller", "pi-ad", "--tuned")
    assert r.returncode == 2 and "no tuned parameters for pi-ad/paper/ideal" in r.stderr
    assert not math.isnan(json.loads(json.dumps(table))["pi-ad/full/ideal"]["params"]["kp"])


def test_a_settings_verdict_names_what_failed() -> None:
    """judged(): the RMS ranges over the paper's six and over the rest, the cases that diverged
    or sat at a limit, the largest share at a limit of the runs that finished."""
    rows = [{"name": "simple-sine", "status": "ok", "rms_error_m": 2e-6, "share_at_limit": 0.0},
            {"name": "multi-sine-f2", "status": "ok", "rms_error_m": 5e-6,
             "share_at_limit": 0.01},
            {"name": "boom-pick", "status": "diverged", "diverged_at_s": 4.8},
            {"name": "sine F1 120 s", "status": "ok", "at_limit": True, "rms_error_m": 1e-3,
             "share_at_limit": 0.3},
            {"name": "Monte-Carlo sample 1", "status": "ok", "rms_error_m": 7e-6,
             "share_at_limit": 0.0}]
    j = tune.judged(rows)
    assert j["paper"] == (2e-6, 5e-6) and j["beyond"] == (7e-6, 7e-6)
    assert j["failed"] == ["boom-pick", "sine F1 120 s"] and j["max_share_at_limit"] == 0.3
    line = tune.summary({"pi-ad/paper/ideal": {"held_out": rows}}).splitlines()[1]
    assert line.startswith("pi-ad/paper/ideal") and "boom-pick, sine F1 120 s (5 cases)" in line


def test_paper_tune_and_sweep_share_one_case_runner_and_status_vocabulary() -> None:
    """One case runner (twin.scenario.assembly.run_case) and one vocabulary, STATUSES: every
    status the committed tunings record is one of them; a refused case is 'refused' in the
    tuner and in a sweep alike."""
    from twin.experiments.sweep.execute import run_one
    from twin.experiments.sweep.spec import Run
    statuses = {r["status"] for e in tuned.read_tuned().values()
                for part in ("training_results", "held_out") for r in e[part]}
    assert statuses <= set(assembly.STATUSES)
    bad = tune.run_case(SHORT[0], "pi-ad", "paper", "ideal", {"controller.kp": -1.0})
    assert bad["status"] == "refused"

    class _Refusing:
        def scenario_of(self, run: Run) -> scenario.Scenario:
            return scenario.load("simple-sine", ["controller.kp=-1"], controller="pi-ad")
    row = run_one(_Refusing(), Run(run_id=0, inputs={}))   # type: ignore[arg-type]
    assert row["status"] == "refused" and row["message"].startswith("controller.kp: ")


def test_a_structural_option_is_fixed_for_the_search_and_kept(tmp_path: Path) -> None:
    """``--option projection=true``: every candidate runs with it, the tuned values carry it,
    a journal of the plain search is not replayed for it, and a key that is not structural is
    refused."""
    journal = tmp_path / "j.jsonl"
    t = tune.tune("pi-ad", "paper", "ideal", generations=1, seed=3, workers=2,
                  training=SHORT[:1], options={"feedforward": False}, journal=journal)
    assert t.params["feedforward"] is False and t.provenance["options"] == {"feedforward": False}
    row = json.loads(journal.read_text().splitlines()[0])
    assert row["options"] == {"feedforward": False}
    with pytest.raises(ConfigError, match=r"^--journal: j\.jsonl line 1 was written for"):
        tune.tune("pi-ad", "paper", "ideal", generations=1, seed=3, training=SHORT[:1],
                  journal=journal)
    with pytest.raises(ConfigError, match=r"^--option: got 'kp' for pi-ad; allowed: "
                                          r"feedforward$"):
        tune.check_options("pi-ad", {"kp": 1.0})
    # a bad value is refused before anything runs, naming the option and what is allowed
    with pytest.raises(ConfigError, match=r"disturbance: got 'foo'; allowed: constant, ramp$"):
        tune.check_options("adrc", {"disturbance": "foo"})
    with pytest.raises(ConfigError, match=r"projection: got 'maybe'; allowed: true or false$"):
        tune.check_options("absmc", {"projection": "maybe"})


def test_several_noise_seeds_per_training_case() -> None:
    """--seeds-per-case K: with noisy sensing each training case runs under K seeds (its own
    s and s + 1000 j), the latency cases once; a noiseless preset is left as it is; 0 refused.
    The protocol's default is two."""
    from twin.experiments.cases import TRAINING
    from twin.experiments.tune import SEEDS_PER_CASE, training_set
    one = training_set("realistic", seeds_per_case=1)
    assert SEEDS_PER_CASE == 2 and training_set("realistic") == training_set(
        "realistic", seeds_per_case=2)
    assert [c.name for c in training_set("realistic")[:2]] == [
        f"{TRAINING[0].name}, seed 1", f"{TRAINING[0].name}, seed 1001"]
    three = training_set("realistic", seeds_per_case=3)
    assert len(one) == len(TRAINING) + 2 and len(three) == 3 * len(TRAINING) + 2
    seeds = [c.changes["seed"] for c in three if not c.survival_only]
    assert len(set(seeds)) == len(seeds) == 3 * len(TRAINING)
    assert seeds[:3] == [1, 1001, 2001]
    assert [c.changes for c in three if c.survival_only] == [
        c.changes for c in one if c.survival_only]
    assert training_set("ideal", seeds_per_case=3) == training_set("ideal")
    with pytest.raises(ConfigError, match=r"^--seeds-per-case: got 0; allowed: an integer >= 1$"):
        training_set("realistic", seeds_per_case=0)


#: pid's protocol-2 values for paper fidelity and realistic sensing before the loop constraint
#: (committed until 2026-12-21): the benchmark's 120 s run diverged at 116.7 s on 8 of 8 seeds.
UNSTABLE_PID = {"kp": 983.9068515243056, "ki": 583605.8693269817, "kd": 0.0012710239141089865,
                "tf_s": 0.0009049396170542035}


def _pid_check(sensing: str = "realistic"):
    from twin.experiments import tune_loop
    nominal = tune.nominal_case(tune.training_set(sensing)[0])
    return tune_loop.loop_check("pid", lambda p: tune.case_scenario(
        nominal, "pid", "paper", sensing, p))


def test_a_loop_unstable_at_rest_costs_as_a_divergence_and_runs_no_case(tmp_path: Path
                                                                        ) -> None:
    """The loop constraint (twin/experiments/tune_loop.py): the old pid values' loop at rest
    through the realistic sensors grows at 0.163 1/s with the nominal latency of one sample
    (its worst of the three positions) and at 0.833 1/s with none (measured), so they cost
    1 + (1 - 1/(sigma T)) with the worst sigma and T = 10 s, the training cases' length; the
    committed values' loops are stable; with ideal sensing (no latency) only the nominal loop
    is checked; ABSMC has no linear form and no check. In a tuning an unstable candidate's
    journal row carries that cost and no case was run for it."""
    import math as m

    from twin.analysis import loop
    from twin.experiments import tune_loop
    check = _pid_check()
    assert check is not None and check.check.lags == (1, 0, 2) and len(check.check.parts) == 9
    assert _pid_check("ideal").check.lags == (0,)                # type: ignore[union-attr]
    changes = {f"controller.{k}": v for k, v in UNSTABLE_PID.items()}
    old = check(changes)
    ctl = assembly.build_controller(check.scn_of(changes))
    nominal = [m.log(loop.largest_pole(p, loop.controller_part(check.check.plant, ctl, p)))
               / check.check.period_s for p in check.check.parts[:3]]
    assert max(nominal) == pytest.approx(0.162851625, rel=1e-6)    # the same to the last
    assert old["growth_per_s"] == pytest.approx(0.832905853, rel=1e-6)  # bit on 4.0.1, 4.2.0
    assert old["cost"] == pytest.approx(1.0 + (1.0 - 1.0 / (old["growth_per_s"] * 10.0)),
                                        rel=1e-12)
    now = check({f"controller.{k}": v for k, v in tuned.read_tuned()["pid/paper/realistic"]
                 ["params"].items()})
    assert now["cost"] == 0.0 and now["growth_per_s"] < 0.0
    assert tune_loop.loop_check("absmc", lambda p: None) is None
    journal = tmp_path / "j.jsonl"
    tune.tune("pid", "paper", "ideal", generations=1, seed=2, workers=2, training=SHORT[:1],
              journal=journal)
    rows = [json.loads(line) for line in journal.read_text().splitlines()]
    unstable = [r for r in rows if r.get("loop", {}).get("cost", 0.0) > 0.0]
    stable = [r for r in rows if r.get("loop", {}).get("cost", 1.0) == 0.0]
    assert unstable and stable and len(unstable) + len(stable) == len(rows)
    for r in unstable:
        sigma = r["loop"]["growth_per_s"]
        assert r["cases"] == [None] and r["cost"] == pytest.approx(
            1.0 + max(0.0, 1.0 - 1.0 / (sigma * 0.3)), rel=1e-12)
    assert all(r["cases"][0] is not None for r in stable)


@pytest.mark.slow
def test_the_unstable_loop_is_the_long_runs_divergence() -> None:
    """The old pid values on the benchmark's 120 s clear F1 sine (paper fidelity, realistic
    sensing): the error's growth between 80-90 s and 100-110 s is the loop's small-signal
    growth at rest (measured 0.119 1/s against the loop's 0.129-0.163 over the three
    positions; the bound is 30 %)."""
    import numpy as np

    from twin.analysis import loop
    from twin.experiments import tune_loop
    scn = tune.case_scenario(cases.Case("clear sine F1 120 s", "simple-sine-f1", {
        **cases.CLEAR_OF_STOPS["simple-sine"], "duration_s": 120.0}),
        "pid", "paper", "realistic", {f"controller.{k}": v for k, v in UNSTABLE_PID.items()})
    scn = scenario.with_changes(scn, {"record_every": 100})
    held: dict = {}
    out = assembly.run_case(lambda: scn, lambda s, r: held.update(result=r))
    assert out["status"] == "diverged" and 110.0 < out["diverged_at_s"] < 120.0
    t, e = held["result"].t, held["result"]["e"]

    def rms(a: float, b: float) -> float:
        w = (t >= a) & (t < b)
        return float(np.sqrt(np.mean(e[w] ** 2)))
    measured = math.log(rms(100.0, 110.0) / rms(80.0, 90.0)) / 20.0
    at = tune_loop.LoopCheck(scn)
    ctl = assembly.build_controller(scn)
    rates = [math.log(loop.largest_pole(part, loop.controller_part(at.plant, ctl, part)))
             / at.period_s for part in at.parts]
    print("measured", measured, "loop", rates)
    assert 0.7 * min(rates) < measured < 1.3 * max(rates)


def test_the_reproduction_script_covers_every_committed_tuning() -> None:
    """scripts/tune_all.py (the one command that re-makes tuned.json) lists every committed
    entry's setting with the seed the entry was made with, and nothing the file lacks."""
    import importlib.util
    path = Path(__file__).resolve().parents[2] / "scripts" / "tune_all.py"
    spec = importlib.util.spec_from_file_location("tune_all", path)
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    listed = {tuned.setting_key(k, f, s): seed for k, f, s, seed in script.SETTINGS}
    committed = tuned.read_tuned()
    assert set(listed) == set(committed)
    assert {key: e["seed"] for key, e in committed.items()} == listed
