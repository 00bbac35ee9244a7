"""How often the calibration's 95 % intervals hold the generating value on logs made by a model
other than the fitted one (issue 34, item 1): the paper-fidelity slide of tests/rig/
test_calibrate.py (oil stiffness and damping fitted, the start pressures as nuisance keys)
against logs of the same command made with

* seal friction the fitted model lacks (60 N and 20 N Coulomb),
* the twin's other fidelity (full: check valves, accumulator, the PI speed loop),
* pump leakage the fitted model lacks (2e-12 m^3/(s Pa) each pump),
* a coarser log (4 ms samples instead of 1 ms),

each under several noise seeds. Prints per case the estimate's error, the interval and whether
it holds, then the coverage per key and over all. Run:

    python scripts/calibration_coverage.py [--seeds 1,2,3]

(about 10 s per case on one core).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parents[1] / "tests"
sys.path[:0] = [str(TESTS / "rig"), str(TESTS)]       # the tests' helpers (conftest) too
from test_calibrate import KNOTS, _base  # noqa: E402  (the tests' slide and command)

from twin import scenario  # noqa: E402
from twin.rig import calibrate  # noqa: E402
from twin.rig import log as rig_log  # noqa: E402

TRUE = {"plant.fluid.bulk_modulus_Pa": 1.1e9, "plant.cylinder.damping_N_s_per_m": 400.0}
#: name -> (what the generating plant has that the fitted one does not, the log's sample step)
GENERATORS = {
    "friction 60 N": ({"plant.cylinder.coulomb_friction_N": 60.0,
                       "plant.cylinder.breakaway_friction_N": 80.0}, 1e-3),
    "friction 20 N": ({"plant.cylinder.coulomb_friction_N": 20.0,
                       "plant.cylinder.breakaway_friction_N": 30.0}, 1e-3),
    "full fidelity": ({"fidelity": "full"}, 1e-3),
    "pump leakage": ({"plant.pumps.leakage_coefficient_a_m3_per_s_Pa": 2e-12,
                      "plant.pumps.leakage_coefficient_b_m3_per_s_Pa": 2e-12}, 1e-3),
    "coarse 4 ms log": ({}, 4e-3),
}


def case(changes: dict[str, object], dt_log: float, seed: int) -> calibrate.Calibration:
    t = np.arange(0.0, 0.9 + 1e-9, dt_log)
    n = np.interp(t, [k[0] for k in KNOTS], [k[1] for k in KNOTS])
    log = rig_log.synthesize(scenario.with_changes(_base(), {**TRUE, **changes}), t, n,
                             seed=seed)
    keys = calibrate.fit_keys(_base(), list(TRUE), {}, log)
    return calibrate.calibrate(log, _base(), keys, workers=1, intervals=set(TRUE), starts=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3", help="noise seeds, comma-separated")
    seeds = [int(s) for s in ap.parse_args().seeds.split(",")]
    held = {k: [0, 0] for k in TRUE}
    t0 = time.perf_counter()
    for name, (changes, dt_log) in GENERATORS.items():
        for seed in seeds:
            cal = case(changes, dt_log, seed)
            flags = ("no intervals (model does not reach the log)" if cal.unreached else
                     "model error" if cal.model_error else "")
            print(f"{name:16s} seed {seed}: misfit s2 {cal.scale:9.3g}, "
                  f"tau {cal.correlation_time:6.1f} {flags}")
            for e in cal.estimates:
                if e.key not in TRUE:
                    continue
                ok = e.covers(TRUE[e.key])
                held[e.key][0] += ok
                held[e.key][1] += 1
                lo = "open" if e.lo95 is None else f"{e.lo95:.4g}"
                hi = "open" if e.hi95 is None else f"{e.hi95:.4g}"
                off = 100 * (e.value / TRUE[e.key] - 1)
                print(f"    {e.key:34s} {e.value:10.4g} ({off:+8.2f} %)  [{lo} .. {hi}]  "
                      f"{'holds' if ok else 'MISSES'}")
    total = [sum(v[0] for v in held.values()), sum(v[1] for v in held.values())]
    for k, (a, b) in held.items():
        print(f"coverage {k}: {a}/{b}")
    print(f"coverage over all: {total[0]}/{total[1]} = {100 * total[0] / total[1]:.1f} % "
          f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
