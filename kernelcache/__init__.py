"""numba's on-disk cache, invalidated by any change in the package that owns a kernel.

numba stamps a cached function with its own file's modification time and size only
(numba/core/caching.py, ``_SourceFileBackedLocatorMixin.get_source_stamp``): a kernel that
reads a constant of another module, or calls a jitted function defined elsewhere (whose
machine code is linked into the caller's cache entry), is loaded stale after that other
file changed — silently wrong results (seen: a multi-body step blowing up at step 0 with a
cache built when ``mca/kernels/kinds.py`` had another pair-table width).

``install(root)`` puts a locator in front of numba's own for every function whose source
file lies under ``root``: same cache directory as numba would use (``NUMBA_CACHE_DIR`` or
``__pycache__``), but the source stamp is a SHA-1 of the contents of every ``*.py`` file
under ``root``. Any edit in the package re-compiles its kernels once; an unchanged checkout
(or another process) loads them. mca and fem each install their own package root.
"""
from __future__ import annotations

import hashlib
import os

_ROOTS: dict[str, str] = {}          # package root -> fingerprint (computed once per process)


def fingerprint(root: str) -> str:
    """SHA-1 of the relative paths and contents of every ``*.py`` file under ``root``."""
    root = os.path.abspath(root)
    if root not in _ROOTS:
        h = hashlib.sha1()
        for folder, dirs, files in os.walk(root):
            dirs[:] = sorted(d for d in dirs if d != "__pycache__")
            for name in sorted(files):
                if name.endswith(".py"):
                    path = os.path.join(folder, name)
                    h.update(os.path.relpath(path, root).encode())
                    with open(path, "rb") as f:
                        h.update(f.read())
        _ROOTS[root] = h.hexdigest()
    return _ROOTS[root]


def _owner(py_file: str) -> str | None:
    path = os.path.abspath(py_file)
    for root in _ROOTS:
        if path.startswith(root + os.sep):
            return root
    return None


def _locator_class():
    from numba.core import caching

    class PackageStampLocator(caching._CacheLocator):
        """numba's locator for the function (directory, disambiguator), stamped with the
        fingerprint of the package that owns its file."""

        def __init__(self, base, stamp):
            self._base = base
            self._stamp = stamp

        def ensure_cache_path(self):
            self._base.ensure_cache_path()

        def get_cache_path(self):
            return self._base.get_cache_path()

        def get_source_stamp(self):
            return ("package", self._stamp)

        def get_disambiguator(self):
            return self._base.get_disambiguator()

        @classmethod
        def from_function(cls, py_func, py_file):
            root = _owner(py_file)
            if root is None:
                return None
            for other in caching.CacheImpl._locator_classes:
                if getattr(other, "project_package_stamp", False):
                    continue
                base = other.from_function(py_func, py_file)
                if base is not None:
                    return cls(base, fingerprint(root))
            return None

    PackageStampLocator.project_package_stamp = True
    return PackageStampLocator


def install(root: str) -> None:
    """Stamp the cached kernels of every file under ``root`` with the package fingerprint
    (idempotent; call before the package's kernels are decorated)."""
    from numba.core import caching

    fingerprint(root)
    classes = caching.CacheImpl._locator_classes
    if not any(getattr(c, "project_package_stamp", False) for c in classes):
        classes.insert(0, _locator_class())
