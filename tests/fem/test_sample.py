"""Point sampling of vector Functions (fem/sample.py) against fields it does not construct:
a linear field interpolated in P1 and a quadratic field interpolated in P2 are reproduced at
random points to round-off (both lie in the space), a quadratic field in P1 is not (the
P1 interpolation error is the check that the P1 branch interpolates, not evaluates the
formula), points outside are refused or sampled as zero."""
import numpy as np
import pytest
from mpi4py import MPI

from fem.errors import InputError
from fem.sample import PointSampler, sample_function

SIZE = np.array([0.5, 0.3, 0.2])


def _space(degree, n=(5, 3, 4)):
    from dolfinx import fem, mesh

    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), SIZE], list(n))
    return fem.VectorFunctionSpace(msh, ("Lagrange", degree))


def _linear(x):
    return np.stack([1.0 + 2.0 * x[0] - x[1], 0.5 * x[2] - 3.0 * x[0], x[0] + x[1] + x[2]])


def _quadratic(x):
    return np.stack([x[0] * x[1], x[2] ** 2 - x[0], 2.0 * x[0] ** 2 + x[1] * x[2]])


def _points(n=300, seed=3):
    return np.random.default_rng(seed).random((n, 3)) * SIZE


@pytest.mark.parametrize("degree, field", [(1, _linear), (2, _linear), (2, _quadratic)])
def test_fields_of_the_space_are_reproduced(degree, field):
    from dolfinx import fem

    u = fem.Function(_space(degree))
    u.interpolate(field)
    pts = _points()
    got = sample_function(u, pts)
    exact = field(pts.T).T
    err = np.abs(got - exact).max() / np.abs(exact).max()
    assert err < 1e-12                      # measured 2.2e-16 (P1), 7.8e-16 / 5.5e-16 (P2)


def test_p1_interpolates_a_quadratic_field_with_the_p1_error():
    from dolfinx import fem

    u = fem.Function(_space(1))
    u.interpolate(_quadratic)
    pts = _points()
    err = np.abs(sample_function(u, pts) - _quadratic(pts.T).T).max()
    # P1 interpolation error of a quadratic: at most h^2/8 * max|second derivative| per
    # direction; cells 0.1 x 0.1 x 0.05 m (diagonals ~0.15 m), |d2| <= 4 -> bound ~0.03
    assert 2e-3 < err < 0.03                  # measured 6.2e-3


def test_outside_points_are_refused_or_zero():
    from dolfinx import fem

    V = _space(2)
    u = fem.Function(V)
    u.interpolate(_linear)
    pts = np.array([[0.25, 0.15, 0.1], [0.7, 0.1, 0.1]])
    with pytest.raises(InputError, match="outside"):
        PointSampler(V.mesh, pts)
    s = PointSampler(V.mesh, pts, allow_outside=True)
    vals = s.values(u)
    assert list(s.outside) == [False, True]
    assert np.allclose(vals[0], _linear(pts[:1].T)[:, 0], rtol=1e-12)
    assert (vals[1] == 0.0).all()


MPI_SCRIPT = r'''
import json, sys
import numpy as np
from mpi4py import MPI
from dolfinx import fem, mesh
from fem.sample import sample_function

comm = MPI.COMM_WORLD
SIZE = np.array([0.5, 0.3, 0.2])
msh = mesh.create_box(comm, [np.zeros(3), SIZE], [6, 4, 4])
field = lambda x: np.stack([x[0] * x[1], x[2] ** 2 - x[0], 2.0 * x[0] ** 2 + x[1] * x[2]])
pts = np.random.default_rng(3).random((200, 3)) * SIZE
out = {}
for degree in (1, 2):
    u = fem.Function(fem.VectorFunctionSpace(msh, ("Lagrange", degree)))
    u.interpolate(field)
    out[degree] = sample_function(u, pts).tolist()
if comm.rank == 0:
    json.dump({"ranks": comm.size, "values": out}, open(sys.argv[1], "w"))
'''


@pytest.mark.mpi
def test_two_ranks_sample_like_one(tmp_path):
    """Under mpirun -n 2 every rank gets the whole (n, 3) array, equal to the serial values
    (P2: the exact quadratic; P1: its interpolation on the same mesh)."""
    import json
    import os
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    from dolfinx import fem, mesh

    if shutil.which("mpirun") is None:
        pytest.skip("mpirun not available")
    script, out = tmp_path / "sample_mpi.py", tmp_path / "sample.json"
    script.write_text(MPI_SCRIPT)
    env = dict(os.environ, OMPI_MCA_rmaps_base_oversubscribe="1")
    subprocess.run(["mpirun", "--allow-run-as-root", "-n", "2", sys.executable, str(script),
                    str(out)], check=True, env=env, cwd=Path(__file__).parents[2], timeout=120)
    r = json.loads(out.read_text())
    assert r["ranks"] == 2
    pts = np.random.default_rng(3).random((200, 3)) * SIZE
    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), SIZE], [6, 4, 4])
    for degree in (1, 2):
        u = fem.Function(fem.VectorFunctionSpace(msh, ("Lagrange", degree)))
        u.interpolate(_quadratic)
        serial = sample_function(u, pts)
        got = np.array(r["values"][str(degree)])
        assert np.abs(got - serial).max() < 1e-14   # measured 5.6e-17 (P1), 1.1e-16 (P2)
