"""The one scenario writer (twin/scenario/writer.py): ``load(write(s)) == s`` for every shipped
scenario and for scenarios that use datasheet keys, perturbations, presets, tuned controllers,
nested configs and files; a scenario calibrated from a datasheet-unit base runs (issue 30)."""

from __future__ import annotations

import json
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import CliRun, run_cli

from twin import scenario
from twin.core.errors import ConfigError
from twin.core.files import shipped
from twin.rig import log as rig_log
from twin.scenario.writer import toml_text, write


def _again(scn: scenario.Scenario, tmp_path: Path) -> scenario.Scenario:
    """The scenario written to a file in tmp_path and read back as a user would read it."""
    path = tmp_path / f"{scn.name}.toml"
    path.write_text(write(scn, ["written by test_writer"]), encoding="utf-8")
    return replace(scenario.load(str(path)), base_dir=scn.base_dir)


@pytest.mark.parametrize("name", sorted(shipped()))
def test_every_shipped_scenario_round_trips(name: str, tmp_path: Path) -> None:
    scn = scenario.load(name)
    assert _again(scn, tmp_path) == scn


CASES = {
    "datasheet keys": ["plant.pumps.leakage_coefficient_a_L_per_min_bar=0.02",
                       "plant.cylinder.bore_mm=63.0", "plant.accumulator.volume_L=1.3",
                       "plant.pumps.displacement_a_cm3_per_rev=3.1",
                       "plant.valves.relief_cracking_bar=180.0"],
    "perturbations": ["perturb.cylinder.mass_kg=2", "perturb.fluid.bulk_modulus_Pa=0.7",
                      "perturb.pumps.leakage_coefficient_a_L_per_min_bar=3.0"],
    "sensing preset and overrides": ["sensing.preset=realistic", "sensing.delay_samples=3"],
    "tuned controller": ["controller.kind=pi-ad", "controller.tuned=true",
                         "sensing.preset=realistic"],
    "controller gains and period": ["controller.kind=pid", "controller.kp=1234.5",
                                    "controller.ki=0.0", "controller.period_s=0.0005"],
    "absmc with paper gains": ["controller.kind=absmc", "fidelity=full", "x0_m=0.05",
                               "p_a0_bar=31.5", "p_b0_bar=10.25", "seed=7", "record_every=10"],
    "open loop, nested speed": ["controller.kind=open-loop", "controller.speed.kind=step",
                                "controller.speed.after_rpm=450.5", "reference.kind=none"],
    "the motor's electrical data": ["plant.electrical.winding_resistance_ohm=1.5",
                                    "plant.electrical.regeneration_efficiency=0.0"],
    "a float that is no short decimal": ["plant.cylinder.mass_kg=100.00000000000001",
                                         "dt_s=3.3333333333333335e-05"],
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_changed_scenarios_round_trip(case: str, tmp_path: Path) -> None:
    scn = scenario.load("simple-sine-f1", CASES[case])
    again = _again(scn, tmp_path)
    assert again == scn
    assert again.true_plant == scn.true_plant                      # the perturbed machine too


def test_written_files_are_canonical_si_and_quoted_perturbations() -> None:
    scn = scenario.load("simple-sine-f1", CASES["datasheet keys"] + CASES["perturbations"])
    text = write(scn)
    data = tomllib.loads(text)
    pumps = data["plant"]["pumps"]
    assert "leakage_coefficient_a_m3_per_s_Pa" in pumps
    assert not any(k.endswith(("_bar", "_mm", "_L", "_cm3_per_rev")) for sec in
                   data["plant"].values() for k in sec)
    assert pumps["leakage_coefficient_a_m3_per_s_Pa"] == 0.02 * (1e-3 / 60.0 / 1e5)
    assert data["plant"]["cylinder"]["bore_m"] == 63.0 * 1e-3
    assert '"cylinder.mass_kg" = 2.0' in text.splitlines()
    assert data["perturb"] == {"cylinder.mass_kg": 2.0, "fluid.bulk_modulus_Pa": 0.7,
                               "pumps.leakage_coefficient_a_m3_per_s_Pa": 3.0}
    # only what differs from the paper's machine and the kinds' defaults is written
    assert set(data["plant"]) == {"pumps", "cylinder", "accumulator", "valves"}


def test_a_table_reference_keeps_its_file(tmp_path: Path) -> None:
    table = tmp_path / "ref.csv"
    table.write_text("t_s,position_m\n" + "".join(f"{0.4 * i:g},{0.1 + 0.01 * i:g}\n"
                                                  for i in range(7)), encoding="utf-8")
    scn = scenario.load("simple-sine", ["reference.kind=table", f"reference.file={table}",
                                        "duration_s=2.0"])
    other = tmp_path / "elsewhere"
    other.mkdir()
    assert _again(scn, other) == scn


def test_toml_text_refuses_what_a_file_cannot_hold() -> None:
    with pytest.raises(ConfigError, match=r"^x: cannot write .*allowed"):
        toml_text({"x": object()})
    assert tomllib.loads(toml_text({"a": {"b.c": 1.5, "d": [1, 2]}, "e": "q\"\\"})) == {
        "a": {"b.c": 1.5, "d": [1, 2]}, "e": "q\"\\"}


def _cli(*args: str) -> CliRun:
    return run_cli(*args)                                   # (in this process)


@pytest.mark.slow
def test_a_scenario_calibrated_from_a_datasheet_base_runs(tmp_path: Path) -> None:
    """The issue's report: a base spelling its leakage in L/(min bar), fitted by that key with
    bounds in that unit, gives a calibrated file that ``ddh-twin run`` takes."""
    base = tmp_path / "base.toml"
    base.write_text(
        (Path(str(shipped()["open-loop-step"]))).read_text(encoding="utf-8").replace(
            'fidelity = "full"', 'fidelity = "paper"')
        + '\n[plant.pumps]\nleakage_coefficient_a_L_per_min_bar = 0.02\n'
        + '\n[perturb]\n"cylinder.mass_kg" = 1.0\n', encoding="utf-8")
    truth = scenario.load(str(base), ["plant.fluid.bulk_modulus_Pa=1.1e9", "duration_s=0.3"])
    t = np.arange(0.0, 0.3 + 1e-9, 1e-3)
    n = np.interp(t, [0.0, 0.1, 0.12, 0.3], [0.0, 0.0, 5.0, 5.0])
    log = tmp_path / "rig.csv"
    rig_log.write_csv(rig_log.synthesize(truth, t, n, seed=3), log)
    out = tmp_path / "calibrated.toml"
    key = "plant.pumps.leakage_coefficient_a_L_per_min_bar"
    r = _cli("calibrate", str(log), str(base), "--fit", f"plant.fluid.bulk_modulus_Pa,{key}",
             "--bounds", f"{key}=0.005:0.08", "--keep-start", "--workers", "2", "--out",
             str(out))
    assert r.returncode == 0, r.stderr
    cal = scenario.load(str(out))
    # measured 1.0918e9: 0.74 % off on this 0.3 s log with the start pressures kept from the
    # log (--keep-start; fitting them too removes that bias, tests/rig/test_calibrate.py)
    assert cal.nominal_plant.fluid.bulk_modulus_Pa == pytest.approx(1.1e9, rel=0.02)
    leak = cal.nominal_plant.pumps.leakage_coefficient_a_m3_per_s_Pa * 60.0 * 1e5 / 1e-3
    assert 0.005 <= leak <= 0.08
    res = tmp_path / "run.json"
    r = _cli("run", str(out), "--json", str(res))
    assert r.returncode == 0, r.stderr
    assert json.loads(res.read_text())["status"] == "ok"
    text = "\n".join(ln for ln in out.read_text().splitlines() if not ln.startswith("#"))
    assert "leakage_coefficient_a_m3_per_s_Pa" in text and "_L_per_min_bar" not in text
    assert f"# {key}" in out.read_text()       # its estimate (or why none) in the header
    assert '"cylinder.mass_kg" = 1.0' in text
