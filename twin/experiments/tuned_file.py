"""The committed tuned parameters (twin/control/tuned.json, read in twin/control/tuned.py):
written with their provenance by :func:`record`, judged in brief (:func:`judged`,
:func:`summary`) and reported (:func:`report`). The tuning itself: twin/experiments/tune.py."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from twin.control.tuned import read_tuned, setting_key
from twin.experiments.cases import HELD_OUT

if TYPE_CHECKING:
    from twin.experiments.tune import Tuning


def record(tuning: Tuning, held_out: list[dict[str, Any]], path: Path) -> None:
    """Write (merge) a tuning into a tuned file: parameters, objective, provenance, the
    training and held-out results."""
    table = copy.deepcopy(read_tuned(path)) if path.exists() else {}
    table[setting_key(tuning.kind, tuning.fidelity, tuning.sensing)] = {
        "params": tuning.params, "objective_m": tuning.objective,
        **tuning.provenance, "training_results": tuning.training, "held_out": held_out}
    _write(table, path)


def record_evaluation(key: str, held_out: list[dict[str, Any]], path: Path) -> None:
    """Replace the held-out results of one committed setting (the evaluation set grew)."""
    table = copy.deepcopy(read_tuned(path))
    table[key]["held_out"] = held_out
    _write(table, path)


def _write(table: dict[str, Any], path: Path) -> None:
    path.write_text(json.dumps(dict(sorted(table.items())), indent=1) + "\n", encoding="utf-8")


def judged(held_out: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One setting's held-out results in brief: the RMS range [m] over the paper's six cases
    and over the rest, the cases that diverged or sat at a limit, the largest share at a
    limit."""
    paper = {c.name for c in HELD_OUT}
    out: dict[str, Any] = {"failed": [r["name"] for r in held_out
                                      if r["status"] != "ok" or r.get("at_limit")]}
    for part, rows in (("paper", [r for r in held_out if r["name"] in paper]),
                       ("beyond", [r for r in held_out if r["name"] not in paper])):
        rms = [r["rms_error_m"] for r in rows if r["status"] == "ok" and not r.get("at_limit")]
        out[part] = (min(rms), max(rms)) if rms else (math.nan, math.nan)
    out["max_share_at_limit"] = max((r.get("share_at_limit", 0.0) for r in held_out
                                     if r["status"] != "diverged"), default=math.nan)
    return out


def summary(table: Mapping[str, Any]) -> str:
    """Every committed setting judged on its held-out cases, one line each (:func:`judged`)."""
    lines = [f"{'setting':24s} {'paper six RMS [mm]':>22s} {'beyond RMS [mm]':>22s} "
             f"{'max at limit':>12s}  diverged or at a limit"]
    for key, entry in sorted(table.items()):
        j = judged(entry["held_out"])
        rng = [f"{lo * 1e3:.3g}-{hi * 1e3:.3g}" for lo, hi in (j["paper"], j["beyond"])]
        share = j["max_share_at_limit"]
        shown = "-" if share != share else f"{share:.1%}"
        lines.append(f"{key:24s} {rng[0]:>22s} {rng[1]:>22s} {shown:>12s}"
                     f"  {', '.join(j['failed']) or '-'} ({len(entry['held_out'])} cases)")
    return "\n".join(lines)


def report(tuning: Tuning, held_out: list[dict[str, Any]]) -> str:
    """The tuning's outcome as lines: objective, parameters, every held-out case's RMS and its
    share of time at a drive limit."""
    lines = [f"objective (worst training RMS): {tuning.objective * 1e3:.4g} mm after "
             f"{tuning.runs} runs; parameters: {json.dumps(tuning.params)}"]
    width = max((len(row["name"]) for row in held_out), default=0)
    for row in held_out:
        rms = row.get("rms_error_m")
        shown = f"{rms * 1e3:.4g} mm RMS" if rms is not None else row["status"]
        share = row.get("share_at_limit")
        limit = "-" if share is None or share != share else f"{share:.1%}"
        lines.append(f"  held out {row['name']:{width}s} {shown:>16s}  at a limit {limit:>6s}")
    return "\n".join(lines)


