"""A run's rows written to a file block by block as the run goes (``ddh-twin run --rows
FILE.npy``; ``simulate(rows_to=RowFile(...))``), so a long run at a fine row rate holds none of
them: a NumPy ``.npy`` file of one record per row with a float64 field per channel (the
result's names: ``t``, ``x``, ``p_a``, ... in SI units), readable without the twin::

    rows = numpy.load("run.npy", mmap_mode="r")     # rows["t"], rows["p_a"], ...

The header is written first with room for every row the run can have and rewritten at
:meth:`RowFile.close` with the rows written (a diverged run's file holds the rows up to the
divergence, and says so by its length).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from twin.core.errors import ConfigError

_MAGIC = b"\x93NUMPY\x01\x00"       # format 1.0: a 2-byte header length


def check_path(path: str | Path) -> Path:
    """A row file's path, or a ConfigError when it is not a .npy file's."""
    if Path(path).suffix != ".npy":
        raise ConfigError(f"--rows: got {str(path)!r}; allowed: a file name ending in .npy")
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
        self.dtype = np.dtype([(n, "<f8") for n in self.names])
        self.size = len(self._header(self.n_max, 0))
        self.file.write(self._header(self.n_max, self.size))
        self.rows = 0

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
        self.file.write(np.ascontiguousarray(rows, dtype="<f8").tobytes())
        self.rows += len(rows)

    def close(self) -> None:
        """The header rewritten with the rows written; the file closed."""
        if self.file is None or self.file.closed:
            return
        self.file.seek(0)
        self.file.write(self._header(self.rows, self.size))
        self.file.close()

    def __enter__(self) -> RowFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
