"""Benchmark of the twin against the physical floor, the compiled loop's start-up, batches of
runs, and the usual alternative.

    python scripts/bench.py [--repeats 3] [--scipy-duration 2.0] [--mc-runs 200] [--no-scipy]

In one process, on the same MJCF model, 20 s of the simple sine with F1 (200 000 physics steps):

* floor: a bare ``mujoco.mj_step`` loop over the same number of steps from Python on the shipped
  model/ddh.xml as written, with MuJoCo's timer callback on (the bindings' default) and off (the
  twin's), the same on the physics-only model the plant runs on (twin/physics/physics_model.py), and
  the same loop compiled (numba, mj_step called from compiled code as the twin calls it);
* twin, full fidelity, ABSMC: metrics only (one recorded row; the per-step metric channels are
  always kept), every step recorded into the result arrays, and with the .rrd written;
* twin, paper fidelity, every step recorded (the paper's case, ``ddh-twin run simple-sine-f1``),
  and end to end as ``ddh-twin paper`` runs it (metrics only);
* the figures issue 32 sets targets for, each as a ratio of two measurements taken
  alternately (pairs; this 2-core machine's speed drifts by 10-20 % between runs): the twin
  (full, ABSMC, metrics only) against the bare Python mj_step loop on ddh.xml; a 2 s run end to
  end against a tenth of the 20 s run, and the same as a process's first run (no model and data
  handed on by an earlier run); the boom (model/boom.xml, ``boom-lift``, paper fidelity,
  ABSMC) per physics step against its own bare compiled mj_step; writing the recording of the
  20 s paper case (1 kHz series, 50 Hz scene) against rerun's own cost of the same recording:
  every call the write makes, with its arguments as the write made them, made again into a new
  file (scripts/bench_record.py's ``rerun_replay_write``; the floor of a write of this content);
* the first compile: a fresh process with an empty numba cache running 0.01 s, less the same
  with the cache warm;
* a Monte-Carlo batch: ``--mc-runs`` samples of the shipped sweep-monte-carlo (ABSMC with
  projection only) on 1 and 2 threads, runs per minute, and five of its runs repeated alone
  (identical metrics); on 2 threads as a share of the floor bound (2 x 60 s over the run's
  steps at the paired bare mj_step loop's cost);
* scipy alternative, for each fidelity: the same plant equations (twin.physics.hydraulics.evaluate,
  twin.physics.motor.rates, Newton's law) and the same ABSMC (eqs. 10-29, continuous in time) as one
  ``solve_ivp`` right-hand side, the way a Python user would write it without this project (no
  MuJoCo, so no end stops). Method RK45. Accuracy is matched on each one's own error estimate:
  the twin's is the RMS change of x(t) when its step is halved; scipy's rtol goes down by decades
  until the RMS change of x(t) from rtol to rtol/10 is no larger. Timed over
  ``--scipy-duration`` seconds (a quarter of it for the slower full fidelity) and scaled.

Prints the median and spread of each (us per physics step, real-time factor, ratio to both
floors), the twin's speed-up over scipy, and peak memory of 20 s and 100 s runs.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from bench_record import cpu_times, rerun_own_write, rerun_replay_write, steal_text
from scipy.integrate import solve_ivp

from twin import record, scenario
from twin.control.absmc import ABSMCConfig, NominalModel
from twin.core import jit
from twin.experiments import sweep
from twin.physics import hydraulics, motor, physics_model, signals
from twin.physics.params import PlantParams, with_fidelity
from twin.physics.physics_model import model_path
from twin.physics.plant import Plant
from twin.scenario import assembly

CASE = "simple-sine-f1"


def _floor_model(physics_only: bool = True) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The MJCF as the plant configures it (same options, e.g. collision detection off): the
    physics-only model the plant runs on, or the file as written."""
    m = Plant(scenario.load(CASE).true_plant, "full", physics_only=physics_only).model
    return m, mujoco.MjData(m)


