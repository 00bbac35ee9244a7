"""Comparison issue: honest recording, fresh acceleration, baselines at their margins, sensing.

Oracles: the reference function called directly; Newton's law by hand; the linearised plant's
eigenvalues (twin.control.linear) against the simulated loop; an independent scipy integration of
the paper's equations under ABSMC; analytic signals through the sensor model.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twin import scenario
from twin.control import design, linear
from twin.control.absmc import ABSMC
from twin.control.base import Controller, tuned_gains
from twin.control.pff import PFF, PFFConfig
from twin.control.piad import PIAD, PIADConfig
from twin.control.pid import PID, PIDConfig
from twin.physics import signals
from twin.physics.params import PlantParams
from twin.physics.plant import Plant
from twin.physics.sensing import SensingParams, Sensor
from twin.simulation.metrics import summarize
from twin.simulation.runner import simulate

P = PlantParams()


# -- recording ---------------------------------------------------------------------------------

def _run(record_every: int, period_steps: int = 3):
    return simulate(Plant(), ABSMC(), signals.load_f1(), 1.2,
                    reference=signals.simple_sine(), control_period_s=period_steps * 1e-4,
                    record_every=record_every)


def test_recorded_error_is_x_minus_reference_now_at_every_row() -> None:
    """Controller period 3 dt: y_d and e at every recorded row are y_d(t_k) and x(t_k) - y_d(t_k)
    with the reference called at t_k, not the values of the last control instant."""
    ref = signals.simple_sine()
    for every in (1, 2):
        r = _run(every)
        yd = np.array([ref(float(t)) for t in r.t])
        assert np.array_equal(r["y_d"], yd)
        assert np.array_equal(r["e"], r["x"] - yd)
        # and the held values would differ: the test can fail
        held = np.array([ref(3e-4 * math.floor(round(t / 1e-4) / 3)) for t in r.t])
        assert np.max(np.abs(held - yd)) > 1e-6


def test_metrics_do_not_depend_on_record_every() -> None:
    a, b = _run(1), _run(10)
    assert len(b) * 10 >= len(a) > len(b)
    ma, mb = summarize(a), summarize(b)
    assert ma.keys() == mb.keys()
    for k in ma:
        assert mb[k] == pytest.approx(ma[k], rel=1e-12, abs=0.0), k


# -- the acceleration the controller sees ----------------------------------------------------------

class _Probe(Controller):
    """Records what the controller is handed; commands a constant speed."""

    name = "probe"

    def __init__(self) -> None:
        self.seen: list[tuple[float, tuple[float, ...]]] = []

    def reset(self, plant: object, period_s: float) -> None:
        self.seen.clear()

    def update(self, t, y, ref):
        self.seen.append((t, y))
        return 2.0


def test_acceleration_uses_the_load_of_the_same_instant() -> None:
    """x'' handed to the controller at t_k equals Newton's law with F(t_k), by hand."""
    load = signals.load_f1()
    probe = _Probe()
    plant = Plant()
    simulate(plant, probe, load, 0.05, x0=0.1, control_period_s=2e-4)
    cyl = P.cylinder
    for t, (_x, v, a, p_a, p_b) in probe.seen[1:]:
        newton = (p_a * cyl.area_a_m2 - p_b * cyl.area_b_m2 - cyl.damping_N_s_per_m * v
                  - load(t)) / cyl.mass_kg
        assert a == pytest.approx(newton, rel=1e-12, abs=1e-9), t
    # with the previous step's load it would be off by (F(t_k) - F(t_k-1)) / M, up to 0.2 m/s^2
    t, y = probe.seen[-1]
    assert abs(load(t) - load(t - 1e-4)) / cyl.mass_kg > 1e-3


def _absmc_oracle(duration_s: float, dt: float) -> np.ndarray:
    """The corrected paper equations (DESIGN.md) under the same ABSMC, integrated by scipy's
    DOP853 between control instants (rtol 1e-11), command held: x at every control instant."""
    cyl, pumps, beta = P.cylinder, P.pumps, P.fluid.bulk_modulus_Pa
    aa, ab, m, b = cyl.area_a_m2, cyl.area_b_m2, cyl.mass_kg, cyl.damping_N_s_per_m
    ga = pumps.displacement_a_m3_per_rev * pumps.efficiency_a
    gb = pumps.displacement_b_m3_per_rev * pumps.efficiency_b
    load, ref = signals.load_f1(), signals.simple_sine()

    def accel(t, y):
        x, v, pa, pb = y
        return (pa * aa - pb * ab - b * v - load(t)) / m

    def rhs(t, y, n):
        x, v, pa, pb = y
        va, vb = cyl.volume_a_m3(x), cyl.volume_b_m3(x)
        return [v, accel(t, y), beta / va * (n * ga - aa * v), beta / vb * (-n * gb + ab * v)]

    ctl = ABSMC()
    ctl.reset(None, dt)
    p_b = P.accumulator.initial_pressure_Pa
    y = np.array([0.0, 0.0, (load(0.0) + p_b * ab) / aa, p_b])
    n_steps = round(duration_s / dt)
    xs = np.empty(n_steps)
    for k in range(n_steps):
        t = k * dt
        xs[k] = y[0]
        u = ctl.update(t, (y[0], y[1], accel(t, y), y[2], y[3]), ref.derivatives(t))
        sol = solve_ivp(rhs, (t, t + dt), y, method="DOP853", rtol=1e-11,
                        atol=[1e-13, 1e-11, 1e-3, 1e-3], args=(u,))
        y = sol.y[:, -1]
    return xs


