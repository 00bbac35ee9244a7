"""Regenerate tests/golden/paper_metrics.json deliberately: the metrics of the twelve paper runs.

    python scripts/make_golden.py

Run it only when a change of the physics or the controllers is intended, and say why in the
commit; tests/test_paper.py compares every run against this file with the tolerances it names.
"""

from __future__ import annotations

import json
from pathlib import Path

from twin import paper

KEYS = ("rms_error_m", "max_abs_error_m", "max_abs_error_after_settle_m", "peak_speed_rpm",
        "peak_torque_Nm", "max_p_a_Pa", "min_p_b_Pa")


def main() -> None:
    results = paper.run_all("paper")
    golden = {case: {c: {k: m[k] for k in KEYS} for c, m in row.items()}
              for case, row in results.items()}
    out = Path(__file__).resolve().parent.parent / "tests" / "golden" / "paper_metrics.json"
    out.write_text(json.dumps({"fidelity": "paper", "duration_s": 20.0, "runs": golden},
                              indent=2) + "\n", encoding="utf-8")
    print(paper.table(results))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