def time_floor(n_steps: int, physics_only: bool = False, timer: bool = False) -> float:
    m, d = _floor_model(physics_only)
    d.qpos[0] = 0.2
    step = mujoco.mj_step
    jit.mujoco_timer(timer)
    try:
        t0 = time.perf_counter()
        for _ in range(n_steps):
            step(m, d)
        return time.perf_counter() - t0
    finally:
        jit.mujoco_timer(False)


def time_paper_case() -> float:
    """The 20 s paper case end to end as ``ddh-twin paper`` runs it (metrics only)."""
    scn = scenario.with_changes(scenario.load(CASE), {"record_every": 100})
    t0 = time.perf_counter()
    assembly.execute(scn)
    return time.perf_counter() - t0


def time_boom() -> tuple[float, int]:
    """(wall [s], physics steps) of the boom-lift case, paper fidelity, ABSMC."""
    scn = scenario.with_changes(scenario.load("boom-lift"), {"record_every": 100})
    t0 = time.perf_counter()
    assembly.execute(scn)
    return time.perf_counter() - t0, round(scn.duration_s / scn.dt_s)


def time_boom_floor() -> float:
    """us per step of a bare compiled mj_step loop on the boom plant's own model (physics-only,
    configured as boom-lift runs it): the boom's floor."""
    scn = scenario.load("boom-lift")
    n = round(scn.duration_s / scn.dt_s)
    plant = Plant(scn.true_plant, None, scn.dt_s)
    plant.reset(x0=0.1)
    m, d = plant.model, plant.data
    _mj_loop(m._address, d._address, 10)
    t0 = time.perf_counter()
    _mj_loop(m._address, d._address, n)
    return (time.perf_counter() - t0) / n * 1e6


def time_recording_write() -> tuple[float, float, float]:
    """(wall, rerun's own of the same recording, rerun's own of its series alone) [s]: writing
    the .rrd of a fresh run of the 20 s paper case at its default rows (1 kHz) and rates; the
    same recording made again from the write's calls with their arguments made in advance
    (scripts/bench_record.py's ``rerun_replay_write``); its series alone sent with
    ``send_columns`` and saved (``rerun_own_write``)."""
    scn = scenario.load(CASE)
    result, _ = assembly.execute(scn)
    model = mujoco.MjModel.from_xml_path(str(model_path()))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        record.write(Path(tmp) / "r.rrd", result, model=model,
                     metadata=record.scenario_metadata(scn),
                     stability=result.meta.get("stability"))
        wall = time.perf_counter() - t0
    return wall, rerun_replay_write(result, model, scn)[0], rerun_own_write(result)[0]


def _pairs(first: Callable[[], Any], second: Callable[[], Any], repeats: int
           ) -> tuple[list[Any], list[Any]]:
    """``repeats`` measurements of each, alternately (first, second, first, ...), so that a
    ratio is of two figures taken moments apart on this (shared, 2-core) machine."""
    a, b = [], []
    for _ in range(repeats):
        a.append(first())
        b.append(second())
    return a, b


def _ratio_text(a: list[float], b: list[float]) -> str:
    """The ratio of the medians and the spread of the pairs' ratios."""
    r = [x / y for x, y in zip(a, b, strict=True)]
    return (f"{statistics.median(a) / statistics.median(b):.2f}x (pairs {min(r):.2f}-"
            f"{max(r):.2f}x, median {statistics.median(r):.2f}x)")


def time_floor_compiled(n_steps: int) -> float:
    m, d = _floor_model()
    d.qpos[0] = 0.2
    _mj_loop(m._address, d._address, 10)
    t0 = time.perf_counter()
    _mj_loop(m._address, d._address, n_steps)
    return time.perf_counter() - t0


@jit.njit
def _mj_loop(model_ptr: int, data_ptr: int, n: int) -> None:
    for _ in range(n):
        jit.mj_step(model_ptr, data_ptr)


