"""Memory figures of the benchmarks: bytes held per automaton / per dof, the machine's copy
bandwidth, and how close a step comes to the bandwidth limit.

The bandwidth is measured, not assumed: ``numpy.copyto`` between two 256 MiB arrays (beyond
any cache), read + write bytes over the wall time, median of 5. A step that streams B bytes
per automaton (or dof) at R automaton-steps/s moves R·B bytes/s; ``bandwidth_fraction`` is
R·B / bandwidth, with B the *minimal* traffic of the step — every array the step reads once
per step, those it also writes twice (an estimate from below of what the step moves: the
real traffic adds re-reads of neighbours that miss the cache).
"""
from __future__ import annotations

import time

import numpy as np


def copy_bandwidth(bytes_each: int = 256 * 2**20, repeat: int = 5) -> float:
    """Measured copy bandwidth (bytes/s, read + write), median of ``repeat`` copies."""
    a = np.ones(bytes_each // 8)
    b = np.empty_like(a)
    np.copyto(b, a)                     # touch both (page faults out of the timing)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        np.copyto(b, a)
        times.append(time.perf_counter() - t)
    return 2.0 * a.nbytes / float(np.median(times))


def held_bytes(obj, depth: int = 2, seen=None) -> int:
    """Bytes of the numpy arrays an object holds (its attributes, and lists, tuples and dicts
    of them, ``depth`` levels down), each array (or base buffer) once."""
    seen = set() if seen is None else seen
    total = 0

    def visit(x, level):
        nonlocal total
        if isinstance(x, np.ndarray):
            base = x if x.base is None else x.base
            if isinstance(base, np.ndarray) and id(base) not in seen:
                seen.add(id(base))
                total += base.nbytes
            return
        if level <= 0:
            return
        if isinstance(x, (list, tuple)):
            for y in x:
                visit(y, level - 1)
        elif isinstance(x, dict):
            for y in x.values():
                visit(y, level - 1)
        elif hasattr(x, "__dict__") and not isinstance(x, type):
            for y in vars(x).values():
                visit(y, level - 1)

    visit(obj, depth)
    return total


def _status(key: str) -> int:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def peak_rss_bytes() -> int:
    """The process's peak resident set (VmHWM, bytes; 0 where /proc is not available)."""
    return _status("VmHWM")


def rss_bytes() -> int:
    """The process's resident set now (VmRSS, bytes): the baseline (interpreter, libraries)
    to subtract from the peak for what a model holds."""
    return _status("VmRSS")


def streamed_bytes(read_write, read_only) -> int:
    """The minimal traffic of one step (bytes): arrays read and written count twice, arrays
    only read once."""
    return int(sum(2 * a.nbytes for a in read_write) + sum(a.nbytes for a in read_only))
