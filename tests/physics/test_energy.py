"""Energy per component (issue 23, twin/physics/energy.py): every physics step integrates each
part's power; the balance input - losses - stored - work - scheme closes to round-off in both
fidelities and every circuit option, per run and per cycle; each part is checked against an
analytic answer; the coupling's numerical work (scheme) shrinks as dt."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli
from scipy import integrate

from twin import scenario
from twin.analysis.linearize import trim
from twin.physics import energy
from twin.physics.coupling import S_E0
from twin.physics.energy import E_PUMP_A
from twin.physics.params import PlantParams
from twin.physics.plant import Plant
from twin.record import series_for, values
from twin.scenario import assembly
from twin.simulation.metrics import METRIC_KEYS

#: Closure |input - sum of lines| over the scale of the lines: measured 1e-15 to 4.3e-12
#: (the largest with the paper's ideal drive under the PI speed loop).
CLOSURE = 5e-11

OPTIONS = {
    "paper, ideal drive": ("simple-sine-f1", ()),
    "paper, PI drive": ("simple-sine-f1", ("plant.motor.drive=pi",)),
    "full": ("simple-sine-f1", ("fidelity=full",)),
    "full, entrained air": ("simple-sine-f1", ("fidelity=full",
                                               "plant.fluid.model=entrained-air")),
    "full, every loss": ("simple-sine-f1", (
        "fidelity=full", "controller.kind=pi-ad", "plant.cylinder.coulomb_friction_N=300",
        "plant.cylinder.breakaway_friction_N=500", "plant.cylinder.spring_N_per_m=2e4",
        "plant.cylinder.internal_leakage_m3_per_s_Pa=1e-13",
        "plant.cylinder.external_leakage_m3_per_s_Pa=1e-14",
        "plant.pumps.case_drain_a_m3_per_s_Pa=1e-13",
        "plant.pumps.case_drain_b_m3_per_s_Pa=1e-13", "plant.motor.friction_Nm_s_per_rad=0.002")),
    "open circuit": ("open-circuit-p", ()),
    "end stop and relief": ("open-loop-step", ("duration_s=8.0",
                                               "plant.valves.relief_cracking_Pa=50e5")),
}


def _run(name: str, sets: tuple[str, ...] = (), duration: str = "duration_s=2.0"):
    scn = scenario.load(name, (duration, *sets) if not any(
        s.startswith("duration_s") for s in sets) else sets)
    return assembly.execute(scn)


@pytest.mark.parametrize("option", OPTIONS)
def test_balance_closes_to_round_off(option: str) -> None:
    """Every option: the lines add up to the shaft input; the parts the option adds are seen
    (a friction run has seal friction, a leaky one leakage, an end stop run its stop)."""
    name, sets = OPTIONS[option]
    result, metrics = _run(name, sets)
    e = result.meta["energy"]
    assert e["closure_relative"] < CLOSURE, e
    assert abs(e["input_J"]) > 1.0
    assert metrics["energy_closure_relative"] == e["closure_relative"]
    if option == "full, every loss":
        for key in ("seal_friction", "cylinder_leakage", "case_drains", "motor_friction",
                    "spring"):
            assert abs(e[f"{key}_J"]) > 1e-3, key
        assert e["seal_friction_J"] > 0 and e["cylinder_leakage_J"] > 0
    if option == "end stop and relief":
        assert result["x"].max() > 0.3999 and e["relief_valves_J"] > 1.0
        assert e["end_stops_J"] != 0.0


def test_the_boom_closes_with_its_linkage_small() -> None:
    """The boom: MuJoCo's kinetic + potential energy at the start and end; what the linkage
    keeps (its soft closure) is 1.3e-5 of the input (measured)."""
    result, _ = _run("boom-lift", (), "duration_s=4.0")
    e = result.meta["energy"]
    assert e["closure_relative"] < CLOSURE
    assert abs(e["linkage_J"]) < 1.3e-4 * abs(e["input_J"]), e
    assert e["mechanism_J"] != 0.0 and e["moving_mass_J"] == 0.0


def test_scheme_work_is_first_order_in_dt() -> None:
    """The coupling's numerical work halves with dt (measured ratio 2.00 on the paper case with
    the ideal drive, where it is largest: 0.7 % of the input at dt = 1e-4 s)."""
    s = []
    for dt in (1e-4, 5e-5):
        result, _ = _run("simple-sine-f1", (f"dt_s={dt}",))
        s.append(result.meta["energy"]["scheme_J"])
    assert s[0] / s[1] == pytest.approx(2.0, rel=0.05)


def test_per_cycle_balance_closes_and_adds_up() -> None:
    """A periodic reference: each cycle's balance from the recorded rows closes; the cycles add
    up to the run's balance between the same rows."""
    result, _ = _run("simple-sine-f1", ("fidelity=full", "record_every=10", "duration_s=20.0"))
    cycles = [energy.between(result, t, t + 10.0) for t in (0.0, 10.0)]
    for b in cycles:
        assert b.closure_relative < CLOSURE
    whole = energy.between(result, 0.0, 20.0)
    for line in whole.lines:
        assert sum(b.lines[line] for b in cycles) == pytest.approx(   # measured <= 6e-14
            whole.lines[line], rel=1e-12, abs=1e-12)


