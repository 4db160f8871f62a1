"""A solver's checkpoint (``ExplicitSolver.state()``) as a file, without pickling.

Arrays go into an uncompressed .npz as they are (bit-exact); the other entries (floats,
ints, strings, None, tuples and dicts of them and of arrays) into a JSON document stored in
the same file, with Python's shortest round-trip float repr, so that ``load_state`` gives the
solver back a state its continued run reproduces bit for bit.
"""
from __future__ import annotations

import json

import numpy as np

from mca.errors import InputError

FORMAT = 1


def _split(value, arrays: dict, path: str):
    if isinstance(value, np.ndarray):
        arrays[path] = value
        return {"__array__": path}
    if isinstance(value, dict):
        return {"__dict__": {str(k): _split(v, arrays, f"{path}.{k}") for k, v in value.items()}}
    if isinstance(value, (tuple, list)):
        return {"__tuple__": [_split(v, arrays, f"{path}[{i}]") for i, v in enumerate(value)]}
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise InputError(f"save_state: entry {path!r} of type {type(value).__name__} cannot be stored")


def _join(value, arrays):
    if isinstance(value, dict):
        if "__array__" in value:
            return arrays[value["__array__"]]
        if "__dict__" in value:
            return {k: _join(v, arrays) for k, v in value["__dict__"].items()}
        if "__tuple__" in value:
            return tuple(_join(v, arrays) for v in value["__tuple__"])
    return value


def save_state(solver, path) -> None:
    """Write ``solver.state()`` to ``path`` (.npz)."""
    arrays: dict = {}
    meta = {k: _split(v, arrays, k) for k, v in solver.state().items()}
    with open(path, "wb") as fh:
        np.savez(fh, __meta__=np.str_(json.dumps({"format": FORMAT, "state": meta})), **arrays)


def load_state(solver, path) -> None:
    """Restore the state written by :func:`save_state` (InputError naming the file when it
    is not one)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as err:
        raise InputError(f"solver state file {str(path)!r}: cannot be read as .npz ({err})") from None
    if "__meta__" not in arrays:
        raise InputError(f"solver state file {str(path)!r}: key '__meta__' missing (not a solver state)")
    meta = json.loads(str(arrays.pop("__meta__")))
    if meta.get("format") != FORMAT:
        raise InputError(f"solver state file {str(path)!r}: format {meta.get('format')!r}, this "
                         f"code reads {FORMAT}")
    solver.set_state({k: _join(v, arrays) for k, v in meta["state"].items()})
