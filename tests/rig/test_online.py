"""Online estimation of the state and the pumps' leakage (twin/rig/online.py, issue 34 item 3).

On a log the twin made with pump A's leakage at 1x for 10 s, rising linearly to 3x over 60 s
and held 10 s (1 kHz, 1 um and 0.2 bar of noise, the machine holding 200 mm under 8 kN against
a 0.5 Hz excitation), the EKF on the twin's own step: measured, the estimate within 0.57 % of
the truth after 5 s of each stretch (the issue asks 10 %), its 95 % band holding the truth at
every sample after the first 5 s (asks 90 %), the 2x alarm 1.6 s after the crossing (asks
within 5 s); on 60 s of a nominal log, no alarm (scripts/bench_estimator.py runs 10 minutes:
none, the estimate within 0.9950-1.0048x).
Pump B's leakage, with chamber B near the accumulator's pressure, is barely observable here:
its band stays wide (0.3-3.7x) and holds 1.
"""

from __future__ import annotations

import numpy as np
import pytest

from twin import scenario
from twin.core.errors import ConfigError
from twin.rig import online
from twin.scenario import assembly

LOAD_N = 8000.0


def estimate(log: object, scn: scenario.Scenario, settings: online.Settings | None = None
             ) -> tuple[np.ndarray, online.Estimator]:
    """Each sample: (t, estimate, low, high) of pump A's multiple, B's band; the filter."""
    ch = log.channels                                   # type: ignore[attr-defined]
    plant = assembly.build(scn, controller=False).plant
    plant.reset(x0=float(ch["x"][0]), load0=LOAD_N, p_a0=float(ch["p_a"][0]),
                p_b0=float(ch["p_b"][0]))
    est = online.Estimator(plant, settings)
    est.start()
    rows = []
    t = log.t                                           # type: ignore[attr-defined]
    for k in range(len(t)):
        if k:
            est.predict(float(ch["n_cmd"][k - 1]), LOAD_N, 10)
        est.update({"x": ch["x"][k], "p_a": ch["p_a"][k], "p_b": ch["p_b"][k]}, float(t[k]))
        rows.append((t[k], *est.multiple("A"), *est.multiple("B")[1:]))
    return np.array(rows), est


@pytest.mark.slow
def test_a_rising_leakage_is_tracked_and_raises_the_alarm() -> None:
    scn = scenario.load("simple-sine", ["fidelity=full", "x0_m=0.2"])
    t = np.arange(0.0, 80.0, 1e-3)
    truth = np.interp(t, [0.0, 10.0, 70.0, 80.0], [1.0, 1.0, 3.0, 3.0])
    log = online.drifting_log(scn, t, 0.5 * np.sin(np.pi * t), truth, load_N=LOAD_N,
                              hold_m=0.2)
    r, est = estimate(log, scn)
    held = np.concatenate([[1.0], truth[:-1]])      # the multiple over the interval to t_k
    settled = (t >= 5.0) & ((t < 10.0) | (t >= 15.0))  # 5 s into each stretch
    assert np.max(np.abs(r[settled, 1] / held[settled] - 1.0)) <= 0.017   # measured 0.0057
    after = t >= 5.0
    inside = (r[:, 2] <= held) & (held <= r[:, 3])
    assert inside[after].mean() >= 0.98
    assert [a[1] for a in est.alarms] == ["A"]
    assert 40.0 < est.alarms[0][0] <= 40.0 + 3.0     # 2x crossed at 40 s
    assert np.all((r[after, 4] <= 1.0) & (1.0 <= r[after, 5]))    # B: wide, and holds 1


@pytest.mark.slow
def test_a_nominal_stream_raises_no_alarm_and_bad_setups_are_refused() -> None:
    scn = scenario.load("simple-sine", ["fidelity=full", "x0_m=0.2"])
    t = np.arange(0.0, 60.0, 1e-3)
    log = online.drifting_log(scn, t, 0.5 * np.sin(np.pi * t), np.ones(len(t)),
                              load_N=LOAD_N, hold_m=0.2, seed=3)
    r, est = estimate(log, scn)
    assert est.alarms == []
    assert np.max(np.abs(r[t >= 5.0, 1] - 1.0)) <= 0.012       # measured 0.0041
    paper = assembly.build(scenario.load("simple-sine"), controller=False).plant
    with pytest.raises(ConfigError, match=r"no leakage to estimate"):
        online.Estimator(paper)
    boom = assembly.build(scenario.load("boom-lift", ["fidelity=full"]),
                          controller=False).plant
    with pytest.raises(ConfigError, match=r"needs the slide"):
        online.Estimator(boom)
    full = assembly.build(scn, controller=False).plant
    with pytest.raises(ConfigError, match=r"alarm multiple"):
        online.Estimator(full, online.Settings(alarm_multiple=0.5))
