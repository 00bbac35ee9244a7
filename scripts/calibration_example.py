"""The worked example of docs/usage.md "Calibrating the twin to a log": a log made by the twin
with a stiffer-than-nominal mass, softer oil and more damping than the shipped plant (1 um and
0.25 bar of noise), then replay and calibration, and the picture of both.

    python scripts/calibration_example.py       # writes docs/examples/rig_log.csv and
                                                # docs/pictures/calibration.png
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twin import scenario
from twin.rig import calibrate
from twin.rig import log as rig_log

ROOT = Path(__file__).resolve().parent.parent
SETS = ("fidelity=paper", "load.kind=constant", "load.force_N=3000.0", "x0_m=0.2")
TRUE = {"plant.fluid.bulk_modulus_Pa": 1.1e9, "plant.cylinder.damping_N_s_per_m": 400.0,
        "plant.cylinder.mass_kg": 150.0}
KNOTS = ((0.0, 0.0), (0.1, 0.0), (0.12, 5.0), (0.5, 5.0), (0.52, -5.0), (0.9, -5.0),
         (0.92, 3.0), (1.2, 3.0))


def main() -> None:
    base = scenario.load("open-loop-step", SETS)
    t = np.arange(0.0, 1.2 + 1e-9, 1e-3)
    n = np.interp(t, [k[0] for k in KNOTS], [k[1] for k in KNOTS])
    log = rig_log.synthesize(scenario.with_changes(base, TRUE), t, n, seed=1)
    csv = ROOT / "docs" / "examples" / "rig_log.csv"
    rig_log.write_csv(log, csv)
    print(f"written to {csv}")
    before, _ = rig_log.replay(log, base)
    keys = calibrate.fit_keys(base, list(TRUE), {}, log)
    cal = calibrate.calibrate(log, base, keys)
    after, _ = rig_log.replay(log, scenario.with_changes(base, cal.values()))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 1, figsize=(8.0, 5.2), sharex=True)
    for ax, ch, f, unit in ((axes[0], "x", 1e3, "mm"), (axes[1], "p_a", 1e-5, "bar")):
        ax.plot(log.t, log.channels[ch] * f, ".", ms=1.5, color="0.55", label="log (rig)")
        ax.plot(before.t, before[ch] * f, lw=1.0, label="twin, shipped plant")
        ax.plot(after.t, after[ch] * f, lw=1.0, label="twin, calibrated")
        ax.set_ylabel(f"{ch} [{unit}]")
    axes[1].set_xlim(0.08, 0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("t [s] (zoom on the first speed step)")
    fig.tight_layout()
    out = ROOT / "docs" / "pictures" / "calibration.png"
    fig.savefig(out, dpi=110)
    print(f"written to {out}")


if __name__ == "__main__":
    main()
