"""Oversized requests are refused before anything large is allocated (exit 2, naming the
memory they would need and what the process has), instead of a numpy ArrayMemoryError
traceback after allocation started (issue: `lab uniaxial-stress --size 3000` died asking for
42.5 TiB, `bench mca --automata 1000000000` for 15.1 GiB).

Each command runs in a subprocess whose address space is limited (RLIMIT_AS): a command that
started building would fail with MemoryError (exit 1) instead of the refusal.
"""
import resource
import subprocess
import sys
import time
import tracemalloc

import pytest

from mca import limits

AS_LIMIT = 2 * 2**30     # bytes of address space for the refused commands


def _limited():
    resource.setrlimit(resource.RLIMIT_AS, (AS_LIMIT, AS_LIMIT))


@pytest.mark.parametrize("argv, knob", [
    (["lab", "uniaxial-stress", "--size", "3000"], "--size"),
    (["lab", "impact", "--speed", "2000", "--size", "3000"], "--size"),
    (["bench", "mca", "--automata", "1000000000"], "--automata"),
    (["modal", "--mesh-size", "1e-4"], "--mesh-size"),
])
def test_oversized_request_refused_within_a_second(argv, knob):
    start = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "hybrid.cli", *argv], capture_output=True,
                       text=True, timeout=60, preexec_fn=_limited)
    wall = time.perf_counter() - start               # measured 0.3 s (machine shared)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr
    assert knob in p.stderr and "would need about" in p.stderr
    assert "TiB" in p.stderr.split("would need about")[1].split("of memory")[0]
    assert "address-space limit" in p.stderr          # what this process may still map
    assert wall < 1.0


def test_system_refuses_bodies_too_large_for_memory():
    """mca.System itself refuses before filling (any builder: scenes, lab, bench)."""
    from mca.errors import InputError
    from mca.materials import STEEL
    from mca.system import Body, System
    start = time.perf_counter()
    with pytest.raises(InputError, match=r"1e\+12 automata would need about .* of memory"):
        System([Body("huge", ((0, 0, 0), (10.0, 10.0, 10.0)), STEEL, "sc", 1e-3)])
    assert time.perf_counter() - start < 1.0


def test_memory_estimate_is_close_to_the_measured_peak():
    """Estimated peak bytes (limits.peak_bytes_per_automaton × estimated automata) against
    the tracemalloc peak of building two SC cubes, finding their stable step and running 3
    steps (kernels compiled before, as in a long run). Measured: estimate / peak = 1.05
    (2×343 automata, peak 1900 B per automaton)."""
    from mca.materials import STEEL
    from mca.system import Body, System

    def cubes(edge):
        return [Body("a", ((0, 0, 0), (edge,) * 3), STEEL, "sc", 1e-3),
                Body("b", ((0, 0, edge + 1.1e-3), (edge, edge, 2 * edge + 1.1e-3)), STEEL, "sc",
                     1e-3)]

    warm = System(cubes(2e-3))
    warm.set_dt(0.5 * warm.stable_dt())
    warm.advance(3)
    bodies = cubes(6e-3)
    estimate = limits.system_memory(bodies)
    tracemalloc.start()
    try:
        s = System(bodies)
        s.set_dt(0.5 * s.stable_dt())
        s.advance(3)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert estimate["automata"] >= s.n
    ratio = estimate["bytes"] / peak
    assert 0.85 < ratio < 1.25, ratio
