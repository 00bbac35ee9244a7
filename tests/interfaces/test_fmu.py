"""FMU export (issue 25, twin/interfaces/fmu.py): the scenario's plant built into an FMI 2.0
co-simulation FMU with pythonfmu, simulated by fmpy against the same run in the twin (identical at
matching communication steps), fmpy's model-description validation clean, bad requests refused."""

from __future__ import annotations

import math
from pathlib import Path

import fmpy
import numpy as np
import pytest
from conftest import run_cli
from fmpy.validation import validate_fmu

from twin import scenario
from twin.interfaces import fmu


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
    plant = fmu.start(scn, {}, 0.1, float(inp["load_N"][0]))
    want = {n: [fmu.outputs(plant, None).get(n, 0.0)] for n in names[:4]}
    for k in range(len(t) - 1):
        row, ok = fmu.advance(plant, float(inp["n_cmd_rpm"][k]), float(inp["load_N"][k]), 10)
        assert ok
        now = fmu.outputs(plant, row)
        for n in names[:4]:
            want[n].append(now[n])
    for n in names[:4]:
        np.testing.assert_array_equal(res[n], want[n], err_msg=n)     # measured: identical
    assert np.ptp(res["x_m"]) > 1e-3 and not res["diverged"].any()


def test_parameters_change_the_fmu(built: Path) -> None:
    """A heavier mass set as the FMU's start value moves the piston differently: the same
    speed step accelerates 4x the mass more slowly, so it lags at first (and the two differ by
    more than 50 micrometres)."""
    inp = np.array([(0.0, 600.0, 0.0), (0.2, 600.0, 0.0)],
                   dtype=[("time", float), ("n_cmd_rpm", float), ("load_N", float)])
    runs = [fmpy.simulate_fmu(str(built), stop_time=0.2, step_size=1e-3, output_interval=1e-3,
                              input=inp, output=["x_m"], start_values={"plant.cylinder.mass_kg": m})
            for m in (100.0, 400.0)]
    light, heavy = runs[0]["x_m"], runs[1]["x_m"]
    # measured: 67 um and 22 um in the first 5 ms, 148 um apart at most
    assert np.max(np.abs(light - heavy)) > 50e-6
    assert 0.0 < heavy[5] - heavy[0] < 0.5 * (light[5] - light[0])


def test_any_communication_step_is_the_twin_on_its_grid(built: Path) -> None:
    """Irregular steps that are not whole physics steps (0.37, 1.13, 0.05, ... of dt, a master
    adding them up) give, at every grid time they land near, the state of regular steps: the FMU
    advances the whole physics steps up to each step's end and carries the rest (a step inside
    one physics step is OK and changes nothing). Constant inputs, so only the stepping differs;
    measured: identical."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(built))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    where = extract(str(built))

    def run(steps: list[float]) -> list[tuple[float, float]]:
        slave = FMU2Slave(guid=md.guid, unzipDirectory=where,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="i")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setReal([refs["n_cmd_rpm"], refs["load_N"]], [400.0, 3000.0])
        slave.exitInitializationMode()
        t, out = 0.0, []
        for h in steps:
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
            out.append((t, slave.getReal([refs["x_m"]])[0]))
        slave.terminate()
        slave.freeInstance()
        return out

    dt = 1e-4
    odd = [f * dt for f in (0.37, 1.13, 0.05, 2.71, 0.9, 0.011, 3.3, 1.0, 0.45)] * 40
    got = run(odd)
    regular = {0: 0.1, **{round(t / dt): x for t, x in run([dt] * 600)}}   # x0 = 0.1 m
    for t, x in got:
        k = math.floor(t / dt + 1e-9)
        assert x == regular[k], (t, k)
    assert len({math.floor(t / dt + 1e-9) for t, _ in got}) > 200    # measured 233 grid times
    small = run([0.3 * dt, 0.3 * dt, 0.5 * dt])       # inside the first physics step, then past
    assert small[0][1] == small[1][1] == pytest.approx(0.1, abs=1e-15)
    assert small[2][1] == regular[1]


def test_an_error_reaches_the_masters_log_as_text_with_a_category(built: Path) -> None:
    """A negative mass set before initialisation: the master's logger gets the one-line reason
    with the category logStatusError, and the first doStep fails, saying so (exitInitialization
    Mode itself returns OK: pythonfmu's wrapper reports a failure there only for a raised
    exception, and then logs its own message with a null category, which aborts some masters)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    md = read_model_description(str(built))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    seen: list[tuple[bytes | None, bytes | None]] = []

    def logger(env, name, status, category, message):  # noqa: ANN001
        seen.append((category, message))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = defaultCallbacks.allocateMemory
    callbacks.freeMemory = defaultCallbacks.freeMemory
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(built)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bad")
    slave.instantiate(callbacks=callbacks, loggingOn=True)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([refs["plant.cylinder.mass_kg"]], [-5.0])
    slave.exitInitializationMode()
    with pytest.raises(Exception, match="fmi2DoStep failed"):
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    errors = [(c, m) for c, m in seen if m and b"mass_kg" in m]
    assert errors and all(c == b"logStatusError" for c, _ in errors), seen
    assert all(c is not None for c, _ in seen)


