"""Regenerate tests/golden/paper_metrics.json deliberately: the metrics of the paper runs.

    python scripts/make_golden.py

The six cases x four controllers (ABSMC, pid, p-ff, pi-ad) at ``paper`` fidelity with ideal
sensing (the paper's case), and the same with the realistic sensing of twin/experiments/paper.py,
each run once per noise seed in SEEDS. A run whose metrics do not move with the seed (by more
than SPREAD_REL, relative) is an **exact** golden: its values, compared tightly. A run that does
move (pressure noise through a controller that reads the pressures; a run riding a limit into
an end stop is chaotic: one ulp of noise moves it as much as a MuJoCo release does) is a
**statistical** golden: per metric the mean and the standard deviation over the seeds,
compared as means over the same seeds (tests/experiments/test_paper.py). Run it only when a
change of the physics or the controllers is intended, and say why in the commit.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Any

import mujoco

from twin.experiments import paper

KEYS = ("rms_error_m", "max_abs_error_m", "max_abs_error_after_settle_m", "peak_speed_rpm",
        "peak_torque_Nm", "max_p_a_Pa", "min_p_b_Pa")
#: The noise seeds every run is made with.
SEEDS = (0, 1, 2, 3, 4, 5)
#: Relative spread over the seeds above which a run is compared statistically.
SPREAD_REL = 1e-6


def values(m: dict[str, Any]) -> dict[str, float]:
    """The golden keys of one run's metrics (a diverged run: its divergence time)."""
    return {k: m[k] for k in KEYS} if m["status"] == "ok" else {
        "diverged_at_s": m["diverged_at_s"]}


def entry(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """One run's golden from its runs over SEEDS (module doc)."""
    statuses = [m["status"] for m in runs]
    per_seed = [values(m) for m in runs]
    keys = per_seed[0].keys()
    same = len(set(statuses)) == 1 and all(v.keys() == keys for v in per_seed)
    if same and all(abs(v[k] - per_seed[0][k]) <= SPREAD_REL * abs(per_seed[0][k])
                    for v in per_seed for k in keys):
        return {"kind": "exact", "status": statuses[0], **per_seed[0]}
    if not same:
        raise SystemExit(f"a run that finishes on some seeds and not on others: {statuses}; "
                         "a golden needs one outcome")
    return {"kind": "statistical", "status": statuses[0],
            "mean": {k: statistics.fmean(v[k] for v in per_seed) for k in keys},
            "sd": {k: statistics.stdev(v[k] for v in per_seed) for k in keys}}


def main() -> None:
    golden: dict[str, Any] = {"fidelity": "paper", "duration_s": 20.0, "seeds": list(SEEDS),
                              "made_with": f"mujoco {mujoco.__version__}"}
    for sensing, sets in paper.SENSINGS.items():
        by_seed = [paper.run_all("paper", {**sets, **paper.METRICS_ONLY, "seed": s}, workers=2)
                   for s in SEEDS]
        golden[sensing] = {case: {c: entry([r[case][c] for r in by_seed]) for c in row}
                           for case, row in by_seed[0].items()}
        print(sensing)
        print(paper.table(by_seed[0]))
    out = Path(__file__).resolve().parent.parent / "tests" / "golden" / "paper_metrics.json"
    out.write_text(json.dumps(golden, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
