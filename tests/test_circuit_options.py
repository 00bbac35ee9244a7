"""Circuit options (issue 11, first part): pump leakage as a coefficient, the drive in either
fidelity, initial chamber pressures independent of the load."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import LoadStep

from twin import assembly, scenario
from twin.control.open_loop import OpenLoop
from twin.errors import ConfigError
from twin.params import Motor, PlantParams, Pumps
from twin.plant import Plant
from twin.runner import simulate
from twin.signals import Constant, Step

P = PlantParams()
CYL = P.cylinder


@pytest.mark.parametrize("fidelity", ["paper", "full"])
def test_pump_leakage_coefficient_is_c_times_dp(fidelity: str) -> None:
    """leakage_from = coefficient: each pump's leakage flow is c (p_chamber - p_acc) at every
    step, in both fidelities, and the delivered flow is the geometric n D less it."""
    pumps = replace(P.pumps, leakage_from="coefficient", leakage_coefficient_a_m3_per_s_Pa=1e-12,
                    leakage_coefficient_b_m3_per_s_Pa=2e-12)
    params = replace(P, pumps=pumps)
    r = simulate(Plant(params, fidelity), OpenLoop(Step(0.0, 8.0, 0.05, 0.05)),
                 Constant(5000.0), 0.5, x0=0.1)
    dp_a, dp_b = r["p_a"] - r["p_acc"], r["p_b"] - r["p_acc"]
    assert np.allclose(r["q_pump_leak_a"], 1e-12 * dp_a, rtol=1e-12, atol=0.0)
    assert np.allclose(r["q_pump_leak_b"], 2e-12 * dp_b, rtol=1e-12, atol=0.0)
    assert np.allclose(r["q_pump_a"], r["n"] * pumps.displacement_a_m3_per_rev
                       - r["q_pump_leak_a"], rtol=1e-12, atol=1e-18)
    assert np.max(np.abs(r["q_pump_leak_a"])) > 1e-6        # a real flow: > 0.06 L/min


def test_leakage_from_is_checked() -> None:
    with pytest.raises(ConfigError, match=r"^pumps\.leakage_from: got 'guess'"):
        Pumps(leakage_from="guess")
    with pytest.raises(ConfigError, match=r"^motor\.drive: got 'servo'"):
        Motor(drive="servo")


def test_ideal_drive_in_full_fidelity_follows_the_command_within_its_limits() -> None:
    """motor.drive = ideal: n = the command clipped to the speed limit, moving at most
    slew dt per step; it reaches the command and never exceeds the limit."""
    params = replace(P, motor=replace(P.motor, drive="ideal", slew_limit_rpm_per_s=30000.0,
                                      speed_limit_rpm=1200.0))
    r = simulate(Plant(params, "full"), OpenLoop(Step(0.0, 30.0, 0.02, 0.0)), Constant(0.0),
                 0.2, x0=0.05)
    n = r["n"]
    assert np.max(np.abs(n)) <= 1200.0 / 60.0 + 1e-12
    assert np.max(np.abs(np.diff(n))) <= 30000.0 / 60.0 * 1e-4 * (1 + 1e-12)
    assert n[-1] == pytest.approx(20.0, rel=1e-12)          # clipped at 1200 rpm
    assert np.array_equal(r["torque_motor"], r["torque_pumps"])   # an ideal drive's torque


def test_pi_drive_in_paper_fidelity_droops_under_its_torque_limit() -> None:
    """motor.drive = pi in paper fidelity: a load the 8 N*m drive cannot hold saturates the
    torque and the speed falls below the command (as in full fidelity)."""
    params = replace(P, motor=replace(P.motor, drive="pi", torque_limit_Nm=8.0))
    r = simulate(Plant(params, "paper"), OpenLoop(Constant(5.0)), Constant(16000.0), 0.3,
                 x0=0.2)
    late = r.t > 0.1
    assert np.max(np.abs(r["torque_motor"][late] - 8.0)) < 1e-9
    assert np.max(r["n"][late]) < 5.0 - 1.0


def test_initial_pressures_independent_of_the_load() -> None:
    """Given p_A0, p_B0 the run starts there, at rest, and x''(0) is Newton's law with them."""
    p_a0, p_b0 = 30e5, 12e5
    r = simulate(Plant(P, "paper"), OpenLoop(Constant(0.0)), LoadStep(0.0), 0.01, x0=0.2,
                 p_a0=p_a0, p_b0=p_b0)
    assert r["p_a"][0] == p_a0 and r["p_b"][0] == p_b0 and r["v"][0] == 0.0
    a0 = (p_a0 * CYL.area_a_m2 - p_b0 * CYL.area_b_m2) / CYL.mass_kg
    assert r["a"][0] == pytest.approx(a0, rel=1e-12)
    assert r["x"][-1] > 0.2                                   # the unbalanced piston moves


def test_initial_pressures_and_options_from_a_scenario_file(tmp_path) -> None:
    f = tmp_path / "s.toml"
    f.write_text('duration_s = 0.01\nx0_m = 0.2\np_a0_bar = 30.0\np_b0_bar = 12.0\n'
                 '[plant.motor]\ndrive = "ideal"\n[plant.pumps]\nleakage_from = "coefficient"\n'
                 'leakage_coefficient_a_m3_per_s_Pa = 1e-12\n')
    scn = scenario.load(f)
    r, _ = assembly.execute(scn)
    assert r["p_a"][0] == pytest.approx(30e5) and r["p_b"][0] == pytest.approx(12e5)
    with pytest.raises(ConfigError, match=r"^p_a0_bar: got -1"):
        scenario.load(f, ["p_a0_bar=-1.0"])


def test_open_circuit_p_runs_without_workarounds() -> None:
    """The shipped open-circuit-p: a tank at 1 bar, pump leakage 1e-12 each, an ideal speed
    source under plain P. A plain P loop on the pumps' integrator lags the reference by
    e = y_d' A_A / (D_A K_p): its max |e| is that at the largest y_d' = 0.15 pi/5 m/s, within 3 %
    (measured 25.93 mm vs 25.70 mm, 0.9 %: leakage and compressibility add the rest); the
    low side stays at the tank pressure and no chamber pressure goes below 0."""
    scn = scenario.load("open-circuit-p")
    r, m = assembly.execute(scn)
    kp_rev_per_m = scn.controller.kp
    lag = 0.15 * np.pi / 5.0 * CYL.area_a_m2 / (P.pumps.displacement_a_m3_per_rev * kp_rev_per_m)
    assert m["max_abs_error_after_settle_m"] == pytest.approx(lag, rel=0.03)
    assert m["min_p_acc_Pa"] == m["max_p_acc_Pa"] == 1e5
    assert m["min_p_a_Pa"] > 0.0 and m["min_p_b_Pa"] > 0.0
    assert r["q_check_b"].max() > 0.0                     # the tank feeds chamber B
