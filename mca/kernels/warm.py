"""One line on stderr when a run is about to compile its kernels (the cold start).

numba compiles a step for each kernel configuration (the compiled effect set) on its first
use and keeps it in the disk cache (``NUMBA_CACHE_DIR``, else ``__pycache__``; stamped with
the package fingerprint, kernelcache). A run whose configuration was never completed with
this source on this machine says so before its first step — what is compiled and about how
long it takes — and after it how long it took; the next run of the same configuration loads
the cache and says nothing. Whether a configuration was compiled is recorded as a marker
file next to numba's cache (removing the cache removes the markers). The time reported is
numba's own compile time inside the block (its "numba:compile" events), not the steps run.
"""
from __future__ import annotations

import hashlib
import os
import sys

import kernelcache

#: what a cold step compile typically costs (s, measured on a 2-core machine: 20-60 s)
TYPICAL_S = "20-60"


def _marker(tag: str, config) -> str:
    from numba.core import config as nb_config
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    base = nb_config.CACHE_DIR or os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                               "__pycache__")
    key = hashlib.sha1(repr((tag, config)).encode()).hexdigest()[:16]
    return os.path.join(base, "compiled", f"{kernelcache.fingerprint(root)[:16]}-{key}")


class ColdStart:
    """``with ColdStart("MCA step", config, describe):`` around the first use of a
    configuration's kernels: the notice before (when not compiled yet), the time after, and
    the marker once it succeeded. Quiet when the marker exists."""

    def __init__(self, what: str, config, describe: str = "", stream=None):
        self.what = what
        self.path = _marker(what, config)
        self.describe = describe
        self.stream = stream if stream is not None else sys.stderr
        self.cold = not os.path.exists(self.path)

    def __enter__(self):
        if self.cold:
            detail = f" ({self.describe})" if self.describe else ""
            print(f"compiling the {self.what} for this configuration{detail}: first run with "
                  f"this source on this machine, about {TYPICAL_S} s; later runs load it from "
                  f"the cache", file=self.stream, flush=True)
        from numba.core import event
        self._timer = event.install_timer("numba:compile", self._add)
        self.compile_s = 0.0
        self._timer.__enter__()
        return self

    def _add(self, seconds: float) -> None:
        self.compile_s += seconds

    def __exit__(self, exc_type, exc, tb):
        self._timer.__exit__(exc_type, exc, tb)
        if self.cold and exc_type is None:
            print(f"compiled the {self.what} in {self.compile_s:.1f} s",
                  file=self.stream, flush=True)
            try:
                os.makedirs(os.path.dirname(self.path), exist_ok=True)
                with open(self.path, "w") as f:
                    f.write(f"{self.what}\n")
            except OSError:
                pass              # a read-only cache: the notice repeats, nothing else
        return False


class CompileTally:
    """``with CompileTally() as tally:`` around a whole command: numba's compile time inside
    it (outermost "numba:compile" events, so nested compiles count once) and how many
    functions were compiled. On exit, if that time reaches ``threshold`` s, one line on
    ``stream`` says how much of the command was compilation and that later runs of the same
    configuration load it from the cache — the kernels the ``ColdStart`` notices do not name
    (lattice, contact search, sorting) included."""

    def __init__(self, threshold: float = 1.0, stream=None, what: str = "this command"):
        self.threshold = float(threshold)
        self.stream = stream if stream is not None else sys.stderr
        self.what = what
        self.compile_s = 0.0
        self.functions = 0

    def _add(self, seconds: float) -> None:
        self.compile_s += seconds

    def __enter__(self):
        import time

        from numba.core import event

        tally = self

        class _Count(event.Listener):
            def on_start(self, ev):
                pass

            def on_end(self, ev):
                tally.functions += 1

        self._count = _Count()
        event.register("numba:compile", self._count)
        self._timer = event.install_timer("numba:compile", self._add)
        self._timer.__enter__()
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, exc_type, exc, tb):
        import time

        from numba.core import event

        self._timer.__exit__(exc_type, exc, tb)
        event.unregister("numba:compile", self._count)
        wall = time.perf_counter() - self._t0
        if self.compile_s >= self.threshold:
            print(f"numba compiled {self.functions} functions in {self.compile_s:.1f} s of "
                  f"{self.what}'s {wall:.1f} s (first run of this configuration with this "
                  "source on this machine; later runs load them from the cache)",
                  file=self.stream, flush=True)
        return False
