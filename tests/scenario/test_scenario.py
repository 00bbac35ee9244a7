"""Controller issue, test 8: malformed scenarios -> exit 2, one line naming the key."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import run_cli

GOOD = """\
duration_s = 0.05
[controller]
kind = "absmc"
[reference]
kind = "simple-sine"
[load]
kind = "F1"
"""

CASES = {
    "bad-toml": ("duration_s = = 1\n", "not valid TOML"),
    "unknown-key": (GOOD + "colour = 'red'\n", "colour"),
    "unknown-nested-key": (GOOD.replace('kind = "F1"', 'kind = "F1"\nforce = 3'), "load.force"),
    "wrong-type": (GOOD.replace("duration_s = 0.05", 'duration_s = "long"'), "duration_s"),
    "out-of-range": (GOOD.replace("duration_s = 0.05", "duration_s = -1.0"), "duration_s"),
    "non-finite": (GOOD.replace("duration_s = 0.05", "duration_s = nan"), "duration_s"),
    "bad-gain": (GOOD.replace('kind = "absmc"', 'kind = "absmc"\nk1 = 0.0'), "controller.k1"),
    "period-not-multiple": (GOOD.replace('kind = "absmc"', 'kind = "absmc"\nperiod_s = 1.5e-4'),
                            "controller.period_s"),
    "missing-csv": (GOOD.replace('kind = "F1"', 'kind = "table"\nfile = "nope.csv"'), "nope.csv"),
    "unknown-controller": (GOOD.replace('kind = "absmc"', 'kind = "lqr"'), "controller.kind"),
    "unknown-perturb": (GOOD + '[perturb]\n"cylinder.colour" = 2.0\n', "perturb.cylinder.colour"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_malformed_scenario(tmp_path: Path, name: str) -> None:
    text, key = CASES[name]
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    r = run_cli("run", str(f))
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in r.stderr, r.stderr


@pytest.mark.slow
def test_good_scenario_runs_and_writes_json(tmp_path: Path) -> None:
    f = tmp_path / "good.toml"
    f.write_text(GOOD)
    out = tmp_path / "m.json"
    r = subprocess.run([sys.executable, "-m", "twin.cli", "run", str(f), "--json", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "rms_error [mm]" in r.stdout
    assert "eq. 31 satisfied" in r.stdout
    import json
    assert json.loads(out.read_text())["metrics"]["duration_s"] == pytest.approx(0.05)


def test_csv_load_and_sensing(tmp_path: Path) -> None:
    from twin import scenario
    from twin.scenario import assembly
    (tmp_path / "load.csv").write_text("t_s,force_N\n0,0\n0.05,2000\n")
    f = tmp_path / "s.toml"
    f.write_text(GOOD.replace('kind = "F1"', 'kind = "table"\nfile = "load.csv"')
                 + "[sensing]\nposition_resolution_m = 1e-6\n")
    scn = scenario.load(f)
    res, m = assembly.execute(scn)
    assert res["load"][-1] == pytest.approx(2000.0 * res.t[-1] / 0.05, rel=1e-12)
    assert m["max_abs_error_m"] < 1e-3


def test_failing_eq31_is_a_warning_not_a_refusal(tmp_path: Path) -> None:
    f = tmp_path / "h1zero.toml"
    f.write_text(GOOD.replace('kind = "absmc"', 'kind = "absmc"\nh1 = 0.0'))
    r = run_cli("run", str(f))
    assert r.returncode == 0, r.stderr
    assert "warning: eq. 31 not satisfied" in r.stdout
