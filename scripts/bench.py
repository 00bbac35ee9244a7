"""Benchmark of the twin against the physical floor and the usual alternative.

    python scripts/bench.py [--repeats 3] [--scipy-duration 2.0]

In one process, on the same MJCF model, 20 s of the simple sine with F1 (200 000 physics steps):

* floor: a bare ``mujoco.mj_step`` loop over the same number of steps -- the cost below which a
  Python-coupled twin cannot go;
* twin, full fidelity, ABSMC, recording on (scenario.execute + record.write);
* twin, paper fidelity, recording on;
* twin, full fidelity, no recording;
* scipy alternative, for each fidelity: the same plant equations (twin.hydraulics.evaluate,
  twin.motor.rates, Newton's law) and the same ABSMC (eqs. 10-29, continuous in time) as one
  ``solve_ivp`` right-hand side, the way a Python user would write it without this project (no
  MuJoCo, so no end stops). Method RK45: on 0.2 s of the full case it needed 0.41 s against
  0.53 s (LSODA), 0.90 s (Radau) and 2.0 s (BDF), all at rtol 1e-5. Accuracy is matched on each
  one's own error estimate: the twin's is the RMS change of x(t) when its step is halved;
  scipy's rtol goes down by decades until the RMS change of x(t) from rtol to rtol/10 is no
  larger. Timed over ``--scipy-duration`` seconds (a quarter of it for the slower full
  fidelity) and scaled to the case's 20 s.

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

from twin import assembly, hydraulics, motor, record, scenario, signals
from twin.control.absmc import ABSMCConfig, NominalModel
from twin.params import PlantParams
from twin.plant import Plant, model_path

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
        result, _ = assembly.execute(scn)
        if recording:
            record.write(Path(tmp) / "r.rrd", result, model=model,
                         metadata=record.scenario_metadata(scn),
                         stability=result.meta.get("stability"))
        return time.perf_counter() - t0


# -- the scipy alternative: plant and controller in one right-hand side ------------------------

def scipy_rhs(fidelity: str):
    """The twin's equations (hydraulics.evaluate, motor.rates, Newton's law, ABSMC eqs. 10-29
    in continuous time) as one RHS and its initial state: what a user without MuJoCo writes."""
    p = PlantParams()
    c, dr, cyl = hydraulics.circuit(p, fidelity), motor.drive(p, fidelity), p.cylinder
    ref, load = signals.simple_sine(), signals.load_f1()
    g = ABSMCConfig()                       # the paper's gains, from their one home
    k1, k2, c1, c2, h1, h2, lam = g.k1, g.k2, g.c1, g.c2, g.h1, g.h2, g.lam

    def rhs(t, y):
        x, v, pa, pb, gas, n, z, t1, t2, t3, t4, a4 = y
        p_acc = hydraulics.accumulator_pressure(c, gas)
        acc = (pa * c.area_a - pb * c.area_b - cyl.damping_N_s_per_m * v - load(t)) / cyl.mass_kg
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
        u = -a4 * g - t1 * x - t2 * v - t3 * acc - t4 + a4 * dy2 - h1 * s - h2 * sgn
        if dr.ideal:
            n, dn, dz = u, 0.0, 0.0
        else:
            dn, dz, _ = motor.rates(dr, u, n, z, hydraulics.pump_torque_Nm(c, pa, pb, p_acc))
        r = hydraulics.evaluate(c, x, v, pa, pb, p_acc, n)
        return [v, acc, r[0], r[1], r[2], dn, dz, s * x / lam[0], s * v / lam[1],
                s * acc / lam[2], s / lam[3], s * (g - dy2) / lam[4]]

    plant = Plant(p, fidelity)
    plant.reset(0.0, load(0.0))
    return rhs, [0.0, 0.0, *plant.circuit_state, *NominalModel.of(p).estimates]


def scipy_run(fidelity: str, duration: float, rtol: float, t_eval: np.ndarray
              ) -> tuple[np.ndarray, float]:
    rhs, y0 = scipy_rhs(fidelity)
    atol = [rtol * 1e-3, rtol * 1e-3, rtol * 1e3, rtol * 1e3, rtol * 1e-9, rtol, rtol,
            rtol, rtol, rtol, rtol, rtol * 1e-3]
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, duration), y0, method="RK45", rtol=rtol, atol=atol,
                    t_eval=t_eval, max_step=1e-3)
    wall = time.perf_counter() - t0
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol.y[0], wall


def twin_halving_error(fidelity: str, duration: float) -> float:
    xs = []
    for dt in (1e-4, 5e-5):
        scn = scenario.load(CASE, (f"fidelity={fidelity}", f"duration_s={duration}",
                                   f"dt_s={dt}"))
        r, _ = assembly.execute(scn)
        xs.append(r["x"][:: round(1e-4 / dt)])
    return float(np.sqrt(np.mean((xs[0] - xs[1]) ** 2)))


def matched_rtol(fidelity: str, duration: float) -> tuple[float, float]:
    """(rtol, twin's halving error): the loosest decade whose rtol -> rtol/10 change of x(t) is
    no larger than the twin's step-halving change over the same run."""
    target = twin_halving_error(fidelity, duration)
    t_eval = np.arange(round(duration / 1e-4)) * 1e-4
    rtol = 1e-4
    x, _ = scipy_run(fidelity, duration, rtol, t_eval)
    while rtol > 1e-10:
        x_next, _ = scipy_run(fidelity, duration, rtol / 10.0, t_eval)
        if np.sqrt(np.mean((x - x_next) ** 2)) <= target:
            return rtol, target
        x, rtol = x_next, rtol / 10.0
    return rtol, target


def peak_rss_mb(duration: float) -> tuple[float, float]:
    """Peak resident memory [MB] of a fresh process running the case, and its result arrays.

    Read from VmHWM in /proc/self/status: ru_maxrss would carry over this (large) parent's
    peak through fork and exec on Linux.
    """
    code = ("from twin import assembly, scenario; "
            f"r, _ = assembly.execute(scenario.load('{CASE}', ('fidelity=full', "
            f"'duration_s={duration}'))); "
            "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]; "
            "print(int(hwm.split()[1]) / 1024, (r.data.nbytes + r.steps.nbytes) / 2**20)")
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
    # scipy at matched accuracy, timed over a shorter run and scaled to the case's length
    matched = {}
    for fidelity, d in (("paper", args.scipy_duration), ("full", args.scipy_duration / 4)):
        rtol, target = matched_rtol(fidelity, d)
        t_eval = np.arange(round(d / 1e-4)) * 1e-4
        matched[fidelity] = (rtol, target, d)
        rows[f"scipy RK45 {fidelity}, rtol {rtol:.0e} ({d:g} s scaled)"] = [
            scipy_run(fidelity, d, rtol, t_eval)[1] * (scn.duration_s / d)
            for _ in range(args.repeats)]
    floor = statistics.median(rows["floor: bare mj_step"])
    print(f"{CASE}, {scn.duration_s:g} s, dt = {scn.dt_s:g} s ({n} physics steps), "
          f"{args.repeats} repeats; median (min-max)")
    print(f"{'':44s} {'us/step':>18s} {'real-time factor':>17s} {'x floor':>8s}")
    for name, ts in rows.items():
        med = statistics.median(ts)
        print(f"{name:44s} {med / n * 1e6:7.2f} ({min(ts) / n * 1e6:.2f}-{max(ts) / n * 1e6:.2f})"
              f" {scn.duration_s / med:17.2f} {med / floor:8.2f}")
    for fidelity, (rtol, target, d) in matched.items():
        twin_key = f"twin {fidelity}, ABSMC, recording"
        sc_key = f"scipy RK45 {fidelity}, rtol {rtol:.0e} ({d:g} s scaled)"
        speedup = statistics.median(rows[sc_key]) / statistics.median(rows[twin_key])
        print(f"{fidelity}: accuracy matched over {d:g} s (twin step-halving RMS change of x "
              f"{target:.2g} m; scipy rtol {rtol:.0e} -> rtol/10 changes x by no more); "
              f"twin speed-up over scipy {speedup:.1f}x")
    for dur in (5.0, 20.0, 100.0):
        rss, arrays = peak_rss_mb(dur)
        print(f"peak memory, {dur:g} s full-fidelity run: {rss:.0f} MB = recorded arrays "
              f"{arrays:.0f} MB + {rss - arrays:.0f} MB")


if __name__ == "__main__":
    main()
