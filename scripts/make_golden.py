"""Regenerate tests/golden/paper_metrics.json deliberately: the metrics of the paper runs.

    python scripts/make_golden.py

The six cases x four controllers (ABSMC, pid, p-ff, pi-ad) at ``paper`` fidelity with ideal
sensing (the paper's case), and the same with the realistic sensing of twin/experiments/paper.py.
Run it only when a change of the physics or the controllers is intended, and say why in the commit;
tests/test_paper.py compares every run against this file with the tolerances it names.
"""

from __future__ import annotations

import json
from pathlib import Path

from twin.experiments import paper

KEYS = ("rms_error_m", "max_abs_error_m", "max_abs_error_after_settle_m", "peak_speed_rpm",
        "peak_torque_Nm", "max_p_a_Pa", "min_p_b_Pa")


def _golden(results: dict) -> dict:
    out: dict = {}
    for case, row in results.items():
        out[case] = {}
        for c, m in row.items():
            out[case][c] = ({k: m[k] for k in KEYS} if m["status"] == "ok"
                            else {"status": m["status"], "diverged_at_s": m["diverged_at_s"]})
    return out


def main() -> None:
    golden = {"fidelity": "paper", "duration_s": 20.0}
    for sensing, sets in paper.SENSINGS.items():
        results = paper.run_all("paper", {**sets, **paper.METRICS_ONLY}, workers=2)
        golden[sensing] = _golden(results)
        print(sensing)
        print(paper.table(results))
    out = Path(__file__).resolve().parent.parent / "tests" / "golden" / "paper_metrics.json"
    out.write_text(json.dumps(golden, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
