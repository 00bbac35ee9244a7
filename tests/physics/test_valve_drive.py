"""The valve-controlled drive (twin/physics/valve_drive.py, issue 33): its relief valve, its
energy balance, its oil bookkeeping, its closed loop against an independent integration of the
documented equations, and the comparison's wiring.

Measured (this suite's runs): a blocked valve puts the whole pump flow across the relief valve
to 1.9e-15 and its loss rate is (p_S - p_T) q to 1.7e-13 (differences of cumulative energies;
tolerances 6e-15 and 5e-13); the energy balance closes to <= 2.2e-15 of the scale on every
supply, with a supply accumulator and on the boom (tolerance 7e-15; the issue asks 1e-9); the
closed loop's x agrees with scipy's Radau to 3.6e-6 of its range (tolerance 1.1e-5; the issue
asks 0.5 %), p_A / p_B / p_S to 5.2e-5 / 4.4e-5 / 3.2e-5 of theirs (tolerances 3x those).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twin import scenario
from twin.control.base import velocity_feedforward_rev_per_m
from twin.control.tuned import setting_sized
from twin.core.errors import ConfigError
from twin.experiments import compare_drives
from twin.physics import energy, hydraulics, valve_drive
from twin.physics.coupling import PLANT_CHANNELS
from twin.physics.params import CircuitTopology, Supply, with_fidelity
from twin.physics.plant import Plant
from twin.physics.servo_valve import ServoValve, land_flows
from twin.scenario import assembly


def valve_scenario(base: str = "simple-sine-f1", **changes: object) -> scenario.Scenario:
    """A shipped DDH scenario as a valve drive, its motor sized to the supply, p-ff at fixed
    gains, clear of the end stops."""
    scn = scenario.with_changes(scenario.load(base), {
        "fidelity": "full", "plant.circuit.topology": "valve", "controller.kind": "p-ff",
        "controller.kp": 60.0, "controller.ki": 0.0, "duration_s": 2.0, **changes})
    if base.startswith("simple-sine"):
        scn = scenario.with_changes(scn, {"reference.shift_m": 0.05, "x0_m": 0.05})
    return scenario.with_changes(scn, setting_sized(scn))


def test_a_blocked_valve_puts_the_pump_flow_across_the_relief_valve() -> None:
    """Spool centred, no valve leakage, a fixed pump: at steady state every m^3 the pump
    delivers leaves through the relief valve, and the relief's loss is (p_S - p_T) q."""
    scn = valve_scenario("simple-sine", **{"plant.servo_valve.leakage_L_per_min": 0.0})
    plant = Plant(scn.true_plant, None, scn.dt_s)
    plant.reset(x0=0.2, load0=0.0)
    rows = plant.advance(0.0, 0.0, 5000)          # 0.5 s with the spool held at centre
    col = {name: i for i, name in enumerate(PLANT_CHANNELS)}
    tail = rows[-1000:]
    q_rs, q_s = tail[:, col["q_relief_supply"]], tail[:, col["q_supply"]]
    assert np.max(np.abs(q_rs - q_s)) <= 6e-15 * np.max(q_s)
    assert np.min(q_s) > 3.5e-4                    # 16 cm^3/rev at 1500 rpm, less leakage
    assert np.max(np.abs(tail[:, col["x_spool"]])) == 0.0
    p_t = scn.true_plant.circuit.tank_pressure_Pa
    e = tail[:, col["energy_relief_valves_J"]]
    rate = np.diff(e) / scn.dt_s
    expect = (tail[:-1, col["p_supply"]] - p_t) * q_rs[:-1]
    assert np.max(np.abs(rate - expect)) <= 5e-13 * np.max(expect)
    assert float(np.mean(tail[:, col["p_supply"]])) == pytest.approx(
        scn.true_plant.supply.pressure_Pa + p_t + 0.5 * scn.true_plant.valves.relief_transition_Pa
        + float(np.mean(q_rs)) / scn.true_plant.supply.relief_conductance_m3_per_s_Pa, rel=1e-12)


@pytest.mark.parametrize("pump,base,accumulator", [
    ("fixed", "simple-sine-f1", 0.0), ("compensated", "simple-sine-f2", 0.0),
    ("load-sensing", "multi-sine-f1", 0.0), ("compensated", "simple-sine-f1", 1e-3),
    ("load-sensing", "boom-pick", 0.0)])
