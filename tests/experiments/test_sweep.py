"""Sweeps issue, tests 1-4: same results on 1, 2 workers and Dask; interruption and resume;
failed runs are rows; malformed sweep files are one-line errors."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import run_cli

from twin.core.errors import ConfigError
from twin.experiments import sweep
from twin.simulation.metrics import METRIC_KEYS

SMALL = """\
description = "test grid"
base = "simple-sine-f1"
[set]
duration_s = {duration}
[grid]
"controller.kind" = ["absmc", "pid"]
"perturb.cylinder.mass_kg" = [0.5, 1.0]
"load.kind" = ["F1", "F2"]
"""
COMPARED = ("status", "message") + tuple(k for k in METRIC_KEYS)


def _write(tmp: Path, text: str, name: str = "s.toml") -> Path:
    f = tmp / name
    f.write_text(text)
    return f


def _rows(path: Path) -> dict[int, dict[str, str]]:
    with open(path, newline="") as fh:
        return {int(r["run_id"]): r for r in csv.DictReader(fh)}


def _same(a: dict[int, dict[str, str]], b: dict[int, dict[str, str]]) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        for c in COMPARED:
            assert a[k][c] == b[k][c], (k, c, a[k][c], b[k][c])


@pytest.mark.slow
def test_same_results_with_one_two_workers_and_dask(tmp_path: Path) -> None:
    from distributed import LocalCluster
    sw = sweep.load(_write(tmp_path, SMALL.format(duration=0.3)))
    assert len(sw.runs) == 8
    one = tmp_path / "one.csv"
    two = tmp_path / "two.csv"
    dsk = tmp_path / "dask.csv"
    sweep.execute(sw, one, workers=1, progress=None)
    sweep.execute(sw, two, workers=2, progress=None)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        sweep.execute(sw, dsk, scheduler=cluster.scheduler_address, progress=None)
    _same(_rows(one), _rows(two))
    _same(_rows(one), _rows(dsk))
    assert all(r["status"] == "ok" for r in _rows(one).values())
    import pyarrow.parquet as pq
    table = pq.read_table(one.with_suffix(".parquet"))
    assert table.num_rows == 8 and table.column("max_abs_error_m").type == "double"


def _interruptible() -> None:
    """The interrupted sweep's process set up (before it starts): Ctrl-C as a user sends it (a
    shell without job control starts background commands with SIGINT ignored, and Python
    keeps an ignored SIGINT ignored, so the default first), and at a low priority (nice 10,
    about a tenth of a contended core), so that on a busy machine (two test workers on two
    cores) the sweep cannot race through all its runs while the test's poller waits for a
    core: the poller is served first (it flaked so, all 12 runs done before the poller woke,
    even with 11 runs of margin)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    os.nice(10)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_interrupt_and_resume(tmp_path: Path, sig: int) -> None:
    text = SMALL.format(duration=12.0).replace('"load.kind" = ["F1", "F2"]',
                                              '"load.kind" = ["F1", "F2", "none"]')
    f = _write(tmp_path, text)
    out = tmp_path / "r.csv"
    cmd = [sys.executable, "-m", "twin.cli", "sweep", str(f), "--workers", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_interruptible)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if out.exists() and out.read_text().count("\n") >= 2:        # header + 1 run: 11
            break                           # runs of margin for a poller starved on a busy machine
        time.sleep(0.05)
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    before = out.read_text()
    n_before = before.count("\n") - 1
    assert 1 <= n_before < 12, n_before
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "--resume" in err
    resume = [*cmd[:cmd.index("--workers") + 1], "2", *cmd[cmd.index("--workers") + 2:]]
    r = subprocess.run(resume + ["--resume"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    after = out.read_text()
    complete_lines = before[: before.rfind("\n") + 1]     # a torn last line may be dropped
    assert after.startswith(complete_lines)                # finished runs kept, not redone
    rows = list(csv.DictReader(after.splitlines()))
    ids = [int(x["run_id"]) for x in rows]
    assert sorted(ids) == list(range(12))                     # every run exactly once
    # and equal to an uninterrupted sweep
    ref = tmp_path / "ref.csv"
    sweep.execute(sweep.load(f), ref, workers=2, progress=None)    # the same rows (tested)
    _same(_rows(out), _rows(ref))


def test_failed_runs_are_rows_and_the_sweep_completes(tmp_path: Path) -> None:
    """A run that diverges is a row and the sweep goes on; a run that cannot run at all (x0
    beyond the stroke) is refused, naming the run and the key, before anything runs."""
    text = """\
base = "open-loop-step"
[set]
duration_s = 8.0
fidelity = "paper"
[grid]
dt_s = [1e-4, 4e-3]
x0_m = [0.01, 0.3]
"""
    sw = sweep.load(_write(tmp_path, text))
    rows = sweep.execute(sw, tmp_path / "f.csv", workers=1, progress=None)
    by = {(r["dt_s"], r["x0_m"]): r for r in rows}
    assert by[("0.0001", "0.01")]["status"] == "ok"
    assert by[("0.004", "0.01")]["status"] == "diverged"
    assert "diverged at t =" in by[("0.004", "0.01")]["message"]
    assert len(rows) == 4
    bad = tmp_path / "bad"
    bad.mkdir()
    with pytest.raises(ConfigError, match=r"^run 1 \(dt_s = 0\.0001, x0_m = 0\.5\): x0_m: got "):
        sweep.load(_write(bad, text.replace("0.3]", "0.5]")))
    assert not (tmp_path / "bad" / "f.csv").exists()


def test_monte_carlo_is_seeded(tmp_path: Path) -> None:
    text = """\
base = "simple-sine"
[monte_carlo]
samples = 5
seed = {seed}
[monte_carlo.parameters]
"perturb.cylinder.mass_kg" = {{distribution = "uniform", low = 0.5, high = 2.0}}
"perturb.fluid.bulk_modulus_Pa" = {{distribution = "log-uniform", low = 0.5, high = 1.0}}
"plant.pumps.efficiency_a" = {{distribution = "normal", mean = 0.85, std = 0.02}}
"""
    a = sweep.load(_write(tmp_path, text.format(seed=7), "a.toml"))
    b = sweep.load(_write(tmp_path, text.format(seed=7), "b.toml"))
    c = sweep.load(_write(tmp_path, text.format(seed=8), "c.toml"))
    assert [r.inputs for r in a.runs] == [r.inputs for r in b.runs]
    assert [r.inputs for r in a.runs] != [r.inputs for r in c.runs]
    masses = [r.inputs["perturb.cylinder.mass_kg"] for r in a.runs]
    assert all(0.5 <= m <= 2.0 for m in masses) and len(set(masses)) == 5


@pytest.mark.parametrize(("text", "key"), [
    ('base = "simple-sine"\n[grid]\n"plant.cylinder.colour" = [1, 2]\n', "plant.cylinder.colour"),
    ('base = "simple-sine"\n[grid]\n"perturb.cylinder.mass_kg" = []\n',
     "grid.perturb.cylinder.mass_kg"),
    ('base = "simple-sine"\n[monte_carlo]\nsamples = 3\n[monte_carlo.parameters]\n'
     '"perturb.cylinder.mass_kg" = {distribution = "gamma", low = 1, high = 2}\n',
     "monte_carlo.parameters.perturb.cylinder.mass_kg.distribution"),
    ('base = "simple-sine"\n[monte_carlo]\nsamples = 0\n[monte_carlo.parameters]\n'
     '"perturb.cylinder.mass_kg" = {distribution = "uniform", low = 1, high = 2}\n',
     "monte_carlo.samples"),
    ('base = "simple-sine"\n[monte_carlo]\nsamples = -4\n[monte_carlo.parameters]\n'
     '"perturb.cylinder.mass_kg" = {distribution = "uniform", low = 1, high = 2}\n',
     "monte_carlo.samples"),
    ('base = "simple-sine"\n[monte_carlo]\nsamples = 3\n[monte_carlo.parameters]\n'
     '"perturb.cylinder.mass_kg" = {distribution = "uniform", low = 2, high = 1}\n',
     "monte_carlo.parameters.perturb.cylinder.mass_kg.high"),
    ('base = "simple-sine"\ncolour = 1\n', "colour"),
    ('base = "no-such-scenario"\n', "no-such-scenario"),
])
def test_malformed_sweep_file(tmp_path: Path, text: str, key: str) -> None:
    f = _write(tmp_path, text)
    r = run_cli("sweep", str(f), "--out", str(tmp_path / "o.csv"))    # (in this process)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "o.csv").exists()


def test_every_shipped_sweep_loads_with_all_its_runs_valid() -> None:
    """Each shipped sweep file validates every one of its runs before any starts (a tuned
    controller finds its committed values for each fidelity it is swept over)."""
    for name, path in sweep.shipped().items():
        sw = sweep.load(path)
        assert sw.runs, name
