"""Tune the three baselines by their stated procedures and write twin/control/baseline_gains.json.

    python scripts/tune_baselines.py            # all three; prints gains, margins, limits
    python scripts/tune_baselines.py --write    # ... and writes the JSON

* ``pid`` (position only): a global search -- scipy's differential evolution over log10 of
  (Kp, Ki, Kd), derivative filter T_f = 2 ms fixed, seed 1, population 18, 12 generations, no
  local polish -- minimising the RMS error of the undisturbed simple sine over one reference
  period (10 s, paper fidelity, dt = 1e-4 s); gains without a 6 dB gain margin at every position
  of the stroke (twin.control.design.pid_margin_ok) are rejected before they are simulated.
* ``p-ff``: Kp = half the plain-P stability limit over the stroke (6 dB), Ki = 0, 100 % velocity
  feed-forward (twin.control.design.design_pff).
* ``pi-ad``: at the position of the lowest hydraulic eigenfrequency, the pressure gain that lets
  the largest Kp keep a 6 dB margin, that Kp, Ki a factor 5 below crossover; checked over the whole
  stroke (twin.control.design.design_piad).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from scipy.optimize import differential_evolution

from twin.control import design, linear
from twin.control.pff import PFF, PFFConfig
from twin.control.piad import PIAD, PIADConfig
from twin.control.pid import PID, PIDConfig
from twin.physics import signals
from twin.physics.params import PlantParams
from twin.physics.plant import Plant
from twin.simulation.runner import simulate

TF_S = 2e-3
BOUNDS = [(0.0, 3.0), (-3.0, 3.0), (-4.0, 1.0)]     # log10 Kp, Ki, Kd
OUT = Path(__file__).resolve().parent.parent / "twin" / "control" / "baseline_gains.json"


def rms_error(ctl, duration_s: float = 10.0) -> float:
    r = simulate(Plant(PlantParams(), "paper"), ctl, signals.Constant(0.0), duration_s,
                 reference=signals.simple_sine(), keep_steps=True)
    return float(np.sqrt(np.mean(r.step("e") ** 2)))


def pid_objective(logk: np.ndarray) -> float:
    kp, ki, kd = (10.0 ** float(v) for v in logk)
    if not design.pid_margin_ok(PlantParams(), kp, ki, kd, TF_S):
        return 1.0 + float(np.sum(np.asarray(logk) ** 2))    # rejected: worse than any stable
    try:
        return rms_error(PID(PIDConfig(kp=kp, ki=ki, kd=kd, tf_s=TF_S)))
    except Exception:                                         # diverged: rejected as well
        return 1.0


def tune_pid(workers: int) -> dict:
    t0 = time.perf_counter()
    res = differential_evolution(pid_objective, BOUNDS, seed=1, popsize=6, maxiter=12,
                                 polish=False, tol=1e-6, workers=workers, updating="deferred")
    kp, ki, kd = (10.0 ** float(v) for v in res.x)
    print(f"pid: {res.nfev} evaluations in {time.perf_counter() - t0:.0f} s")
    return {"kp": kp, "ki": ki, "kd": kd, "tf_s": TF_S}


def report(name: str, ctl, params: PlantParams) -> dict:
    gm, x_gm = linear.worst_margin(params, ctl.linear())
    rms = rms_error(ctl, 20.0)
    print(f"{name}: worst gain margin {gm:.4f} ({20 * math.log10(gm):.2f} dB) at x = {x_gm:.3f} m;"
          f" RMS error, undisturbed simple sine, 20 s: {rms * 1e3:.4f} mm")
    return {"gain_margin": gm, "gain_margin_position_m": x_gm, "rms_error_simple_sine_m": rms}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("which", nargs="*", help="pid, p-ff, pi-ad (default: all three)")
    ap.add_argument("--write", action="store_true", help=f"write {OUT.name}")
    ap.add_argument("--workers", type=int, default=2, help="processes for the pid search")
    args = ap.parse_args()
    args.which = args.which or ["pid", "p-ff", "pi-ad"]
    bad = sorted(set(args.which) - {"pid", "p-ff", "pi-ad"})
    if bad:
        ap.error(f"unknown baseline {bad[0]!r}; allowed: pid, p-ff, pi-ad")
    params = PlantParams()
    data = json.loads(OUT.read_text(encoding="utf-8")) if OUT.is_file() else {}
    limit, x_lim = design.plain_p_limit(params)
    print(f"plain P stability limit: {limit:.2f} rev/s per m (weakest at x = {x_lim:.3f} m)")
    for which in args.which:
        if which == "pid":
            gains = tune_pid(args.workers)
            ctl = PID(PIDConfig(**gains))
            how = ("differential evolution over log10 (Kp, Ki, Kd), seed 1, 18 x 13 "
                   "evaluations, RMS error of the undisturbed simple sine over 10 s, paper "
                   "fidelity; 6 dB gain margin at 21 positions over the stroke")
        elif which == "p-ff":
            gains = design.design_pff(params)
            ctl = PFF(PFFConfig(**gains), params)
            how = "Kp = plain-P stability limit over the stroke / 2 (6 dB), Ki = 0"
        else:
            gains = design.design_piad(params)
            ctl = PIAD(PIADConfig(**gains), params)
            how = ("at the lowest-eigenfrequency position: pressure gain maximising the Kp "
                   "that keeps 6 dB, that Kp, Ki = Kp w_c / 5; margin checked over the stroke")
        print(f"{which}: " + ", ".join(f"{k} = {v:.6g}" for k, v in gains.items()))
        data[which] = {"gains": gains, "procedure": how, **report(which, ctl, params),
                       "plain_p_limit_rev_per_s_per_m": limit}
    if args.write:
        OUT.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
