"""Controller issue, tests 3 and 7: the paper's claims and the golden metrics of its runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from twin import paper

GOLDEN = json.loads((Path(__file__).parent / "golden" / "paper_metrics.json").read_text())
# Same code and machine reproduce the golden values exactly; other numpy/MuJoCo builds may round
# differently, and the chattering sgn(s) makes micrometre errors sensitive to that:
REL_TOL = {"rms_error_m": 0.05, "max_abs_error_m": 0.10, "max_abs_error_after_settle_m": 0.10,
           "peak_speed_rpm": 0.01, "peak_torque_Nm": 0.01, "max_p_a_Pa": 0.01, "min_p_b_Pa": 0.01}


@pytest.fixture(scope="module")
def results() -> dict:
    return paper.run_all("paper")


def test_absmc_error_after_first_second(results) -> None:
    """ABSMC max |e| <= 0.1 mm after the first second, in all six cases."""
    for case in paper.CASES:
        assert results[case]["absmc"]["max_abs_error_after_settle_m"] <= 1e-4, case


def test_pid_error_at_least_ten_times_absmc(results) -> None:
    for case in paper.CASES:
        row = results[case]
        assert row["pid"]["rms_error_m"] >= 10.0 * row["absmc"]["rms_error_m"], case


def test_disturbed_rms_relative_to_undisturbed(results) -> None:
    """The paper's "basically unchanged" under load, measured: F1 about 3x, F2 about 12x the
    undisturbed RMS error (the claim's 3x holds for F1 only). A documented shortfall."""
    for base in ("simple-sine", "multi-sine"):
        r0 = results[base]["absmc"]["rms_error_m"]
        f1 = results[f"{base}-f1"]["absmc"]["rms_error_m"] / r0
        f2 = results[f"{base}-f2"]["absmc"]["rms_error_m"] / r0
        assert 2.0 < f1 < 3.6, (base, f1)
        assert 8.0 < f2 < 16.0, (base, f2)


def test_golden_metrics(results) -> None:
    for case, row in GOLDEN["runs"].items():
        for ctl, metrics in row.items():
            got = results[case][ctl]
            assert got["status"] == "ok", (case, ctl)
            for key, want in metrics.items():
                assert got[key] == pytest.approx(want, rel=REL_TOL[key]), (case, ctl, key)


@pytest.fixture(scope="module")
def full_results() -> dict:
    return paper.run_all("full")


def test_full_fidelity_runs_complete(full_results) -> None:
    """Controller issue, test 6: the twelve runs in full fidelity complete (no bound on the error
    yet beyond "it tracks at all"); the motor never exceeds its torque limit."""
    for case in paper.CASES:
        for ctl in paper.CONTROLLERS:
            m = full_results[case][ctl]
            assert m["status"] == "ok", (case, ctl, m)
            assert m["rms_error_m"] < 0.15, (case, ctl)
            assert m["peak_torque_Nm"] <= 13.5 + 1e-9
            assert m["min_p_a_Pa"] >= 0.0 and m["min_p_b_Pa"] >= 0.0


def test_full_fidelity_projection_tames_the_drift() -> None:
    """Measured: with free adaptation the full-fidelity ABSMC sits at the torque limit all the
    time (34 mm RMS on the simple sine); projection brings it to under 1 mm RMS."""
    m = paper.run_case("simple-sine", "absmc", "full", ("controller.projection=true",))
    assert m["status"] == "ok" and m["rms_error_m"] < 1e-3
    assert m["share_above_rated_torque"] < 0.05
