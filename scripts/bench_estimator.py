"""Benchmark: the online estimator (twin/rig/online.py, issue 34 item 3) on logs the twin made.

1. The drifting stream of tests/rig/test_online.py (pump A's leakage 1x for 10 s, rising to 3x over
   60 s, held 10 s; 1 kHz, 1 um / 0.2 bar noise): the largest error of the estimate 5 s into
   each stretch, the share of samples whose 95 % band holds the truth, the 2x alarm's delay.
2. ``--minutes`` (default 10) of a nominal stream: alarms raised (the target is none), the
   estimate's range.
Each with the filter's time per sample (keeping up with 1 kHz needs < 1 ms).

    .venv/bin/python scripts/bench_estimator.py [--minutes 10]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from twin import scenario
from twin.rig import online
from twin.scenario import assembly

LOAD_N = 8000.0


def run(scn: scenario.Scenario, log: object) -> tuple[np.ndarray, online.Estimator, float]:
    ch, t = log.channels, log.t                        # type: ignore[attr-defined]
    plant = assembly.build(scn, controller=False).plant
    plant.reset(x0=float(ch["x"][0]), load0=LOAD_N, p_a0=float(ch["p_a"][0]),
                p_b0=float(ch["p_b"][0]))
    est = online.Estimator(plant)
    est.start()
    rows = []
    start = time.perf_counter()
    for k in range(len(t)):
        if k:
            est.predict(float(ch["n_cmd"][k - 1]), LOAD_N, 10)
        est.update({"x": ch["x"][k], "p_a": ch["p_a"][k], "p_b": ch["p_b"][k]}, float(t[k]))
        rows.append(est.multiple("A"))
    return np.array(rows), est, (time.perf_counter() - start) / len(t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    args = ap.parse_args()
    scn = scenario.load("simple-sine", ["fidelity=full", "x0_m=0.2"])
    t = np.arange(0.0, 80.0, 1e-3)
    truth = np.interp(t, [0.0, 10.0, 70.0, 80.0], [1.0, 1.0, 3.0, 3.0])
    log = online.drifting_log(scn, t, 0.5 * np.sin(np.pi * t), truth, load_N=LOAD_N,
                              hold_m=0.2)
    r, est, per = run(scn, log)
    held = np.concatenate([[1.0], truth[:-1]])
    settled = (t >= 5.0) & ((t < 10.0) | (t >= 15.0))
    inside = ((r[:, 1] <= held) & (held <= r[:, 2]))[t >= 5.0].mean()
    print(f"drifting stream: error 5 s into each stretch <= "
          f"{100 * np.max(np.abs(r[settled, 0] / held[settled] - 1)):.2f} %, band holds the "
          f"truth {100 * inside:.1f} % of the time, alarms {est.alarms} (2x crossed at 40 s); "
          f"{1e3 * per:.3f} ms per sample")
    t = np.arange(0.0, 60.0 * args.minutes, 1e-3)
    log = online.drifting_log(scn, t, 0.5 * np.sin(np.pi * t), np.ones(len(t)),
                              load_N=LOAD_N, hold_m=0.2, seed=7)
    r, est, per = run(scn, log)
    print(f"nominal stream, {args.minutes:g} min: alarms {est.alarms}; the estimate after 5 s "
          f"{r[5000:, 0].min():.4f}-{r[5000:, 0].max():.4f}; {1e3 * per:.3f} ms per sample")


if __name__ == "__main__":
    main()
