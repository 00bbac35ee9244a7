"""The plant against analytic answers (plant issue, tests 2-9 and the divergence error)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import LoadStep, upward_crossing_period

from twin.control.open_loop import OpenLoop
from twin.core.errors import DivergenceError
from twin.physics.hydraulics import FLOW_NAMES, net_port_flows
from twin.physics.params import Motor, PlantParams
from twin.physics.plant import Plant
from twin.physics.signals import Constant, Step, Table
from twin.simulation.runner import simulate

P = PlantParams()
CYL = P.cylinder
AA, AB = CYL.area_a_m2, CYL.area_b_m2
BETA = P.fluid.bulk_modulus_Pa


def run(fidelity: str, speed, load, duration: float, x0: float, params: PlantParams = P,
        dt: float = 1e-4):
    return simulate(Plant(params, fidelity, dt), OpenLoop(speed), load, duration, x0=x0)


@pytest.mark.parametrize("force", [0.0, 8000.0, 14000.0])
def test_static_hold(force: float) -> None:
    """n = 0 under a constant load: no motion, p_A A_A - p_B A_B = F to 1e-6 relative."""
    r = run("paper", Constant(0.0), Constant(force), 1.0, x0=0.2)
    assert np.max(np.abs(r["x"] - 0.2)) < 1e-9          # 1 nm
    balance = r["p_a"] * AA - r["p_b"] * AB
    scale = max(force, r["p_b"][0] * AB)
    assert np.max(np.abs(balance - force)) <= 1e-6 * scale


def test_quasi_static_velocity_and_pressure_ramp() -> None:
    """Paper fidelity, no load, mid-stroke, constant n: v and the pressure ramps are the
    quasi-static values (DESIGN.md), within 0.5 % (velocity) and 1 % (ramp rates)."""
    n = 10.0
    r = run("paper", Step(0.0, n, 0.0, 0.3), Constant(0.0), 1.0, x0=0.18)
    eta = P.pumps.efficiency_a
    q_a = n * P.pumps.displacement_a_m3_per_rev * eta
    q_b = n * P.pumps.displacement_b_m3_per_rev * eta
    late = r.t >= 0.5
    x, v = r["x"][late], r["v"][late]
    va, vb = CYL.volume_a_m3(x), CYL.volume_b_m3(x)
    v_qs = (AA * q_a / va + AB * q_b / vb) / (AA**2 / va + AB**2 / vb)
    assert np.max(np.abs(v / v_qs - 1.0)) < 0.005
    # pressure ramps: slope of a straight-line fit against the predicted mean rate
    t = r.t[late]
    rate_a = BETA / va * (q_a - AA * v_qs)
    rate_b = BETA / vb * (-q_b + AB * v_qs)
    slope_a = np.polyfit(t, r["p_a"][late], 1)[0]
    slope_b = np.polyfit(t, r["p_b"][late], 1)[0]
    assert slope_a > 0.0 and slope_b > 0.0                 # pump B too small: both climb
    assert slope_a == pytest.approx(rate_a.mean(), rel=0.01)
    assert slope_b == pytest.approx(rate_b.mean(), rel=0.01)


@pytest.mark.parametrize("x0", [0.02, 0.2, 0.38])
def test_hydraulic_natural_frequency(x0: float) -> None:
    """A 200 N load step rings at sqrt(beta/M (A_A^2/V_A + A_B^2/V_B))/2pi within 0.5 %
    (measured 0.045 / 0.011 / 0.042 % at x = 0.02 / 0.2 / 0.38 m)."""
    r = run("paper", Constant(0.0), LoadStep(200.0), 0.3, x0=x0)
    f_measured = 1.0 / upward_crossing_period(r.t, r["v"])
    f_analytic = P.hydraulic_frequency_Hz(x0)
    assert 150.0 < f_analytic < 200.0 or 80.0 < f_analytic < 100.0
    assert f_measured == pytest.approx(f_analytic, rel=0.005)
    assert np.ptp(r["x"]) < 1e-4                          # small: V_A, V_B stay those at x0


# With the default 13.5 N*m drive, pump A stalls near 65 bar, far below the 200 bar relief
# setting; a 60 N*m motor lets the end-stop pressure reach the relief valves.
STRONG = replace(P, motor=Motor(torque_limit_Nm=60.0))
LEAKY = replace(STRONG, cylinder=replace(CYL, internal_leakage_m3_per_s_Pa=2e-13,
                                          external_leakage_m3_per_s_Pa=1e-13))
# extend into the far end stop (relief valves open), then retract (check valves open)
EXTEND_THEN_RETRACT = Table([0.0, 0.05, 1.2, 1.3, 2.0], [0.0, 20.0, 20.0, -20.0, -20.0])


def test_flow_bookkeeping_full() -> None:
    """In a run where every valve kind opens, the accumulator's gas volume follows its net
    inflow step by step (the chambers' own balance: tests/physics/test_bookkeeping.py)."""
    r = run("full", EXTEND_THEN_RETRACT, Constant(3000.0), 2.0, x0=0.36, params=LEAKY)
    flows = [r[name] for name in FLOW_NAMES]
    _, _, into_acc = net_port_flows(flows)
    assert (r["q_leak_external_a"] + r["q_leak_external_b"]).max() > 0.0
    assert r["q_relief_a"].max() > 1e-6          # > 0.06 L/min: the relief valve really opened
    assert max(r["q_check_a"].max(), r["q_check_b"].max()) > 1e-6
    # and the accumulator's gas volume follows its net inflow
    dgas = np.diff(hgas := _gas_volume(r))
    assert np.allclose(dgas, -into_acc[:-1] * 1e-4, rtol=1e-9, atol=1e-18)
    assert hgas.min() > 0.0


def _gas_volume(r) -> np.ndarray:
    acc = P.accumulator
    return acc.volume_m3 * (acc.precharge_Pa / r["p_acc"]) ** (1.0 / acc.polytropic_index)


def test_extension_settles_and_retraction_opens_check_valve() -> None:
    """Full fidelity: on extension both pressures rise then settle where the pump leakage takes
    the mismatch (the analytic steady state within 1 %); on retraction a check valve opens; no
    pressure ever falls below 0 Pa."""
    n = 15.0
    # a 1 m^3 accumulator holds p_acc constant, so the steady state below is exact
    big_acc = replace(P, accumulator=replace(P.accumulator, volume_m3=1.0))
    ext = run("full", Step(0.0, n, 0.0, 0.05), Constant(0.0), 1.5, x0=0.05, params=big_acc)
    t, p_acc = ext.t, ext["p_acc"]
    dp_a, dp_b = ext["p_a"] - p_acc, ext["p_b"] - p_acc
    # both rose (from rest with the valves shut: p_A on check valve A's edge, p_B 2.9 bar over
    # p_acc; measured rises 3.5 and 4.6 bar)
    assert dp_a[-1] > dp_a[0] + 3e5 and dp_b[-1] > dp_b[0] + 4e5
    rise = (dp_b[t <= 0.1][-1] - dp_b[0]) / 0.1
    late = t > 1.0
    assert abs(np.polyfit(t[late], dp_b[late], 1)[0]) < 0.02 * rise      # settled
    # steady state: n D_A - c_A dp_A = A_A v;  n D_B + c_B dp_B = A_B v;
    #               A_A dp_A - A_B dp_B - B v = -p_acc (A_A - A_B)
    n_rated = P.motor.rated_speed_rev_per_s
    c_a, c_b = P.pumps.leakage_a_m3_per_s_Pa(n_rated), P.pumps.leakage_b_m3_per_s_Pa(n_rated)
    i = np.searchsorted(t, 1.2)
    lhs = np.array([[AA, c_a, 0.0], [AB, 0.0, -c_b], [-CYL.damping_N_s_per_m, AA, -AB]])
    rhs = np.array([n * P.pumps.displacement_a_m3_per_rev, n * P.pumps.displacement_b_m3_per_rev,
                    -p_acc[i] * (AA - AB)])
    v_ss, dpa_ss, dpb_ss = np.linalg.solve(lhs, rhs)
    assert ext["v"][i] == pytest.approx(v_ss, rel=0.01)
    assert dp_a[i] == pytest.approx(dpa_ss, rel=0.01)
    assert dp_b[i] == pytest.approx(dpb_ss, rel=0.01)
    ret = run("full", Step(0.0, -15.0, 0.0, 0.05), Constant(0.0), 1.5, x0=0.35)
    assert ret["q_check_a"].max() + ret["q_check_b"].max() > 1e-6
    for res in (ext, ret):
        assert min(res["p_a"].min(), res["p_b"].min(), res["p_acc"].min()) >= 0.0


@pytest.mark.parametrize("fidelity", ["paper", "full"])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_end_stops_hold(fidelity: str, direction: float) -> None:
    """Driving into either end holds x within 1 mm of the limits; in full fidelity the pressure
    stays under the relief setting plus its override."""
    x0 = 0.36 if direction > 0 else 0.04
    r = run(fidelity, Step(0.0, direction * 15.0, 0.0, 0.05), Constant(2000.0), 1.0, x0=x0,
            params=STRONG)
    assert r["x"].min() >= -1e-3 and r["x"].max() <= CYL.stroke_m + 1e-3
    reached = CYL.stroke_m if direction > 0 else 0.0
    assert abs(r["x"][-1] - reached) < 1e-3
    if fidelity == "full":
        val = P.valves
        q_max = 15.0 * P.pumps.displacement_a_m3_per_rev
        override = q_max / val.relief_conductance_m3_per_s_Pa + val.relief_transition_Pa
        bound = r["p_acc"].max() + val.relief_cracking_Pa + override
        assert max(r["p_a"].max(), r["p_b"].max()) <= bound
        assert r["q_relief_a" if direction > 0 else "q_relief_b"].max() > 1e-6


def test_torque_limit_makes_speed_droop() -> None:
    """A load the motor cannot hold: the drive sits at its torque limit and n falls below n_cmd."""
    params = replace(P, motor=Motor(torque_limit_Nm=8.0))
    n_cmd = 5.0
    r = run("full", Constant(n_cmd), Constant(16000.0), 0.3, x0=0.2, params=params)
    late = r.t > 0.1
    assert np.max(np.abs(r["torque_motor"][late] - 8.0)) < 1e-9
    assert np.max(r["n"][late]) < n_cmd - 1.0
    assert r["torque_pumps"][late].mean() > 8.0


@pytest.mark.parametrize("fidelity", ["paper", "full"])
def test_convergence_halving_the_step(fidelity: str) -> None:
    """Halving dt from 1e-4 s changes x(t) by < 0.00075 % of the stroke and p(t) by < 0.1 % of
    its range (RMS) over a 2 s open-loop run with a speed step and a load step (measured: x
    0.00022 / 0.00025 %, p 0.010, 0.006 / 0.021, 0.031 % in paper / full fidelity)."""
    speed = Table([0.0, 0.2, 0.3, 1.2, 1.3], [0.0, 0.0, 12.0, 12.0, -6.0])
    load = Table([0.0, 0.8, 0.85], [0.0, 0.0, 4000.0])
    coarse = run(fidelity, speed, load, 2.0, x0=0.1, dt=1e-4)
    fine = run(fidelity, speed, load, 2.0, x0=0.1, dt=5e-5)
    x_f = fine["x"][::2]
    assert np.sqrt(np.mean((coarse["x"] - x_f) ** 2)) < 7.5e-6 * CYL.stroke_m
    for name in ("p_a", "p_b"):
        p_c, p_f = coarse[name], fine[name][::2]
        rms = np.sqrt(np.mean((p_c - p_f) ** 2))
        assert rms < 1e-3 * np.ptp(p_f), (name, rms, np.ptp(p_f))


def test_divergence_is_a_typed_error_with_its_time() -> None:
    """dt = 4 ms cannot resolve the ~170 Hz mode near the cap: the run diverges, and says when."""
    plant = Plant(P, "paper", dt=4e-3)
    with pytest.raises(DivergenceError) as info:
        simulate(plant, OpenLoop(Constant(5.0)), Constant(0.0), 20.0, x0=0.01)
    err = info.value
    assert 0.0 < err.time_s < 20.0
    assert "diverged at t =" in str(err)
    assert err.partial is not None and len(err.partial) > 0
    assert math.isfinite(err.partial["x"][-1])