def test_the_energy_balance_closes(pump: str, base: str, accumulator: float) -> None:
    """input = losses + stored + work + scheme to round-off, on every supply, with a gas
    accumulator on the supply line, and on the boom; the lands and the supply carry energy."""
    changes: dict[str, object] = {"plant.supply.pump": pump,
                                  "plant.supply.accumulator_volume_m3": accumulator}
    if base == "boom-pick":
        changes.update({"controller.kp": 200.0, "duration_s": 3.0})
    result, metrics = assembly.execute(valve_scenario(base, **changes))
    bal = energy.from_dict(result.meta["energy"])
    assert bal.closure_relative <= 7e-15
    lands = sum(bal.lines[f"land {x}"] for x in ("P-A", "A-T", "P-B", "B-T"))
    assert lands > 0.05 * bal.input_J
    assert bal.lines["supply pump"] > 0.0
    assert metrics["rms_error_m"] < 1e-2                 # it tracks (0.4-4.7 mm measured)


def test_oil_is_conserved_step_by_step() -> None:
    """Each chamber's and the supply line's pressure step is the flows that enter it (the
    implicit flows of the step), to round-off: V/beta (p_k+1 - p_k) = dt q_net."""
    scn = valve_scenario(**{"record_every": 1, "duration_s": 0.5,
                            "plant.supply.pump": "compensated"})
    result, _ = assembly.execute(scn)
    c = hydraulics.circuit(scn.true_plant)
    r = {n: result[n] for n in ("x", "v", "p_a", "p_b", "p_supply", "q_valve_pa", "q_valve_at",
                                "q_valve_pb", "q_valve_bt", "q_supply", "q_relief_supply",
                                "q_check_a", "q_check_b", "q_relief_a", "q_relief_b")}
    dt = scn.dt_s
    x1, v1 = r["x"][1:], r["v"][1:]
    net_a = (r["q_valve_pa"] - r["q_valve_at"] + r["q_check_a"] - r["q_relief_a"])[:-1]
    net_b = (r["q_valve_pb"] - r["q_valve_bt"] + r["q_check_b"] - r["q_relief_b"])[:-1]
    dp_a = (c.v0_a + c.area_a * x1) / c.beta * np.diff(r["p_a"])
    dp_b = (c.v0_b + c.area_b * (c.stroke - x1)) / c.beta * np.diff(r["p_b"])
    assert np.max(np.abs(dp_a - dt * (net_a - c.area_a * v1))) <= 1e-9 * np.max(np.abs(dp_a))
    assert np.max(np.abs(dp_b - dt * (net_b + c.area_b * v1))) <= 1e-9 * np.max(np.abs(dp_b))
    net_s = (r["q_supply"] - r["q_valve_pa"] - r["q_valve_pb"] - r["q_relief_supply"])[:-1]
    cap = np.array([valve_drive.supply_capacitance(c, p) for p in r["p_supply"][:-1]])
    dp_s = cap * np.diff(r["p_supply"])
    assert np.max(np.abs(dp_s - dt * net_s)) <= 1e-9 * np.max(np.abs(dp_s))


def radau(scn: scenario.Scenario, y0: list[float], t_eval: np.ndarray) -> np.ndarray:
    """The valve drive's documented equations (module doc of twin/physics/valve_drive.py) for
    the slide under p-ff (u = K_ff y_d' + Kp (y_d - x), continuous) with the spool's
    second-order dynamics, the pump at its constant speed, integrated by Radau."""
    p = scn.true_plant
    sv, sup, cyl = p.servo_valve, p.supply, p.cylinder
    ref, load = scn.reference.build(), scn.load.build()
    k = sv.rated_flow_L_per_min * 1e-3 / 60.0 / math.sqrt(sv.rated_drop_bar * 1e5)
    c_l = sv.leakage_L_per_min * 1e-3 / 60.0 / (0.5 * sv.leakage_at_bar * 1e5)
    w, zeta = 2.0 * math.pi * sv.bandwidth_Hz, sv.damping_ratio
    p_t, beta = p.circuit.tank_pressure_Pa, p.fluid.bulk_modulus_Pa
    kff, kp = velocity_feedforward_rev_per_m(scn.nominal_plant), float(scn.controller.kp)
    q_geo = sup.displacement_m3_per_rev * sup.speed_rpm / 60.0
    w_rv, k_rv = p.valves.relief_transition_Pa, sup.relief_conductance_m3_per_s_Pa

    def rhs(t: float, y: np.ndarray) -> list[float]:
        x, v, p_a, p_b, p_s, x_v, v_v = y
        yd, yd1 = ref.derivatives(t)[:2]
        u = min(max(kff * yd1 + kp * (yd - x), -1.0), 1.0)
        q_pa, q_at, q_pb, q_bt = land_flows(x_v, p_s, p_t, p_a, p_b, k, sv.lap, c_l,
                                            sv.transition_bar * 1e5)
        d = p_s - p_t - sup.pressure_Pa
        q_rs = 0.0 if d <= 0 else k_rv * (d * d / (2 * w_rv) if d < w_rv else d - w_rv / 2)
        q_s = q_geo - sup.leakage_m3_per_s_Pa * (p_s - p_t)
        acc = (p_a * cyl.area_a_m2 - p_b * cyl.area_b_m2 - cyl.damping_N_s_per_m * v
               - load(t)) / cyl.mass_kg
        return [v, acc,
                beta / cyl.volume_a_m3(x) * (q_pa - q_at - cyl.area_a_m2 * v),
                beta / cyl.volume_b_m3(x) * (q_pb - q_bt + cyl.area_b_m2 * v),
                (q_s - q_pa - q_pb - q_rs) / (sup.line_volume_m3 / beta),
                v_v, w * w * (u - x_v) - 2.0 * zeta * w * v_v]

    sol = solve_ivp(rhs, (0.0, float(t_eval[-1])), y0, method="Radau", t_eval=t_eval,
                    rtol=1e-8, atol=[1e-10, 1e-9, 1.0, 1.0, 1.0, 1e-9, 1e-6], max_step=2e-4)
    assert sol.success, sol.message
    return np.asarray(sol.y)


