"""Where the paper's cases lose their energy, per fidelity and controller (docs/results.md
"Energy"), and the picture docs/pictures/energy.png.

    python scripts/energy_table.py                  # both fidelities, ideal sensing
    python scripts/energy_table.py --png docs/pictures/energy.png

Every controller runs with its tuned values for the setting (``kind*``, twin/control/tuned.json);
a diverged run is marked. Lines are J over the 20 s of each case, from the run's balance
(twin/physics/energy.py).
"""

from __future__ import annotations

import argparse
import time

from twin.analysis.energy_report import bars_png, segments
from twin.experiments import paper
from twin.physics import energy
from twin.physics.energy import Balance

CONTROLLERS = ("absmc*", "pi-ad*", "p-ff*", "pid*")


def balance_of(m: dict[str, float]) -> Balance:
    lines = {line: float(m[f"energy_{key}_J"])
             for key, (line, _) in zip(energy.LINE_KEYS, energy.LINES, strict=True)}
    return Balance(lines, dict(energy.LINES), float(m["duration_s"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--png", help="the stacked bars of the loaded simple sine (F1) per fidelity")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    bars: dict[str, Balance] = {}
    for fidelity in ("paper", "full"):
        t0 = time.perf_counter()
        res = paper.run_all(fidelity, paper.SENSINGS["ideal"], workers=args.workers,
                            controllers=CONTROLLERS)
        print(f"\n{fidelity} fidelity, ideal sensing ({time.perf_counter() - t0:.0f} s)")
        print(f"{'case':<16} {'controller':<8} {'RMS [mm]':>9} {'input [J]':>10} "
              f"{'losses':>8} {'pumps':>8} {'valves':>8} {'cylinder':>8} {'stored':>8} "
              f"{'load':>8} {'scheme':>8}")
        for case, row in res.items():
            for ctl in CONTROLLERS:
                m = row[ctl]
                if m.get("status") != "ok":
                    print(f"{case:<16} {ctl:<8} diverged at {m['diverged_at_s']:.2f} s")
                    continue
                b = balance_of(m)
                seg = segments(b)
                inp = b.input_J

                def pct(v: float, inp: float = inp) -> str:
                    return f"{100.0 * v / inp:7.2f}%"
                print(f"{case:<16} {ctl:<8} {m['rms_error_m'] * 1e3:9.2g} {inp:10.4g} "
                      f"{pct(b.total('loss'))} {pct(seg['pumps (volumetric)'])} "
                      f"{pct(seg['valves'])} "
                      f"{pct(seg['cylinder (leakage, friction, damping, stops)'])} "
                      f"{pct(b.total('stored'))} {pct(b.total('work'))} "
                      f"{pct(b.total('scheme'))}")
                if case == "simple-sine-f1":
                    bars[f"{fidelity}: {ctl}"] = b
    if args.png:
        bars_png(args.png, bars, "Loaded simple sine (F1), 20 s: where the shaft input goes")
        print(f"written to {args.png}")


if __name__ == "__main__":
    main()
