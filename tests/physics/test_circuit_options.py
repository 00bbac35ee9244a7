"""Circuit options (issue 11): pump leakage as a coefficient and case drains, the drive in either
fidelity, initial chamber pressures independent of the load, the open circuit, the entrained-air
fluid with cavitation, seal friction, datasheet units at the edge."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import LoadStep

from twin import scenario
from twin.control.open_loop import OpenLoop
from twin.core.errors import ConfigError
from twin.physics import hydraulics
from twin.physics.params import Cylinder, Fluid, Motor, PlantParams, Pumps, with_fidelity
from twin.physics.plant import Plant
from twin.physics.signals import Constant, Step
from twin.scenario import assembly
from twin.simulation.runner import simulate

P = PlantParams()
CYL = P.cylinder


@pytest.mark.parametrize("fidelity", ["paper", "full"])
def test_pump_leakage_coefficient_is_c_times_dp(fidelity: str) -> None:
    """leakage_from = coefficient: each pump's leakage flow over a step is c (p_chamber - p_acc)
    at the step's implicit end pressure p(t_k+1) (twin.physics.hydraulics.step), in both fidelities,
    and the delivered flow is the geometric n(t_k+1) D less it."""
    pumps = replace(P.pumps, leakage_from="coefficient", leakage_coefficient_a_m3_per_s_Pa=1e-12,
                    leakage_coefficient_b_m3_per_s_Pa=2e-12)
    params = replace(P, pumps=pumps)
    r = simulate(Plant(params, fidelity), OpenLoop(Step(0.0, 8.0, 0.05, 0.05)),
                 Constant(5000.0), 0.5, x0=0.1)
    dp_a, dp_b = r["p_a"][1:] - r["p_acc"][:-1], r["p_b"][1:] - r["p_acc"][:-1]
    for name, c, dp in (("q_pump_leak_a", 1e-12, dp_a), ("q_pump_leak_b", 2e-12, dp_b)):
        q = r[name][:-1]          # the end pressure carries p's round-off (1e-16 x 25 bar)
        assert np.allclose(q, c * dp, rtol=1e-9, atol=1e-9 * np.max(np.abs(q))), name
    assert np.allclose(r["q_pump_a"][:-1], r["n"][1:] * pumps.displacement_a_m3_per_rev
                       - r["q_pump_leak_a"][:-1], rtol=1e-12, atol=1e-18)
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
    # an ideal drive delivers what the pumps need: (D_A (p_A - p_acc) - D_B (p_B - p_acc)) / 2 pi
    need = (P.pumps.displacement_a_m3_per_rev * (r["p_a"] - r["p_acc"])
            - P.pumps.displacement_b_m3_per_rev * (r["p_b"] - r["p_acc"])) / (2.0 * np.pi)
    assert np.allclose(r["torque_motor"], need, rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(need)) > 0.1                              # the pumps load the shaft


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
    tank holds chamber B through its check valve at the valve law's pressure and no chamber
    pressure goes below 0."""
    scn = scenario.load("open-circuit-p")
    r, m = assembly.execute(scn)
    kp_rev_per_m = scn.controller.kp
    lag = 0.15 * np.pi / 5.0 * CYL.area_a_m2 / (P.pumps.displacement_a_m3_per_rev * kp_rev_per_m)
    assert m["max_abs_error_after_settle_m"] == pytest.approx(lag, rel=0.03)
    assert m["min_p_a_Pa"] > 0.0 and m["min_p_b_Pa"] > 0.0
    # the tank feeds chamber B through its check valve: at the valve's largest flow p_B sits
    # where the valve law puts it, p_tank - cracking - blend/2 - q/K (measured: 10 Pa apart,
    # the flow being the step's linearised one)
    v = P.valves
    q = r["q_check_b"]
    k = int(np.argmax(q))
    assert q[k] > 1e-6
    law = 1e5 - v.check_cracking_Pa - 0.5 * v.check_transition_Pa - q[k] / (
        v.check_conductance_m3_per_s_Pa)
    assert r["p_b"][k] == pytest.approx(law, abs=100.0)
    assert m["min_p_b_Pa"] == pytest.approx(law, abs=100.0)


# -- the entrained-air fluid ----------------------------------------------------------------------

def _simscape_bulk_modulus(p: float, alpha: float, n: float, beta_l: float, p0: float) -> float:
    """Simscape's isothermal-liquid mixture bulk modulus (constant entrained air, no
    dissolution), as its documentation writes it: beta_L (1 + a (p0/p)^(1/n) e^((p-p0)/beta_L))
    / (1 + a beta_L p0^(1/n) e^((p-p0)/beta_L) / (n p^((n+1)/n))), a = alpha / (1 - alpha)."""
    a = alpha / (1.0 - alpha)
    e = math.exp((p - p0) / beta_l)
    return beta_l * (1.0 + a * (p0 / p) ** (1.0 / n) * e) / (
        1.0 + a * beta_l * p0 ** (1.0 / n) * e / (n * p ** ((n + 1.0) / n)))


