"""Controller issue, tests 2, 4, 5: ABSMC identities, robustness, zero initial estimates."""

from __future__ import annotations

import numpy as np
import pytest

from twin import scenario
from twin.control.absmc import ABSMC, NominalModel, stability_check
from twin.experiments import paper
from twin.physics import signals
from twin.physics.params import PlantParams
from twin.physics.plant import Plant
from twin.scenario import assembly
from twin.simulation.runner import simulate


def test_recorded_signals_satisfy_their_defining_equations() -> None:
    """Eqs. 10, 14, 18, 20, 27 hold for the recorded e1..e3, y1, y2, s, u at every step."""
    ref = signals.simple_sine()
    ctl = ABSMC()
    r = simulate(Plant(), ctl, signals.load_f1(), 1.0, reference=ref)
    t, x1, x2, x3 = r.t, r["x"], r["v"], r["a"]
    d = np.array([ref.derivatives(float(ti)) for ti in t])
    yd, yd1, yd2, yd3 = d.T
    k1, k2, c1, c2, h1, h2 = 200.0, 200.0, 0.5, 0.5, 0.01, 0.01
    tol = dict(rtol=1e-12, atol=1e-12)
    assert np.allclose(r["e1"], x1 - yd, **tol)                              # eq. 10
    assert np.allclose(r["y1"], -k1 * r["e1"] + yd1, **tol)                  # eq. 14
    assert np.allclose(r["e2"], x2 - r["y1"], **tol)                         # eq. 10
    dy1 = -k1 * (x2 - yd1) + yd2
    assert np.allclose(r["y2"], -k2 * r["e2"] + dy1 - r["e1"], rtol=1e-12, atol=1e-9)  # eq. 18
    assert np.allclose(r["e3"], x3 - r["y2"], rtol=1e-12, atol=1e-9)         # eq. 10
    s = c1 * r["e1"] + c2 * r["e2"] + r["e3"]
    assert np.allclose(r["s"], s, rtol=1e-12, atol=1e-9)                     # eq. 20
    ddy1 = -k1 * (x3 - yd2) + yd3
    dy2 = -k2 * (x3 - dy1) + ddy1 - (x2 - yd1)
    a4 = r["a4_hat"]
    u = (-c1 * a4 * (x2 - yd1) - c2 * a4 * (x3 - dy1) - r["tau1_hat"] * x1 - r["tau2_hat"] * x2
         - r["tau3_hat"] * x3 - r["tau4_hat"] + a4 * dy2 - h1 * r["s"] - h2 * np.sign(r["s"]))
    assert np.allclose(r["u"], u, rtol=1e-9, atol=1e-9)                      # eq. 27
    assert np.array_equal(r["u"], r["n_cmd"])


def test_nominal_estimates_and_stability_report() -> None:
    nm = NominalModel.of(PlantParams())
    assert nm.b == pytest.approx(1.2e3, rel=0.1)            # DESIGN.md: about 1.2e3 at mid-stroke
    assert np.sqrt(-nm.a2) / (2 * np.pi) == pytest.approx(PlantParams().hydraulic_frequency_Hz(0.2))
    assert ABSMC().report.q_positive_definite                 # the paper's gains satisfy eq. 31
    bad = stability_check(k1=200, k2=200, c1=0.5, c2=0.5, h1=0.0, h2=0.01)
    assert not bad.q_positive_definite and bad.message().startswith("warning: eq. 31")


@pytest.mark.parametrize("sets", [
    {"perturb.cylinder.mass_kg": 2.0},
    {"perturb.fluid.bulk_modulus_Pa": 0.5},
    {"plant.cylinder.internal_leakage_m3_per_s_Pa": 1e-13,
     "plant.cylinder.external_leakage_m3_per_s_Pa": 1e-14},
], ids=["mass-x2", "bulk-modulus-x0.5", "leakage"])
def test_robustness_to_parameter_changes(sets: dict[str, float]) -> None:
    """The same ABSMC settings on a changed plant stay stable with max |e| <= 0.1 mm
    (measured: 8.2 / 13.6 / 8.1 um)."""
    m = paper.run_case("simple-sine-f1", "absmc", "paper", sets)
    assert m["status"] == "ok"
    assert m["max_abs_error_m"] <= 1e-4


def test_zero_initial_estimates_diverge_as_a_typed_error() -> None:
    """Free adaptation from zero estimates diverges within 0.05 s (DESIGN.md): a DivergenceError
    with its time, not NaN."""
    m = paper.run_case("simple-sine", "absmc", "paper", {"controller.initial_estimates": "zero"})
    assert m["status"] == "diverged"
    assert 0.0 < m["diverged_at_s"] < 0.05


def test_projection_from_zero_estimates_converges() -> None:
    """With projection onto twin.control.absmc.projection_ranges the same zero start stays
    stable and the error shrinks as the estimates adapt (measured: max |e| 3.2 mm after 1 s,
    0.76 mm after 5 s, 0.46 mm after 10 s, 0.25 mm after 15 s)."""
    scn = scenario.load("simple-sine", ('controller.initial_estimates="zero"',
                                        "controller.projection=true"))
    r, m = assembly.execute(scn)
    e = np.abs(r["e"])
    after = [float(e[r.t >= t0].max()) for t0 in (5.0, 10.0, 15.0)]
    assert after[0] > after[1] > after[2]
    assert after[2] < 0.5e-3
    assert m["max_abs_error_m"] < 5e-3


LEAKAGE_1E_12 = {"plant.cylinder.internal_leakage_m3_per_s_Pa": 1e-12,
                 "plant.cylinder.external_leakage_m3_per_s_Pa": 1e-14}


def test_large_leakage_fails_free_and_projection_fixes_it() -> None:
    """Internal leakage 1e-12 m^3/(s Pa) (0.6 L/min at 100 bar): free adaptation diverges within
    0.05 s (the estimates of eq. 29 drift); with projection max |e| stays <= 0.3 mm (measured
    37 um)."""
    free = paper.run_case("simple-sine-f1", "absmc", "paper", LEAKAGE_1E_12)
    assert free["status"] == "diverged" and free["diverged_at_s"] < 0.05
    proj = paper.run_case("simple-sine-f1", "absmc", "paper",
                          {**LEAKAGE_1E_12, "controller.projection": True})
    assert proj["status"] == "ok" and proj["max_abs_error_m"] <= 3e-4


def test_sigma_modification_leaks_every_estimate_to_its_nominal_value() -> None:
    """With s = 0 (at rest on the reference) eq. 29 moves nothing and the sigma-modification's
    leak alone acts: t_i^ - t_i,nominal shrinks by (1 - h sigma) per update, exactly as the
    closed form (1 - h sigma)^k says (measured 5.6e-16, bound 2e-15); sigma = 0 keeps the
    estimates."""
    from twin.control.absmc import ABSMCConfig
    ctl = ABSMC(ABSMCConfig(initial_estimates="zero", sigma_per_s=50.0))
    h = 1e-4
    ctl.reset(None, h)
    nominal = ctl.nominal_values
    for _ in range(200):
        ctl.update(0.0, (0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    want = [n + (1.0 - h * 50.0) ** 200 * (0.0 - n) for n in nominal]
    assert ctl.est == pytest.approx(want, rel=2e-15, abs=1e-300)
    still = ABSMC(ABSMCConfig(initial_estimates="zero"))
    still.reset(None, h)
    for _ in range(10):
        still.update(0.0, (0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    assert still.est == (0.0,) * 5
