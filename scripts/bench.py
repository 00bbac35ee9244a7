"""Benchmark of the twin against the physical floor and the usual alternative.

    python scripts/bench.py [--repeats 3] [--scipy-duration 2.0]

In one process, on the same MJCF model, 20 s of the simple sine with F1 (200 000 physics steps):

* floor: a bare ``mujoco.mj_step`` loop over the same number of steps -- the cost below which a
  Python-coupled twin cannot go;
* twin, full fidelity, ABSMC, recording on (scenario.execute + record.write);
* twin, paper fidelity, recording on;
* twin, full fidelity, no recording;
* scipy alternative: the same paper-fidelity plant (eqs. 1-7, corrected) and the same ABSMC
  (eqs. 10-29) written as one ``solve_ivp`` right-hand side, the way a Python user would without
  this project (no MuJoCo: the controller is evaluated inside the RHS, continuous in time).
  Method RK45 (LSODA and Radau were slower here: the sgn(s) term is discontinuous). Accuracy is
  matched on each method's own error estimate: the twin's is the RMS change of x(t) when its step
  is halved; scipy's rtol is lowered by decades until the RMS change of x(t) between rtol and
  rtol/10 is no larger than the twin's. That run is timed over ``--scipy-duration`` seconds and
  scaled per physics step of the twin.

Prints the median and spread of each (µs per physics step, real-time factor, ratio to the floor),
the twin's speed-up over scipy, and peak memory of 20 s and 100 s runs in fresh processes.
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from scipy.integrate import solve_ivp

from twin import record, scenario, signals
from twin.control.absmc import ABSMC, NominalModel
from twin.params import PlantParams
from twin.plant import model_path

CASE = "simple-sine-f1"


def time_floor(n_steps: int) -> float:
    m = mujoco.MjModel.from_xml_path(str(model_path()))
    d = mujoco.MjData(m)
    d.qpos[0] = 0.2
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(n_steps):
        step(m, d)
    return time.perf_counter() - t0


def time_twin(fidelity: str, recording: bool) -> float:
    scn = scenario.load(CASE, (f"fidelity={fidelity}",))
    model = mujoco.MjModel.from_xml_path(str(model_path()))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result, _ = scenario.execute(scn)
        if recording:
            record.write(Path(tmp) / "r.rrd", result, model=model,
                         metadata=record.scenario_metadata(scn),
                         stability=result.meta.get("stability"))
        return time.perf_counter() - t0


# -- the scipy alternative: everything in one right-hand side ------------------------------------

def scipy_rhs_factory():
    p = PlantParams()
    cyl, pumps = p.cylinder, p.pumps
    aa, ab, m, b = cyl.area_a_m2, cyl.area_b_m2, cyl.mass_kg, cyl.damping_N_s_per_m
    beta, L = p.fluid.bulk_modulus_Pa, cyl.stroke_m
    qa, qb = pumps.displacement_a_m3_per_rev * pumps.efficiency_a, \
        pumps.displacement_b_m3_per_rev * pumps.efficiency_b
    ref, load = signals.simple_sine(), signals.load_f1()
    k1 = k2 = 200.0
    c1 = c2 = 0.5
    h1 = h2 = 0.01
    lam = (1.0, 1.0, 0.5, 0.3, 100.0)

    def rhs(t, y):
        x, v, pa, pb, t1, t2, t3, t4, a4 = y
        F = load(t)
        acc = (pa * aa - pb * ab - b * v - F) / m
        yd, yd1, yd2, yd3 = ref.derivatives(t)
        e1 = x - yd
        y1 = -k1 * e1 + yd1
        e2 = v - y1
        dy1 = -k1 * (v - yd1) + yd2
        ddy1 = -k1 * (acc - yd2) + yd3
        y2 = -k2 * e2 + dy1 - e1
        e3 = acc - y2
        dy2 = -k2 * (acc - dy1) + ddy1 - (v - yd1)
        s = c1 * e1 + c2 * e2 + e3
        g = c1 * (v - yd1) + c2 * (acc - dy1)
        sgn = math.copysign(1.0, s) if s != 0.0 else 0.0
        n = -a4 * g - t1 * x - t2 * v - t3 * acc - t4 + a4 * dy2 - h1 * s - h2 * sgn
        dpa = beta / (cyl.dead_volume_a_m3 + aa * x) * (qa * n - aa * v)
        dpb = beta / (cyl.dead_volume_b_m3 + ab * (L - x)) * (-qb * n + ab * v)
        return [v, acc, dpa, dpb, s * x / lam[0], s * v / lam[1], s * acc / lam[2], s / lam[3],
                s * (g - dy2) / lam[4]]

    nominal = NominalModel.of(p).estimates
    p_b0 = p.accumulator.initial_pressure_Pa
    y0 = [0.0, 0.0, (load(0.0) + p_b0 * ab) / aa, p_b0, *nominal]
    return rhs, y0


def scipy_run(duration: float, rtol: float, t_eval: np.ndarray) -> tuple[np.ndarray, float]:
    rhs, y0 = scipy_rhs_factory()
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, duration), y0, method="RK45", rtol=rtol,
                    atol=[rtol * 1e-3, rtol * 1e-3, rtol * 1e3, rtol * 1e3, rtol, rtol, rtol,
                          rtol, rtol * 1e-3], t_eval=t_eval)
    wall = time.perf_counter() - t0
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol.y[0], wall


def twin_halving_error(duration: float) -> float:
    xs = []
    for dt in (1e-4, 5e-5):
        scn = scenario.load(CASE, ("fidelity=paper", f"duration_s={duration}", f"dt_s={dt}"))
        r, _ = scenario.execute(scn)
        xs.append(r["x"][:: round(1e-4 / dt)])
    return float(np.sqrt(np.mean((xs[0] - xs[1]) ** 2)))


def peak_rss_mb(duration: float) -> float:
    code = ("import resource; from twin import scenario; "
            f"r, _ = scenario.execute(scenario.load('{CASE}', ('fidelity=full', "
            f"'duration_s={duration}'))); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, r.data.nbytes / 2**20)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    rss, arrays = out.stdout.split()
    return float(rss), float(arrays)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scipy-duration", type=float, default=2.0)
    args = ap.parse_args()
    scn = scenario.load(CASE)
    n = round(scn.duration_s / scn.dt_s)
    rows: dict[str, list[float]] = {
        "floor: bare mj_step": [time_floor(n) for _ in range(args.repeats)],
        "twin full, ABSMC, recording": [time_twin("full", True) for _ in range(args.repeats)],
        "twin paper, ABSMC, recording": [time_twin("paper", True) for _ in range(args.repeats)],
        "twin full, ABSMC, no recording": [time_twin("full", False)
                                           for _ in range(args.repeats)],
    }
    # scipy at matched accuracy
    d = args.scipy_duration
    target = twin_halving_error(d)
    t_eval = np.arange(round(d / 1e-4)) * 1e-4
    rtol, prev = 1e-5, None
    while True:
        x, _ = scipy_run(d, rtol, t_eval)
        if prev is not None and np.sqrt(np.mean((x - prev) ** 2)) <= target:
            break
        prev, rtol = x, rtol / 10.0
        if rtol < 1e-12:
            break
    rtol_matched = rtol * 10.0 if prev is not None else rtol
    sc = [scipy_run(d, rtol_matched, t_eval)[1] * (scn.duration_s / d)
          for _ in range(args.repeats)]
    rows[f"scipy RK45, rtol {rtol_matched:.0e} (scaled from {d:g} s)"] = sc

    floor = statistics.median(rows["floor: bare mj_step"])
    print(f"{CASE}, {scn.duration_s:g} s, dt = {scn.dt_s:g} s ({n} physics steps), "
          f"{args.repeats} repeats; median (min-max)")
    print(f"{'':44s} {'us/step':>18s} {'real-time factor':>17s} {'x floor':>8s}")
    for name, ts in rows.items():
        med = statistics.median(ts)
        print(f"{name:44s} {med / n * 1e6:7.2f} ({min(ts) / n * 1e6:.2f}-{max(ts) / n * 1e6:.2f})"
              f" {scn.duration_s / med:17.2f} {med / floor:8.2f}")
    twin = statistics.median(rows["twin full, ABSMC, recording"])
    paper_twin = statistics.median(rows["twin paper, ABSMC, recording"])
    print(f"accuracy matched: twin step-halving RMS change of x = {target:.3g} m; scipy rtol "
          f"{rtol_matched:.0e} -> rtol/10 RMS change <= that")
    print(f"speed-up of the twin (paper fidelity, same equations) over scipy: "
          f"{statistics.median(sc) / paper_twin:.1f}x; full-fidelity twin over scipy: "
          f"{statistics.median(sc) / twin:.1f}x")
    for dur in (20.0, 100.0):
        rss, arrays = peak_rss_mb(dur)
        print(f"peak memory, {dur:g} s full-fidelity run: {rss:.0f} MB "
              f"(of which recorded arrays {arrays:.0f} MB)")


if __name__ == "__main__":
    main()
