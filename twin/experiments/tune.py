"""One tuning procedure for every controller: the same optimiser, budget and objective, a stated
training set, and the tuned parameters kept as data with their provenance.

**Setting.** A controller is tuned for the setting it is judged in: a fidelity (``paper`` |
``full`` | ``full-valve``, the valve drive) and a sensor preset (``ideal`` | ``realistic``).

**Search space.** The fields the controller's config declares tunable
(``ControllerConfig.tunables()``: range and scale; a list field such as ABSMC's lambda is one
dimension per element), log-scaled fields searched in log10. Structural options (projection,
initial estimates, feed-forward, switching) stay as the config gives them, or as ``options``
(``--option KEY=VALUE``) fixes them for the whole search; they are kept with the tuned values,
so a tuning of ABSMC with a boundary layer and projection is that controller when it runs. A
controller may declare structural variants the procedure itself chooses between
(``ControllerConfig.variants``, e.g. ADRC's two disturbance models): each is searched alike
and the lowest training objective is kept (:func:`tune_variants`).

**Objective** (the same for all; smaller is better; docs/protocol.md), over the training cases:

    J = max over cases of c_i,     c_i = RMS error [m]                  when the run survives
                                         and meets every constraint
                                   c_i = 1 + (1 - t_div / T)            when it diverges at t_div
                                   c_i = 0.5 + (the worst broken constraint's excess) / 2
                                   c_i = 2                              when the values are refused
    J = 1 + max(0, 1 - 1 / (sigma T))    when the loop linearised at rest grows at sigma > 0
                                         (twin/experiments/tune_loop.py; no case is run)

The constraints every controller meets alike: at a drive limit at most LIMIT_SHARE of the time;
command activity (the command's total variation) at most ACTIVITY_LIMIT times the reference's
own (the feed-forward's, twin.simulation.metrics.reference_activity); the winding below its
temperature limit; and, under sensing with latency, the training's latency-mismatch cases
survived (the setpoint aligned to the nominal latency while the sensors lag one sample more or
less; these cases count only by surviving and meeting the constraints, their RMS being the
mismatch's own one-sample error, the same for every controller). Any infeasible candidate
costs more than any feasible one, and the worst case's RMS is minimised. A controller with a
linear form at rest (pid, p-ff, pi-ad, adrc) must also have a stable small-signal loop there,
through the setting's sensors (twin/experiments/tune_loop.py: a slowly growing mode hides
under the error for longer than a training case lasts); ABSMC has none.

**Optimiser.** scipy's differential evolution (``best1bin``, mutation 0.5-1, recombination
0.7, Latin-hypercube start, no gradient polish, ``updating = "deferred"`` so a generation's
candidates run in parallel on threads; the compiled loop releases the GIL). Why it: global,
derivative-free and bounded, indifferent to the discontinuities a divergence makes, in scipy
already, and reproducible from its seed (CMA-ES would need a new dependency). **Racing**
(twin/experiments/tune_search.py): a trial whose cases already cost more than the population
member it would replace loses whatever its other cases cost, so they are not run; the search
is exactly the one without racing (same candidates, same result), in fewer runs.

**Equal search effort**: every controller gets the same number of generations
(:data:`GENERATIONS`) and the same POPSIZE candidates per searched dimension, so the runs
(candidates x training cases x generations) grow with the dimensions alike (:func:`plan`).
Every evaluation goes to a journal (one JSON line per candidate); a run started again with the
same journal replays it (same seed, same candidates) and so resumes where it stopped.

**Training and held-out sets** are disjoint and stated in twin/experiments/cases.py
(:data:`TRAINING`, :data:`JUDGED`, :data:`HELD_OUT`, :data:`EVALUATION`): training on perturbed
plants of the loaded simple sine clear of the end stops (10 s, each parameter on both sides of
nominal, a noise seed per plant) and the setting's latency-mismatch cases
(:func:`training_set`), evaluation on the judged cases, on the paper's six cases with the
nominal plant (20 s) and on other loads, starts, long runs, a Monte-Carlo sample and the boom.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from twin import scenario
from twin.control import CONTROLLERS
from twin.control.tuned import SETTINGS, setting_changes, setting_sized
from twin.core.config import from_fields
from twin.core.errors import ConfigError
from twin.experiments.cases import EVALUATION, TRAINING, Case
from twin.experiments.tune_loop import loop_check
from twin.experiments.tune_search import (  # the search space and its bookkeeping
    Dimension,
    Race,
    decode,
    dimensions,
    journal_stamp,
    read_journal,
    worst_of,
)
from twin.experiments.tuned_file import (  # the committed file: written and summarised there
    judged,
    record,
    record_evaluation,
    report,
    summary,
)
from twin.physics.sensing import PRESETS
from twin.scenario import assembly
from twin.simulation.metrics import METRICS_RECORD_EVERY

__all__ = ["judged", "record", "record_evaluation", "report", "summary", "tune", "evaluate",
           "run_case", "training_set", "plan", "dimensions", "decode", "Dimension",
           "tune_variants"]

#: A run at a drive limit longer than this share of its steps is not tracking (infeasible).
LIMIT_SHARE = 0.05
#: A command varying more than this many times the reference's own is infeasible (measured on
#: the judged F1 cases, paper fidelity: the tuned baselines 1.02-1.21, tuned ABSMC 2.4-3.2 with
#: ideal and 23-28 with realistic sensing).
ACTIVITY_LIMIT = 3.0
#: The generations of every tuning (equal search effort).
GENERATIONS = 12
#: The protocol's noise seeds per training case with noisy sensing (:func:`training_set`): every
#: case runs under its own seed s and s + 1000, the worse counting (docs/protocol.md).
SEEDS_PER_CASE = 2
#: The version of the protocol a tuning in tuned.json was made by (1: before docs/protocol.md:
#: setpoint not aligned, training from the end stop, no effort constraint, budgets unequal).
PROTOCOL = 2
#: DE's population per dimension, its mutation and recombination.
POPSIZE, MUTATION, RECOMBINATION = 8, (0.5, 1.0), 0.7


def check_setting(kind: str, fidelity: str, sensing: str) -> None:
    if kind not in CONTROLLERS or not CONTROLLERS[kind].tunables():
        allowed = [k for k, c in CONTROLLERS.items() if c.tunables()]
        raise ConfigError(f"tune: got controller {kind!r}; allowed: {', '.join(allowed)}")
    if fidelity not in SETTINGS:
        raise ConfigError(f"--fidelity: got {fidelity!r}; allowed: {', '.join(SETTINGS)}")
    if kind == "absmc" and "plant.circuit.topology" in setting_changes(fidelity):
        raise ConfigError(f"tune: got absmc for {fidelity}; allowed: the valve drive's kinds "
                          "(pid, p-ff, pi-ad, adrc): ABSMC's law is the DDH's")
    if sensing not in PRESETS:
        raise ConfigError(f"--sensing: got {sensing!r}; allowed: {', '.join(PRESETS)}")


def case_scenario(case: Case, kind: str, fidelity: str, sensing: str,
                  params: Mapping[str, Any]) -> scenario.Scenario:
    """The scenario of one case for a controller and setting with the given parameters."""
    scn = scenario.with_changes(scenario.load(case.scenario), {
        "controller.kind": kind, **params, **setting_changes(fidelity),
        "sensing.preset": sensing, **case.changes, "record_every": METRICS_RECORD_EVERY})
    return scenario.with_changes(scn, setting_sized(scn))


def run_case(case: Case, kind: str, fidelity: str, sensing: str,
             params: Mapping[str, Any], protocol: int = PROTOCOL) -> dict[str, Any]:
    """One case (twin.scenario.assembly.run_case, the one case runner and status vocabulary):
    its cost (module doc; ``protocol = 1``: the cost the tunings before the protocol were made
    by, without the activity and winding constraints), its status and what it measured;
    ``at_limit``: the tuning's
    constraint on the share of time at a drive limit broken (the run itself is ok)."""
    try:
        scn = case_scenario(case, kind, fidelity, sensing, params)
    except ConfigError as err:
        return {"cost": 2.0, "status": "refused", "message": str(err)}
    out = assembly.run_case(lambda: scn)
    if out["status"] == "refused":
        return {"cost": 2.0, "status": "refused", "message": out["message"]}
    if out["status"] == "diverged":
        t = float(out["diverged_at_s"])
        return {"cost": 1.0 + (1.0 - t / scn.duration_s), "status": "diverged",
                "diverged_at_s": t}
    share = out["share_at_limit"]
    rms = out["rms_error_m"]
    if not math.isfinite(rms):
        return {"cost": 1.0, "status": "diverged", "diverged_at_s": scn.duration_s}
    at_limit = share > LIMIT_SHARE
    activity = float(out.get("command_activity_ratio", math.nan))
    hot = float(out.get("winding_temperature_max_C", -math.inf))
    limit_C = scn.true_plant.electrical.winding_limit_C
    excess = [share] if at_limit else []
    if activity > ACTIVITY_LIMIT and protocol >= 2:
        excess.append(1.0 - ACTIVITY_LIMIT / activity)
    if hot > limit_C and protocol >= 2:
        excess.append(min(1.0, (hot - limit_C) / limit_C))
    tracked = 0.0 if case.survival_only else rms
    return {"cost": 0.5 + 0.5 * max(excess) if excess else tracked, "status": "ok",
            "at_limit": at_limit, "rms_error_m": rms, "max_abs_error_after_settle_m":
            out.get("max_abs_error_after_settle_m", math.nan), "share_at_limit": share,
            "command_activity_ratio": activity, "too_active": activity > ACTIVITY_LIMIT,
            "winding_temperature_max_C": hot}


def plan(n_dims: int, n_cases: int, generations: int) -> tuple[int, int]:
    """(population, runs): POPSIZE candidates per dimension over ``generations`` generations of
    ``n_cases`` training runs each (equal search effort, module doc)."""
    if generations < 1:
        raise ConfigError(f"--generations: got {generations}; allowed: an integer >= 1")
    pop = POPSIZE * n_dims
    return pop, pop * n_cases * generations


def training_set(sensing: str, base: Sequence[Case] = TRAINING,
                 seeds_per_case: int = SEEDS_PER_CASE) -> tuple[Case, ...]:
    """The training cases of a setting: ``base`` (each run under ``seeds_per_case`` noise seeds
    when the sensing preset is noisy: its own seed s and s + 1000 j for j = 1 .. k - 1; a
    noiseless preset's runs do not depend on a seed) and, when the preset has a latency of d
    samples, the latency-mismatch cases: the nominal plant on the first case's run with the
    sensors lagging d + 1 and d - 1 (when d >= 1) samples, the setpoint aligned to d."""
    if type(seeds_per_case) is not int or seeds_per_case < 1:
        raise ConfigError(f"--seeds-per-case: got {seeds_per_case!r}; allowed: an integer >= 1")
    if seeds_per_case > 1 and any(k.endswith(("_noise_Pa", "_noise_m", "_resolution_m")) and v
                                  for k, v in PRESETS[sensing].items()):     # a noisy preset
        seeds = [(c, int(c.changes.get("seed", 0)) + 1000 * j)
                 for c in base for j in range(seeds_per_case)]
        base = tuple(Case(f"{c.name}, seed {s}", c.scenario, {**c.changes, "seed": s},
                          c.survival_only) for c, s in seeds)
    d = int(PRESETS[sensing].get("delay_samples", 0))
    if d == 0 or not base:
        return tuple(base)
    first = base[0]
    keep = nominal_case(first).changes
    extra = [Case(f"latency {lag} samples, aligned to {d}", first.scenario,
                  {**keep, "sensing.delay_samples": lag, "sensing.assumed_delay_samples": d,
                   "seed": 100 + lag}, survival_only=True)
             for lag in (d + 1, d - 1) if lag >= 0]
    return (*base, *extra)


def nominal_case(case: Case) -> Case:
    """``case`` on the nominal plant: its changes without the perturbations."""
    return Case("nominal", case.scenario, {k: v for k, v in case.changes.items()
                                           if not k.startswith("perturb.")})


@dataclass
class Tuning:
    """The outcome of :func:`tune`: the best parameters, their cost and the provenance."""

    kind: str
    fidelity: str
    sensing: str
    params: dict[str, Any]
    objective: float
    training: list[dict[str, Any]]
    runs: int
    provenance: dict[str, Any]


def check_options(kind: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """The structural options of a tuning as typed controller changes, or a ConfigError naming
    the kind's structural fields."""
    cfg = CONTROLLERS[kind]
    for key in options:
        if key not in cfg.structural:
            raise ConfigError(f"--option: got {key!r} for {kind}; allowed: "
                              f"{', '.join(cfg.structural) or 'none (no structural options)'}")
    from_fields(cfg, dict(options), "--option", f" for {kind}")    # the values, before a run
    return {f"controller.{k}": v for k, v in options.items()}


def tune(kind: str, fidelity: str, sensing: str, *, generations: int = GENERATIONS,
         seed: int = 0, workers: int = 2, journal: Path | None = None,
         training: Sequence[Case] | None = None, options: Mapping[str, Any] | None = None,
         say: Callable[[str], None] | None = None,
         seeds_per_case: int = SEEDS_PER_CASE, race: bool = True) -> Tuning:
    """Tune ``kind`` for (fidelity, sensing) by the procedure of the module doc, its structural
    ``options`` fixed; ``seeds_per_case`` noise seeds per training case (:func:`training_set`);
    ``race``: stop a losing candidate's cases early (twin/experiments/tune_search.py: exact,
    the same search in fewer runs)."""
    from scipy.optimize import differential_evolution
    check_setting(kind, fidelity, sensing)
    fixed = check_options(kind, options or {})
    training = tuple(training or training_set(sensing, seeds_per_case=seeds_per_case))
    dims = dimensions(kind)
    pop, budget = plan(len(dims), len(training), generations)
    generations -= 1                       # scipy's maxiter: the generations after the first
    stamp = journal_stamp(kind, fidelity, sensing, training, options or {})
    done = read_journal(journal, stamp)
    counter = {"runs": 0, "replayed": 0, "cut": 0}
    racing = Race(len(training), enabled=race)
    out = open(journal, "a", encoding="utf-8") if journal is not None else None  # noqa: SIM115
    say = say or (lambda s: None)

    nominal = nominal_case(training[0])
    stability = loop_check(kind, lambda p: case_scenario(nominal, kind, fidelity, sensing, p))

    def cost(x: Sequence[float], bound: float = math.inf) -> float:
        key = json.dumps([float(v) for v in x])
        row = done.get(key)
        params = {**fixed, **decode(dims, list(x))}
        lp = (row or {}).get("loop")
        if stability is not None and (lp is None or lp.get("check") != stability.describe):
            lp = stability(params)         # a row of another check (or none) is checked anew
        if lp is not None and lp["cost"] > 0.0:       # an unstable loop: no case is run
            if row is not None and row.get("loop") == lp:
                counter["replayed"] += 1
            else:
                counter["cut"] += 1
                write(key, float(lp["cost"]), list(row["cases"]) if row else
                      [None] * len(training), lp)
            return float(lp["cost"])
        if row is not None and (row["complete"] or row["cost"] > bound):
            counter["replayed"] += 1
            return float(row["cost"])
        worst, cases, complete, runs = worst_of(
            row["cases"] if row else [None] * len(training), racing.order(),
            lambda i: run_case(training[i], kind, fidelity, sensing, params), bound)
        counter["runs"] += runs
        if complete:
            racing.was_worst(max(range(len(cases)), key=lambda i: float(cases[i]["cost"])))
        else:
            counter["cut"] += 1
        write(key, worst, cases, lp)
        return worst

    def write(key: str, worst: float, cases: list[Any], lp: dict[str, Any] | None) -> None:
        complete = all(c is not None for c in cases)
        done[key] = {"cost": worst, "cases": cases, "complete": complete, "loop": lp}
        if out is not None:
            out.write(json.dumps({"x": key, "cost": worst, "cases": cases,
                                  **({} if complete else {"complete": False}),
                                  **({"loop": lp} if lp else {}), **stamp}) + "\n")
            out.flush()

    start = time.perf_counter()
    generation = [0]

    def progress(intermediate_result: Any) -> None:
        racing.population(intermediate_result.population_energies)
        generation[0] += 1
        say(f"generation {generation[0]}/{generations + 1}: best J = "
            f"{float(intermediate_result.fun) * 1e3:.4g} mm, {counter['runs']} runs "
            f"({counter['cut']} losing candidates stopped early, {counter['replayed']} "
            f"replayed), {time.perf_counter() - start:.0f} s")

    try:
        with ThreadPoolExecutor(max(1, workers)) as pool:
            res = differential_evolution(
                cost, [d.bounds for d in dims], strategy="best1bin", maxiter=generations,
                popsize=POPSIZE, mutation=MUTATION, recombination=RECOMBINATION, seed=seed,
                polish=False, init="latinhypercube", updating="deferred",
                workers=racing.mapper(pool.map, cost), tol=0.0, atol=0.0, callback=progress)
    finally:
        if out is not None:
            out.close()
    best = {**fixed, **decode(dims, list(res.x))}
    cases = [c if c is not None else run_case(training[i], kind, fidelity, sensing, best)
             for i, c in enumerate(done[json.dumps([float(v) for v in res.x])]["cases"])]
    provenance = {
        "procedure": (f"scipy differential_evolution best1bin, population {pop} "
                      f"({POPSIZE} x {len(dims)} dimensions), mutation {MUTATION}, recombination "
                      f"{RECOMBINATION}, Latin-hypercube start, no polish, {generations + 1} "
                      "generations"),
        "search_space": {d.label: [d.tunable.lo, d.tunable.hi, d.tunable.scale] for d in dims},
        "budget_runs": budget, "runs": int(res.nfev) * len(training), "seed": seed,
        "runs_made": counter["runs"], "racing": race,
        "protocol": PROTOCOL, "options": dict(options or {}), "seeds_per_case": seeds_per_case,
        "objective": ("worst RMS error over the training cases [m]; a diverged run costs "
                      "1 + (1 - t/T); a run at a drive limit more than "
                      f"{LIMIT_SHARE:.0%} of the time, with a command activity above "
                      f"{ACTIVITY_LIMIT:g} x the reference's or the winding over its limit "
                      "0.5 + half the worst excess; a loop unstable at rest (linearised, "
                      "growth sigma) 1 + max(0, 1 - 1/(sigma T)), no case run"),
        "loop_check": stability.describe if stability else "none (no linear form)",
        "training": [{"name": c.name, "scenario": c.scenario, "changes": dict(c.changes),
                      **({"survival_only": True} if c.survival_only else {})}
                     for c in training],
        "wall_s": round(time.perf_counter() - start, 1),   # of this invocation
        "replayed_from_journal": counter["replayed"],
        "date": datetime.now(UTC).strftime("%Y-%m-%d"),
    }
    return Tuning(kind, fidelity, sensing, {k.removeprefix("controller."): v
                                            for k, v in best.items()},
                  float(res.fun), cases, int(res.nfev) * len(training), provenance)


def tune_variants(kind: str, fidelity: str, sensing: str, *,
                  options: Mapping[str, Any] | None = None, journal: Path | None = None,
                  say: Callable[[str], None] | None = None, **kw: Any) -> Tuning:
    """:func:`tune` for each structural variant the controller declares
    (``ControllerConfig.variants``) unless ``options`` fixes one: each variant is its own
    search (its own journal, ``NAME.KEY=VALUE.jsonl``; a fixed one keeps ``journal``) and the
    lowest training objective is kept (the first on a tie); the provenance lists every
    variant's objective."""
    variants = [dict(options)] if options else [dict(v) for v in CONTROLLERS[kind].variants]
    found = []
    for v in variants:
        tag = "" if options else ".".join(f"{k}={val}" for k, val in sorted(v.items()))
        j = journal if journal is None or not tag else journal.with_name(
            f"{journal.stem}.{tag}{journal.suffix}")
        if len(variants) > 1 and say is not None:
            say(f"variant {tag or 'as configured'}")
        found.append(tune(kind, fidelity, sensing, options=v, journal=j, say=say, **kw))
    best = min(found, key=lambda t: t.objective)
    if len(found) > 1:
        best.provenance["variants"] = [
            {"options": t.provenance["options"], "objective_m": t.objective,
             "runs_made": t.provenance["runs_made"], "wall_s": t.provenance["wall_s"]}
            for t in found]
    return best


def evaluate(kind: str, fidelity: str, sensing: str, params: Mapping[str, Any],
             cases: Sequence[Case] = EVALUATION, workers: int = 2, protocol: int = PROTOCOL
             ) -> list[dict[str, Any]]:
    """The evaluation cases (default: every held-out case, :data:`EVALUATION`) with the given
    controller parameters (keys as in the config), costed by ``protocol``."""
    changes = {f"controller.{k}": v for k, v in params.items()}
    with ThreadPoolExecutor(max(1, workers)) as pool:
        rows = list(pool.map(lambda c: run_case(c, kind, fidelity, sensing, changes, protocol),
                             cases))
    return [{"name": c.name, **r} for c, r in zip(cases, rows, strict=True)]


def stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def command(args: Any) -> int:
    """``ddh-twin tune``: tune a controller for a setting, resumable (Ctrl-C: exit 130)."""
    from twin.control.plugins import kind_of
    from twin.core.errors import EXIT_INTERRUPTED
    from twin.core.files import check_writable
    args.kind = kind_of(args.kind, "tune")
    check_setting(args.kind, args.fidelity, args.sensing)
    if args.workers < 1:
        raise ConfigError(f"--workers: got {args.workers}; allowed: an integer >= 1")
    key = f"{args.kind}-{args.fidelity}-{args.sensing}"
    journal = Path(args.journal) if args.journal else Path(f"tune-{key}.jsonl")
    out = Path(args.out)
    for path, what in ((journal, "--journal"), (out, "--out")):
        if not path.exists():
            check_writable(path, what)
    from twin.core.files import parse_assignment
    options = dict(parse_assignment(o, "--option") for o in (args.option or []))
    check_options(args.kind, options)
    dims = dimensions(args.kind)
    training = training_set(args.sensing, seeds_per_case=args.seeds_per_case)
    pop, runs = plan(len(dims), len(training), args.generations)
    print(f"tuning {args.kind} for {args.fidelity} fidelity, {args.sensing} sensing: "
          f"{len(dims)} parameters, population {pop}, {args.generations} generations, "
          f"{runs} runs of {len(training)} training cases; journal {journal}")
    try:
        result = tune_variants(args.kind, args.fidelity, args.sensing,
                               generations=args.generations, options=options, seed=args.seed,
                               workers=args.workers, journal=journal, say=stderr,
                               seeds_per_case=args.seeds_per_case)
    except KeyboardInterrupt:
        print(f"ddh-twin: tuning interrupted; the same command resumes from {journal}",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    held = evaluate(args.kind, args.fidelity, args.sensing, result.params,
                         workers=args.workers)
    record(result, held, out)
    print(report(result, held))
    print(f"written to {out}")
    return 0