def test_holding_a_load_the_input_is_the_pumps_leakage() -> None:
    """At rest under a held load with leaking pumps (full fidelity, at its trim point, where
    pump B draws through its check valve): pump A loses c_A dp_A^2, pump B c_B dp_B^2, the
    check valve q (p_acc - p_B) with q = n D_B + c_B dp_B, and they add up to the input
    (measured to 3e-9 relative over 0.5 s: the trim's residual)."""
    plant = Plant(PlantParams(), "full")
    op = trim(plant, 0.2, 8000.0)
    assert op.valves_open == ("check valve B",)
    plant.reset(0.2, 8000.0, op.n_cmd, p_a0=op.p_a, p_b0=op.p_b)
    plant.advance(op.n_cmd, 8000.0, 5000)
    c, t = plant.circuit, 0.5
    p_acc = plant.pressures[2]
    dp_a, dp_b = op.p_a - p_acc, op.p_b - p_acc
    lines = plant.energy_balance().lines
    checks = {"pump A": c.c_pump_a * dp_a ** 2 * t, "pump B": c.c_pump_b * dp_b ** 2 * t,
              "check valves": (op.n_cmd * c.d_b + c.c_pump_b * dp_b) * -dp_b * t}
    for line, analytic in checks.items():
        assert lines[line] == pytest.approx(analytic, rel=3e-8), line
    assert lines["input"] == pytest.approx(sum(checks.values()), rel=3e-8)


def test_load_work_is_force_times_displacement() -> None:
    """A constant load: its work is F (x_end - x_0) up to |F (v_end - v_0)| dt / 2 (v_bar
    against the position's v_k+1)."""
    result, _ = _run("open-loop-step", ("load.kind=constant", "load.force_N=3000"),
                     "duration_s=1.0")
    e = result.meta["energy"]
    x_end = result["x"][-1]
    dx = x_end - result["x"][0]
    assert e["load_J"] == pytest.approx(3000.0 * dx, abs=3000.0 * 1e-4 * 0.5 + 1e-9)
    assert abs(dx) > 0.01


def test_gas_energy_is_the_compression_work() -> None:
    """The accumulator's stored energy is the work -integral p dV from its precharge volume
    (quadrature, 1e-10), for a polytropic and the isothermal index."""
    p0, v0, v = 2e6, 1e-3, 0.6e-3
    for kappa in (1.4, 1.0):
        work, _ = integrate.quad(lambda vol, k=kappa: p0 * (v0 / vol) ** k, v, v0)
        assert energy.gas_energy_J(p0, v0, kappa, v) == pytest.approx(work, rel=1e-10)


