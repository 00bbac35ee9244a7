"""Reproduce the committed tuned parameters (twin/control/tuned.json): every (controller,
fidelity, sensing) of SETTINGS tuned by the one procedure of twin/experiments/tune.py with its
generations (the same for every controller, tune.GENERATIONS), its noise seeds per training case
with noisy sensing (tune.SEEDS_PER_CASE) and seed, evaluated on the held-out cases, merged into
the file.

    python scripts/tune_all.py                 # every setting below (hours on 2 cores)
    python scripts/tune_all.py pi-ad/full/ideal --journal-dir /tmp/tune
    python scripts/tune_all.py --evaluate-only      # judge the committed values again

A journal per setting (``--journal-dir``, default the current folder) makes an interrupted run
resume where it stopped.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from twin.control import tuned
from twin.experiments import tune

#: The kinds tuned, every one for every setting with the same generations, and the seed.
KINDS = ("adrc", "pi-ad", "p-ff", "pid", "absmc")
#: The kinds tuned for the valve-controlled drive (``full-valve``): ABSMC is refused there and
#: pid has no committed valve values (``ddh-twin tune pid --fidelity full-valve`` makes them).
VALVE_KINDS = ("adrc", "pi-ad", "p-ff")
SEED = 1
SENSINGS = ("ideal", "realistic")
SETTINGS = (tuple((kind, fidelity, sensing, SEED) for kind in KINDS
                  for fidelity in ("paper", "full") for sensing in SENSINGS)
            + tuple((kind, "full-valve", sensing, SEED) for kind in VALVE_KINDS
                    for sensing in SENSINGS))
OUT = Path(__file__).resolve().parent.parent / "twin" / "control" / tuned.TUNED_FILE


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("only", nargs="*", help="kind/fidelity/sensing keys (default: all)")
    ap.add_argument("--journal-dir", default=".", help="where the journals go")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--evaluate-only", action="store_true",
                    help="judge the committed values on the evaluation set again, no tuning")
    args = ap.parse_args()
    if args.evaluate_only:
        for key, entry in tuned.read_tuned(OUT).items():
            if not args.only or key in args.only:
                kind, fidelity, sensing = key.split("/")
                held = tune.evaluate(kind, fidelity, sensing, entry["params"],
                                     workers=args.workers)
                tune.record_evaluation(key, held, OUT)
                print(f"== {key}: judged on {len(held)} cases", flush=True)
        print(tune.summary(tuned.read_tuned(OUT)))
        return 0
    for kind, fidelity, sensing, seed in SETTINGS:
        key = tuned.setting_key(kind, fidelity, sensing)
        if args.only and key not in args.only:
            continue
        journal = Path(args.journal_dir) / f"tune-{kind}-{fidelity}-{sensing}.jsonl"
        print(f"== {key}: {tune.GENERATIONS} generations, seed {seed}", flush=True)
        result = tune.tune_variants(kind, fidelity, sensing, seed=seed,
                                    workers=args.workers, journal=journal, say=tune.stderr)
        held = tune.evaluate(kind, fidelity, sensing, result.params, workers=args.workers)
        tune.record(result, held, OUT)
        print(tune.report(result, held), flush=True)
    print(tune.summary(tuned.read_tuned(OUT)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
