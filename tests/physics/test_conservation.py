"""The circuit conserves oil (issue 20): the chambers and the accumulator advance in one
consistent step (twin.physics.hydraulics.step), so the oil in the chambers, in the accumulator and
what leaked out add up to a constant to round-off over runs with valves acting, in both fidelities
and every circuit option; a run starts at rest with every valve shut; every result row is the
state at one instant."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from twin.control.open_loop import OpenLoop
from twin.physics import hydraulics
from twin.physics.coupling import ROW, S_GAS
from twin.physics.params import PlantParams
from twin.physics.plant import Plant
from twin.physics.signals import Constant, Step
from twin.simulation.runner import simulate

P = PlantParams()


def _oil_balance(plant: Plant, r) -> tuple[np.ndarray, float]:
    """Per step: the change of the oil in both chambers, in the accumulator, and what left the
    circuit, from the recorded rows (every step) by an independent bookkeeping: a chamber of the
    linear fluid holds dO = V(x_k+1) dp / beta + A dx more oil; the entrained-air fluid's
    contents are its states; the accumulator holds V_acc - V_gas(p_acc); outflow is the
    external leakage and drains. Returns (residual per step [m^3], scale [m^3])."""
    c = plant.circuit
    x, pa, pb, pacc = r["x"], r["p_a"], r["p_b"], r["p_acc"]
    dt = plant.dt
    va = c.v0_a + c.area_a * x
    vb = c.v0_b + c.area_b * (c.stroke - x)
    d_cham = (va[1:] * np.diff(pa) + vb[1:] * np.diff(pb)) / c.beta + c.area_a * np.diff(x) \
        - c.area_b * np.diff(x)
    if c.acc_dynamic:
        gas = c.acc_v0 * (c.acc_p0 / pacc) ** (1.0 / c.acc_kappa)
        d_acc = -np.diff(gas)
    else:            # a tank or the paper's fixed accumulator: an infinite reservoir; count its
        into_acc = hydraulics.net_port_flows([r[n] for n in hydraulics.FLOW_NAMES])[2]
        d_acc = dt * into_acc[:-1]            # side as the flows it takes
    out = (r["q_leak_external_a"] + r["q_leak_external_b"] + r["q_drain_a"]
           + r["q_drain_b"])[:-1] * dt
    scale = float(np.max(np.abs(r["q_pump_a"]))) * dt
    return d_cham + d_acc + out, scale


CASES = {
    "full, valves acting": ("full", {}),
    "full, leakage coefficients and case drains": ("full", {
        "pumps": dict(leakage_from="coefficient", leakage_coefficient_a_m3_per_s_Pa=2e-12,
                      leakage_coefficient_b_m3_per_s_Pa=1e-12, case_drain_a_m3_per_s_Pa=1e-12,
                      case_drain_b_m3_per_s_Pa=2e-12)}),
    "full, cylinder leakage (coupled chambers)": ("full", {
        "cylinder": dict(internal_leakage_m3_per_s_Pa=3e-11, external_leakage_m3_per_s_Pa=1e-13)}),
    "paper, leakage coefficients": ("paper", {
        "pumps": dict(leakage_from="coefficient", leakage_coefficient_a_m3_per_s_Pa=1e-12,
                      leakage_coefficient_b_m3_per_s_Pa=1e-12)}),
    "open circuit, full": ("full", {"circuit": dict(topology="open"),
                                    "valves": dict(relief_cracking_Pa=40e5)}),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_oil_is_conserved_step_by_step(name: str) -> None:
    """30 rev/s out for 0.5 s, then 30 rev/s back: pump B is 4 % too small, so the chambers
    climb into the relief valves (cracking at 5 bar over the accumulator here) on extension and
    fall onto the check valves on retraction (both act in the closed full cases). Every step's
    oil balance closes to round-off: the largest residual is below 5e-11 of one step's pump
    flow (measured 4e-13 to 6e-12; before the consistent step the explicit accumulator left
    residuals of up to 1.3e-2 of it, 6e-8 m^3 over the second)."""
    fidelity, parts = CASES[name]
    parts = {"valves": dict(relief_cracking_Pa=5e5), **parts}
    params = replace(P, **{sec: replace(getattr(P, sec), **kv) for sec, kv in parts.items()})
    plant = Plant(params, fidelity)
    r = simulate(plant, OpenLoop(Step(30.0, -30.0, 0.5, 0.05)), Constant(2000.0), 1.0, x0=0.1)
    if fidelity == "full" and params.circuit.topology == "closed":
        assert r["q_check_b"].max() > 1e-6 or r["q_check_a"].max() > 1e-6     # valves act
        assert r["q_relief_a"].max() > 1e-6 or r["q_relief_b"].max() > 1e-6
    res, scale = _oil_balance(plant, r)
    assert np.max(np.abs(res)) < 5e-11 * scale, (name, np.max(np.abs(res)) / scale)


def test_entrained_air_contents_and_accumulator_balance() -> None:
    """With the entrained-air fluid the chambers' oil contents are states: each step their
    change times v(p) equals the flows used over it, and the accumulator's gas volume changes by
    the same flows, to round-off (out and back through the relief and check valves)."""
    params = replace(P, fluid=replace(P.fluid, model="entrained-air"),
                     valves=replace(P.valves, relief_cracking_Pa=5e5))
    plant = Plant(params, "full")
    plant.reset(x0=0.2, load0=2000.0)
    c, dt = plant.circuit, plant.dt
    worst, scale = 0.0, 0.0
    for k in range(3000):
        s0, (p_a, p_b, _), gas0 = plant.oil_content_m3, plant.pressures, plant.state[S_GAS]
        row = plant.step(30.0 if k < 1500 else -30.0, 2000.0)
        s1, gas1 = plant.oil_content_m3, plant.state[S_GAS]
        flows = row[ROW.q_pump_a:ROW.q_pump_a + len(hydraulics.FLOW_NAMES)]
        into_a, into_b, into_acc = hydraulics.net_port_flows(flows)
        res = ((s1[0] - s0[0]) * hydraulics.specific_volume(c, p_a) - dt * into_a,
               (s1[1] - s0[1]) * hydraulics.specific_volume(c, p_b) - dt * into_b,
               (gas1 - gas0) + dt * into_acc)
        worst = max(worst, *(abs(v) for v in res))
        scale = max(scale, abs(dt * flows[0]))
    assert worst < 1e-9 * scale, worst / scale


def test_a_run_starts_at_rest_with_every_valve_shut() -> None:
    """No load at the retracted end (the paper's start): p_A rests on check valve A's cracking
    edge and p_B holds the force balance, so no valve flows in the first step (before: 65 L/min
    through check valve A). Loads up to what the valves allow start shut too."""
    for load in (0.0, 6000.0, 14000.0, -2000.0):
        plant = Plant(P, "full")
        r = simulate(plant, OpenLoop(Constant(0.0)), Constant(load), 1e-3, x0=0.0)
        for name in ("q_check_a", "q_check_b", "q_relief_a", "q_relief_b"):
            assert r[name][0] == 0.0, (load, name, r[name][0])
        force = r["p_a"][0] * P.cylinder.area_a_m2 - r["p_b"][0] * P.cylinder.area_b_m2
        assert force == pytest.approx(load, abs=1e-6)
        assert abs(r["a"][0]) < 1e-9


def test_every_row_is_the_state_at_one_instant() -> None:
    """Row k holds n(t_k) beside x(t_k) and p(t_k): a step by step walk through Plant.step
    sees the speed of the row before the step, not after it (the PI drive ramps the speed)."""
    plant = Plant(P, "full")
    plant.reset(x0=0.1)
    speeds = []
    for _ in range(20):
        n_before = float(plant.state[6])
        row = plant.step(10.0, 0.0)
        speeds.append((n_before, row[6]))
    assert all(a == b for a, b in speeds)
    assert speeds[-1][0] > 0.5          # it moved: the loop accelerates the shaft