def test_the_model_description_has_units_a_default_experiment_and_every_plant_parameter(
        built: Path) -> None:
    from fmpy import read_model_description
    md = read_model_description(str(built))
    assert md.defaultExperiment.stopTime == "2.0" and md.defaultExperiment.stepSize == "0.0001"
    units = {u.name for u in md.unitDefinitions}
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["x_m"].unit == "m" and by_name["p_a_Pa"].unit == "Pa" and "Pa" in units
    assert by_name["plant.cylinder.mass_kg"].causality == "parameter"
    assert by_name["plant.fluid.bulk_modulus_Pa"].unit == "Pa"
    assert all(v.description for v in md.modelVariables)
    assert len([v for v in md.modelVariables if v.name.startswith("plant.")]) >= 40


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


HOST_ONLY_FMPY = """
import sys
import fmpy
import numpy as np
t = np.arange(0.0, 0.05 + 1e-12, 1e-3)
inp = np.zeros(len(t), dtype=[("time", float), ("n_cmd_rpm", float), ("load_N", float)])
inp["time"], inp["n_cmd_rpm"], inp["load_N"] = t, 300 * np.sin(2 * np.pi * t), 2e3 + 1e3 * t
res = fmpy.simulate_fmu(sys.argv[1], stop_time=0.05, step_size=1e-3, output_interval=1e-3,
                        input=inp, output=["x_m"])
held = list(sys.modules["twin.interfaces.fmu"]._HELD.values())
print(repr(float(res["x_m"][-1])), held)
"""


def test_a_host_that_imports_only_fmpy_exits_cleanly(built: Path, tmp_path: Path) -> None:
    """pythonfmu 0.7's binary releases its interpreter state twice at exit (the second release
    writes into the freed block: twin/interfaces/fmu.py, FINALIZE_PROLOGUE); the slave holds
    the state, so a fresh process that imports only fmpy (and numpy) ends with exit 0 and its
    results. Measured before: 5 of 6 such runs aborted (exit 134) on this machine; after:
    0 of 8. Here 4 runs, the FMU unzipped at paths of different lengths (the heap's layout,
    and so the old abort, depended on them)."""
    import subprocess
    import sys

    from fmpy import extract
    script = tmp_path / "host.py"
    script.write_text(HOST_ONLY_FMPY)
    outs = []
    for k in range(4):
        where = extract(str(built), unzipdir=str(tmp_path / ("d" * (1 + 7 * k))))
        r = subprocess.run([sys.executable, str(script), where], capture_output=True,
                           text=True, timeout=600)
        assert r.returncode == 0, (k, r.returncode, r.stderr[-1000:])
        outs.append(r.stdout.split())
    assert {o[1] for o in outs} == {"[True]"}        # the state was held in each
    assert len({o[0] for o in outs}) == 1 and float(outs[0][0]) > 0.1   # same run, it moved


def test_the_state_is_left_alone_where_the_binary_is_not_the_checked_one(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fmu, "_HELD", {})
    (tmp_path / "resources").mkdir()
    assert fmu.hold_interpreter_state(str(tmp_path / "resources")) is False
    assert list(fmu._HELD.values()) == [False]
    assert fmu.hold_interpreter_state(str(tmp_path / "resources")) is False   # decided once
    assert len(fmu._HELD) == 1
