"""The paper's experiments (section 4): six cases, each with ABSMC and the PID baseline."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from twin import scenario
from twin.errors import DivergenceError

CASES = ("simple-sine", "simple-sine-f1", "simple-sine-f2",
         "multi-sine", "multi-sine-f1", "multi-sine-f2")
CONTROLLERS = ("absmc", "pid")
#: The paper's figures and the cases each shows (figs. 6 and 8 have an F1 and an F2 half).
FIGURES = {5: ("simple-sine",), 6: ("simple-sine-f1", "simple-sine-f2"),
           7: ("multi-sine",), 8: ("multi-sine-f1", "multi-sine-f2")}

OnResult = Callable[[str, str, Any], None]


def run_case(case: str, controller: str, fidelity: str = "paper",
             sets: tuple[str, ...] = (), on_result: OnResult | None = None) -> dict[str, Any]:
    """Metrics of one shipped case, or {"status": "diverged", "diverged_at_s": t}.

    ``on_result(case, controller, result)`` sees the full result (the partial one if it
    diverged) before it is dropped: that is how figures are made without keeping twelve runs.
    """
    scn = scenario.load(case, (f"controller.kind={controller}", f"fidelity={fidelity}", *sets))
    try:
        result, metrics = scenario.execute(scn)
    except DivergenceError as err:
        if on_result is not None and err.partial is not None:
            on_result(case, controller, err.partial)
        return {"status": "diverged", "diverged_at_s": err.time_s, "message": str(err)}
    if on_result is not None:
        on_result(case, controller, result)
    return {"status": "ok", **metrics}


def run_all(fidelity: str = "paper", sets: tuple[str, ...] = (),
            on_result: OnResult | None = None) -> dict[str, dict[str, Any]]:
    return {case: {c: run_case(case, c, fidelity, sets, on_result) for c in CONTROLLERS}
            for case in CASES}


class Traces:
    """Decimated x, y_d, e of each (case, controller), collected through ``on_result``."""

    def __init__(self, rate_hz: float = 1000.0) -> None:
        self.rate_hz = rate_hz
        self.data: dict[tuple[str, str], dict[str, Any]] = {}

    def __call__(self, case: str, controller: str, result: Any) -> None:
        from twin.record import stride_for
        k = stride_for(result, self.rate_hz)
        self.data[(case, controller)] = {n: result[n][::k].copy() for n in ("t", "x", "y_d", "e")}


def _cell(m: dict[str, Any], key: str) -> str:
    if m["status"] != "ok":
        return f"diverged@{m['diverged_at_s']:.3f}s"
    return f"{m[key] * 1e3:.4f}"


def table(results: dict[str, dict[str, Any]]) -> str:
    """Per case, ABSMC and PID side by side: RMS error and max |e| after 1 s [mm], PID/ABSMC."""
    head = (f"{'case':16s} {'ABSMC rms':>11s} {'ABSMC max>1s':>13s} {'PID rms':>11s} "
            f"{'PID max>1s':>11s} {'PID/ABSMC rms':>14s}")
    lines = [head + "   [mm]", "-" * len(head)]
    for case, row in results.items():
        a, p = row["absmc"], row["pid"]
        ratio = (p["rms_error_m"] / a["rms_error_m"]
                 if a["status"] == "ok" and p["status"] == "ok" else float("nan"))
        lines.append(f"{case:16s} {_cell(a, 'rms_error_m'):>11s} "
                     f"{_cell(a, 'max_abs_error_after_settle_m'):>13s} "
                     f"{_cell(p, 'rms_error_m'):>11s} {_cell(p, 'max_abs_error_after_settle_m'):>11s}"
                     f" {ratio:14.0f}")
    return "\n".join(lines)
