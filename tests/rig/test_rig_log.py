"""Replaying a measured log (twin/rig/log.py, ``ddh-twin replay``): logs the twin itself wrote
with known noise replay to residuals at the noise level, through the speed command (open loop)
and through the reference (closed loop); bad logs are refused with one line naming the column
or row."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from twin import scenario
from twin.core.errors import ConfigError
from twin.rig import log as rig_log
from twin.scenario import assembly

NOISE_X_MM, NOISE_P_BAR = 1e-3, 0.25


def _write(path: Path, cols: dict[str, np.ndarray]) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        w.writerows(zip(*cols.values(), strict=True))
    return path


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """4 s of pi-ad on the loaded simple sine, logged at a non-uniform ~1 kHz with a 1 um
    encoder's and 0.25 bar transducers' noise."""
    scn = scenario.with_changes(scenario.load("simple-sine-f1"),
                                {"controller.kind": "pi-ad", "duration_s": 4.0,
                                 "record_every": 1})
    res, _ = assembly.execute(scn)
    rng = np.random.default_rng(5)
    k = np.sort(rng.choice(np.arange(1, len(res.t)), size=4000, replace=False))
    k = np.concatenate([[0], k])
    cols = {"t_s": res.t[k] + 100.0,                          # a rig clock not at 0
            "n_cmd_rpm": res["n_cmd"][k] * 60.0, "y_d_mm": res["y_d"][k] * 1e3,
            "x_mm": res["x"][k] * 1e3 + rng.normal(0.0, NOISE_X_MM, k.size),
            "p_a_bar": res["p_a"][k] / 1e5 + rng.normal(0.0, NOISE_P_BAR, k.size),
            "p_b_bar": res["p_b"][k] / 1e5 + rng.normal(0.0, NOISE_P_BAR, k.size),
            "load_kN": res["load"][k] / 1e3}
    return _write(tmp_path_factory.mktemp("log") / "rig.csv", cols)


@pytest.mark.parametrize("drive", ["speed", "reference"])
def test_the_true_plant_replays_to_the_noise(logged: Path, drive: str) -> None:
    """Residual RMS within 1.6x the noise for x (measured 1.05 um open loop, 1.04 um closed)
    and 2x for the pressures (0.30 / 0.33 bar both ways: the ~1 kHz command interpolated where
    the run held it over 0.1 ms adds a little)."""
    base = scenario.with_changes(scenario.load("simple-sine-f1"), {"controller.kind": "pi-ad"})
    _, residuals = rig_log.replay(rig_log.read(logged), base, drive)
    by = {r.channel: r for r in residuals}
    assert set(by) == {"x", "p_a", "p_b"}
    assert by["x"].rms < 1.6 * NOISE_X_MM
    assert by["p_a"].rms < 2.0 * NOISE_P_BAR and by["p_b"].rms < 2.0 * NOISE_P_BAR
    assert by["x"].rms > 0.7 * NOISE_X_MM                     # the noise is in there
    r = run_cli("replay", str(logged), "--scenario", "simple-sine-f1", "--set",
                "controller.kind=pi-ad", "--drive", drive)
    assert r.returncode == 0 and r.stdout.splitlines()[1].startswith("x ")


def test_a_closed_loop_replay_senses_as_the_scenario_says(logged: Path) -> None:
    """``--drive reference`` runs the scenario's controller through the scenario's [sensing]
    (one build path): realistic sensing gives the run a run of the same scenario gives, not
    the ideal one's."""
    log = rig_log.read(logged)
    base = scenario.with_changes(scenario.load("simple-sine-f1"), {"controller.kind": "pi-ad"})
    real = scenario.with_changes(base, {"sensing.preset": "realistic"})
    ideal_run, _ = rig_log.replay(log, base, "reference")
    real_run, _ = rig_log.replay(log, real, "reference")
    # the noisy, delayed measurements move the command (before: the two runs were identical)
    assert float(np.max(np.abs(ideal_run["n_cmd"] - real_run["n_cmd"]))) > 1e-3
    assert float(np.max(np.abs(ideal_run["x"] - real_run["x"]))) > 1e-7


def test_a_wrong_plant_shows_in_the_residuals(logged: Path) -> None:
    """The same log against a plant with 30 % softer oil: x errs 28.8 um RMS (26x the noise)
    and the pressures 50 / 67 bar (the closed circuit's pressure level follows the oil's
    stiffness)."""
    base = scenario.with_changes(scenario.load("simple-sine-f1"), {
        "controller.kind": "pi-ad", "perturb.fluid.bulk_modulus_Pa": 0.7})
    _, residuals = rig_log.replay(rig_log.read(logged), base, "speed")
    by = {r.channel: r for r in residuals}
    assert by["x"].rms > 10 * NOISE_X_MM and by["p_a"].rms > 40 * NOISE_P_BAR