def test_volumetric_efficiency_loss_in_paper_fidelity() -> None:
    """The paper's pumps (flow times eta): pump A's loss is (1 - eta) n D_A dp_A, the rest
    reaches the oil (a step at constant speed, from the pressures of that step)."""
    plant = Plant(PlantParams(), "paper")
    plant.reset(0.1, 2000.0)
    plant.advance(5.0, 2000.0, 2000)
    e0 = plant.state[S_E0 + E_PUMP_A]
    p_a, _, p_acc = plant.pressures
    row = plant.advance(5.0, 2000.0, 1)[0]
    del row
    p_a1 = plant.pressures[0]
    c = plant.circuit
    expect = (1.0 - c.e_a) * 5.0 * c.d_a * (0.5 * (p_a + p_a1) - p_acc) * plant.dt
    assert plant.state[S_E0 + E_PUMP_A] - e0 == pytest.approx(expect, rel=1e-12)
    assert c.e_a < 1.0


def test_metrics_and_sweep_columns_carry_the_energy() -> None:
    """A sweep's table has every line as a column, the losses and their share of the input."""
    for key in ("energy_input_J", "energy_pump_a_J", "energy_load_J", "energy_scheme_J",
                "energy_losses_J", "loss_share"):
        assert key in METRIC_KEYS
    _, metrics = _run("simple-sine-f1", ("fidelity=full",))
    assert 0.0 < metrics["loss_share"] <= 1.0
    assert metrics["energy_losses_J"] == pytest.approx(
        sum(metrics[f"energy_{k}_J"] for k, (_, g) in zip(energy.LINE_KEYS, energy.LINES,
                                                           strict=True) if g == "loss"))


def test_recording_draws_each_components_mean_power() -> None:
    """The recording's power-flow series: each the mean power between rows, so its integral
    over the rows is the energy between the first and last row."""
    result, _ = _run("simple-sine-f1", ("fidelity=full", "record_every=20"))
    panel = series_for(result)["signals/power_flows"]
    assert panel[0][1] == "rate:energy_input_J"
    p = values(result, "rate:energy_input_J")
    t = result.t
    assert float(np.sum(p[:-1] * np.diff(t))) == pytest.approx(
        result["energy_input_J"][-1] - result["energy_input_J"][0], rel=1e-12)
    assert all(np.any(values(result, ch) != 0.0) for _, ch, _ in panel)


def test_cli_analyze_energy(tmp_path: Path) -> None:
    js = tmp_path / "balance.json"
    r = run_cli("analyze", "energy", "simple-sine-f1", "--set", "fidelity=full", "--cycles",
                "--json", str(js))
    assert r.returncode == 0, r.stderr
    assert "pump A" in r.stdout and "closure" in r.stdout and "10.00-20.00" in r.stdout
    data = json.loads(js.read_text())
    assert data["closure_relative"] < CLOSURE and math.isfinite(data["input_J"])


def test_cli_warns_when_the_numerical_work_is_large() -> None:
    """pi-ad's design gains on the boom ring at the hydraulic mode: the coupling's numerical
    work is 68 % of the input (measured; 46 % at dt/2, so first order), and the report says
    the energies are not converged; the full circuit's simple sine (below 1e-6) gets none."""
    r = run_cli("analyze", "energy", "boom-lift", "--controller", "pi-ad", "--set",
                "duration_s=4.0")
    assert r.returncode == 0 and "not converged" in r.stdout
    quiet = run_cli("analyze", "energy", "simple-sine", "--set", "fidelity=full")
    assert quiet.returncode == 0 and "not converged" not in quiet.stdout


@pytest.mark.parametrize("args,key", [
    (["analyze", "energy", "simple-sine-f1", "--at", "0.2"], "--at"),
    (["analyze", "energy", "open-loop-step", "--cycles"], "--cycles"),
    (["analyze", "frequency", "simple-sine-f1", "--cycles"], "--cycles"),
    (["analyze", "energy", "simple-sine-f1", "--connect", "rerun+http://127.0.0.1:1/proxy"],
     "--connect"),
    (["analyze", "frequency", "simple-sine-f1", "--controller", "absmc"], "--controller"),
    (["analyze", "energy", "simple-sine-f1", "--controller", "lqr"], "controller"),
])
def test_cli_analyze_bad_input_is_one_line(args: list[str], key: str) -> None:
    r = run_cli(*args)
    assert r.returncode == 2 and key in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