def test_absmc_under_f1_agrees_with_an_independent_integration() -> None:
    """ABSMC with F1, dt = control period = 0.1 ms, first 1.5 s (start and load transients):
    RMS tracking error of the twin within 2 % of the oracle's (measured: 0.64 %)."""
    dt, dur = 1e-4, 1.5
    ref = signals.simple_sine()
    x_or = _absmc_oracle(dur, dt)
    e_or = x_or - np.array([ref(k * dt) for k in range(len(x_or))])
    r = simulate(Plant(), ABSMC(), signals.load_f1(), dur, reference=ref, keep_steps=True)
    rms_twin = float(np.sqrt(np.mean(r.step("e") ** 2)))
    rms_or = float(np.sqrt(np.mean(e_or ** 2)))
    assert rms_twin == pytest.approx(rms_or, rel=0.02), (rms_twin, rms_or)


# -- baselines: committed gains, margins, the linear analysis against the simulated loop -----------

def test_plain_p_limit_is_the_documented_one() -> None:
    limit, where = design.plain_p_limit(P)
    assert limit == pytest.approx(255.67, rel=1e-4) and where == 0.0     # DESIGN.md: about 256


def test_committed_gains_follow_their_procedures_and_margins() -> None:
    pff, piad, pid = tuned_gains("p-ff"), tuned_gains("pi-ad"), tuned_gains("pid")
    for k, v in design.design_pff(P).items():
        assert pff[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    for k, v in design.design_piad(P).items():
        assert piad[k] == pytest.approx(v, rel=1e-6), k
    gm_pff = linear.worst_margin(P, PFF(PFFConfig(**pff)).linear())[0]
    gm_piad = linear.worst_margin(P, PIAD(PIADConfig(**piad)).linear())[0]
    gm_pid = linear.worst_margin(P, PID(PIDConfig(**pid)).linear())[0]
    assert gm_pff == pytest.approx(2.0, rel=1e-5)          # designed exactly at 6 dB
    assert 2.0 <= gm_piad < 2.05                          # 6 dB at x*, at least 6 dB elsewhere
    assert gm_pid >= 2.0
    assert design.pid_margin_ok(P, pid["kp"], pid["ki"], pid["kd"], pid["tf_s"])


def _regulate(ctl, x0: float, duration_s: float) -> np.ndarray:
    """|e| of the loop holding x0 after a 1 um smooth reference step (paper fidelity; small, so
    the command stays far from its limit and the loop linear)."""
    ref = signals.Step(x0, x0 + 1e-6, 0.01, 0.005)
    r = simulate(Plant(), ctl, signals.Constant(0.0), duration_s, reference=ref, x0=x0,
                 keep_steps=True)
    return np.abs(r.step("e"))


def _growth_rate(e: np.ndarray, dt: float, t0: float) -> float:
    """Slope of log(envelope) [1/s]: the peak |e| in 50 ms windows after t0, fitted by lines."""
    w = round(0.05 / dt)
    k0 = round(t0 / dt)
    peaks = np.array([e[i:i + w].max() for i in range(k0, len(e) - w + 1, w)])
    ts = (np.arange(len(peaks)) + 0.5) * 0.05 + t0
    return float(np.polyfit(ts, np.log(peaks), 1)[0])


def test_pi_ad_simulated_growth_rate_matches_the_linear_analysis() -> None:
    """At x* the linearised loop with pi-ad's output x 0.9 / 1.1 of its gain margin decays /
    grows at the rate of its rightmost eigenvalue; the simulated loop does the same (within
    7 % of the rate, measured 2.2 % and 0.4 %)."""
    x_star = linear.lowest_frequency_position(P)
    g = tuned_gains("pi-ad")
    base = PIAD(PIADConfig(**g))
    gm = linear.gain_margin(P, x_star, base.linear())
    assert gm == pytest.approx(2.0, rel=1e-3)
    for f in (0.9, 1.1):
        s = f * gm
        scaled = PIAD(PIADConfig(kp=s * g["kp"], ki=s * g["ki"], kpl=s * g["kpl"],
                                 tau_hp_s=g["tau_hp_s"]))
        want = float(np.max(linear.eigenvalues(P, x_star, base.linear(), s).real))
        got = _growth_rate(_regulate(scaled, x_star, 1.2), 1e-4, 0.3)
        assert np.sign(got) == np.sign(want)
        assert got == pytest.approx(want, rel=0.07), (f, got, want)


def test_plain_p_stable_below_and_unstable_above_its_limit() -> None:
    """Plain P at x = 0.2 m: 0.5 x the limit decays, 1.5 x grows (rates of +-0.25 1/s, slow
    because the hydraulic mode has almost no damping), as the eigenvalues say (within 4 %;
    measured 1.2 % and 0.6 %)."""
    x0 = 0.2
    unit_p = PFF(PFFConfig(kp=1.0, ki=0.0)).linear()
    lim = linear.gain_margin(P, x0, unit_p)
    for f in (0.5, 1.5):
        want = float(np.max(linear.eigenvalues(P, x0, unit_p, f * lim).real))
        got = _growth_rate(_regulate(PFF(PFFConfig(kp=f * lim, ki=0.0)), x0, 4.0), 1e-4, 0.5)
        assert np.sign(got) == np.sign(want) and abs(want) > 0.1
        assert got == pytest.approx(want, rel=0.04), (f, got, want)


# -- the sensor model --------------------------------------------------------------------------

def _synthetic(t: float, d: float) -> tuple[float, float, float, float, float]:
    """A motion and pressures that satisfy Newton's law with the load -d (nominal model)."""
    cyl = P.cylinder
    w = 2.0 * math.pi * 2.0
    x, v, a = 0.2 + 0.01 * math.sin(w * t), 0.01 * w * math.cos(w * t), \
        -0.01 * w * w * math.sin(w * t)
    p_b = 1e6
    f_h = cyl.mass_kg * a + cyl.damping_N_s_per_m * v - d
    return x, v, a, (f_h + p_b * cyl.area_b_m2) / cyl.area_a_m2, p_b


def test_observer_recovers_velocity_and_acceleration_under_a_ramp_load() -> None:
    """Exact x and pressures of a 2 Hz motion under a load ramping at 10 kN/s: after 0.1 s the
    observer's v and x'' match the analytic ones (v: 1 %, x'': 3 % of their amplitudes; measured
    0.38 % and 1.4 %)."""
    sensor = Sensor(SensingParams(estimator="observer", observer_bandwidth_Hz=100.0), P)
    T = 2e-4
    sensor.reset(_synthetic(0.0, -6000.0), T)
    worst_v = worst_a = 0.0
    for k in range(1, 2000):
        t = k * T
        y = _synthetic(t, -6000.0 - 1e4 * t)
        m = sensor(t, y)
        if t > 0.1:
            worst_v = max(worst_v, abs(m[1] - y[1]))
            worst_a = max(worst_a, abs(m[2] - y[2]))
    assert worst_v < 0.01 * 0.01 * 4 * math.pi
    assert worst_a < 0.03 * 0.01 * (4 * math.pi) ** 2


def test_sensor_quantises_delays_and_filters() -> None:
    sensor = Sensor(SensingParams(position_resolution_m=1e-6, delay_samples=2,
                                  pressure_bandwidth_Hz=100.0), P)
    T = 1e-3
    y0 = (0.1, 0.0, 0.0, 2e6, 1e6)
    sensor.reset(y0, T)
    outs = [sensor(k * T, (0.1 + 1.7e-6 * k, 0.0, 0.0, 3e6, 1e6)) for k in range(1, 8)]
    assert outs[0] == y0 and outs[1] == y0                      # two samples of delay
    assert outs[2][0] == pytest.approx(1e-6 * round((0.1 + 1.7e-6) / 1e-6), abs=1e-15)
    alpha = 1.0 - math.exp(-2.0 * math.pi * 100.0 * T)          # exact first-order lag
    assert outs[2][3] == pytest.approx(2e6 + alpha * 1e6, rel=1e-12)


def test_sensing_keys_are_checked() -> None:
    from twin.core.errors import ConfigError
    with pytest.raises(ConfigError, match="sensing.estimator"):
        scenario.load("simple-sine", ["sensing.estimator=\"kalman\""])
    with pytest.raises(ConfigError, match="sensing.delay_samples"):
        scenario.load("simple-sine", ["sensing.delay_samples=-1"])
    with pytest.raises(ConfigError, match="control_period_s"):
        simulate(Plant(), ABSMC(), signals.Constant(0.0), 0.01,
                 reference=signals.simple_sine(), control_period_s=1.5e-4)