@pytest.mark.parametrize("alpha", [0.0, 1e-3, 0.01, 0.1])
@pytest.mark.parametrize("n", [1.0, 1.4])
def test_bulk_modulus_against_its_closed_form(alpha: float, n: float) -> None:
    """beta(p) against Simscape's closed form at 0.05 to 400 bar (measured 1.7e-15; bound
    5e-15);
    pressure() inverts v(p) (1e-12, or 1 uPa: v is known to 1e-16 and dp = beta dv); the
    linear model's is the constant."""
    fl = Fluid(model="entrained-air", air_fraction=alpha, air_polytropic_index=n)
    c = hydraulics.circuit(with_fidelity(replace(P, fluid=fl), "paper"))
    for p in (5e3, 2e4, 1e5, 5e5, 2e6, 1e7, 4e7):
        want = _simscape_bulk_modulus(p, alpha, n, fl.bulk_modulus_Pa,
                                      fl.air_reference_pressure_Pa)
        assert hydraulics.bulk_modulus(c, p) == pytest.approx(want, rel=5e-15)
        v = hydraulics.specific_volume(c, p)
        assert hydraulics.pressure(c, v, 1e5) == pytest.approx(p, rel=1e-12, abs=1e-6)
    betas = [hydraulics.bulk_modulus(c, p) for p in (5e3, 2e4, 1e5, 5e5, 2e6, 1e7, 4e7)]
    assert all(b0 <= b1 for b0, b1 in zip(betas, betas[1:], strict=False))  # stiffens with p
    assert betas[-1] > 0.5 * fl.bulk_modulus_Pa                 # at 400 bar nearly the liquid
    assert hydraulics.pressure(c, 1.01 * c.v_vapour, 1e5) == fl.vapour_pressure_Pa
    linear = hydraulics.circuit(with_fidelity(P, "paper"))
    assert hydraulics.bulk_modulus(linear, 2e3) == P.fluid.bulk_modulus_Pa


def _forced_motion(fluid: Fluid) -> tuple[Plant, object]:
    """Chamber A sealed (no pump flow or leakage) while a 1e5 kg piston is driven through
    x = 0.2 + 0.05 (1 - cos 4 pi t) m by its load: A expands by 45 % and is compressed back
    (B leaks freely to a 1 bar tank)."""
    m, x_amp, w = 1e5, 0.05, 4.0 * math.pi
    params = replace(
        P, fluid=fluid, cylinder=replace(CYL, mass_kg=m, damping_N_s_per_m=0.0),
        circuit=replace(P.circuit, topology="open"),
        pumps=replace(P.pumps, leakage_from="coefficient",
                      leakage_coefficient_b_m3_per_s_Pa=1e-8))
    plant = Plant(params, "paper")
    r = simulate(plant, OpenLoop(Constant(0.0)), lambda t: -m * x_amp * w * w * math.cos(w * t),
                 0.5, x0=0.2, p_a0=7.5e5, p_b0=1e5)
    return plant, r


def test_forced_piston_motion_conserves_oil_and_never_goes_below_vapour_pressure() -> None:
    """Entrained air (0.2 %): pulled out, chamber A cavitates at the vapour pressure and refills;
    its oil, V_A(x) / v(p_A) with v from the closed form, is the same at every step it is not
    cavitating (measured 4.4e-16; bound 5e-15; the issue asks 1e-9), and the plant's oil content
    never changes. The
    linear model of the same run goes to a negative pressure."""
    fluid = Fluid(model="entrained-air", air_fraction=0.002)
    plant, r = _forced_motion(fluid)
    c = plant.circuit
    p_a = r["p_a"]
    assert r["x"].max() > 0.29                                 # the motion was forced
    assert p_a.min() >= fluid.vapour_pressure_Pa
    cavitated = p_a == fluid.vapour_pressure_Pa
    assert 1000 < cavitated.sum() < len(p_a) - 1000            # it cavitates and recovers
    oil = (c.v0_a + c.area_a * r["x"]) / np.array([hydraulics.specific_volume(c, p)
                                                   for p in p_a])
    liquid = ~cavitated
    assert np.max(np.abs(oil[liquid] / oil[0] - 1.0)) < 5e-15
    assert plant.oil_content_m3[0] == oil[0]
    _, linear = _forced_motion(Fluid())
    assert linear["p_a"].min() < 0.0


