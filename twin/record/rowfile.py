"""A run's rows written to a file block by block as the run goes (``ddh-twin run --rows
FILE.parquet`` or ``FILE.npy``; ``simulate(rows_to=RowFile(...))``), so a long run at a fine row
rate holds none of them: a float64 column per channel (the result's names: ``t``, ``x``,
``p_a``, ... in SI units), readable without the twin::

    rows = pyarrow.parquet.read_table("run.parquet")     # or pandas.read_parquet, polars, ...
    rows = numpy.load("run.npy", mmap_mode="r")          # rows["t"], rows["p_a"], ...

Parquet: row groups of PARQUET_ROW_GROUP rows, written as they fill (so at most one group is
held). NumPy: one record per row; the header is written first with room for every row the run
can have and rewritten at :meth:`RowFile.close` with the rows written. Either way a diverged
run's file holds the rows up to the divergence.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from twin.core.errors import ConfigError

_MAGIC = b"\x93NUMPY\x01\x00"       # format 1.0: a 2-byte header length


#: The rows of a Parquet row group (about 30 MB of a run's ~60 channels).
PARQUET_ROW_GROUP = 65_536


def check_path(path: str | Path) -> Path:
    """A row file's path, or a ConfigError when it is not a .parquet or .npy file's."""
    if Path(path).suffix not in (".parquet", ".npy"):
        raise ConfigError(f"--rows: got {str(path)!r}; allowed: a file name ending in "
                          ".parquet or .npy")
    return Path(path)


class RowFile:
    """Rows written to ``path`` in order: the runner calls :meth:`open` with the result's
    names and the most rows the run can have, :meth:`write` after every block, and
    :meth:`close` at the end (also of a diverged run)."""

    def __init__(self, path: str | Path) -> None:
        self.path = check_path(path)
        self.file: Any = None
        self.names: tuple[str, ...] = ()
        self.n_max = self.rows = self.size = 0

    def open(self, names: tuple[str, ...], n_rows: int) -> None:
        """Rows of ``names`` (a float64 field each), at most ``n_rows`` of them."""
        try:
            self.file = open(self.path, "wb")
        except OSError as err:
            raise ConfigError(f"--rows: cannot write {str(self.path)!r} ({err.strerror}); "
                              "allowed: a writable file path") from None
        self.names, self.n_max = tuple(names), int(n_rows)
        self.rows = 0
        if self.path.suffix == ".parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq
            self.schema = pa.schema([(n, pa.float64()) for n in self.names])
            self.file.close()
            self.file = pq.ParquetWriter(str(self.path), self.schema)
            self.pending: list[np.ndarray] = []
            return
        self.dtype = np.dtype([(n, "<f8") for n in self.names])
        self.size = len(self._header(self.n_max, 0))
        self.file.write(self._header(self.n_max, self.size))

    def _header(self, n: int, size: int) -> bytes:
        """The .npy header of n rows, padded with spaces to ``size`` bytes (0: to the next
        multiple of 64, as numpy writes it)."""
        text = repr({"descr": self.dtype.descr, "fortran_order": False, "shape": (n,)})
        body = text.encode("latin1")
        total = len(_MAGIC) + 2 + len(body) + 1
        if size == 0:
            size = -(-total // 64) * 64
        body += b" " * (size - total) + b"\n"
        return _MAGIC + (len(body)).to_bytes(2, "little") + body

    def write(self, rows: np.ndarray) -> None:
        """The next rows, shape (k, len(names)), float64."""
        if rows.shape[1] != len(self.names):
            raise ValueError(f"rows of {rows.shape[1]} values for {len(self.names)} names")
        if self.rows + len(rows) > self.n_max:
            raise ValueError(f"more than the {self.n_max} rows the file was opened for")
        self.rows += len(rows)
        if self.path.suffix == ".parquet":
            self.pending.append(np.array(rows, dtype=float))       # a copy: the buffer is reused
            if sum(len(p) for p in self.pending) >= PARQUET_ROW_GROUP:
                self._flush()
            return
        self.file.write(np.ascontiguousarray(rows, dtype="<f8").tobytes())

    def _flush(self) -> None:
        """The pending rows as one Parquet row group."""
        import pyarrow as pa
        if self.pending:
            block = np.concatenate(self.pending)
            self.pending = []
            self.file.write_table(pa.Table.from_arrays(
                [pa.array(block[:, j]) for j in range(block.shape[1])], schema=self.schema))

    def close(self) -> None:
        """The rows still pending written (Parquet) or the header rewritten with the rows
        written (NumPy); the file closed."""
        if self.file is None or getattr(self.file, "closed", False):
            return
        if self.path.suffix == ".parquet":
            self._flush()
            self.file.close()
            self.file = None
            return
        self.file.seek(0)
        self.file.write(self._header(self.rows, self.size))
        self.file.close()

    def __enter__(self) -> RowFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
