"""The servo valve's pure functions (twin/physics/servo_valve.py, issue 33's first part): the
orifice law against its closed form, the laps, Merritt's linearised coefficients against the
land flows, and the spool's frequency response against its datasheet bandwidth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.core.errors import ConfigError
from twin.physics.servo_valve import (
    BAR,
    L_PER_MIN,
    ServoValve,
    land_flows,
    linear_coefficients,
    opening,
    root_flow,
    spool_matrices,
    spool_step,
)

V = ServoValve(leakage_L_per_min=0.0)
K = V.k_m3_per_s_sqrt_Pa
DP_T = V.transition_bar * BAR


def test_the_orifice_law_is_the_closed_form_beyond_the_transition() -> None:
    """q = C_d A sqrt(2 dp / rho) with C_d A sqrt(2 / rho) = k a: the rated point exactly, and
    any opening and drop beyond the transition to round-off (the issue asks 1e-9; measured
    2.2e-16, asserted 5e-16)."""
    q = land_flows(1.0, 35.0 * BAR, 0.0, 0.0, 35.0 * BAR, K, 0.0, 0.0, DP_T)
    assert q[0] == pytest.approx(40.0 * L_PER_MIN, rel=1e-12)     # P->A at the rated drop
    assert q[3] == pytest.approx(40.0 * L_PER_MIN, rel=1e-12)     # B->T
    rho, cd = 870.0, 0.61                       # any: the datasheet fixes their product
    area_max = K / (cd * math.sqrt(2.0 / rho))
    for a in (0.05, 0.3, 1.0):
        for dp in (2.0 * BAR, 50.0 * BAR, 210.0 * BAR):
            q_pa = land_flows(a, dp, 0.0, 0.0, 0.0, K, 0.0, 0.0, DP_T)[0]
            closed = cd * a * area_max * math.sqrt(2.0 * dp / rho)
            assert q_pa == pytest.approx(closed, rel=5e-16), (a, dp)


def test_the_laminar_blend_is_continuous_odd_and_monotone() -> None:
    s = math.sqrt(DP_T)
    eps = 1e-6 * DP_T
    for side in (1.0, -1.0):
        edge = side * DP_T
        assert root_flow(edge - side * eps, DP_T) == pytest.approx(root_flow(edge, DP_T),
                                                                 rel=1e-6)
        slope_in = (root_flow(edge, DP_T) - root_flow(edge - side * eps, DP_T)) / (side * eps)
        assert slope_in == pytest.approx(0.5 / s, rel=1e-5)       # the root's slope at dp_t
    dps = np.linspace(-3.0 * DP_T, 3.0 * DP_T, 601)
    f = np.array([root_flow(float(d), DP_T) for d in dps])
    assert np.all(np.diff(f) > 0.0)
    assert np.allclose(f, -f[::-1], rtol=0.0, atol=1e-12)
    assert root_flow(0.0, DP_T) == 0.0
    assert root_flow(1e-3, DP_T) == pytest.approx(1.25e-3 / s, rel=1e-9)   # laminar at 0


def test_laps_make_a_dead_band_or_a_flow_at_centre() -> None:
    assert opening(0.1, 1.0, 0.15) == 0.0 and opening(-0.1, -1.0, 0.15) == 0.0
    assert opening(1.0, 1.0, 0.15) == 1.0 and opening(0.575, 1.0, 0.15) == pytest.approx(0.5)
    q = land_flows(0.0, 100.0 * BAR, 0.0, 50.0 * BAR, 50.0 * BAR, K, -0.1, 0.0, DP_T)
    open_c = 0.1 / 1.1
    assert q[0] == pytest.approx(K * open_c * math.sqrt(50.0 * BAR), rel=1e-12)
    assert q[0] == pytest.approx(q[1]) == pytest.approx(q[2]) == pytest.approx(q[3])
    zero = land_flows(0.0, 100.0 * BAR, 0.0, 50.0 * BAR, 50.0 * BAR, K, 0.0, 0.0, DP_T)
    assert zero == (0.0, 0.0, 0.0, 0.0)
    leak = ServoValve()                           # 0.3 L/min at 100 bar through two lands
    c = leak.leakage_m3_per_s_Pa
    ql = land_flows(0.0, 100.0 * BAR, 0.0, 50.0 * BAR, 50.0 * BAR, K, 0.0, c, DP_T)
    assert ql[0] == pytest.approx(0.3 * L_PER_MIN, rel=1e-12)


def test_merritts_flow_gain_and_pressure_coefficients() -> None:
    """A matched, symmetric, critically lapped valve at x_v > 0: Q_L through P->A equals
    B->T at p_A = (p_s + p_L)/2, p_B = (p_s - p_L)/2, and its central differences are
    Merritt's K_q and K_c (2e-10; measured 6e-11, the differences' own error)."""
    p_s = 140.0 * BAR

    def q_load(x_v: float, p_l: float) -> float:
        q = land_flows(x_v, p_s, 0.0, 0.5 * (p_s + p_l), 0.5 * (p_s - p_l), K, 0.0, 0.0, DP_T)
        assert q[0] == pytest.approx(q[3], rel=1e-14)
        return q[0]
    for x_v, p_l in ((0.2, 30.0 * BAR), (0.6, 80.0 * BAR), (0.9, -20.0 * BAR)):
        k_q, k_c, k_p = linear_coefficients(V, x_v, p_s, p_l)
        h, hp = 1e-6, 1e-3 * BAR
        dq_dx = (q_load(x_v + h, p_l) - q_load(x_v - h, p_l)) / (2 * h)
        dq_dp = (q_load(x_v, p_l + hp) - q_load(x_v, p_l - hp)) / (2 * hp)
        assert dq_dx == pytest.approx(k_q, rel=2e-10)
        assert -dq_dp == pytest.approx(k_c, rel=2e-10)
        assert k_p == pytest.approx(2.0 * (p_s - p_l) / x_v, rel=1e-12)


def test_the_spool_responds_at_its_datasheet_bandwidth() -> None:
    """A small sine command at f_90 and at f_90/10: the spool's gain and phase are the
    second-order system's, |G| = 1/sqrt((1 - r^2)^2 + (2 zeta r)^2) and its phase, with the
    zero-order hold's half-sample lag (0.18 deg at 100 Hz, dt = 10 us): at f_90 a lag of 90 deg
    and a gain of 1/(2 zeta) (measured within 2e-6 and 1e-9 deg); a step settles at the
    command; a command beyond the stroke is clipped."""
    dt = 1e-5
    sp = spool_matrices(V, dt)
    zeta = V.damping_ratio
    for f in (V.bandwidth_Hz, V.bandwidth_Hz / 10.0):
        r = f / V.bandwidth_Hz
        gain = 1.0 / math.hypot(1.0 - r * r, 2.0 * zeta * r)
        lag = math.degrees(math.atan2(2.0 * zeta * r, 1.0 - r * r)) + 180.0 * f * dt
        n = int(round(20 / f / dt))
        x, v, xs, ts = 0.0, 0.0, [], []
        for k in range(n):
            t = k * dt
            x, v = spool_step(sp, x, v, 0.01 * math.sin(2 * math.pi * f * t))
            xs.append(x)
            ts.append(t + dt)
        t_arr, x_arr = np.array(ts), np.array(xs)
        keep = t_arr > 10 / f                     # the transient gone
        basis = np.column_stack([np.sin(2 * np.pi * f * t_arr[keep]),
                                 np.cos(2 * np.pi * f * t_arr[keep])])
        (s, c), *_ = np.linalg.lstsq(basis, x_arr[keep], rcond=None)
        assert math.hypot(s, c) / 0.01 == pytest.approx(gain, rel=5e-6)
        assert -math.degrees(math.atan2(c, s)) == pytest.approx(lag, abs=1e-8)
    assert 1.0 / (2.0 * zeta) == pytest.approx(0.7142857)
    x, v = 0.0, 0.0
    for _ in range(20_000):
        x, v = spool_step(sp, x, v, 0.5)
    assert x == pytest.approx(0.5, abs=1e-9)
    assert spool_step(sp, 0.0, 0.0, 7.0)[0] == spool_step(sp, 0.0, 0.0, 1.0)[0]


def test_bad_valve_data_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"servo_valve.lap"):
        ServoValve(lap=0.9)
    with pytest.raises(ConfigError, match=r"servo_valve.bandwidth_Hz"):
        ServoValve(bandwidth_Hz=0.0)