def test_the_closed_loop_agrees_with_an_independent_integration() -> None:
    """The twin's valve drive under p-ff (its command at every physics step, held) against
    Radau on the documented equations: x within 1.1e-5 of its range and each pressure within
    3x its measured agreement (RMS), on 2 s of the loaded simple sine clear of the stops, the
    valve 2 % overlapped."""
    scn = valve_scenario(**{"plant.motor.drive": "ideal", "plant.servo_valve.lap": 0.02})
    result, _ = assembly.execute(scn)
    t = result.t
    y0 = [float(result[n][0]) for n in ("x", "v", "p_a", "p_b", "p_supply", "x_spool")] + [0.0]
    y = radau(scn, y0, t)
    assert np.ptp(result["x"]) > 0.05                      # it moved
    assert np.max(np.abs(result["x_spool"])) > 0.1         # the spool opened
    for name, i, tol in (("x", 0, 1.1e-5), ("p_a", 2, 1.6e-4), ("p_b", 3, 1.4e-4),
                         ("p_supply", 4, 1e-4)):
        rms = float(np.sqrt(np.mean((result[name] - y[i]) ** 2)))
        assert rms <= tol * float(np.ptp(y[i])), (name, rms / float(np.ptp(y[i])))


def test_compare_drives_runs_every_drive_on_the_same_cycle() -> None:
    """The DDH and the three valve drives: the same reference and load, each balance closed,
    the fixed pump's relief and the valves' throttling reported, DDH's saving positive."""
    scn = scenario.with_changes(scenario.load("simple-sine-f1"), {
        "duration_s": 2.0, "reference.shift_m": 0.05, "x0_m": 0.05, "controller.kind": "pi-ad"})
    runs = compare_drives.compare(scn)
    assert list(runs) == ["DDH"] + [label for label, _ in compare_drives.VALVE_DRIVES]
    for label, m in runs.items():
        assert m["closure_relative"] <= 1.5e-14        # measured <= 5.0e-15
        assert m["metrics"]["duration_s"] == 2.0
        if label != "DDH":
            assert 0.0 < m["ddh_saving"] < 1.0
            assert m["throttling_share"] > 0.3            # measured 0.50-0.72
    assert runs["valve, fixed pump"]["relief_share"] > 0.25     # measured 0.31
    assert runs["valve, PC pump"]["relief_share"] < 1e-6
    text = compare_drives.table(scn.name, runs)
    assert "DDH's saving" in text and "throttling" in text
    covered = [ln for _, lines in compare_drives.GROUPS for ln in lines if ln[0] != "@"]
    assert sorted(covered) == sorted(line for line, g in energy.LINES if g != "input")


def test_bad_valve_drives_are_refused() -> None:
    """A motor too small for the supply, ABSMC on a valve drive, entrained air, a DDH scenario
    given to compare-drives as a valve drive: each a one-line ConfigError."""
    base = with_fidelity(replace(scenario.load("simple-sine").nominal_plant,
                                 circuit=CircuitTopology(topology="valve")), "full")
    with pytest.raises(ConfigError, match=r"torque_limit_Nm.*needs 25.46"):
        Plant(base, None)
    with pytest.raises(ConfigError, match=r"absmc.*valve"):
        assembly.build(scenario.with_changes(valve_scenario(), {"controller.kind": "absmc"}))
    with pytest.raises(ConfigError, match=r"entrained-air"):
        assembly.build(scenario.with_changes(valve_scenario(),
                                             {"plant.fluid.model": "entrained-air"}))
    with pytest.raises(ConfigError, match=r"already a valve drive"):
        compare_drives.variants(valve_scenario(), "pi-ad")
    with pytest.raises(ConfigError, match=r"supply.pump"):
        Supply(pump="variable")
    with pytest.raises(ConfigError, match=r"servo_valve.bandwidth_Hz"):
        ServoValve(bandwidth_Hz=-1.0)


