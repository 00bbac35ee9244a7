"""Memory-flat runs (issue 32): the metrics come from totals accumulated block by block
(twin/simulation/totals.py), so they are the same -- to the last bit, and the issue asks for
1e-12 -- whatever the row rate, the block size or whether the rows are held or written to a
file; the totals of the blocks are those of one pass over every step; a row file holds exactly
the rows a result would hold."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from twin import scenario
from twin.core.errors import ConfigError, DivergenceError
from twin.core.files import shipped
from twin.record.rowfile import RowFile
from twin.scenario import assembly
from twin.simulation import runner
from twin.simulation.totals import Totals

#: Long enough for a boom's pick (at 0.5 s) and every controller's start.
SHORT_S = 0.7


def _same(a: dict[str, float], b: dict[str, float], what: str) -> None:
    """The same metrics to the last bit (the issue asks 1e-12; the sums are added in the same
    order whatever the rows or blocks, so they are bit-identical, measured and asserted)."""
    assert a.keys() == b.keys(), what
    for k in a:
        if isinstance(a[k], float) and math.isnan(a[k]):
            assert math.isnan(b[k]), (what, k)
        else:
            assert b[k] == a[k], (what, k)


@pytest.mark.parametrize("name", sorted(shipped()))
def test_the_metrics_do_not_depend_on_rows_or_blocks(name: str, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    scn = scenario.load(name, [f"duration_s={SHORT_S}"])
    every_step, m1 = assembly.execute(replace(scn, record_every=1), keep_steps=True)
    _, m37 = assembly.execute(replace(scn, record_every=37))
    _same(m1, m37, "record_every 37")
    for suffix in (".npy", ".parquet"):
        path = tmp_path / f"rows{suffix}"
        streamed, m_file = assembly.execute(replace(scn, record_every=1), rows_to=RowFile(path))
        _same(m1, m_file, f"rows to a {suffix} file")
        assert len(streamed) == 0
        if suffix == ".npy":
            written = np.load(path)
            columns = {n: written[n] for n in written.dtype.names}
        else:
            import pyarrow.parquet as pq
            table = pq.read_table(path)
            columns = {n: table.column(n).to_numpy() for n in table.column_names}
        assert tuple(columns) == every_step.names
        for j, n in enumerate(every_step.names):
            assert np.array_equal(columns[n], every_step.data[:, j], equal_nan=True), n
    monkeypatch.setattr(runner, "WARNING_POLL_STEPS", 333)   # other blocks (and events)
    _, m_blocks = assembly.execute(scn)
    _same(m1, m_blocks, "blocks of 333 steps")
    # the blocks' totals are one pass's over every step
    assert every_step.steps is not None and every_step.totals is not None
    one = every_step.totals
    whole = Totals(one.dt, one.n_steps, one.rated_torque_Nm, one.electrical,
                   one.reference_period_s, one.speed_limit_rev_per_s, one.torque_limit_Nm)
    whole.add(every_step.steps, 0, len(every_step.steps), 0)
    assert np.array_equal(whole.values, one.values, equal_nan=True)


def test_a_long_run_holds_only_its_rows() -> None:
    """60 s of full fidelity at the default row rate (1 kHz): the result holds 60 000 rows and
    no per-step channels (they would be 600 000 x 11 values); its metrics are those of the run
    that keeps every step's rows."""
    scn = scenario.load("simple-sine-f1", ["fidelity=full", "duration_s=60",
                                           "controller.kind=pi-ad"])
    assert scn.rows_every == 10
    result, m = assembly.execute(scn)
    assert len(result) == 60_000 and result.steps is None
    assert result.data.nbytes < 40e6
    assert m["duration_s"] == pytest.approx(60.0)
    assert result.totals is not None and result.totals.steps_done == 600_000


def test_a_diverged_run_writes_its_rows_up_to_the_divergence(tmp_path: Path) -> None:
    """dt = 4 ms cannot resolve the mode near the cap (tests/physics/test_plant.py): the file
    holds the rows up to the divergence, readable, and the partial result's metrics are there
    too."""
    from twin.control.open_loop import OpenLoop
    from twin.physics.plant import Plant
    from twin.physics.signals import Constant
    path = tmp_path / "d.npy"
    with pytest.raises(DivergenceError) as err:
        runner.simulate(Plant(None, "paper", dt=4e-3), OpenLoop(Constant(5.0)), Constant(0.0),
                        20.0, x0=0.01, rows_to=RowFile(path))
    rows = np.load(path)
    assert 0 < len(rows) <= round(err.value.time_s / 4e-3) + 1
    import pyarrow.parquet as pq
    with pytest.raises(DivergenceError):
        runner.simulate(Plant(None, "paper", dt=4e-3), OpenLoop(Constant(5.0)), Constant(0.0),
                        20.0, x0=0.01, rows_to=RowFile(tmp_path / "d.parquet"))
    assert pq.read_table(tmp_path / "d.parquet").num_rows == len(rows)
    assert rows["t"][-1] <= err.value.time_s and np.isfinite(rows["x"]).all()
    assert err.value.partial is not None and err.value.partial.totals is not None
    assert err.value.partial.totals.steps_done == len(rows)


def test_rows_to_a_file_and_an_observer_are_one_or_the_other(tmp_path: Path) -> None:
    scn = scenario.load("simple-sine-f1", ["duration_s=0.1"])
    with pytest.raises(ConfigError, match=r"^rows_to: .* allowed: one of rows_to and observer$"):
        assembly.execute(scn, observer=lambda r: None, rows_to=RowFile(tmp_path / "x.npy"))
    with pytest.raises(ConfigError, match=r"^--rows: got 'x.csv'; allowed: a file name ending"):
        RowFile("x.csv")
