"""Bad input: a ConfigError naming the parameter and the allowed range; exit 2 from the CLI."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import run_cli

from twin.control.open_loop import OpenLoop
from twin.core.errors import ConfigError
from twin.physics.params import Accumulator, Cylinder, Fluid, Motor, PlantParams, Pumps
from twin.physics.plant import Plant
from twin.physics.signals import Constant
from twin.simulation.runner import simulate


@pytest.mark.parametrize(("make", "names"), [
    (lambda: Cylinder(mass_kg=0.0), "cylinder.mass_kg"),
    (lambda: Cylinder(mass_kg=-5.0), "cylinder.mass_kg"),
    (lambda: Fluid(bulk_modulus_Pa=0.0), "fluid.bulk_modulus_Pa"),
    (lambda: Cylinder(bore_m=-0.06), "cylinder.bore_m"),
    (lambda: Cylinder(dead_volume_a_m3=0.0), "cylinder.dead_volume_a_m3"),
    (lambda: Cylinder(dead_volume_b_m3=-1e-6), "cylinder.dead_volume_b_m3"),
    (lambda: Cylinder(stroke_m=0.0), "cylinder.stroke_m"),
    (lambda: Cylinder(bore_m=0.03, rod_m=0.03), "cylinder.rod_m"),
    (lambda: Cylinder(mass_kg=math.nan), "cylinder.mass_kg"),
    (lambda: Cylinder(mass_kg=math.inf), "cylinder.mass_kg"),
    (lambda: Pumps(efficiency_a=1.5), "pumps.efficiency_a"),
    (lambda: Pumps(displacement_a_m3_per_rev="13"), "pumps.displacement_a_m3_per_rev"),
    (lambda: Accumulator(initial_pressure_Pa=1e5), "accumulator.initial_pressure_Pa"),
    (lambda: Motor(torque_limit_Nm=0.0), "motor.torque_limit_Nm"),
    (lambda: Plant(fidelity="simulink"), "fidelity"),
    (lambda: Plant(dt=0.0), "dt"),
    (lambda: Plant(dt=-1e-4), "dt"),
    (lambda: PlantParams(cylinder=Fluid()), "plant.cylinder"),
])
def test_invalid_parameter_names_itself_and_the_range(make, names: str) -> None:
    with pytest.raises(ConfigError) as info:
        make()
    msg = str(info.value)
    assert msg.startswith(names + ":"), msg
    assert "allowed" in msg
    assert "\n" not in msg


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_speed_command_is_rejected(bad: float) -> None:
    from twin.core.errors import DivergenceError
    with pytest.raises(DivergenceError, match="controller command"):
        simulate(Plant(), OpenLoop(Constant(bad)), Constant(0.0), 0.01, x0=0.2)


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "twin.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=120)


@pytest.mark.parametrize(("args", "key"), [
    (["--set", "plant.cylinder.mass_kg=0"], "plant.cylinder.mass_kg"),
    (["--set", "plant.fluid.bulk_modulus_Pa=-1"], "plant.fluid.bulk_modulus_Pa"),
    (["--set", "plant.cylinder.rod_m=0.07"], "plant.cylinder.rod_m"),
    (["--set", "fidelity=simulink"], "fidelity"),
    (["--set", "dt_s=0"], "dt_s"),
    (["--set", "dt_s=-1e-4"], "dt_s"),
    (["--set", "controller.speed.after_rpm=nan"], "controller.speed.after_rpm"),
    (["--set", "controller.speed.after_rpm=inf"], "controller.speed.after_rpm"),
    (["--set", "plant.cylinder.colour=1"], "plant.cylinder.colour"),
    (["--set", "duration=3"], "duration"),
])
def test_cli_bad_input_is_one_line_and_exit_2(args: list[str], key: str) -> None:
    r = run_cli("run", "open-loop-step", *args)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert r.stdout == ""


def test_cli_divergence_is_one_line_with_the_time(tmp_path: Path) -> None:
    r = _cli("run", "open-loop-step", "--set", "dt_s=4e-3", "--set", "duration_s=20.0",
             "--set", "x0_m=0.01", "--set", "fidelity=paper")
    assert r.returncode == 3, r.stderr
    assert r.stderr.startswith("ddh-twin: simulation diverged at t = ")
    assert len(r.stderr.strip().splitlines()) == 1


def test_output_into_a_closed_pipe_is_no_traceback() -> None:
    """``ddh-twin list | head``: the reader is gone before the command writes (its read end is
    closed at once, while the child still imports), so every write fails with EPIPE."""
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "list"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    proc.stdout.close()                              # type: ignore[union-attr]
    _, err = proc.communicate(timeout=120)
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert proc.returncode == 0
