"""The results folder of a run and crash-safe writes into it.

A results folder is never overwritten: :func:`results_folder` claims a new (or empty)
folder, numbering it when the name is taken. Every file is written by :func:`atomic_write`:
to a hidden temporary name in the same folder first, then renamed in one step, so a run
that is interrupted (Ctrl-C, a crash, a full disk) leaves either the complete file or no
file of that name — never a truncated file that looks like a result.
"""
from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import Callable

from mca.errors import InputError

MAX_NUMBERED = 10_000   # numbered candidates tried before giving up


def results_folder(path, *, numbered: bool = True) -> Path:
    """Create and return the results folder for ``path``.

    A missing or empty folder ``path`` is used as is. If ``path`` exists and is not an empty
    folder: with ``numbered`` the first free (missing or empty) of ``path-1``, ``path-2``, …
    is created and returned; without, InputError naming ``path``. Claiming uses ``mkdir``,
    so two runs started at once do not share a folder.
    """
    base = Path(path)
    if base.name in ("", ".", ".."):   # "." or "..": number the folder's own name
        base = base.resolve()
    numbered_names = (base.with_name(f"{base.name}-{k}") for k in range(1, MAX_NUMBERED + 1))
    for candidate in itertools.chain([base], numbered_names):
        if _claim(candidate):
            return candidate
        if not numbered:
            raise InputError(f"{base}: the results folder exists and is not empty; refusing "
                             f"to overwrite it (choose another output folder)")
    raise InputError(f"{base}: {MAX_NUMBERED} numbered results folders exist already")


def _claim(folder: Path) -> bool:
    """Create ``folder`` (True), or accept it if it is an existing empty folder (True)."""
    try:
        folder.mkdir(parents=True)
        return True
    except FileExistsError:
        return folder.is_dir() and not any(folder.iterdir())
    except OSError as err:
        raise InputError(f"{folder}: cannot create the results folder ({err.strerror})") from err


def atomic_write(path, write_fn: Callable[[Path], object], *, overwrite: bool = False) -> Path:
    """Write ``path`` through ``write_fn(tmp_path)`` and rename it into place; return ``path``.

    ``write_fn`` must create the file it is given. The temporary name is hidden (leading dot)
    and keeps the suffix, so writers that pick the format from it (meshio, matplotlib) work.
    The file is flushed to disk before the rename. Without ``overwrite`` an existing
    ``path`` is refused (InputError naming it), also when it appears during the write (the
    final step is a hard link, which fails if the name exists); with ``overwrite`` it is
    replaced in one step (``os.replace``). On any failure or interrupt the temporary file is
    removed and the exception propagates.
    """
    path = Path(path)
    if not overwrite and path.exists():
        raise InputError(f"{path}: exists already; refusing to overwrite a result")
    tmp = path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")
    try:
        write_fn(tmp)
        if not tmp.is_file():
            raise RuntimeError(f"{path}: the writer returned without creating the file")
        _fsync(tmp)
        if overwrite:
            os.replace(tmp, path)
        else:
            _rename_no_overwrite(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _fsync(path: Path) -> None:
    with open(path, "rb") as f:
        os.fsync(f.fileno())


def _rename_no_overwrite(tmp: Path, path: Path) -> None:
    """Give ``tmp`` the name ``path`` unless ``path`` exists (InputError)."""
    try:
        os.link(tmp, path)
    except FileExistsError as err:
        raise InputError(f"{path}: exists already; refusing to overwrite a result") from err
    except OSError:
        # file systems without hard links: check, then rename (not race-free)
        if path.exists():
            raise InputError(f"{path}: exists already; refusing to overwrite a result")
        os.replace(tmp, path)
