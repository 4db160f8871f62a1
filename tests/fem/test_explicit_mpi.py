"""Serial vs `mpirun -n 2`: same explicit traces; numba vs dolfinx reference under MPI.

The tolerance 1e-10 (relative to each trace's maximum) allows only the different
summation order of the partitioned reductions (ghost ADD/REVERSE of forces, allreduce of
energies); any partition bug (a force counted twice, a ghost left stale) is O(1).
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

HERE = Path(__file__).parent


def _close(a, b, rel=1e-10):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b).max() <= rel * max(np.abs(b).max(), 1e-300)


@pytest.fixture(scope="module")
def mpi_result(tmp_path_factory):
    if shutil.which("mpirun") is None:
        pytest.skip("mpirun not available")
    out = tmp_path_factory.mktemp("mpi") / "trace.json"
    env = dict(os.environ, OMPI_MCA_rmaps_base_oversubscribe="1")
    subprocess.run(["mpirun", "--allow-run-as-root", "-n", "2", sys.executable,
                    str(HERE / "mpi_trace.py"), str(out)], check=True, env=env,
                   cwd=HERE.parent.parent, timeout=300)
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def serial_result():
    sys.path.insert(0, str(HERE))
    from mpi_trace import traces

    return traces(MPI.COMM_SELF)


@pytest.mark.mpi
@pytest.mark.parametrize("path", ["linear", "numba", "dolfinx", "materials"])
def test_two_ranks_give_the_serial_trace(mpi_result, serial_result, path):
    a, b = mpi_result[path], serial_result[path]
    assert a["cells"] == b["cells"]
    assert a["dt"] == pytest.approx(b["dt"], rel=1e-6)   # SLEPc tolerance, same on both
    assert np.max(np.abs(b["velocity"])) > 0.1            # the pulse did arrive
    assert _close(a["velocity"], b["velocity"])
    for key, value in b["energies"].items():
        assert a["energies"][key] == pytest.approx(value, rel=1e-10, abs=1e-300)
    assert _close(a["reaction"], b["reaction"], rel=1e-9)


@pytest.mark.mpi
def test_numba_matches_dolfinx_under_mpi(mpi_result):
    a, b = mpi_result["numba"], mpi_result["dolfinx"]
    assert _close(a["velocity"], b["velocity"], rel=1e-12)
    for key, value in b["energies"].items():
        assert a["energies"][key] == pytest.approx(value, rel=1e-11)


@pytest.mark.mpi
def test_two_ranks_on_a_finer_bar(tmp_path):
    """Same comparison on 12 288 cells (many more ghost nodes and partition faces)."""
    if shutil.which("mpirun") is None:
        pytest.skip("mpirun not available")
    sys.path.insert(0, str(HERE))
    from mpi_trace import traces

    out = tmp_path / "trace.json"
    env = dict(os.environ, OMPI_MCA_rmaps_base_oversubscribe="1")
    subprocess.run(["mpirun", "--allow-run-as-root", "-n", "2", sys.executable,
                    str(HERE / "mpi_trace.py"), str(out), "0.0125"], check=True, env=env,
                   cwd=HERE.parent.parent, timeout=900)
    par, ser = json.loads(out.read_text()), traces(MPI.COMM_SELF, h=0.0125)
    for path in ("linear", "numba", "dolfinx"):
        assert _close(par[path]["velocity"], ser[path]["velocity"])
        for key, value in ser[path]["energies"].items():
            assert par[path]["energies"][key] == pytest.approx(value, rel=1e-10, abs=1e-300)


@pytest.mark.mpi
def test_failure_on_one_rank_stops_all_ranks(tmp_path):
    """A NaN injected on rank 0 only stops both ranks with a NumericalError naming the step
    (and, on the rank that has it, the place); a restore of the saved state recovers on
    both."""
    if shutil.which("mpirun") is None:
        pytest.skip("mpirun not available")
    env = dict(os.environ, OMPI_MCA_rmaps_base_oversubscribe="1")
    out = tmp_path / "failure.json"
    subprocess.run(["mpirun", "--allow-run-as-root", "-n", "2", sys.executable,
                    str(HERE / "mpi_failure.py"), str(out)], env=env, cwd=HERE.parent.parent,
                   timeout=120, capture_output=True, text=True, check=True)
    rows = json.loads(out.read_text())
    assert sorted(r["rank"] for r in rows) == [0, 1]
    # every rank stops at the same check (step 5) with a NumericalError; the rank holding
    # the NaN names the place, the other says the failure is elsewhere, unless the NaN
    # reached its own nodes through the ghost exchange first (depends on the partition,
    # which the partitioner may vary from run to run)
    for row in rows:
        assert row["outcome"].startswith("NumericalError: step 5"), row
        assert row["step"] == 15, row
    assert any("non-finite velocity at node" in r["outcome"] for r in rows), rows


@pytest.fixture(scope="module")
def partition_rows(tmp_path_factory):
    """Rows of tests/fem/mpi_partition.py under 2 ranks (one run for both tests)."""
    if shutil.which("mpirun") is None:
        pytest.skip("mpirun not available")
    sys.path.insert(0, str(HERE))
    from mpirun_util import run_mpirun

    out = tmp_path_factory.mktemp("partition") / "partition.json"
    run_mpirun([HERE / "mpi_partition.py", out], timeout=120, cwd=HERE.parent.parent)
    rows = json.loads(out.read_text())
    assert sorted(r["rank"] for r in rows) == [0, 1]
    return rows


@pytest.mark.mpi
def test_roller_normal_is_decided_on_all_ranks(partition_rows):
    """Regression (issue 7, item 7): ``Roller("x-min")`` without a component on a bar split
    along its length, one rank holding no node of x-min. The axis was decided from
    rank-local sums: that rank raised alone while the other entered a collective, and the
    run hung (old code: killed by the timeout after 60 s). Now both agree on x."""
    rows = partition_rows
    assert all(r["outcome"] == "ok" for r in rows), rows
    assert min(r["x_min_nodes"] for r in rows) == 0, rows      # the case under test
    for r in rows:
        assert r["roller_components"] == ([0] if r["x_min_nodes"] else []), r


@pytest.mark.mpi
def test_nodal_forces_count_each_shared_node_once(partition_rows):
    """Regression (issue 7, item 9): every rank applies f_z on every node of y-max it holds
    (owned + ghost), and spreads 1 N per owned cell over the cell's nodes; the z-momentum
    must be ``(1.5 N n_nodes + 1 N n_cells) t`` exactly (free in z). Old code (run with
    ``mpi_partition.py out 0``: an explicit roller component, no "sum" forces): 2.807e-3
    against 2.600e-3 N s, +7.9 %, the 5 ghost nodes of y-max counted twice. Now equal to
    round-off (measured 4e-16 relative)."""
    rows = partition_rows
    assert sum(r["y_max_ghosts"] for r in rows) > 0, rows        # shared nodes on the face
    for r in rows:
        assert r["outcome"] == "ok", r
        assert r["momentum_z"] == pytest.approx(r["expected_z"], rel=1e-12)
