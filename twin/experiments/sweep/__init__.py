"""Scenario sweeps: grids and Monte-Carlo, run on local threads or a Dask cluster, resumable.

Sweep file (TOML; unknown keys are errors)::

    description = "..."
    base = "simple-sine-f1"              # a shipped scenario or a path relative to this file
    summary_by = ["controller.kind"]     # axes to group the summary by (default: see summary())

    [set]                                # fixed overrides of the base, dotted scenario keys
    duration_s = 10.0

    [grid]                               # axes: dotted scenario key -> non-empty list
    "controller.kind" = ["absmc", "pid"]
    "perturb.cylinder.mass_kg" = [0.5, 1.0, 2.0]
    "controller" = [{kind = "absmc"}, {kind = "absmc", projection = true}]   # whole tables too

    [monte_carlo]                        # N samples of each parameter, per grid point
    samples = 200
    seed = 1
    [monte_carlo.parameters]
    "perturb.cylinder.mass_kg" = {distribution = "uniform", low = 0.5, high = 2.0}
    "perturb.fluid.bulk_modulus_Pa" = {distribution = "log-uniform", low = 0.5, high = 1.5}
    "plant.pumps.efficiency_a" = {distribution = "normal", mean = 0.85, std = 0.03}

Runs are the cartesian product of the axes (times the samples). Every run is parsed before the
sweep starts, so a bad axis key or value is a one-line ConfigError naming it. Samples come from
numpy's PCG64 seeded by ``seed``: the same seed gives the same samples and the same results.

Results: one row per run -- its inputs, status (ok | diverged | error), message, wall time and
the metrics of twin.simulation.metrics.METRIC_KEYS -- appended to a CSV journal as each run
finishes (one flushed line per run, floats written exactly), so nothing done is lost; a Parquet copy
is written when the sweep ends. ``resume`` skips the runs whose rows are already in the journal.
"""

from __future__ import annotations

from twin.experiments.sweep.execute import (
    Progress,
    columns,
    execute,
    format_row,
    read_journal,
    run_one,
    summary,
    write_parquet,
)
from twin.experiments.sweep.spec import (
    MAX_RUNS,
    STATUS_COLUMNS,
    TOP_KEYS,
    Run,
    Sweep,
    default_summary_by,
    load,
    parse,
)
from twin.scenario.montecarlo import MonteCarlo, shipped

__all__ = ["MAX_RUNS", "STATUS_COLUMNS", "TOP_KEYS", "MonteCarlo", "Progress", "Run", "Sweep",
           "columns", "default_summary_by", "execute", "format_row", "load", "parse",
           "read_journal", "run_one", "shipped", "summary", "write_parquet"]
