"""Tune the PID baseline by the stated procedure and write twin/control/pid_gains.json.

Procedure: Nelder-Mead (scipy.optimize.minimize) over log10(Kp, Ki, Kd), derivative filter
T_f = 2 ms fixed, minimising the RMS tracking error of the undisturbed simple sine (paper fidelity,
20 s, dt = 1e-4 s), with any gains that fail the 6 dB gain margin (twin.control.pid.margin_ok)
rejected. Deterministic: same start, same result.

    python scripts/tune_pid.py            # prints the result; --write updates the JSON
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from twin import signals
from twin.control.pid import PID, margin_ok
from twin.params import PlantParams
from twin.plant import Plant
from twin.runner import simulate

TF_S = 2e-3
START = (2.0, 0.5, -1.0)          # log10 of Kp [rev/s/m], Ki [rev/s/(m s)], Kd [rev/m]


def rms_error(kp: float, ki: float, kd: float, duration_s: float = 20.0) -> float:
    r = simulate(Plant(PlantParams(), "paper"), PID(kp=kp, ki=ki, kd=kd, tf_s=TF_S),
                 signals.Constant(0.0), duration_s, reference=signals.simple_sine())
    return float(np.sqrt(np.mean(r["e"] ** 2)))


def objective(logk: np.ndarray) -> float:
    kp, ki, kd = (10.0 ** float(v) for v in logk)
    if not margin_ok(PlantParams(), kp, ki, kd, TF_S):
        return 1.0 + float(np.sum(np.asarray(logk) ** 2))     # rejected: worse than any stable
    try:
        return rms_error(kp, ki, kd)
    except Exception:
        return 1.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="write twin/control/pid_gains.json")
    ap.add_argument("--maxfev", type=int, default=80)
    args = ap.parse_args()
    t0 = time.perf_counter()
    res = minimize(objective, np.array(START), method="Nelder-Mead",
                   options={"maxfev": args.maxfev, "xatol": 0.01, "fatol": 1e-6})
    kp, ki, kd = (10.0 ** float(v) for v in res.x)
    rms = rms_error(kp, ki, kd)
    print(f"Kp = {kp:.6g} rev/s/m, Ki = {ki:.6g} rev/s/(m s), Kd = {kd:.6g} rev/m, "
          f"Tf = {TF_S:g} s")
    print(f"RMS error on the undisturbed simple sine: {rms * 1e3:.3f} mm "
          f"({res.nfev} evaluations, {time.perf_counter() - t0:.0f} s)")
    print(f"6 dB margin: {margin_ok(PlantParams(), kp, ki, kd, TF_S)}")
    if args.write:
        out = Path(__file__).resolve().parent.parent / "twin" / "control" / "pid_gains.json"
        out.write_text(json.dumps({
            "kp": kp, "ki": ki, "kd": kd, "tf_s": TF_S, "rms_error_m": rms,
            "procedure": "scripts/tune_pid.py: Nelder-Mead on log10 gains, RMS error of the "
                         "undisturbed simple sine, paper fidelity, 6 dB gain margin",
        }, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {out}")
    assert math.isfinite(rms)


if __name__ == "__main__":
    main()
