"""The FMU in masters nobody on the project wrote (issue 36, items 5 and 6): libcosim (DNV's
Open Simulation Platform co-simulation library, C++, loaded through libcosimpy) and a plain C
master (scripts/fmi2_host.c, compiled here) in its own process through ``ddh-twin fmu-env``.
Each is held against the twin's own physics steps (twin.interfaces.fmu.start/advance) with the
same inputs; measured: identical (difference 0) in both."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from twin import scenario
from twin.interfaces import fmu

NAMES = ("x_m", "p_a_Pa", "p_b_Pa", "v_m_per_s")


def twin_steps(commands_rpm: list[float], load_N: float, per_step: int) -> np.ndarray:
    """The twin's own steps: per communication step ``per_step`` physics steps with the command
    held; the outputs after each."""
    plant = fmu.start(scenario.load("open-loop-step", ["fidelity=full"]), {}, 0.1, load_N)
    out = []
    for n in commands_rpm:
        row, ok = fmu.advance(plant, n, load_N, per_step)
        assert ok
        now = fmu.outputs(plant, row)
        out.append([now[k] for k in NAMES])
    return np.array(out)


def test_libcosim_runs_the_fmu_as_the_twin(built: Path) -> None:
    """libcosim's fixed-step algorithm at 1 ms (its time in integer nanoseconds, the FMU's
    communication points k * 1e-3 s as doubles), the speed command changed by its override
    manipulator half way: x, p_A, p_B and v equal the twin's steps at all 400 points."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=1_000_000)          # ns
    i = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(built), instance_name="ddh"))
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(i)}
    manipulator, observer = CosimManipulator.create_override(), CosimObserver.create_last_value()
    ex.add_manipulator(manipulator=manipulator)
    ex.add_observer(observer=observer)
    ex.real_initial_value(i, refs["n_cmd_rpm"], 400.0)
    ex.real_initial_value(i, refs["load_N"], 3000.0)
    commands = [400.0] * 200 + [-200.0] * 200
    got = []
    for k in range(len(commands)):
        if k == 200:
            manipulator.slave_real_values(i, [refs["n_cmd_rpm"]], [-200.0])
        assert ex.step()
        got.append(observer.last_real_values(i, [refs[n] for n in NAMES]))
    assert ex.status().error_code == 0                 # CosimErrorCode.SUCCESS
    want = twin_steps(commands, 3000.0, 10)
    np.testing.assert_array_equal(np.array(got), want)
    assert np.ptp(want[:, 0]) > 3e-3                  # it moved: 7 mm out and back (measured)
    del observer, manipulator, ex


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    """scripts/fmi2_host.c compiled with the machine's C compiler."""
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc is not None, "a C compiler (cc or gcc) is needed for the C master's check"
    exe = tmp_path_factory.mktemp("host") / "fmi2_host"
    src = Path(__file__).resolve().parents[2] / "scripts" / "fmi2_host.c"
    subprocess.run([cc, "-O1", "-o", str(exe), str(src), "-ldl"], check=True)
    return exe


def run_c_host(exe: Path, built: Path, tmp: Path, env: dict[str, str],
               via_fmu_env: bool) -> subprocess.CompletedProcess[str]:
    from fmpy import extract, read_model_description
    md = read_model_description(str(built))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    where = extract(str(built), unzipdir=str(tmp / "unzipped"))
    args = [str(exe), where, md.coSimulation.modelIdentifier, md.guid, "0.001", "300",
            f"{refs['n_cmd_rpm']}=400,{refs['load_N']}=3000", *(str(refs[n]) for n in NAMES)]
    if via_fmu_env:
        ddh = str(Path(sys.executable).parent / "ddh-twin")
        args = [ddh, "fmu-env", "--exec", *args]
    return subprocess.run(args, env=env, capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_a_c_master_runs_the_fmu_in_its_own_process_through_fmu_env(
        built: Path, c_host: Path, tmp_path: Path) -> None:
    """Without the environment the FMU's binary cannot load (it calls CPython and does not link
    it: "undefined symbol"); through ``ddh-twin fmu-env --exec`` the same C master runs 300 steps
    of 1 ms, equal to the twin's, logs nothing with a null category and exits 0."""
    bare = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp")}
    r = run_c_host(c_host, built, tmp_path, bare, via_fmu_env=False)
    assert r.returncode == 3 and "undefined symbol" in r.stderr, r.stderr
    r = run_c_host(c_host, built, tmp_path, bare, via_fmu_env=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "(null category)" not in r.stderr and "(null message)" not in r.stderr
    rows = np.array([[float(v) for v in line.split()] for line in r.stdout.splitlines()])
    assert rows.shape == (301, 1 + len(NAMES))
    np.testing.assert_allclose(rows[:, 0], np.arange(301) * 1e-3, rtol=0, atol=1e-12)
    want = twin_steps([400.0] * 300, 3000.0, 10)
    np.testing.assert_array_equal(rows[1:, 1:], want)         # printed with 17 digits: exact


def test_fmu_env_says_what_it_sets_and_refuses_a_missing_command() -> None:
    r = run_cli("fmu-env")
    lines = r.stdout.strip().splitlines()
    assert r.returncode == 0 and [ln.split("=")[0] for ln in lines] == [
        "export LD_PRELOAD", "export PATH"]
    assert "libpython3" in lines[0] and str(Path(sys.executable).parent) in lines[1]
    r = run_cli("fmu-env", "--exec", "no-such-master")
    assert r.returncode == 2 and "no-such-master" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
