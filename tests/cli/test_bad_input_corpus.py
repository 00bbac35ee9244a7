"""A corpus of plausible mistakes, end to end through the command line (issue 15): each one is
exit 2, at most three lines on stderr naming what was wrong, no traceback, and the folder it ran
in is left exactly as it was (nothing created or changed), refused before anything simulates."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import run_cli

SCENARIO = 'duration_s = 0.2\n[reference]\nkind = "simple-sine"\n[controller]\nkind = "pid"\n'
SWEEP = 'base = "simple-sine"\n[set]\nduration_s = 0.2\n[grid]\n"seed" = [0, 1]\n'
CSV_HEADER = "t_s,position_m\n"

#: (name, files to create {name: bytes | str}, argv, text the error must contain)
CASES: list[tuple[str, dict[str, bytes | str], list[str], str]] = [
    # files that are not what they should be
    ("utf16 scenario", {"s.toml": SCENARIO.encode("utf-16")}, ["run", "s.toml"], "UTF-16"),
    ("latin1 scenario", {"s.toml": ('description = "caf\xe9"\n' + SCENARIO).encode("latin-1")},
     ["run", "s.toml"], "not UTF-8"),
    ("binary scenario", {"s.toml": b"PK\x03\x04\x00\x00binary"}, ["run", "s.toml"], "s.toml"),
    ("rrd as scenario", {"s.rrd": b"RRF2\x00\x00\x00\x01" * 10}, ["run", "s.rrd"], "s.rrd"),
    ("not toml", {"s.toml": "duration_s = = 1\n"}, ["run", "s.toml"], "not valid TOML"),
    ("empty scenario", {"s.toml": ""}, ["run", "s.toml"], "duration_s"),
    ("missing file", {}, ["run", "nope.toml"], "nope.toml"),
    ("utf16 sweep", {"w.toml": SWEEP.encode("utf-16")}, ["sweep", "w.toml"], "UTF-16"),
    ("binary sweep", {"w.toml": b"\x00\x01\x02parquet"}, ["sweep", "w.toml"], "w.toml"),
    ("utf16 csv", {"s.toml": SCENARIO.replace('kind = "simple-sine"',
                                              'kind = "table"\nfile = "r.csv"'),
                   "r.csv": (CSV_HEADER + "0,0.1\n1,0.2\n").encode("utf-16")},
     ["run", "s.toml"], "r.csv"),
    ("csv wrong columns", {"s.toml": SCENARIO.replace('kind = "simple-sine"',
                                                      'kind = "table"\nfile = "r.csv"'),
                           "r.csv": "time,pos\n0,0.1\n1,0.2\n"}, ["run", "s.toml"], "t_s"),
    ("csv nan row", {"s.toml": SCENARIO.replace('kind = "simple-sine"',
                                                'kind = "table"\nfile = "r.csv"'),
                     "r.csv": CSV_HEADER + "0,0.1\n1,nan\n2,0.2\n"}, ["run", "s.toml"], "row 3"),
    ("csv unsorted", {"s.toml": SCENARIO.replace('kind = "simple-sine"',
                                                 'kind = "table"\nfile = "r.csv"'),
                      "r.csv": CSV_HEADER + "0,0.1\n2,0.2\n1,0.3\n"}, ["run", "s.toml"], "row 4"),
    ("csv text value", {"s.toml": SCENARIO.replace('kind = "simple-sine"',
                                                   'kind = "table"\nfile = "r.csv"'),
                        "r.csv": CSV_HEADER + "0,0.1\n1,abc\n"}, ["run", "s.toml"], "row 3"),
    ("csv missing", {"s.toml": SCENARIO.replace('kind = "simple-sine"',
                                                'kind = "table"\nfile = "r.csv"')},
     ["run", "s.toml"], "reference.file"),
    # keys, values, units
    ("unknown top key", {"s.toml": "durations = 1\n" + SCENARIO}, ["run", "s.toml"], "durations"),
    ("unknown section key", {"s.toml": SCENARIO + "kp_gain = 1\n"}, ["run", "s.toml"], "kp_gain"),
    ("unknown plant key", {"s.toml": SCENARIO + "[plant.cylinder]\nbore = 0.06\n"},
     ["run", "s.toml"], "plant.cylinder.bore"),
    ("unknown plant section", {"s.toml": SCENARIO + "[plant.pipes]\nx = 1\n"},
     ["run", "s.toml"], "plant.pipes"),
    ("negative duration", {}, ["run", "simple-sine", "--set", "duration_s=-1"], "duration_s"),
    ("text duration", {}, ["run", "simple-sine", "--set", "duration_s=long"], "duration_s"),
    ("nan duration", {}, ["run", "simple-sine", "--set", "duration_s=nan"], "duration_s"),
    ("duration not whole steps", {}, ["run", "simple-sine", "--set", "duration_s=0.00015"],
     "duration_s"),
    ("a day of results", {}, ["run", "simple-sine", "--set", "duration_s=86400"], "GiB"),
    ("record_every too long", {}, ["run", "simple-sine", "--set", "duration_s=0.1", "--set",
                                   "record_every=5000"], "record_every"),
    ("record_every zero", {}, ["run", "simple-sine", "--set", "record_every=0"], "record_every"),
    ("reference in mm", {"s.toml": SCENARIO.replace('kind = "simple-sine"',
                                                    'kind = "step"\nafter_m = 150.0\n'
                                                    'rise_time_s = 0.1')},
     ["run", "s.toml"], "reference"),
    ("x0 beyond stroke", {}, ["run", "simple-sine", "--set", "x0_m=0.5"], "x0_m"),
    ("dt too large", {}, ["run", "simple-sine", "--set", "dt_s=0.5"], "dt_s"),
    ("period not whole steps", {}, ["run", "simple-sine", "--set", "controller.period_s=1.5e-4"],
     "controller.period_s"),
    ("bad fidelity", {}, ["run", "simple-sine", "--set", "fidelity=high"], "fidelity"),
    ("bad controller kind", {}, ["run", "simple-sine", "--set", "controller.kind=lqr"],
     "controller"),
    ("bad controller option", {}, ["run", "simple-sine", "--controller", "lqr"], "--controller"),
    ("controller twice", {}, ["run", "simple-sine", "--controller", "pid", "--set",
                              "controller.kind=absmc"], "--controller"),
    ("bad load kind", {}, ["run", "simple-sine", "--set", "load.kind=F3"], "load"),
    ("bad reference kind", {}, ["run", "simple-sine", "--set", "reference.kind=square"],
     "reference"),
    ("negative mass", {}, ["run", "simple-sine", "--set", "plant.cylinder.mass_kg=-100"],
     "mass_kg"),
    ("rod wider than bore", {}, ["run", "simple-sine", "--set", "plant.cylinder.rod_mm=70"],
     "rod"),
    ("bar key below zero", {}, ["run", "simple-sine", "--set",
                                "plant.circuit.tank_pressure_bar=-1"], "tank_pressure_bar"),
    ("both unit spellings", {"s.toml": SCENARIO + "[plant.circuit]\ntank_pressure_bar = 1\n"
                                                   "tank_pressure_Pa = 1e5\n"},
     ["run", "s.toml"], "one of the two"),
    ("bad fluid model", {}, ["run", "simple-sine", "--set", "plant.fluid.model=gas"],
     "fluid.model"),
    ("breakaway below coulomb", {}, ["run", "simple-sine", "--set",
                                     "plant.cylinder.coulomb_friction_N=100", "--set",
                                     "plant.cylinder.breakaway_friction_N=50"], "breakaway"),
    ("bad mechanism", {}, ["run", "simple-sine", "--set", "plant.mechanism.model=crane"],
     "mechanism.model"),
    ("release before attach", {}, ["run", "boom-pick", "--set",
                                   "plant.mechanism.release_s=5"], "release_s"),
    ("boom angle out of reach", {}, ["run", "boom-lift", "--set", "reference.high_deg=80"],
     "high_deg"),
    ("perturb unknown", {}, ["run", "simple-sine", "--set", "perturb.cylinder.colour=2"],
     "perturb"),
    ("perturb negative", {}, ["run", "simple-sine", "--set", "perturb.cylinder.mass_kg=-1"],
     "perturb"),
    ("bad set syntax", {}, ["run", "simple-sine", "--set", "duration_s"], "--set"),
    ("set into a value", {}, ["run", "simple-sine", "--set", "duration_s.x=1"], "duration_s"),
    # outputs
    ("rrd is a folder", {"out/keep": ""}, ["run", "simple-sine", "--rrd", "out"], "--rrd"),
    ("rrd trailing slash", {}, ["run", "simple-sine", "--rrd", "runs/"], "--rrd"),
    ("rrd no folder", {}, ["run", "simple-sine", "--rrd", "no/such/run.rrd"], "--rrd"),
    ("json equals rrd", {}, ["run", "simple-sine", "--json", "a.out", "--rrd", "a.out"],
     "--json"),
    ("json into folder", {"out/keep": ""}, ["run", "simple-sine", "--json", "out"], "--json"),
    ("connect not grpc", {}, ["run", "simple-sine", "--connect", "http://x"], "--connect"),
    ("bad series rate", {}, ["run", "simple-sine", "--series-hz", "0"], "--series-hz"),
    ("paper rrd dir is file", {"figs": "x"}, ["paper", "--rrd-dir", "figs"], "--rrd-dir"),
    ("paper bad workers", {}, ["paper", "--workers", "0"], "--workers"),
    ("paper bad fidelity", {}, ["paper", "--fidelity", "low"], "fidelity"),
    # sweeps
    ("sweep unknown key", {"w.toml": SWEEP + "[extra]\na = 1\n"}, ["sweep", "w.toml"], "extra"),
    ("sweep no base", {"w.toml": '[grid]\n"seed" = [0]\n'}, ["sweep", "w.toml"], "base"),
    ("sweep empty grid", {"w.toml": 'base = "simple-sine"\n'}, ["sweep", "w.toml"], "grid"),
    ("sweep empty axis", {"w.toml": 'base = "simple-sine"\n[grid]\n"seed" = []\n'},
     ["sweep", "w.toml"], "grid.seed"),
    ("sweep overlapping axes", {"w.toml": 'base = "simple-sine"\n[grid]\n'
                                          '"controller.kind" = ["pid"]\n'
                                          'controller = [{kind = "absmc"}]\n'},
     ["sweep", "w.toml"], "overlaps"),
    ("sweep axis shadows set", {"w.toml": 'base = "simple-sine"\n[set]\nseed = 1\n[grid]\n'
                                          '"seed" = [0, 1]\n'}, ["sweep", "w.toml"], "overlaps"),
    ("sweep axis both grid and mc", {"w.toml": 'base = "simple-sine"\n[grid]\n'
                                               '"perturb.cylinder.mass_kg" = [1.0]\n'
                                               '[monte_carlo]\nsamples = 2\n'
                                               '[monte_carlo.parameters]\n'
                                               '"perturb.cylinder.mass_kg" = {distribution = '
                                               '"uniform", low = 0.5, high = 2.0}\n'},
     ["sweep", "w.toml"], "also a grid axis"),
    ("sweep huge grid", {"w.toml": 'base = "simple-sine"\n[grid]\n'
                                   + "".join(f'"perturb.cylinder.{k}" = {list(range(1, 41))}\n'
                                             for k in ("mass_kg", "bore_m", "stroke_m",
                                                       "damping_N_s_per_m"))},
     ["sweep", "w.toml"], "at most"),
    ("sweep huge monte carlo", {"w.toml": 'base = "simple-sine"\n[monte_carlo]\n'
                                          'samples = 100000000\n[monte_carlo.parameters]\n'
                                          '"perturb.cylinder.mass_kg" = {distribution = '
                                          '"uniform", low = 0.5, high = 2.0}\n'},
     ["sweep", "w.toml"], "at most"),
    ("sweep run that cannot run", {"w.toml": SWEEP.replace('"seed" = [0, 1]',
                                                           '"x0_m" = [0.1, 0.9]')},
     ["sweep", "w.toml"], "x0_m"),
    ("sweep duration not whole steps", {"w.toml": SWEEP.replace(
        '"seed" = [0, 1]', '"duration_s" = [0.2, 0.20005]').replace("duration_s = 0.2\n", "")},
     ["sweep", "w.toml"], "duration_s: got 0.20005 s"),
    ("sweep set dotted unquoted", {"w.toml": SWEEP.replace("duration_s = 0.2",
                                                           "duration_s = 0.2\ncontroller.k1 = 0")},
     ["sweep", "w.toml"], "set.controller.k1: got 0"),
    ("step reference beyond the stroke", {}, ["run", "simple-sine", "--set",
                                              "reference.kind=step", "--set",
                                              "reference.after_m=0.45", "--set",
                                              "reference.t0_s=19.9995", "--set",
                                              "reference.rise_time_s=1e-4"], "y_d = 0.45 m"),
    ("step reference in mm", {}, ["run", "simple-sine-f1", "--set", "reference.kind=step",
                                  "--set", "reference.before_m=100", "--set",
                                  "reference.after_m=200", "--set", "reference.t0_s=1",
                                  "--set", "reference.rise_time_s=0.5"], "metres, not mm"),
    ("sweep out parquet", {"w.toml": SWEEP}, ["sweep", "w.toml", "--out", "r.parquet"], "--out"),
    ("sweep out folder", {"w.toml": SWEEP, "res/keep": ""},
     ["sweep", "w.toml", "--out", "res", "--resume"], "--out"),
    ("sweep rrd dir is file", {"w.toml": SWEEP, "recs": "x"},
     ["sweep", "w.toml", "--rrd-dir", "recs"], "--rrd-dir"),
    ("sweep scheduler no port", {"w.toml": SWEEP}, ["sweep", "w.toml", "--scheduler",
                                                    "tcp://127.0.0.1"], "--scheduler"),
    ("sweep scheduler nothing there", {"w.toml": SWEEP},
     ["sweep", "w.toml", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
    ("sweep bad workers", {"w.toml": SWEEP}, ["sweep", "w.toml", "--workers", "-1"], "--workers"),
    ("sweep exists without resume", {"w.toml": SWEEP, "w-results.csv": "run_id\n"},
     ["sweep", "w.toml"], "--resume"),
    ("sweep resume other sweep", {"w.toml": SWEEP, "r.csv": "a,b\n1,2\n"},
     ["sweep", "w.toml", "--out", "r.csv", "--resume"], "--resume"),
    ("bad distribution", {"w.toml": 'base = "simple-sine"\n[monte_carlo]\nsamples = 2\n'
                                    '[monte_carlo.parameters]\n"seed" = {distribution = '
                                    '"cauchy"}\n'}, ["sweep", "w.toml"], "distribution"),
    # the command line itself
    ("bare command", {}, [], "usage"),
    ("unknown command", {}, ["fly"], "invalid choice"),
    ("unknown option", {}, ["run", "simple-sine", "--fast"], "--fast"),
]


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every path under ``folder`` (folders too) with its bytes (None for a folder)."""
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None
            for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize("name,files,argv,needle", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_refused_cleanly(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                      name: str, files: dict[str, bytes | str], argv: list[str],
                                      needle: str) -> None:
    for rel, content in files.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, str):
            p.write_text(content, encoding="utf-8")
        else:
            p.write_bytes(content)
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    r = run_cli(*argv)
    assert r.returncode == 2, (name, r.stdout, r.stderr)
    assert needle in r.stderr, (name, r.stderr)
    assert "Traceback" not in r.stderr
    if argv:                                     # (the bare command prints its usage)
        assert len(r.stderr.strip().splitlines()) <= 3, r.stderr
    assert _snapshot(tmp_path) == before, name


