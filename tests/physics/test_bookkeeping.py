"""What the integrator and the controller rely on, checked directly: the chambers' Jacobian, the
adaptive law of eq. 29, and the oil volume balance of a whole run."""

from __future__ import annotations

import numpy as np
import pytest
from test_plant import EXTEND_THEN_RETRACT, LEAKY, run

from twin.control.absmc import ABSMC, ABSMCConfig
from twin.physics import hydraulics, signals
from twin.physics.hydraulics import net_port_flows
from twin.physics.params import PlantParams, with_fidelity
from twin.physics.signals import Constant

P = PlantParams()


def test_chamber_jacobian_against_finite_differences() -> None:
    """j_a = d(dp_A/dt)/dp_A and j_b = d(dp_B/dt)/dp_B from evaluate() against central
    differences over states that open and blend every valve (full fidelity): within 3e-7
    relative of the largest term (measured 9.8e-8)."""
    c = hydraulics.circuit(with_fidelity(LEAKY, "full"))
    rng = np.random.default_rng(7)
    p_acc = 1e6
    worst = 0.0
    for _ in range(400):
        x = rng.uniform(0.0, 0.4)
        v = rng.uniform(-0.2, 0.2)
        n = rng.uniform(-30.0, 30.0)
        # pressures around the valves' cracking points, in and out of their blends
        p_a = p_acc + rng.choice([-1.0, 1.0]) * rng.uniform(0.0, 2.2e7)
        p_b = p_acc + rng.choice([-1.0, 1.0]) * rng.uniform(0.0, 2.2e7)
        r = hydraulics.evaluate(c, x, v, p_a, p_b, p_acc, n)
        h = 0.1                                   # Pa: well inside the 5 kPa check blend
        fd_a = (hydraulics.evaluate(c, x, v, p_a + h, p_b, p_acc, n)[0]
                - hydraulics.evaluate(c, x, v, p_a - h, p_b, p_acc, n)[0]) / (2 * h)
        fd_b = (hydraulics.evaluate(c, x, v, p_a, p_b + h, p_acc, n)[1]
                - hydraulics.evaluate(c, x, v, p_a, p_b - h, p_acc, n)[1]) / (2 * h)
        worst = max(worst, abs(fd_a - r[3]) / max(abs(r[3]), 1.0),
                    abs(fd_b - r[4]) / max(abs(r[4]), 1.0))
    assert worst < 3e-7, worst


def test_adaptive_law_eq29_one_update() -> None:
    """One update moves each estimate by dt/lambda_i times its eq. 29 rate, computed by hand."""
    lam = (1.0, 2.0, 0.5, 0.3, 100.0)
    ctl = ABSMC(ABSMCConfig(lam=lam))
    dt = 2e-4
    ctl.reset(None, dt)
    before = ctl.est
    k1 = k2 = 200.0
    c1 = c2 = 0.5
    x1, x2, x3 = 0.1012, 0.031, -0.42
    ref = signals.simple_sine().derivatives(3.3)
    yd, yd1, yd2, yd3 = ref
    ctl.update(3.3, (x1, x2, x3, 2e6, 1e6), ref)
    e1 = x1 - yd
    y1 = -k1 * e1 + yd1
    e2 = x2 - y1
    dy1 = -k1 * (x2 - yd1) + yd2
    ddy1 = -k1 * (x3 - yd2) + yd3
    y2 = -k2 * e2 + dy1 - e1
    e3 = x3 - y2
    dy2 = -k2 * (x3 - dy1) + ddy1 - (x2 - yd1)
    s = c1 * e1 + c2 * e2 + e3
    rates = (s * x1, s * x2, s * x3, s, s * (c1 * (x2 - yd1) + c2 * (x3 - dy1) - dy2))
    for b, a, r, lm in zip(before, ctl.est, rates, lam, strict=True):
        assert a - b == pytest.approx(dt * r / lm, rel=1e-10)
    assert abs(s) > 1.0                                        # the rates were not trivial


def _balance_residuals(dt: float) -> list[float]:
    r = run("full", EXTEND_THEN_RETRACT, Constant(3000.0), 2.0, x0=0.36, params=LEAKY, dt=dt)
    cyl, beta = LEAKY.cylinder, LEAKY.fluid.bulk_modulus_Pa
    into_a, into_b, _ = net_port_flows([r[name] for name in hydraulics.FLOW_NAMES])
    x = r["x"]
    out = []
    for q, vol, p in ((into_a, cyl.volume_a_m3(x), r["p_a"]),
                      (into_b, cyl.volume_b_m3(x), r["p_b"])):
        # row k holds the state at t_k and the flows over [t_k, t_k+1]
        taken = np.sum(q[:-1]) * dt
        compression = np.sum(0.5 * (vol[1:] + vol[:-1]) / beta * np.diff(p))
        change = vol[-1] - vol[0]
        through = np.sum(np.abs(q[:-1])) * dt
        assert through > 1e-4                                 # 0.1 L went through: not trivial
        out.append(abs(taken - change - compression) / through)
    return out


def test_oil_volume_balance_of_a_run() -> None:
    """Over a 2 s full-fidelity run in which every valve kind opens, the oil each chamber took in
    through its ports equals its volume change plus its compression, int Q dt = dV + int V/beta
    dp, relative to the oil that went through it: A within 4e-6, B within 2e-3 (measured 1.2e-6
    and 6.7e-4: B's check valve is stiff, and the step is implicit in its flow while the recorded
    flow is that at the start of the step); halving dt shrinks both (measured 3.7e-7, 1.7e-4)."""
    coarse, fine = _balance_residuals(1e-4), _balance_residuals(5e-5)
    assert coarse[0] < 4e-6 and coarse[1] < 2e-3, coarse
    assert fine[0] < 0.6 * coarse[0] and fine[1] < 0.6 * coarse[1], (coarse, fine)
