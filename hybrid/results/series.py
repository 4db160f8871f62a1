"""Time series of a run: CSV files with SI units in the header, and the in-run recorder buffer.

File format: one header line of ``name_unit`` fields, e.g. ``t_s,friction_force_N``, then
one line per sample, comma-separated, every value with 17 significant digits (floats
round-trip exactly). A name is letters, digits and underscores starting with a letter; a
unit is an SI expression without prefixes: symbols ``1 s m kg N Pa J W Hz rad K A V C mol``
with an optional integer power, joined by ``.`` (product) or ``/`` (quotient), e.g. ``m/s``,
``m/s2``, ``N.m``, ``J/m3``, ``1`` (dimensionless). Since units hold no underscore, a
header field splits at its last underscore.
"""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from mca.errors import InputError
from hybrid.results.folder import atomic_write

_SYMBOL = r"(?:1|s|m|kg|N|Pa|J|W|Hz|rad|K|A|V|C|mol)(?:-?[0-9])?"
_UNIT = re.compile(rf"{_SYMBOL}(?:[./]{_SYMBOL})*")
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def _check_column(name, unit, where: str) -> tuple[str, str]:
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise InputError(f"{where}: column name {name!r} must be letters, digits and "
                         f"underscores, starting with a letter")
    if not isinstance(unit, str) or not _UNIT.fullmatch(unit):
        raise InputError(f"{where}: unit {unit!r} of column {name!r} is not an SI unit "
                         f"expression such as 's', 'N', 'm/s', 'J/m3' or '1'")
    return name, unit


def _check_names(pairs, where: str) -> tuple:
    pairs = tuple(_check_column(name, unit, where) for name, unit in pairs)
    if not pairs:
        raise InputError(f"{where}: needs at least one column")
    names = [name for name, _ in pairs]
    duplicate = sorted({n for n in names if names.count(n) > 1})
    if duplicate:
        raise InputError(f"{where}: duplicate column name(s) {duplicate}")
    return pairs


def write_series(path, columns) -> Path:
    """Write ``columns``, a list of ``(name, unit, array (m,))``, as CSV at ``path``.

    The header is ``name_unit`` per column; every array must have the same length m (m = 0
    writes the header only). Refuses to overwrite (InputError); written atomically.
    """
    columns = list(columns)
    if any(len(c) != 3 for c in columns):
        raise InputError(f"{path}: columns must be (name, unit, array) triples")
    pairs = _check_names([(c[0], c[1]) for c in columns], str(path))
    arrays = [np.asarray(c[2], dtype=np.float64) for c in columns]
    lengths = {a.shape for a in arrays}
    if any(a.ndim != 1 for a in arrays) or len(lengths) != 1:
        raise InputError(f"{path}: every column must be a 1-D array of the same length, "
                         f"got shapes {[a.shape for a in arrays]}")
    header = ",".join(f"{name}_{unit}" for name, unit in pairs)
    table = np.column_stack(arrays)

    def write(tmp: Path) -> None:
        with open(tmp, "w") as f:
            f.write(header + "\n")
            np.savetxt(f, table, fmt="%.17g", delimiter=",")

    return atomic_write(path, write)


def read_header(path) -> list[tuple[str, str]]:
    """The ``(name, unit)`` of every column of the series file ``path``."""
    with open(path) as f:
        fields = f.readline().strip().split(",")
    pairs = [tuple(field.rsplit("_", 1)) for field in fields]
    if any(len(p) != 2 for p in pairs):
        raise InputError(f"{path}: header fields must be name_unit, got {fields}")
    return list(_check_names(pairs, str(path)))


def read_series(path) -> dict[str, np.ndarray]:
    """Read a series file: ``{name: array (m,)}`` in file order (units: :func:`read_header`)."""
    pairs = read_header(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)   # header-only file: "no data"
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=np.float64)
    if table.size == 0:
        table = np.empty((0, len(pairs)))
    if table.shape[1] != len(pairs):
        raise InputError(f"{path}: {table.shape[1]} values per line for {len(pairs)} columns")
    return {name: table[:, j].copy() for j, (name, _) in enumerate(pairs)}


class SeriesBuffer:
    """Rows of a recorder, appended during a run; storage grows by ``capacity`` rows at once.

    Args:
        columns: list of ``(name, unit)`` (see the module for the rules), e.g.
            ``[("t", "s"), ("friction_force", "N")]``.
        capacity: rows allocated at start and added each time the buffer is full.
    """

    def __init__(self, columns, capacity: int = 1024):
        self.columns = _check_names(columns, "SeriesBuffer columns")
        if int(capacity) != capacity or capacity < 1:
            raise InputError(f"capacity: must be an integer ≥ 1, got {capacity!r}")
        self.capacity = int(capacity)
        self._data = np.empty((self.capacity, len(self.columns)))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def append(self, row) -> None:
        """Append one sample ``row (k,)``, one value per column in column order (SI)."""
        row = np.asarray(row, dtype=np.float64)
        if row.shape != (len(self.columns),):
            raise InputError(f"row: expected {len(self.columns)} values "
                             f"{[n for n, _ in self.columns]}, got shape {row.shape}")
        if self._n == len(self._data):
            grown = np.empty((len(self._data) + self.capacity, len(self.columns)))
            grown[: self._n] = self._data
            self._data = grown
        self._data[self._n] = row
        self._n += 1

    def as_arrays(self) -> dict[str, np.ndarray]:
        """``{name: array (len,)}`` copies of the rows appended so far."""
        return {name: self._data[: self._n, j].copy() for j, (name, _) in enumerate(self.columns)}

    def write(self, path) -> Path:
        """Write the rows so far with :func:`write_series`."""
        arrays = self.as_arrays()
        return write_series(path, [(name, unit, arrays[name]) for name, unit in self.columns])

    def state(self) -> dict[str, np.ndarray]:
        """The buffer as numpy arrays only (``np.savez`` without pickle) for a checkpoint."""
        return {"names": np.array([n for n, _ in self.columns]),
                "units": np.array([u for _, u in self.columns]),
                "capacity": np.array(self.capacity),
                "rows": self._data[: self._n].copy()}

    @classmethod
    def from_state(cls, state) -> "SeriesBuffer":
        """The buffer saved by :meth:`state`, bit for bit."""
        missing = {"names", "units", "capacity", "rows"} - set(state)
        if missing:
            raise InputError(f"SeriesBuffer state: missing {sorted(missing)}")
        buf = cls(list(zip(state["names"].tolist(), state["units"].tolist())),
                  int(state["capacity"]))
        rows = np.asarray(state["rows"], dtype=np.float64)
        if rows.ndim != 2 or rows.shape[1] != len(buf.columns):
            raise InputError(f"SeriesBuffer state: rows of shape {rows.shape} for "
                             f"{len(buf.columns)} columns")
        chunks = max(1, -(-len(rows) // buf.capacity))
        buf._data = np.empty((chunks * buf.capacity, len(buf.columns)))
        buf._data[: len(rows)] = rows
        buf._n = len(rows)
        return buf