def test_the_linearised_valve_drive_has_the_spools_bandwidth_and_the_hydraulic_mode() -> None:
    """``analyze frequency`` on the valve drive (twin/analysis/linearize.py): u -> x_spool at
    the datasheet's f_90 lags 90 deg (plus the zero-order hold's half sample, 180 f dt) with
    the gain 1 / (2 zeta) (less the hold's (w dt)^2 / 24: measured -1.6e-4 at 100 Hz, and the
    phase within 5.2e-6 deg); at f_90 / 10 the second-order values (1.6e-6, 1.7e-7 deg); the
    hydraulic mode at mid-stroke is the analytic sqrt(beta/M (A_A^2/V_A + A_B^2/V_B)) (2.7e-5
    apart: the valve's leakage and K_c damp it)."""
    from twin.analysis.linearize import (
        analytic_natural_frequency_Hz,
        frequency_response,
        hydraulic_mode,
        linearize,
    )
    scn = valve_scenario("simple-sine")
    plant = Plant(scn.true_plant, None, scn.dt_s)
    lin = linearize(plant, 0.2, 0.0)
    zeta, f_90 = scn.true_plant.servo_valve.damping_ratio, scn.true_plant.servo_valve.bandwidth_Hz
    for f, rel, deg in ((f_90, 5e-4, 1.6e-5), (f_90 / 10.0, 5e-6, 5e-7)):
        h = frequency_response(lin, [f], "x_spool")[0]
        r = f / f_90
        gain = 1.0 / math.hypot(1.0 - r * r, 2.0 * zeta * r)
        lag = math.degrees(math.atan2(2.0 * zeta * r, 1.0 - r * r)) + 180.0 * f * scn.dt_s
        assert abs(h) == pytest.approx(gain, rel=rel)
        assert -math.degrees(float(np.angle(h))) == pytest.approx(lag, abs=deg)
    assert hydraulic_mode(lin).frequency_Hz == pytest.approx(
        analytic_natural_frequency_Hz(plant, 0.2), rel=8e-5)
    with pytest.raises(ConfigError, match=r"x_spool: needs the valve drive"):
        from twin.analysis.frequency import plant_data
        plant_data(Plant(scenario.load("simple-sine").true_plant, None), [0.2], output="x_spool")


def test_the_gym_and_the_fmu_refuse_a_valve_drive() -> None:
    """Their action / input is the DDH's pump speed: a valve drive is one line, not a run."""
    pytest.importorskip("gymnasium")
    pytest.importorskip("pythonfmu")
    from pathlib import Path

    from twin.interfaces import fmu
    from twin.interfaces.gym import DDHEnv
    sets = ["fidelity=full", "plant.circuit.topology=valve", "plant.motor.torque_limit_Nm=80"]
    env = DDHEnv("simple-sine-f1", tuple(sets + ["controller.kind=p-ff"]))
    with pytest.raises(ConfigError, match=r"circuit.topology = 'valve' in a Gymnasium"):
        env.reset(seed=0)
    out = Path("/tmp/ddh-never-written.fmu")
    with pytest.raises(ConfigError, match=r"got 'valve' for export-fmu"):
        fmu.export("simple-sine-f1", sets, out)
    assert not out.exists()


def test_a_valve_drives_recording_shows_its_spool_supply_and_lands() -> None:
    """The recording's panels follow the drive that ran: the spool's command and position,
    the supply and tank pressures, the lands' flows; no pump-speed command panel."""
    from twin import record
    result, _ = assembly.execute(valve_scenario(**{"duration_s": 0.3}))
    series = record.series_for(result)
    assert [n for n, _, _ in series["signals/spool"]] == ["u from the controller", "x_spool"]
    assert "p_S" in [n for n, _, _ in series["signals/pressure"]]
    assert "P -> A" in [n for n, _, _ in series["signals/flows"]]
    assert "signals/motor/command" not in series
    ddh, _ = assembly.execute(scenario.load("simple-sine-f1", ("duration_s=0.3",)))
    assert "signals/spool" not in record.series_for(ddh)
