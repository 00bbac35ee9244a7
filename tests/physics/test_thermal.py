"""The thermal twin (twin/physics/thermal.py, issue 32): the node against its closed form, the
heat ledger closing, the viscosity by ASTM D341 through its datasheet points, the leakage
following the viscosity ratio, and a run heated by exactly its loss lines."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from twin import scenario
from twin.core.errors import ConfigError
from twin.physics import thermal
from twin.physics.thermal import Thermal, node_step, viscosity_ratio, walther_mm2_per_s
from twin.scenario import assembly

TH = Thermal(enabled=True)


def test_a_constant_loss_settles_at_ambient_plus_p_over_ha_with_time_constant_c_over_ha() -> None:
    """Constant P in 0.1 s steps (the runner's blocks) for 10 tau: T(t) = T_amb + P/G (1 -
    exp(-t/tau)) at every step (the scheme is the exact solution: 1e-12 relative to the rise,
    measured 4e-13 over the 403 000 blocks); at t = tau the rise is 1 - 1/e of P/G and at
    10 tau within 0.5 % of it."""
    c, g, amb, p = TH.capacity_J_per_K, TH.conductance_W_per_K, 40.0, 60.0
    tau = c / g
    h = 0.1
    n = int(round(10 * tau / h))
    t, worst = amb, 0.0
    at_tau = None
    for k in range(1, n + 1):
        t, _ = node_step(t, p, h, c, g, amb)
        exact = amb + p / g * -math.expm1(-k * h / tau)
        worst = max(worst, abs(t - exact) / (p / g))
        if at_tau is None and k * h >= tau:
            at_tau = (t - amb) / (p / g), k * h
    assert worst < 1e-12
    assert at_tau is not None
    assert at_tau[0] == pytest.approx(-math.expm1(-at_tau[1] / tau), rel=1e-12)
    assert at_tau[0] == pytest.approx(1.0 - 1.0 / math.e, rel=5e-3)
    assert (t - amb) == pytest.approx(p / g, rel=5e-3)
    assert tau == pytest.approx((2e-3 * 870.0 * 1900.0 + 12.0 * 900.0) / (10.0 * 0.35))


def test_heat_in_equals_stored_plus_convected() -> None:
    """A varying power over 2 000 blocks: the convected heat (its own closed form) plus
    C (T_end - T_0) is the heat in to round-off (1e-12 of the heat in; measured 2.3e-13)."""
    c, g, amb = TH.capacity_J_per_K, TH.conductance_W_per_K, 25.0
    t, heat, conv = 30.0, 0.0, 0.0
    for k in range(2000):
        p = 80.0 + 60.0 * math.sin(0.01 * k)
        t1, q = node_step(t, p, 0.5, c, g, amb)
        heat += p * 0.5
        conv += q
        t = t1
    assert heat - c * (t - 30.0) - conv == pytest.approx(0.0, abs=1e-12 * heat)


def test_walther_passes_through_its_datasheet_points_and_thins_monotonically() -> None:
    assert walther_mm2_per_s(40.0, 46.0, 6.8) == pytest.approx(46.0, rel=1e-12)
    assert walther_mm2_per_s(100.0, 46.0, 6.8) == pytest.approx(6.8, rel=1e-12)
    nus = [walther_mm2_per_s(t, 46.0, 6.8) for t in np.linspace(0.0, 120.0, 25)]
    assert all(a > b for a, b in zip(nus, nus[1:], strict=False))
    # ISO VG 46 (VI about 100) is near 20 mm^2/s at 60 degC (datasheets: 19-21)
    assert 18.0 < walther_mm2_per_s(60.0, 46.0, 6.8) < 22.0
    assert viscosity_ratio(TH, TH.reference_temperature_C) == 1.0


def test_the_laminar_leakage_and_damping_follow_the_viscosity_ratio() -> None:
    """At 70 degC the laminar coefficients are those at 40 degC divided by mu(70)/mu(40) and
    the damping multiplied by it (to round-off); the orifice (check, relief) data unchanged."""
    from twin.physics.plant import Plant
    scn = scenario.load("simple-sine-f1", ["fidelity=full", "plant.thermal.enabled=true",
                                           "plant.thermal.start_temperature_C=70"])
    plant = Plant(scn.true_plant, None, scn.dt_s)
    node = plant.thermal
    assert node is not None
    c0, m0 = node.base_circuit, node.base_mechanics
    circuit, mechanics, r = node.coefficients()
    assert 0.3 < r < 0.5                                  # the oil at 70 degC: thinner
    laminar = ("c_pump_a", "c_pump_b", "c_i", "c_e", "c_drain_a", "c_drain_b")
    for name in laminar:
        assert getattr(circuit, name) == pytest.approx(getattr(c0, name) / r, rel=1e-15), name
    assert [f for f in c0._fields if getattr(circuit, f) != getattr(c0, f)] == [
        f for f in laminar if getattr(c0, f) != 0.0]      # nothing else changes
    assert c0.c_pump_a > 0.0                              # full fidelity: the pumps leak
    assert mechanics.damping == pytest.approx(m0.damping * r, rel=1e-15)
    assert plant.circuit.c_pump_a == circuit.c_pump_a     # the plant runs with them
    assert plant.model.dof_damping[plant._dof] == pytest.approx(m0.damping * r, rel=1e-15)


def test_a_run_heats_its_oil_by_exactly_its_loss_lines() -> None:
    """A loaded full-fidelity run of 5 s: the node's heat in is the sum of the balance's heat
    lines (1e-12), the ledger closes (3e-12 of the heat in), the oil warms, and the run is the
    same as with the node off until the first block (0.1 s) ends."""
    on = scenario.load("simple-sine-f1", ["fidelity=full", "duration_s=5.0",
                                          "controller.kind=pi-ad",
                                          "plant.thermal.enabled=true"])
    result, m = assembly.execute(on)
    e = result.meta["energy"]
    lines = ("pump_a", "pump_b", "case_drains", "check_valves", "relief_valves",
             "cylinder_leakage", "seal_friction", "damping")
    heat = sum(e[f"{k}_J"] for k in lines)
    assert m["heat_in_J"] == pytest.approx(heat, rel=1e-12)
    assert abs(m["heat_closure_J"]) < 3e-12 * m["heat_in_J"]      # measured 1.0e-12
    assert m["oil_temperature_end_C"] > 40.0
    t_oil = result["T_oil_C"]
    assert t_oil[0] == 40.0 and np.all(np.diff(t_oil) >= 0.0)
    assert 40.0 < t_oil[-1] <= m["oil_temperature_end_C"]
    off = scenario.with_changes(on, {"plant.thermal.enabled": False})
    r_off, _ = assembly.execute(off)
    first = result.t < 0.1 - 1e-9
    assert np.array_equal(result["x"][first], r_off["x"][first])


def test_bad_thermal_data_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"^plant.thermal.viscosity_100C_mm2_per_s: got 50; "):
        scenario.load("simple-sine-f1", ["plant.thermal.viscosity_100C_mm2_per_s=50"])
    with pytest.raises(ConfigError, match=r"plant.thermal.housing_area_m2"):
        scenario.load("simple-sine-f1", ["plant.thermal.housing_area_m2=0"])
    assert thermal.HEAT_LINES[0] == "energy_pump_a_J"


def test_the_gym_and_the_fmu_refuse_the_thermal_node(tmp_path: Path) -> None:
    """Neither steps through the runner, which exchanges with the node: refused, not ignored."""
    import twin.interfaces.gym as tg
    env = tg.DDHEnv("simple-sine-f1", ("duration_s=0.05", "plant.thermal.enabled=true"))
    with pytest.raises(ConfigError, match=r"^plant: thermal.enabled or circuit.topology"):
        env.reset(seed=0)
    pytest.importorskip("pythonfmu")
    from twin.interfaces import fmu
    with pytest.raises(ConfigError, match=r"^plant.thermal.enabled: got true for export-fmu"):
        fmu.export("simple-sine-f1", ["plant.thermal.enabled=true"], tmp_path / "t.fmu")
    assert not any(k.startswith("plant.thermal.") for k in fmu.parameters(
        scenario.load("simple-sine-f1")))
