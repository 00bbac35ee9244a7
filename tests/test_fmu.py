"""FMU export (issue 25, twin/interfaces/fmu.py): the scenario's plant built into an FMI 2.0
co-simulation FMU with pythonfmu, simulated by fmpy against the same run in the twin (identical at
matching communication steps), fmpy's model-description validation clean, bad requests refused."""

from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
import pytest
from conftest import run_cli
from fmpy.validation import validate_fmu

from twin import scenario
from twin.interfaces import fmu


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fmu") / "ddh.fmu"
    r = run_cli("export-fmu", "open-loop-step", str(out), "--set", "fidelity=full")
    assert r.returncode == 0, r.stderr
    return out


def test_the_fmu_validates(built: Path) -> None:
    assert validate_fmu(str(built)) == []


def test_the_fmu_is_the_twin_at_every_communication_step(built: Path) -> None:
    """1 s in 1 ms communication steps, a sine speed command and a load ramp through fmpy's
    input table: x, p_A, p_B and the torque equal the twin's own steps (measured: identical,
    difference 0)."""
    t = np.arange(0.0, 1.0 + 1e-12, 1e-3)
    inp = np.zeros(len(t), dtype=[("time", float), ("n_cmd_rpm", float), ("load_N", float)])
    inp["time"], inp["n_cmd_rpm"], inp["load_N"] = t, 300 * np.sin(2 * np.pi * t), 2e3 + 1e3 * t
    names = ["x_m", "v_m_per_s", "p_a_Pa", "p_b_Pa", "torque_motor_Nm", "end_stop", "diverged"]
    res = fmpy.simulate_fmu(str(built), start_time=0.0, stop_time=1.0, step_size=1e-3,
                            output_interval=1e-3, input=inp, output=names)
    scn = scenario.load("open-loop-step", ["fidelity=full"])
    nom = scn.nominal
    plant = fmu.start(scn, nom.cylinder.mass_kg, nom.fluid.bulk_modulus_Pa * 1e-5,
                      nom.cylinder.damping_N_s_per_m, 0.1, float(inp["load_N"][0]))
    want = {n: [fmu.outputs(plant, None).get(n, 0.0)] for n in names[:4]}
    for k in range(len(t) - 1):
        row, ok = fmu.advance(plant, float(inp["n_cmd_rpm"][k]), float(inp["load_N"][k]), 1e-3)
        assert ok
        now = fmu.outputs(plant, row)
        for n in names[:4]:
            want[n].append(now[n])
    for n in names[:4]:
        np.testing.assert_allclose(res[n], want[n], rtol=1e-9, atol=1e-12, err_msg=n)
    assert np.ptp(res["x_m"]) > 1e-3 and not res["diverged"].any()


def test_parameters_change_the_fmu(built: Path) -> None:
    """A heavier mass set as the FMU's start value moves the piston differently: the same
    speed step accelerates 4x the mass more slowly, so it lags at first (and the two differ by
    more than 50 micrometres)."""
    inp = np.array([(0.0, 600.0, 0.0), (0.2, 600.0, 0.0)],
                   dtype=[("time", float), ("n_cmd_rpm", float), ("load_N", float)])
    runs = [fmpy.simulate_fmu(str(built), stop_time=0.2, step_size=1e-3, output_interval=1e-3,
                              input=inp, output=["x_m"], start_values={"mass_kg": m})
            for m in (100.0, 400.0)]
    light, heavy = runs[0]["x_m"], runs[1]["x_m"]
    # measured: 67 um and 22 um in the first 5 ms, 148 um apart at most
    assert np.max(np.abs(light - heavy)) > 50e-6
    assert 0.0 < heavy[5] - heavy[0] < 0.5 * (light[5] - light[0])


@pytest.mark.parametrize("args,key", [
    (["export-fmu", "open-loop-step", "out.zip"], "out.zip"),
    (["export-fmu", "boom-lift", "b.fmu"], "mechanism.model"),
    (["export-fmu", "no-such", "x.fmu"], "no-such"),
])
def test_bad_export_requests_are_one_line(args: list[str], key: str, tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    r = run_cli(*args)
    assert r.returncode == 2 and key in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
