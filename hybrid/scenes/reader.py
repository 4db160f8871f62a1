"""Reading a scene's TOML tables into checked values: every error names the scene file,
the key (a dotted path such as ``bodies[1].shape.radius``) and the reason.

A :class:`Table` wraps one TOML table. Each ``take`` of a key marks it as used; ``close()``
refuses any key that was not taken, naming the closest valid key (difflib). Scenes are data
only: values are numbers, strings, booleans, arrays and tables, nothing is evaluated.
"""
from __future__ import annotations

import difflib
import math

from mca.errors import InputError


class SceneError(InputError):
    """A scene that cannot be run as written (CLI exit 2)."""

    def __init__(self, source: str, key: str, reason: str):
        self.source, self.key, self.reason = source, key, reason
        super().__init__(f"{source}: {key}: {reason}" if key else f"{source}: {reason}")


_MISSING = object()


def _type_name(value) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(value), type(value).__name__)


class Table:
    """One TOML table being read: ``take`` keys, then ``close`` to refuse the rest."""

    def __init__(self, data, source: str, path: str = ""):
        if not isinstance(data, dict):
            raise SceneError(source, path or "(top level)", f"expected a table, got {_type_name(data)}")
        self.data, self.source, self.path = data, source, path
        self._taken: set = set()
        self._valid: set = set()

    def key(self, name: str) -> str:
        """The dotted path of ``name`` inside this table."""
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, reason: str) -> SceneError:
        return SceneError(self.source, self.key(name) if name else self.path, reason)

    def has(self, name: str) -> bool:
        self._valid.add(name)
        return name in self.data

    def raw(self, name: str, default=_MISSING):
        """The value as written (marked as used); ``default`` when absent, else an error."""
        self._valid.add(name)
        if name in self.data:
            self._taken.add(name)
            return self.data[name]
        if default is _MISSING:
            raise self.error(name, "required value missing")
        return default

    def number(self, name: str, default=_MISSING, *, lo=None, hi=None, lo_open=False,
               hi_open=False, unit: str = "") -> float | None:
        """A finite number within [lo, hi] (open ends when asked); ints are accepted."""
        value = self.raw(name, default)
        if value is None:
            return None
        return check_number(self, name, value, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open,
                            unit=unit)

    def integer(self, name: str, default=_MISSING, *, lo=None, hi=None) -> int | None:
        value = self.raw(name, default)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected an integer, got {_type_name(value)} {value!r}")
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise self.error(name, f"must be in [{lo}, {hi if hi is not None else '∞'}], got {value}")
        return value

    def string(self, name: str, default=_MISSING, *, choices=None) -> str | None:
        value = self.raw(name, default)
        if value is None:
            return None
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {_type_name(value)} {value!r}")
        if choices is not None and value not in choices:
            close = difflib.get_close_matches(value, list(choices), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise self.error(name, f"{value!r} is not one of {', '.join(map(repr, choices))}{hint}")
        return value

    def boolean(self, name: str, default=_MISSING) -> bool | None:
        value = self.raw(name, default)
        if value is None:
            return None
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {_type_name(value)} {value!r}")
        return value

    def vector(self, name: str, default=_MISSING, *, size: int = 3, unit: str = "",
               lo=None) -> tuple | None:
        value = self.raw(name, default)
        if value is None:
            return None
        if not isinstance(value, (list, tuple)) or len(value) != size:
            raise self.error(name, f"expected an array of {size} numbers, got {value!r}")
        return tuple(check_number(self, f"{name}[{i}]", v, lo=lo, unit=unit) for i, v in enumerate(value))

    def table(self, name: str, default=_MISSING) -> "Table | None":
        value = self.raw(name, default)
        if value is None:
            return None
        return Table(value, self.source, self.key(name))

    def tables(self, name: str) -> list:
        """An array of tables (``[[name]]``), possibly empty."""
        value = self.raw(name, [])
        if isinstance(value, dict):       # a single [name] table is accepted as one entry
            value = [value]
        if not isinstance(value, list):
            raise self.error(name, f"expected an array of tables ([[{name}]]), got {_type_name(value)}")
        return [Table(v, self.source, f"{self.key(name)}[{i}]") for i, v in enumerate(value)]

    def close(self) -> None:
        """Refuse every key that was not read, naming the closest valid key."""
        for name in self.data:
            if name in self._taken:
                continue
            close = difflib.get_close_matches(name, sorted(self._valid), n=1, cutoff=0.5)
            hint = f"; did you mean {close[0]!r}?" if close else (
                f"; valid keys here: {', '.join(sorted(self._valid))}" if self._valid else "")
            raise self.error(name, f"unknown key{hint}")


def check_number(table: Table, name: str, value, *, lo=None, hi=None, lo_open=False,
                 hi_open=False, unit: str = "") -> float:
    """``value`` as a float, or a SceneError naming ``table.key(name)`` and the range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise table.error(name, f"expected a number{f' in {unit}' if unit else ''}, got "
                                f"{_type_name(value)} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise table.error(name, f"must be finite, got {value}")
    bad_lo = lo is not None and (value <= lo if lo_open else value < lo)
    bad_hi = hi is not None and (value >= hi if hi_open else value > hi)
    if bad_lo or bad_hi:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        rng = f"{left}{lo if lo is not None else '−∞'}, {hi if hi is not None else '∞'}{right}"
        raise table.error(name, f"must be in {rng}{f' {unit}' if unit else ''}, got {value:g}")
    return value
