"""numba's disk cache must not serve a kernel compiled against another version of the
package (kernelcache): a cached kernel reading a constant of a sibling module, after only
that sibling changed, is re-compiled, not loaded stale. Reproduces the defect numba has
without it (numba stamps a function with its own file only): the second process below
printed 1 (stale) with plain numba caching, 2 with the package stamp."""
import json
import os
import subprocess
import sys
import textwrap

import pytest


def _package(tmp_path, value):
    pkg = tmp_path / "stamped"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text(textwrap.dedent("""
        import os, kernelcache
        if os.environ.get("STAMP", "1") == "1":
            kernelcache.install(os.path.dirname(os.path.abspath(__file__)))
    """))
    (pkg / "consts.py").write_text(f"VALUE = {value}\n")
    (pkg / "kern.py").write_text(textwrap.dedent("""
        import numba
        from stamped import consts

        @numba.njit(cache=True)
        def value():
            return consts.VALUE
    """))


def _run(tmp_path, stamp):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.getcwd()]),
               NUMBA_CACHE_DIR=str(tmp_path / "cache"), STAMP=stamp)
    out = subprocess.run([sys.executable, "-c", "from stamped import kern; print(kern.value())"],
                         env=env, capture_output=True, text=True, check=True)
    return int(out.stdout.strip())


@pytest.mark.parametrize("stamp, second", [("1", 2), ("0", 1)])
def test_a_changed_sibling_module_recompiles_the_cached_kernel(tmp_path, stamp, second):
    _package(tmp_path, 1)
    assert _run(tmp_path, stamp) == 1
    (tmp_path / "stamped" / "consts.py").write_text("VALUE = 2\n")   # only this file changed
    assert _run(tmp_path, stamp) == second    # "0": numba alone serves the stale kernel


def test_the_packages_kernels_carry_the_package_stamp():
    import kernelcache
    import mca
    from mca.kernels import sweep
    fn = sweep.bond_vector
    loc = fn._cache._impl._locator
    assert getattr(type(loc), "project_package_stamp", False)
    assert loc.get_source_stamp() == ("package", kernelcache.fingerprint(os.path.dirname(mca.__file__)))


COLD = """
import time
t = time.perf_counter()
from mca.materials import STEEL
from mca.system import Body, System
s = System([Body("b", ((0, 0, 0), (2e-3, 2e-3, 2e-3)), STEEL, "sc", 1e-3)], parallel=False)
s.set_dt(0.5 * s.stable_dt())
s.advance(2)
print(time.perf_counter() - t)
"""


def test_a_second_process_starts_without_compiling_and_the_first_says_it_compiles(tmp_path):
    """The cold start (mca/kernels/warm.py): the first process of a configuration says what
    it compiles and how long it took (stderr); a second process loads the disk cache, says
    nothing and reaches its first steps much sooner. Measured (2 cores, loaded): first 54 s
    (bound 26 s, step 13 s of compile), second 1.8 s."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    runs = [subprocess.run([sys.executable, "-c", COLD], env=env, capture_output=True,
                           text=True, check=True) for _ in range(2)]
    first, second = runs
    assert "compiling the MCA step" in first.stderr and "compiled the MCA step in" in first.stderr
    assert "compiling the stable-step bound" in first.stderr
    assert "compiling" not in second.stderr, second.stderr
    t1, t2 = float(first.stdout), float(second.stdout)
    print(f"time to the first steps: cold {t1:.1f} s, warm {t2:.1f} s")
    assert t2 < 0.25 * t1


MODAL = ["modal", "--model", "mca", "--packing", "sc", "--d", "0.025", "--rotation", "explicit",
         "--shape", "box", "--size", "1,0.1,0.1", "--material", "E=210e9,nu=0.3,rho=7800",
         "--fixed", "x-min", "--modes", "2", "--json"]


def test_the_command_says_how_much_of_it_was_compilation(tmp_path):
    """Every ``hybrid`` command tallies numba's compile time (mca/kernels/warm.CompileTally),
    the kernels the ColdStart notices do not name included: ``hybrid modal --model mca``
    compiles only lattice and sorting kernels (no notice of its own). Measured: first
    process 17 functions in 3.0 s of 4.3 s; the second compiles nothing and prints nothing."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    runs = [subprocess.run([sys.executable, "-m", "hybrid.cli", *MODAL], env=env,
                           capture_output=True, text=True, check=True) for _ in range(2)]
    first, second = runs
    line = next(x for x in first.stderr.splitlines() if x.startswith("numba compiled"))
    n, seconds = int(line.split()[2]), float(line.split(" in ")[1].split()[0])
    assert n >= 5 and seconds >= 1.0, line
    assert "hybrid modal" in line and "later runs load them from the cache" in line
    assert "numba compiled" not in second.stderr, second.stderr
    assert json.loads(first.stdout)["frequencies_hz"] == json.loads(second.stdout)["frequencies_hz"]
