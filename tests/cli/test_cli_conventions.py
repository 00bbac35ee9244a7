"""One command-line convention (issues 30 and 35): the recording flags through one helper and
checked before any run (no viewer, no display, nobody at the address: one line, exit 2),
``analyze frequency --json``, the scenario positional for replay and calibrate (``--scenario``
kept), a diverged run's JSON written with null metrics."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from twin import scenario
from twin.rig import log as rig_log
from twin.simulation.metrics import METRIC_KEYS


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize("command", [["run", "simple-sine"],
                                     ["analyze", "frequency", "simple-sine"]])
def test_connect_to_nobody_fails_fast_in_one_line(command: list[str]) -> None:
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    r = run_cli(*command, "--connect", url)
    assert r.returncode == 2 and r.stdout == "", r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ddh-twin: error: --connect: no viewer "
                                                   f"answers at {url}"), r.stderr


def test_spawn_without_a_display_fails_fast(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    r = run_cli("run", "simple-sine", "--spawn")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip() == ("ddh-twin: error: --spawn: no display (neither DISPLAY nor "
                                "WAYLAND_DISPLAY is set); allowed: --rrd FILE and open it "
                                "elsewhere, or --connect URL")


def test_spawn_without_a_viewer_fails_fast(monkeypatch: pytest.MonkeyPatch) -> None:
    from twin.cli import recording
    monkeypatch.setattr(recording, "viewer_executable", lambda: None)
    r = run_cli("run", "simple-sine", "--spawn")
    assert r.returncode == 2 and "--spawn: no rerun viewer executable found" in r.stderr


@pytest.mark.parametrize(("args", "says"), [
    (["--rrd", "a.rrd", "--save", "b.rrd"], "--save b.rrd: the recording is already a.rrd"),
    (["--connect", "http://127.0.0.1:9876"], "--connect: got 'http://127.0.0.1:9876'"),
    (["--connect", "rerun+http://:9876/proxy"], "--connect: got 'rerun+http://:9876/proxy', "
                                                "no host"),
    (["--spawn", "--connect", "rerun+http://127.0.0.1:9876/proxy"], "--spawn and --connect"),
    (["--rrd", "x.json", "--json", "x.json"], "--json and --rrd: both x.json"),
])
def test_recording_flags_are_checked_first(args: list[str], says: str, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    r = run_cli("run", "simple-sine", *args)
    assert r.returncode == 2 and says in r.stderr and r.stdout == "", r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())                 # nothing written


def test_a_diverged_run_still_writes_its_json(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    r = run_cli("run", "open-loop-step", "--set", "dt_s=4e-3", "--set", "duration_s=20.0",
                "--set", "x0_m=0.01", "--set", "fidelity=paper", "--json", str(out))
    assert r.returncode == 3
    data = json.loads(out.read_text())
    assert data["status"] == "diverged" and data["diverged_at_s"] > 0.0
    assert r.stderr.strip().endswith(data["error"])
    assert data["metrics"] == {k: None for k in METRIC_KEYS}


def test_analyze_frequency_writes_json(tmp_path: Path) -> None:
    out = tmp_path / "f.json"
    r = run_cli("analyze", "frequency", "simple-sine", "--at", "0.1", "--at", "0.3",
                "--controller", "pi-ad", "--json", str(out))
    assert r.returncode == 0, r.stderr
    data = json.loads(out.read_text())
    assert data["scenario"] == "simple-sine" and data["output_unit"] == "m"
    a, b = data["positions"]
    assert (a["x_m"], b["x_m"]) == (0.1, 0.3)
    for p in (a, b):        # the linearised mode against the analytic one (docs/verification)
        assert p["f_n_Hz"] == pytest.approx(p["analytic_f_n_Hz"], rel=3e-4)
        assert 0.0 < p["zeta"] < 0.01 and len(p["bode"]) == 25
    # the table prints what the JSON holds
    assert f"{a['f_n_Hz']:9.2f}" in r.stdout and f"{a['bode'][0]['gain_dB']:10.2f}" in r.stdout
    rows = data["loop"]["rows"]
    assert [row["x_m"] for row in rows] == [0.1, 0.3] and all(row["stable"] for row in rows)
    assert data["loop"]["controller"] == "pi-ad" and data["loop"]["period_s"] == 1e-4
    assert 1.9 < rows[0]["gain_margin"] < 3.0


def _log(tmp_path: Path) -> Path:
    base = scenario.load("open-loop-step", ["fidelity=paper", "x0_m=0.2", "duration_s=0.3"])
    t = np.arange(0.0, 0.3 + 1e-9, 1e-3)
    n = np.interp(t, [0.0, 0.1, 0.12, 0.3], [0.0, 0.0, 3.0, 3.0])
    path = tmp_path / "rig.csv"
    rig_log.write_csv(rig_log.synthesize(base, t, n, seed=1), path)
    return path


def test_replay_takes_the_scenario_positionally_or_as_the_old_flag(tmp_path: Path) -> None:
    log = _log(tmp_path)
    sets = ["--set", "fidelity=paper", "--set", "x0_m=0.2"]
    a = run_cli("replay", str(log), "open-loop-step", *sets)
    b = run_cli("replay", str(log), "--scenario", "open-loop-step", *sets)
    assert a.returncode == b.returncode == 0, a.stderr + b.stderr
    assert a.stdout == b.stdout and "x" in a.stdout
    c = run_cli("replay", str(log), "open-loop-step", "--scenario", "simple-sine")
    assert c.returncode == 2 and "allowed: one of the two" in c.stderr
    d = run_cli("replay", str(log))
    assert d.returncode == 2 and "replay LOG SCENARIO" in d.stderr


@pytest.mark.parametrize(("assignment", "says"), [
    ("controller.kidn=pid", "controller.kidn: unknown key for kind 'absmc' (did you mean kind?)"),
    ("sensing.dleay_samples=2", "sensing.dleay_samples: unknown key (did you mean "
                                "delay_samples?); allowed:"),
    ("plant.cylinder.mass_gk=3", "plant.cylinder.mass_gk: unknown key (did you mean mass_kg?)"),
    ("plant.cylindre.mass_kg=3", "plant.cylindre: unknown section (did you mean cylinder?)"),
    ("duratoin_s=3", "duratoin_s: unknown key (did you mean duration_s?)"),
    ("controller.kind=pdi", "controller.kind: got 'pdi' (did you mean pid?)"),
    ("sensing.zzz=1", "sensing.zzz: unknown key; allowed:"),       # nothing near: no guess
])
def test_a_misspelt_key_gets_the_nearest_one(assignment: str, says: str) -> None:
    r = run_cli("run", "simple-sine", "--set", assignment)
    assert r.returncode == 2 and r.stderr.startswith(f"ddh-twin: error: {says}"), r.stderr
    assert "kind ''" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_the_run_header_says_the_gains_are_tuned() -> None:
    r = run_cli("run", "simple-sine-f1", "--controller", "pi-ad", "--tuned", "--set",
                "duration_s=0.05")
    head = r.stdout.splitlines()[0]
    assert head.startswith("simple-sine-f1  (paper fidelity, ideal sensing, pi-ad*, 0.05 s")
    plain = run_cli("run", "simple-sine-f1", "--controller", "pi-ad", "--set", "duration_s=0.05")
    assert ", pi-ad, 0.05 s" in plain.stdout.splitlines()[0] and "*" not in plain.stdout


def test_the_tune_report_aligns_and_shows_no_nan() -> None:
    from twin.experiments.tune import Tuning, report
    tuning = Tuning(kind="pi-ad", fidelity="paper", sensing="ideal", params={"kp": 1.0},
                    objective=1e-5, training=[], runs=8, provenance={})
    text = report(tuning, [
        {"name": "simple-sine", "status": "ok", "rms_error_m": 2e-5, "share_at_limit": 0.0},
        {"name": "mid-stroke-start-long", "status": "diverged"},
        {"name": "f2", "status": "ok", "rms_error_m": 3e-5, "share_at_limit": float("nan")}])
    rows = text.splitlines()[1:]
    assert "nan" not in text and len({row.index("at a limit") for row in rows}) == 1
    assert rows[1].endswith("diverged  at a limit      -")


def test_the_usage_page_lists_every_shipped_scenario() -> None:
    from twin.core.files import shipped
    text = (Path(__file__).resolve().parents[2] / "docs" / "usage.md").read_text(encoding="utf-8")
    part = text[text.index("Shipped scenarios (`ddh-twin list`)"):][:800]
    assert all(f"`{name}`" in part for name in shipped()), sorted(shipped())


def test_what_the_docs_examples_write_is_ignored_by_git() -> None:
    import subprocess
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        pytest.skip("not a git checkout (an installed copy)")
    names = ["b.json", "bode.png", "energy.json", "energy.png", "calibrated.toml", "run.rrd",
             "mass_sweep-results.csv", "mass_sweep-results.parquet", "runs/run00001.rrd",
             "figures/fig6_paper.rrd"]
    r = subprocess.run(["git", "check-ignore", *names], cwd=root, capture_output=True,
                       text=True)
    assert sorted(r.stdout.split()) == sorted(names)