def test_entrained_air_start_below_the_vapour_pressure_is_refused() -> None:
    params = replace(P, fluid=Fluid(model="entrained-air"))
    with pytest.raises(ConfigError, match=r"^p_a0: got 1000 Pa below fluid\.vapour_pressure_Pa"):
        Plant(params, "paper").reset(0.2, p_a0=1e3)


# -- open circuit, case drain --------------------------------------------------------------------

@pytest.mark.parametrize("fidelity", ["paper", "full"])
def test_open_circuit_quasi_static_velocity(fidelity: str) -> None:
    """Open circuit, ideal drive at n = 20 rev/s, pump leakage c = 1e-11 each, 3 kN: at steady
    state A_A v = n D_A - c (p_A - p_t), A_B v = n D_B + c (p_B - p_t) and
    p_A A_A - p_B A_B = F + B v, so v = (n (D_A A_A + D_B A_B) + c (p_t (A_A - A_B) - F))
    / (A_A^2 + A_B^2 + B c). Over the last 0.2 s of 1 s within 6e-8 (measured 1.8e-8)."""
    c, n, f, p_t = 1e-11, 20.0, 3000.0, 1e5
    params = replace(P, circuit=replace(P.circuit, topology="open", tank_pressure_Pa=p_t),
                     motor=replace(P.motor, drive="ideal"),
                     pumps=replace(P.pumps, leakage_from="coefficient",
                                   leakage_coefficient_a_m3_per_s_Pa=c,
                                   leakage_coefficient_b_m3_per_s_Pa=c))
    r = simulate(Plant(params, fidelity), OpenLoop(Constant(n)), Constant(f), 1.0, x0=0.05)
    a_a, a_b = CYL.area_a_m2, CYL.area_b_m2
    d_a, d_b = P.pumps.displacement_a_m3_per_rev, P.pumps.displacement_b_m3_per_rev
    v = (n * (d_a * a_a + d_b * a_b) + c * (p_t * (a_a - a_b) - f)) / (
        a_a**2 + a_b**2 + CYL.damping_N_s_per_m * c)
    late = r.t > 0.8
    assert np.max(np.abs(r["v"][late] / v - 1.0)) < 6e-8
    assert r["p_a"][-1] == pytest.approx(p_t + (n * d_a - a_a * v) / c, rel=1e-6)


@pytest.mark.parametrize("fidelity", ["paper", "full"])
def test_case_drain_is_c_times_dp_and_leaves_the_circuit(fidelity: str) -> None:
    """pumps.case_drain_*: q = c_d (p_chamber - p_case) with the case at the tank pressure (at the
    step's end pressure, as every flow of twin.physics.hydraulics.step), and
    the net port flows sum to minus all flows out (cylinder external leakage and drains)."""
    pumps = replace(P.pumps, case_drain_a_m3_per_s_Pa=2e-12, case_drain_b_m3_per_s_Pa=3e-12)
    params = replace(P, pumps=pumps)
    r = simulate(Plant(params, fidelity), OpenLoop(Step(0.0, 8.0, 0.05, 0.05)),
                 Constant(5000.0), 0.3, x0=0.1)
    p_case = P.circuit.tank_pressure_Pa      # at the step's implicit end pressure p(t_k+1)
    assert np.allclose(r["q_drain_a"][:-1], 2e-12 * (r["p_a"][1:] - p_case), rtol=1e-9, atol=0.0)
    assert np.allclose(r["q_drain_b"][:-1], 3e-12 * (r["p_b"][1:] - p_case), rtol=1e-9, atol=0.0)
    assert r["q_drain_a"].max() > 1e-6
    flows = [r[name] for name in hydraulics.FLOW_NAMES]
    total = sum(hydraulics.net_port_flows(flows))
    out = r["q_leak_external_a"] + r["q_leak_external_b"] + r["q_drain_a"] + r["q_drain_b"]
    assert np.allclose(total, -out, rtol=0.0, atol=1e-12 * np.max(np.abs(r["q_pump_a"])))


# -- seal friction --------------------------------------------------------------------------------

def _friction_run(force: float, duration: float) -> object:
    """F_c = 500 N, F_s = 800 N, v_s = 10 mm/s, no viscous part; both chambers held at a 1 bar
    tank by very leaky pumps, so the net force is the load plus a small hydraulic residual."""
    params = replace(
        P, cylinder=replace(CYL, coulomb_friction_N=500.0, breakaway_friction_N=800.0,
                            stribeck_velocity_m_per_s=0.01, damping_N_s_per_m=0.0),
        circuit=replace(P.circuit, topology="open"),
        pumps=replace(P.pumps, leakage_from="coefficient", leakage_coefficient_a_m3_per_s_Pa=1e-6,
                      leakage_coefficient_b_m3_per_s_Pa=1e-6))
    return simulate(Plant(params, "paper"), OpenLoop(Constant(0.0)), Constant(-force), duration,
                    x0=0.1, p_a0=1e5, p_b0=1e5)