def time_twin(fidelity: str, record_every: int | None, rrd: bool = False,
              duration_s: float = 20.0, first: bool = False) -> float:
    """One run of the case (20 s); record_every None: one row (metrics only). ``first``: as a
    process's first run, with no model and data handed on by an earlier run
    (twin.physics.physics_model's pool emptied before it; its own set-up makes both)."""
    if first:
        physics_model._FREE.clear()
    scn = scenario.load(CASE, (f"fidelity={fidelity}", f"duration_s={duration_s!r}"))
    n = round(scn.duration_s / scn.dt_s)
    scn = scenario.with_changes(scn, {"record_every": n if record_every is None
                                      else record_every})
    model = mujoco.MjModel.from_xml_path(str(model_path()))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result, _ = assembly.execute(scn)
        if rrd:
            record.write(Path(tmp) / "r.rrd", result, model=model,
                         metadata=record.scenario_metadata(scn),
                         stability=result.meta.get("stability"))
        return time.perf_counter() - t0


def first_compile_s() -> tuple[float, float]:
    """(first run with an empty numba cache, the same with it warm) [s], fresh processes."""
    cmd = [sys.executable, "-m", "twin.cli", "run", CASE, "--set", "duration_s=0.01"]
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = []
        for _ in range(2):
            t0 = time.perf_counter()
            subprocess.run(cmd, env=env, check=True, capture_output=True)
            out.append(time.perf_counter() - t0)
    return out[0], out[1]


def monte_carlo(runs: int, workers: int) -> tuple[float, float]:
    """(runs per minute on ``workers`` threads, largest relative metric difference of five runs
    repeated alone)."""
    text = sweep.shipped()["monte-carlo"].read_text()
    text = text.replace('controller = [{kind = "absmc"}, {kind = "absmc", projection = true}, '
                        '{kind = "pi-ad"}]', 'controller = [{kind = "absmc", projection = true}]')
    text = text.replace("samples = 200", f"samples = {runs}")
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "mc.toml"
        f.write_text(text)
        sw = sweep.load(f)
        t0 = time.perf_counter()
        rows = sweep.execute(sw, Path(tmp) / "mc.csv", workers=workers, progress=None)
        wall = time.perf_counter() - t0
        by_id = {int(r["run_id"]): r for r in rows}
        worst = 0.0
        for run in sw.runs[:5]:
            alone = sweep.run_one(sw, run)
            for key in ("rms_error_m", "max_abs_error_m", "peak_speed_rpm"):
                a, b = float(by_id[run.run_id][key]), float(alone[key])
                worst = max(worst, abs(a - b) / max(abs(b), 1e-300))
    return 60.0 * len(sw.runs) / wall, worst


# -- the scipy alternative: plant and controller in one right-hand side ------------------------

