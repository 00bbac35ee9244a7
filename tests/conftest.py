"""Shared helpers for the suite."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest


class LoadStep:
    """0 N at t = 0 (so the run starts balanced at no load), then ``force`` from ``t0``."""

    def __init__(self, force: float, t0: float = 1e-12) -> None:
        self.force, self.t0 = force, t0

    def __call__(self, t: float) -> float:
        return self.force if t >= self.t0 else 0.0


def upward_crossing_period(t: np.ndarray, y: np.ndarray) -> float:
    """Mean period between upward zero crossings of y - mean(y) (linear interpolation)."""
    z = y - y.mean()
    i = np.nonzero((z[:-1] < 0.0) & (z[1:] >= 0.0))[0]
    tc = t[i] - z[i] * (t[i + 1] - t[i]) / (z[i + 1] - z[i])
    return float(np.mean(np.diff(tc)))


class CliRun:
    """What an in-process ``ddh-twin`` call returned: its exit code and what it printed."""

    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def run_cli(*args: str) -> CliRun:
    """``ddh-twin ARGS`` in this process (as the entry point calls ``twin.cli.main``): a second
    faster than a subprocess, and an uncaught exception fails the test with its traceback.
    The entry point itself is exercised by the subprocess tests."""
    import contextlib
    import io

    from twin.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(list(args))
        except SystemExit as exc:                  # argparse's own exits
            rc = int(exc.code or 0)
    return CliRun(rc, out.getvalue(), err.getvalue())


@pytest.fixture(scope="session")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The FMU of open-loop-step in full fidelity, built once for the FMU tests
    (tests/interfaces: fmpy, libcosim, the C master)."""
    out = tmp_path_factory.mktemp("fmu") / "ddh.fmu"
    r = run_cli("export-fmu", "open-loop-step", str(out), "--set", "fidelity=full")
    assert r.returncode == 0, r.stderr
    return out


def read_component(path: Path, entity: str, component: str = "Scalars:scalars"
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], values) of one entity's temporal component on the sim_time timeline of a
    recording (.rrd), read back with rerun's own reader."""
    import pyarrow as pa
    import pyarrow.compute as pc
    from rerun.chunk import RrdReader

    stream = RrdReader(str(path)).stream().filter(content="/" + entity, is_static=False,
                                                  components=component)
    ts, vs = [], []
    for ch in stream:
        rb = ch.to_record_batch()
        if "sim_time" not in rb.schema.names or component not in rb.schema.names:
            continue
        t = rb.column("sim_time").cast(pa.int64()).to_numpy(zero_copy_only=False) * 1e-9
        vals = rb.column(component)
        lens = pc.list_value_length(vals).to_numpy(zero_copy_only=False)
        items = pc.list_flatten(vals)
        inner = 1
        while pa.types.is_fixed_size_list(items.type):
            inner *= items.type.list_size
            items = items.flatten()
        k = int(lens.max())
        arr = items.to_numpy(zero_copy_only=False)
        shape = (len(lens),) + ((k,) if k > 1 else ()) + ((inner,) if inner > 1 else ())
        ts.append(t)
        vs.append(arr.reshape(shape))
    t = np.concatenate(ts)
    v = np.concatenate(vs)
    order = np.argsort(t, kind="stable")
    return t[order], v[order]