@pytest.mark.parametrize(("rows", "message"), [
    ("t_s,x_mm\n0,1\n0.1,1\n0.1,1\n",
     r"^log: row 4 \(t_s = 0\.1\) is the same time as the row before \(0\.1\)"),
    ("t_s,x_mm\n0,1\n0.2,1\n0.1,1\n",
     r"^log: row 4 \(t_s = 0\.1\) is an earlier time than the row before \(0\.2\)"),
    ("t_s,x_in\n0,1\n0.1,1\n", r"^log column 'x_in': unknown unit 'in' for x; allowed: x_m, x_mm"),
    ("t_s,speed\n0,1\n0.1,1\n", r"^log column 'speed': not a channel of the log format"),
    ("time,x_mm\n0,1\n0.1,1\n", r"^log: no time column 't_s'"),
    ("t_s,x_mm\n0,1\n", r"^log: 1 rows; allowed: at least two"),
    ("t_s,x_mm\n0,1\n0.1,\n0.2,\n0.3,1\n",
     r"^log column 'x_mm': 2 missing or non-finite value\(s\) from row 3"),
    ("t_s,x_mm\n0,1\n0.1,1\n0.2,1\n9,1\n", r"^log: a gap of 8\.8 s after t = 0\.2 s"),
    ("t_s,x_mm\n0,1\n0.1,abc\n", r"^log: .* row 3: a value is not a number"),
    ("t_s,x_mm,x_m\n0,1,0.001\n0.1,1,0.001\n", r"^log column 'x_m': a second column for x"),
])
def test_bad_logs_are_refused_naming_the_column_or_row(tmp_path: Path, rows: str,
                                                       message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(rows)
    with pytest.raises(ConfigError, match=message):
        rig_log.read(path)
    r = run_cli("replay", str(path), "--scenario", "simple-sine")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_a_mapping_and_parquet(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq
    path = tmp_path / "rig.parquet"
    pq.write_table(pa.table({"time": [0.0, 0.1, 0.2], "Pos": [1.0, 2.0, 3.0]}), path)
    log = rig_log.read(path, {"time": "t_s", "Pos": "x_mm"})
    assert log.channels["x"].tolist() == [0.001, 0.002, 0.003]
    with pytest.raises(ConfigError, match=r"^--map Foo=x_mm: the log has no column 'Foo'"):
        rig_log.read(path, {"Foo": "x_mm"})
    with pytest.raises(ConfigError, match=r"^--drive speed: the log has neither n_cmd nor n"):
        rig_log.replay(log, scenario.load("simple-sine"), "speed")


def test_the_replay_recording_shows_the_log_beside_the_twin(logged: Path, tmp_path: Path) -> None:
    """--rrd: the rig's channels are the recording's "measured" series, beside the twin's in the
    same panel, equal to the log (within the 1 kHz interpolation) at the recorded times."""
    from conftest import read_component
    out = tmp_path / "replay.rrd"
    r = run_cli("replay", str(logged), "--scenario", "simple-sine-f1", "--set",
                "controller.kind=pi-ad", "--rrd", str(out))
    assert r.returncode == 0, r.stderr
    t, v = read_component(out, "signals/measured/position")
    assert v.shape[1] == 2                  # x measured (rig, drawn first: under) and x (twin)
    log = rig_log.read(logged)
    span = float(log.t[-1] - log.t[0])
    assert t[-1] <= span + 1e-9                               # the log's own time span
    want = np.interp(t, log.t - log.t[0], log.channels["x"]) * 1e3
    assert np.nanmax(np.abs(v[:, 0] - want)) < 0.01           # mm
    assert np.nanmax(np.abs(v[:, 0] - v[:, 1])) < 0.02        # the twin tracks the rig
    _, d = read_component(out, "signals/measured/difference/position")
    assert np.allclose(d, v[:, 1] - v[:, 0], atol=1e-9, equal_nan=True)   # a residual panel
    _, p = read_component(out, "signals/measured/pressure")
    assert p.shape[1] == 4                  # measured and twin, p_A and p_B, in one panel
    from rerun.chunk import RrdReader
    paths = {str(ch.entity_path) for ch in RrdReader(str(out)).stream()}
    assert not any("measured/velocity" in s or "measured/acceleration" in s for s in paths)
