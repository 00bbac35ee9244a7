"""``ddh-twin analyze frequency``: what it computes as data (the one source of its table, its
JSON and its plots), the table, and the Bode plots, from the linearised twin
(twin/analysis/linearize.py) and a controller's loop (twin/analysis/loop.py).

The JSON (``--json PATH``, :func:`plant_data` and :func:`loop_rows`), SI throughout::

    {"scenario": NAME, "fidelity": "paper" | "full", "load_N": F, "output": "x",
     "output_unit": "m",                       # the response's unit per rev/s of n_cmd
     "positions": [                            # per --at position
       {"x_m": ..., "n_trim_rev_per_s": ..., "p_a_Pa": ..., "p_b_Pa": ...,   # the rest point
        "f_n_Hz": ..., "zeta": ...,            # the hydraulic mode of the linearised twin
        "analytic_f_n_Hz": ... | null,         # sqrt(beta/M (A_A^2/V_A + A_B^2/V_B)) / 2 pi
        "drift_p_a_Pa_per_s": ..., "drift_p_b_Pa_per_s": ..., "valves_open": [...],
        "bode": [{"f_Hz": ..., "gain_dB": ..., "phase_deg": ...}, ...]}],
     "notes": [...],
     "loop": null | {"controller": NAME, "sensing": PRESET, "period_s": T,
                     "rows": [{"x_m", "stable", "gain_margin", "lower_gain_margin",
                               "phase_margin_deg", "crossover_Hz", "bandwidth_Hz",
                               "largest_pole"}, ...]},
     "design": null | "..."}                   # --design: the note on the designed gains

A margin without a crossing below the Nyquist frequency is written as null (JSON has no inf).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin.analysis.linearize import (
    Linear,
    analytic_natural_frequency_Hz,
    frequency_response,
    hydraulic_mode,
    linearize,
)
from twin.core.errors import ConfigError
from twin.physics.plant import Plant

#: The unit of each output's response per rev/s of the speed command.
OUTPUT_UNITS = {"x": "m", "v": "m/s", "p_a": "Pa", "p_b": "Pa", "p_l": "Pa", "x_spool": "1"}


def positions(texts: list[str] | None, stroke_m: float) -> list[float]:
    """The --at values in m ("x=0.2" or "0.2"); none: a quarter, half and three quarters of
    the stroke."""
    if not texts:
        return [0.25 * stroke_m, 0.5 * stroke_m, 0.75 * stroke_m]
    out = []
    for text in texts:
        try:
            out.append(float(text.removeprefix("x=")))
        except ValueError:
            raise ConfigError(f"--at: got {text!r}; allowed: a position in m, e.g. x=0.2"
                              ) from None
    return out


def default_frequencies_Hz(plant: Plant, lin: Linear, n: int = 25) -> np.ndarray:
    """From 0.5 Hz to four times the hydraulic mode (below 0.45 / dt), log-spaced."""
    f_n = hydraulic_mode(lin).frequency_Hz
    return np.geomspace(0.5, min(4.0 * f_n, 0.45 / plant.dt), n)


def plant_data(plant: Plant, positions_m: Any, load_N: float = 0.0, output: str = "x",
               freqs_Hz: Any = None) -> tuple[dict[str, Any], list[Linear]]:
    """Per position the rest point, the hydraulic mode against its analytic value, the drift
    and the response n_cmd -> ``output`` (module doc's JSON); and the linear models."""
    slide_linear = not plant.general and not plant.circuit.air
    if output == "x_spool" and not plant.circuit.valve:
        raise ConfigError("--output x_spool: needs the valve drive (circuit.topology = "
                          "'valve'); allowed for a DDH: x, v, p_a, p_b, p_l")
    rows, lins = [], []
    for x in positions_m:
        lin = linearize(plant, float(x), load_N)
        lins.append(lin)
        m = hydraulic_mode(lin)
        ia, ib = lin.states.index("p_a"), lin.states.index("p_b")
        freqs = default_frequencies_Hz(plant, lins[0]) if freqs_Hz is None else freqs_Hz
        h = frequency_response(lin, freqs, output)
        rows.append({
            "x_m": float(x), "n_trim_rev_per_s": lin.point.n_cmd, "p_a_Pa": lin.point.p_a,
            "p_b_Pa": lin.point.p_b, "f_n_Hz": m.frequency_Hz, "zeta": m.damping,
            "analytic_f_n_Hz": analytic_natural_frequency_Hz(plant, float(x))
            if slide_linear else None,
            "drift_p_a_Pa_per_s": float(lin.drift[ia]), "drift_p_b_Pa_per_s": float(lin.drift[ib]),
            "valves_open": list(lin.point.valves_open),
            "bode": [{"f_Hz": float(f), "gain_dB": 20.0 * math.log10(abs(v)),
                      "phase_deg": math.degrees(float(np.angle(v)))}
                     for f, v in zip(freqs, h, strict=True)]})
    notes = []
    opened = sorted({v for lin in lins for v in lin.point.valves_open})
    if opened:
        notes.append(f"{' and '.join(opened)} open at the rest point (leaking pumps drain the "
                     "lower chamber until its check valve opens): a kink, so the small-signal "
                     "model there depends on the amplitude")
    cyl = plant.params.cylinder
    if cyl.coulomb_friction_N > 0.0 or cyl.breakaway_friction_N > 0.0:
        notes.append("dry seal friction holds the piston at rest, so this is the stuck piston; "
                     "--set plant.cylinder.coulomb_friction_N=0 --set plant.cylinder."
                     "breakaway_friction_N=0 for the sliding dynamics")
    return {"load_N": float(load_N), "output": output, "output_unit": OUTPUT_UNITS[output],
            "input": "u" if plant.circuit.valve else "n_cmd", "positions": rows,
            "notes": notes}, lins


def report(data: dict[str, Any]) -> str:
    """The table of ``ddh-twin analyze frequency`` from :func:`plant_data`: per position the
    operating point and the hydraulic mode, then the response at the first position."""
    valve = data.get("input") == "u"       # the valve drive's command: the spool's u
    lines = [f"{'x [mm]':>8s} {'u_trim [-]' if valve else 'n_trim [rpm]':>12s} "
             f"{'f_n [Hz]':>9s} {'zeta':>8s} "
             f"{'analytic f_n [Hz]':>18s} {'drift p_A, p_B [bar/s]':>24s}"]
    for r in data["positions"]:
        ref = f"{'-':>18s}" if r["analytic_f_n_Hz"] is None else f"{r['analytic_f_n_Hz']:18.2f}"
        trim = r["n_trim_rev_per_s"] * (1.0 if valve else 60.0)
        lines.append(f"{r['x_m'] * 1e3:8.1f} {trim:12.3g} "
                     f"{r['f_n_Hz']:9.2f} {r['zeta']:8.4f} {ref} "
                     f"{r['drift_p_a_Pa_per_s'] / 1e5:11.3g}, {r['drift_p_b_Pa_per_s'] / 1e5:.3g}")
    lines += [f"note: {n}" for n in data["notes"]]
    first, output = data["positions"][0], data["output"]
    lines.append(f"\nresponse {'u' if valve else 'n_cmd'} -> {output} at x = "
                 f"{first['x_m'] * 1e3:.1f} mm ({data['output_unit']} per "
                 f"{'unit of u' if valve else 'rev/s'}):")
    lines.append(f"{'f [Hz]':>9s} {'gain [dB]':>10s} {'phase [deg]':>12s}")
    lines += [f"{b['f_Hz']:9.3f} {b['gain_dB']:10.2f} {b['phase_deg']:12.2f}"
              for b in first["bode"]]
    return "\n".join(lines)


def loop_rows(positions_m: Any, loops: Any) -> list[dict[str, Any]]:
    """The loop table as data: per position stability, margins, crossover, bandwidth and the
    largest closed-loop pole (an infinite margin: None)."""
    def finite(v: float) -> float | None:
        return float(v) if math.isfinite(v) else None
    return [{"x_m": float(x), "stable": bool(lp.stable), "gain_margin": finite(lp.gain_margin),
             "lower_gain_margin": float(lp.lower_gain_margin),
             "phase_margin_deg": finite(lp.phase_margin_deg),
             "crossover_Hz": finite(lp.crossover_Hz), "bandwidth_Hz": finite(lp.bandwidth_Hz),
             "largest_pole": float(lp.largest_pole)}
            for x, lp in zip(positions_m, loops, strict=True)]


def bode_curves(lins: list[Linear], output: str = "x", loops: Any = None
                ) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """The curves of the Bode plots: (group ``plant`` | ``loop``, label, frequencies [Hz],
    complex response) of the plant at each position (``output`` / n_cmd) and of each loop L
    (``loops``: (label, Loop) pairs, below their Nyquist frequency); from 0.5 Hz to four times
    the highest hydraulic natural frequency."""
    f_n = max(hydraulic_mode(lin).frequency_Hz for lin in lins)
    freqs = np.geomspace(0.5, min(4.0 * f_n, 0.45 / lins[0].dt), 600)
    out = [("plant", f"x = {lin.x0_m * 1e3:.0f} mm", freqs,
            frequency_response(lin, freqs, output)) for lin in lins]
    for label, lp in loops or []:
        fl = freqs[freqs < 0.5 / lp.period_s]
        out.append(("loop", label, fl, lp.L(fl)))
    return out


def bode_png(path: str, lins: list[Linear], output: str = "x", loops: Any = None) -> None:
    """Bode plots of the linearised plant at each position (and of each controller loop L,
    ``loops``: (label, Loop) pairs) into a PNG: needs the extra ``plots`` (matplotlib)."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ConfigError("--png: needs matplotlib; allowed after pip install "
                          "'ddh-twin[plots]'") from None
    rows = 2 if not loops else 4
    fig, axes = plt.subplots(rows, 1, figsize=(7.5, 2.4 * rows), sharex=True)
    for group, label, f, h in bode_curves(lins, output, loops):
        i = 0 if group == "plant" else 2
        axes[i].semilogx(f, 20.0 * np.log10(np.abs(h)), label=label)
        axes[i + 1].semilogx(f, np.degrees(np.unwrap(np.angle(h))), label=label)
    axes[0].set_ylabel(f"|{output}/n_cmd| [dB]")
    axes[1].set_ylabel("phase [deg]")
    axes[0].legend(fontsize=8)
    if loops:
        axes[2].axhline(0.0, color="0.6", lw=0.8)
        axes[3].axhline(-180.0, color="0.6", lw=0.8)
        axes[2].set_ylabel("|L| [dB]")
        axes[3].set_ylabel("arg L [deg]")
        axes[2].legend(fontsize=8)
    axes[-1].set_xlabel("frequency [Hz]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
