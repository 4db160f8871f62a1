"""numba's on-disk cache keys a function on its bytecode and its closure's values, not on the
jit options (numba/core/caching.py, ``_index_key``): a kernel built with ``parallel=True``
and its serial twin must differ in a closure value, else whichever was compiled first is
loaded for both. (Found through a serial 135-automaton bar stepping at 10 ms instead of
20 µs: it ran the cached parallel code, whose thread launches wait for a scheduler quantum
on a loaded machine.)"""
from dataclasses import replace

import pytest

from mca.kernels.step import make_kernels
from mca.physics import KernelConfig

PASSES = ("mean_strain_pass", "averaged_rotation_pass", "sweep_pass", "halo_pass")


@pytest.mark.parametrize("name", PASSES)
def test_parallel_and_serial_passes_have_distinct_cache_keys(name):
    cfg = KernelConfig(rotation="averaged", constraints=True)
    serial, threaded = (getattr(make_kernels(replace(cfg, parallel=p)), name) for p in (False, True))
    codegen = serial.targetctx.codegen()
    assert serial._cache._index_key((), codegen) != threaded._cache._index_key((), codegen)