def test_the_corpus_is_large_enough() -> None:
    assert len(CASES) >= 60


def test_a_killed_sweep_leaves_no_process_behind(tmp_path: Path) -> None:
    """SIGKILL of a sweep's main process (what the OOM killer does): its runs are threads of
    that one process, so nothing survives it, and a pipe reading its output closes at once."""
    f = tmp_path / "w.toml"
    f.write_text('base = "simple-sine"\n[set]\nduration_s = 5.0\n[grid]\n'
                 '"seed" = [0, 1, 2, 3, 4, 5, 6, 7]\n', encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "sweep", str(f), "--workers", "2",
                             "--out", str(tmp_path / "r.csv")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=tmp_path, start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (tmp_path / "r.csv").exists():
        time.sleep(0.05)
    time.sleep(0.5)
    children = _children(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    t0 = time.monotonic()
    proc.communicate(timeout=10)                 # returns once no process holds the pipes
    assert time.monotonic() - t0 < 2.0
    time.sleep(0.2)
    alive = [c for c in children if _alive(c)]
    assert not alive, alive
    try:                                        # nothing left in its process group either
        os.killpg(proc.pid, 0)
        group_alive = True
    except ProcessLookupError:
        group_alive = False
    assert not group_alive


def _children(pid: int) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                fields = (p / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(p.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_a_byte_order_mark_is_accepted(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "s.toml").write_bytes(b"\xef\xbb\xbf" + SCENARIO.encode("utf-8"))
    (tmp_path / "r.csv").write_bytes(b"\xef\xbb\xbf" + (CSV_HEADER + "0,0.1\n1,0.2\n2,0.25\n"
                                                          "3,0.2\n4,0.1\n5,0.1\n").encode())
    monkeypatch.chdir(tmp_path)
    assert run_cli("run", "s.toml").returncode == 0
    assert run_cli("run", "s.toml", "--set", "reference.kind=table", "--set",
                   "reference.file=r.csv").returncode == 0


def test_resume_refuses_an_edited_sweep_and_a_torn_journal(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    """Editing the sweep's fixed settings changes every run's fingerprint: --resume refuses the
    old journal; a journal whose run_id column is not a number names its line."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "w.toml").write_text(SWEEP, encoding="utf-8")
    assert run_cli("sweep", "w.toml", "--workers", "1").returncode == 0
    journal = tmp_path / "w-results.csv"
    (tmp_path / "w.toml").write_text(SWEEP.replace("duration_s = 0.2", "duration_s = 0.3"),
                                     encoding="utf-8")
    before = journal.read_bytes()
    r = run_cli("sweep", "w.toml", "--resume")
    assert r.returncode == 2 and "other inputs than this sweep" in r.stderr
    assert journal.read_bytes() == before
    lines = before.decode().splitlines()
    lines[1] = "x" + lines[1]
    journal.write_text("\n".join(lines) + "\n", encoding="utf-8")
    r = run_cli("sweep", "w.toml", "--resume")
    assert r.returncode == 2 and "line 2" in r.stderr and "run_id" in r.stderr
