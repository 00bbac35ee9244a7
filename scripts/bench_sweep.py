"""Benchmark: sweep throughput (runs per minute) with 1 and 2 local workers, and the speed-up.

    python scripts/bench_sweep.py [--runs 8] [--duration 20]

The grid is the simple sine with F1 under ABSMC at `--runs` masses (paper fidelity); the same
runs go through twin.experiments.sweep.execute with 1 worker (in process) and 2 worker processes.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from twin.experiments import sweep


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args()
    masses = [round(0.5 + 1.5 * i / max(args.runs - 1, 1), 4) for i in range(args.runs)]
    text = (f'base = "simple-sine-f1"\n[set]\nduration_s = {args.duration}\n[grid]\n'
            f'"perturb.cylinder.mass_kg" = {masses}\n')
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "bench.toml"
        f.write_text(text)
        sw = sweep.load(f)
        rates = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            sweep.execute(sw, Path(tmp) / f"w{workers}.csv", workers=workers, progress=None)
            wall = time.perf_counter() - t0
            rates[workers] = 60.0 * len(sw.runs) / wall
            print(f"{workers} worker(s): {len(sw.runs)} runs of {args.duration:g} s in "
                  f"{wall:.1f} s -> {rates[workers]:.1f} runs/min")
    print(f"speed-up 2 vs 1 worker: {rates[2] / rates[1]:.2f}x on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