def test_static_friction_holds_a_force_below_break_away() -> None:
    """770 N net (above F_c, below F_s) for 1 s: the piston moves less than 0.25 um (measured
    0.077 um: MuJoCo's friction constraint, made nearly hard; the issue asks 1 um) and friction
    balances the force."""
    r = _friction_run(700.0, 1.0)
    assert np.max(np.abs(r["x"] - 0.1)) < 2.5e-7
    net = r["force_hydraulic"][-1] + 700.0
    assert net > 500.0
    assert r["force_friction"][-1] == pytest.approx(-net, rel=1e-6)


def test_sliding_friction_is_coulomb_above_the_stribeck_velocity() -> None:
    """1 kN pulls through break-away; once v >> v_s the piston accelerates by (F - F_c)/M:
    within 1e-5 (measured 3.1e-6; the issue asks 1 %)."""
    r = _friction_run(1000.0, 0.2)
    fast = r["v"] > 0.05
    accel = np.polyfit(r.t[fast], r["v"][fast], 1)[0]
    net = np.mean(r["force_hydraulic"][fast]) + 1000.0
    assert accel == pytest.approx((net - 500.0) / CYL.mass_kg, rel=1e-5)
    assert np.allclose(r["force_friction"][fast], -500.0, rtol=1e-9)
    assert r["force_friction"][:50].min() < -790.0       # break-away: F_s before it slides


def test_friction_parameters_are_checked() -> None:
    with pytest.raises(ConfigError, match=r"^cylinder\.breakaway_friction_N: got 100 N below"):
        Cylinder(coulomb_friction_N=200.0, breakaway_friction_N=100.0)
    assert Cylinder(coulomb_friction_N=200.0).friction_N(0.0) == 200.0


# -- datasheet units at the edge -------------------------------------------------------------------

def test_datasheet_units_at_the_edge(tmp_path) -> None:
    """bar, cm^3/rev, L/(min*bar), L, cm^3, mm keys set their SI fields; both spellings of
    one parameter are an error; a bad value is reported in the key's own unit; --set replaces
    the file's key in either spelling."""
    f = tmp_path / "s.toml"
    f.write_text('duration_s = 0.01\n[plant.circuit]\ntank_pressure_bar = 2.0\n'
                 '[plant.pumps]\ndisplacement_a_cm3_per_rev = 14.0\n'
                 'leakage_coefficient_a_L_per_min_bar = 0.006\n'
                 '[plant.accumulator]\nvolume_L = 1.5\n[plant.cylinder]\nbore_mm = 63.0\n'
                 'dead_volume_a_cm3 = 60.0\n')
    nom = scenario.load(f).nominal_plant
    assert nom.circuit.tank_pressure_Pa == 2e5
    assert nom.pumps.displacement_a_m3_per_rev == pytest.approx(14e-6, rel=1e-15)
    assert nom.pumps.leakage_coefficient_a_m3_per_s_Pa == pytest.approx(1e-12, rel=1e-15)
    assert nom.accumulator.volume_m3 == pytest.approx(1.5e-3, rel=1e-15)
    assert nom.cylinder.bore_m == pytest.approx(0.063, rel=1e-15)
    assert nom.cylinder.dead_volume_a_m3 == pytest.approx(60e-6, rel=1e-15)
    assert scenario.load(f, ["plant.circuit.tank_pressure_Pa=3e5"]).nominal_plant.circuit \
        .tank_pressure_Pa == 3e5
    with pytest.raises(ConfigError, match=r"^plant\.circuit\.tank_pressure_bar: got -1; "
                       r"allowed: a finite number in \(0, inf\) bar$"):
        scenario.load(f, ["plant.circuit.tank_pressure_bar=-1"])
    g = tmp_path / "both.toml"
    g.write_text('duration_s = 0.01\n[plant.circuit]\ntank_pressure_bar = 2.0\n'
                 'tank_pressure_Pa = 2e5\n')
    with pytest.raises(ConfigError, match=r"tank_pressure_Pa is already set by "
                       r"tank_pressure_bar; allowed: one of the two"):
        scenario.load(g)
    with pytest.raises(ConfigError, match=r"^plant\.circuit\.tank_pres_bar: unknown key \(did "
                       r"you mean tank_pressure_bar\?\); allowed: accumulator, pump_flow, "
                       r"tank_pressure_Pa, tank_pressure_bar, topology, valves$"):
        scenario.load(f, ["plant.circuit.tank_pres_bar=1"])
    changed = scenario.with_changes(scenario.load(f), {"plant.cylinder.rod_mm": 40.0})
    assert changed.nominal_plant.cylinder.rod_m == pytest.approx(0.04, rel=1e-15)
