"""mujoco.sysid against twin/rig/calibrate.py on the worked example's log (docs/usage.md
"Calibrating the twin to a log"): the same weighted residual (twin.rig.calibrate.Problem, a custom
rollout of the twin), the same parameters in ln(theta / start) with the same bounds, from the
same start; mujoco.sysid's ``optimize`` (its own ``mujoco`` least squares, and ``scipy``) and
its Gauss-Newton ``calculate_intervals`` beside ``ddh-twin calibrate``'s growing-horizon fit and
profile intervals. Needs the extra mujoco.sysid wants (not a dependency of this project):

    pip install "mujoco[sysid]==4.0.1"
    python scripts/compare_sysid.py
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from twin import scenario
from twin.rig import calibrate
from twin.rig import log as rig_log

ROOT = Path(__file__).resolve().parent.parent
SETS = ["fidelity=paper", "load.kind=constant", "load.force_N=3000.0", "x0_m=0.2"]
KEYS = ["plant.fluid.bulk_modulus_Pa", "plant.cylinder.damping_N_s_per_m",
        "plant.cylinder.mass_kg"]
TRUE = {"plant.fluid.bulk_modulus_Pa": 1.1e9, "plant.cylinder.damping_N_s_per_m": 400.0,
        "plant.cylinder.mass_kg": 150.0}


def main() -> None:
    from mujoco import sysid
    log = rig_log.read(ROOT / "docs" / "examples" / "rig_log.csv")
    base = scenario.load("open-loop-step", SETS)
    keys = calibrate.fit_keys(base, KEYS, {}, log)
    span = float(log.t[-1] - log.t[0])
    problem = calibrate.Problem(log, base, keys, "speed", (0.0, 0.7 * span), workers=1)
    params = sysid.ParameterDict({
        f"u{i}": sysid.Parameter(f"u{i}", 0.0, math.log(k.lo / k.start),
                                 math.log(k.hi / k.start)) for i, k in enumerate(keys)})

    def residual_fn(x: np.ndarray, _params: object) -> tuple[list[np.ndarray], None, None]:
        x = np.asarray(x, dtype=float)
        if x.ndim == 2:                   # mujoco.minimize evaluates points as columns
            return [np.column_stack([problem.residual(c) for c in x.T])], None, None
        return [problem.residual(x)], None, None

    def show(name: str, u: np.ndarray, seconds: float, runs: int, half: np.ndarray | None,
             cost: float) -> None:
        print(f"\n{name}: {seconds:.1f} s, {runs} runs, cost |r|^2 = {cost:.6g} "
              f"(n = {problem.n})")
        for i, k in enumerate(keys):
            v = k.start * math.exp(float(u[i]))
            band = ""
            if half is not None and i < len(half) and np.isfinite(half[i]):
                band = (f"  95 %: {k.start * math.exp(u[i] - half[i]):.6g} .. "
                        f"{k.start * math.exp(u[i] + half[i]):.6g}")
            truth = f"  (true {TRUE[k.key]:.6g})" if k.key in TRUE else ""
            print(f"  {k.key:36s} {v:12.6g}{band}{truth}")

    for optimizer in ("mujoco", "scipy"):
        problem.runs = 0
        t0 = time.perf_counter()
        try:
            opt, res = sysid.optimize(params, residual_fn, optimizer=optimizer, verbose=False)
        except Exception as err:          # report, as measured
            print(f"\nmujoco.sysid optimize({optimizer!r}) failed: {err}")
            continue
        seconds, runs = time.perf_counter() - t0, problem.runs
        u = np.asarray(opt.as_vector(), dtype=float)
        r = problem.residual(u)
        jac = problem.jacobian(u, r)
        _, half = sysid.calculate_intervals([r], jac)
        show(f"mujoco.sysid optimize({optimizer!r}) from the start, Gauss-Newton intervals",
             u, seconds, runs, np.asarray(half, dtype=float), float(r @ r))

    t0 = time.perf_counter()
    cal = calibrate.calibrate(log, base, keys, workers=2)
    u = np.array([math.log(e.value / e.start) for e in cal.estimates])
    print(f"\nddh-twin calibrate (growing horizon, 8 starts, profile intervals): "
          f"{time.perf_counter() - t0:.1f} s, {cal.runs} runs, cost {cal.cost:.6g}")
    for e in cal.estimates:
        truth = f"  (true {TRUE[e.key]:.6g})" if e.key in TRUE else ""
        print(f"  {e.key:36s} {e.value:12.6g}  95 %: {e.lo95} .. {e.hi95}{truth}")


if __name__ == "__main__":
    main()