def scipy_rhs(fidelity: str):
    """The twin's equations (hydraulics.evaluate, motor.rates, Newton's law, ABSMC eqs. 10-29
    in continuous time) as one RHS and its initial state: what a user without MuJoCo writes."""
    p = PlantParams()
    p = with_fidelity(p, fidelity)
    c, dr, cyl = hydraulics.circuit(p), motor.drive(p), p.cylinder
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
    code = ("from twin import scenario; from twin.scenario import assembly; "
            f"r, _ = assembly.execute(scenario.load('{CASE}', ('fidelity=full', "
            f"'duration_s={duration}'))); "
            "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]; "
            "print(int(hwm.split()[1]) / 1024, r.data.nbytes / 2**20)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    rss, arrays = out.stdout.split()
    return float(rss), float(arrays)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scipy-duration", type=float, default=2.0)
    ap.add_argument("--mc-runs", type=int, default=200)
    ap.add_argument("--no-scipy", action="store_true", help="skip the scipy comparison")
    args = ap.parse_args()
    steal0 = cpu_times()
    scn = scenario.load(CASE)
    n = round(scn.duration_s / scn.dt_s)
    time_twin("full", None)                      # compile (or load the cache) first
    rows: dict[str, list[float]] = {
        "floor: mj_step (Python), ddh.xml, timer on": [time_floor(n, False, True)
                                                        for _ in range(args.repeats)],
        "floor: bare mj_step loop (Python)": [time_floor(n) for _ in range(args.repeats)],
        "floor: mj_step (Python), physics-only": [time_floor(n, True)
                                                  for _ in range(args.repeats)],
        "floor: mj_step loop, compiled": [time_floor_compiled(n) for _ in range(args.repeats)],
        "twin full, ABSMC, metrics only": [time_twin("full", None) for _ in range(args.repeats)],
        "twin full, ABSMC, every step recorded": [time_twin("full", 1)
                                                  for _ in range(args.repeats)],
        "twin full, ABSMC, recorded + .rrd": [time_twin("full", 1, True)
                                              for _ in range(args.repeats)],
        "twin paper, ABSMC, every step recorded": [time_twin("paper", 1)
                                                   for _ in range(args.repeats)],
    }
    matched = {}
    if not args.no_scipy:       # at matched accuracy, over a shorter run, scaled to 20 s
        for fidelity, d in (("paper", args.scipy_duration), ("full", args.scipy_duration / 4)):
            rtol, target = matched_rtol(fidelity, d)
            t_eval = np.arange(round(d / 1e-4)) * 1e-4
            matched[fidelity] = (rtol, target, d)
            rows[f"scipy RK45 {fidelity}, rtol {rtol:.0e} ({d:g} s scaled)"] = [
                scipy_run(fidelity, d, rtol, t_eval)[1] * (scn.duration_s / d)
                for _ in range(args.repeats)]
    floor = statistics.median(rows["floor: bare mj_step loop (Python)"])
    floor_c = statistics.median(rows["floor: mj_step loop, compiled"])
    print(f"{CASE}, {scn.duration_s:g} s, dt = {scn.dt_s:g} s ({n} physics steps), "
          f"{args.repeats} repeats; median (min-max)")
    print(f"{'':44s} {'us/step':>18s} {'real-time':>10s} {'x floor':>8s} {'x compiled':>10s}")
    for name, ts in rows.items():
        med = statistics.median(ts)
        print(f"{name:44s} {med / n * 1e6:7.2f} ({min(ts) / n * 1e6:.2f}-{max(ts) / n * 1e6:.2f})"
              f" {scn.duration_s / med:10.1f} {med / floor:8.2f} {med / floor_c:10.2f}")
    paper_wall = statistics.median(rows["twin paper, ABSMC, every step recorded"])
    print(f"the 20 s paper case: {paper_wall:.3f} s wall (compile excluded), every step "
          "recorded")
    ends = [time_paper_case() for _ in range(args.repeats)]
    print(f"the 20 s paper case end to end as `ddh-twin paper` runs it: median "
          f"{statistics.median(ends):.3f} s (min {min(ends):.3f}, max {max(ends):.3f})")
    twin_s, floor_s = _pairs(lambda: time_twin("full", None), lambda: time_floor(n),
                             args.repeats)
    print(f"interleaved (twin, floor) pairs: twin full, ABSMC, metrics only "
          f"{statistics.median(twin_s) / n * 1e6:.2f} us per step, the bare mj_step loop "
          f"(Python, ddh.xml, timer off) {statistics.median(floor_s) / n * 1e6:.2f} us: "
          f"{_ratio_text(twin_s, floor_s)}")
    short_s, long_s = _pairs(lambda: time_twin("full", None, duration_s=2.0),
                             lambda: time_twin("full", None), args.repeats)
    print(f"a 2 s run end to end (full, ABSMC, metrics only, set-up included) "
          f"{statistics.median(short_s) * 1e3:.1f} ms against its steps at the 20 s run's "
          f"per-step cost {statistics.median(long_s) / 10.0 * 1e3:.1f} ms, interleaved: "
          f"{_ratio_text(short_s, [t / 10.0 for t in long_s])}")
    lone_s, long_s = _pairs(lambda: time_twin("full", None, duration_s=2.0, first=True),
                            lambda: time_twin("full", None), args.repeats)
    print(f"the same 2 s run as a process's first (no model and data handed on by an earlier "
          f"run) {statistics.median(lone_s) * 1e3:.1f} ms against "
          f"{statistics.median(long_s) / 10.0 * 1e3:.1f} ms, interleaved: "
          f"{_ratio_text(lone_s, [t / 10.0 for t in long_s])}")
    booms, floors = _pairs(time_boom, time_boom_floor, args.repeats)
    us = [w / k * 1e6 for w, k in booms]
    print(f"boom (boom-lift, ABSMC): {statistics.median(us):.2f} us per physics step "
          f"({min(us):.2f}-{max(us):.2f}), end to end; its own bare mj_step "
          f"{statistics.median(floors):.2f} us, interleaved: {_ratio_text(us, floors)}")
    writes, whole, own = [], [], []     # each write, then rerun's own of what it wrote
    for _ in range(args.repeats):
        wall, floor_wall, series_wall = time_recording_write()
        writes.append(wall)
        whole.append(floor_wall)
        own.append(series_wall)
    print(f"writing the 20 s recording (1 kHz series, 50 Hz scene): median "
          f"{statistics.median(writes):.3f} s (min {min(writes):.3f}, max {max(writes):.3f}); "
          f"rerun's own cost of the same recording (every call of the write made again, its "
          f"arguments made in advance) right after each {statistics.median(whole):.3f} s "
          f"(min {min(whole):.3f}): {_ratio_text(writes, whole)}; rerun's own send_columns "
          f"and save of its series alone {statistics.median(own):.3f} s "
          f"(min {min(own):.3f}): {_ratio_text(writes, own)}")
    for fidelity, (rtol, target, d) in matched.items():
        twin_key = "twin paper, ABSMC, every step recorded" if fidelity == "paper" else \
            "twin full, ABSMC, every step recorded"
        sc_key = f"scipy RK45 {fidelity}, rtol {rtol:.0e} ({d:g} s scaled)"
        speedup = statistics.median(rows[sc_key]) / statistics.median(rows[twin_key])
        print(f"{fidelity}: accuracy matched over {d:g} s (twin step-halving RMS change of x "
              f"{target:.2g} m; scipy rtol {rtol:.0e} -> rtol/10 changes x by no more); "
              f"twin speed-up over scipy {speedup:.1f}x")
    cold, warm = first_compile_s()
    print(f"first compile: a 0.01 s run takes {cold:.1f} s with an empty numba cache, "
          f"{warm:.1f} s with it warm: compiling costs {cold - warm:.1f} s once")
    rates = {}
    mc_floor: list[float] = []
    for workers in (1, 2):
        mc_floor += [time_floor(n) for _ in range(2)]      # around the batch, as it ran
        rate, worst = monte_carlo(args.mc_runs if workers == 2 else max(args.mc_runs // 5, 4),
                                  workers)
        rates[workers] = rate
        print(f"Monte-Carlo of the 20 s case on {workers} thread(s): {rate:.0f} runs per minute; "
              f"five runs repeated alone differ by {worst:.1g} (relative)")
    print(f"Monte-Carlo speed-up, 2 threads over 1: {rates[2] / rates[1]:.2f}x")
    mc_floor += [time_floor(n) for _ in range(2)]
    bound = 2 * 60.0 / statistics.median(mc_floor)
    print(f"Monte-Carlo on 2 threads against the floor bound 2 x 60 s / (steps x the bare "
          f"mj_step loop's {statistics.median(mc_floor) / n * 1e6:.2f} us, measured before, "
          f"between and after the batches, {min(mc_floor) / n * 1e6:.2f}-"
          f"{max(mc_floor) / n * 1e6:.2f}) = {bound:.0f} runs per minute: {rates[2] / bound:.2f}")
    for dur in (20.0, 100.0):
        rss, arrays = peak_rss_mb(dur)
        print(f"peak memory, {dur:g} s full-fidelity run (rows at 1 kHz): {rss:.0f} MB = "
              f"recorded rows {arrays:.0f} MB + {rss - arrays:.0f} MB")
    print(steal_text(steal0))


if __name__ == "__main__":
    main()
