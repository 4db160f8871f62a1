"""Point location (fem/locate.py): host cells, node ids and P1 barycentric weights.

Checked against things the location does not construct: a linear field is reproduced
exactly by P1 interpolation (to round-off, 1e-15 relative measured), the weights place
the point (sum N_I X_I = x), mesh vertices and face points on shared faces get exactly
one cell, points outside are named; under ``mpirun -n 2`` every point is owned by exactly
one rank and the interpolation equals the serial one.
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

from fem.errors import InputError
from fem.locate import locate_points

HERE = Path(__file__).parent
A = np.array([[1.0, -2.0, 0.5], [0.3, 4.0, -1.0], [2.0, 0.0, 3.0]])
b = np.array([0.1, -0.2, 0.7])


def _mesh(comm=MPI.COMM_SELF, n=(5, 3, 4)):
    from dolfinx import fem, mesh

    msh = mesh.create_box(comm, [np.zeros(3), np.array([0.5, 0.3, 0.2])], list(n))
    V = fem.VectorFunctionSpace(msh, ("Lagrange", 1))
    nc = msh.topology.index_map(3).size_local
    cells = V.dofmap.list.array.reshape(-1, 4)[:nc]
    imap = V.dofmap.index_map
    X = V.tabulate_dof_coordinates()[: imap.size_local + imap.num_ghosts]
    return msh, cells, X


def test_linear_field_is_interpolated_exactly_at_random_points():
    msh, cells, X = _mesh()
    rng = np.random.default_rng(1)
    pts = rng.random((400, 3)) * [0.5, 0.3, 0.2]
    loc = locate_points(msh, cells, X, pts)
    assert loc.owned.all() and not loc.outside.any()
    u_nodes = X @ A.T + b                       # (nn, 3) linear field at the nodes
    exact = pts @ A.T + b
    N = loc.operator()
    assert N.shape == (400, len(X))
    err = np.abs(N @ u_nodes - exact).max() / np.abs(exact).max()
    assert err < 1e-13                          # measured ~2e-16
    # the weights are barycentric: non-negative, partition of unity, and place the point
    assert loc.weights.min() >= -1e-12
    assert np.allclose(loc.weights.sum(axis=1), 1.0, rtol=0, atol=1e-14)
    placed = np.einsum("pa,pai->pi", loc.weights, X[loc.nodes])
    assert np.abs(placed - pts).max() < 1e-15 * 10
    # the host cell is the one whose nodes are listed
    assert (loc.nodes == cells[loc.cells]).all()
    # restricted to the host nodes (the coupling's subset), in their order
    sub = loc.host_nodes()[::-1]
    Ns = loc.operator(columns=sub)
    assert Ns.shape == (400, len(sub))
    assert np.abs(Ns @ u_nodes[sub] - exact).max() / np.abs(exact).max() < 1e-13
    with pytest.raises(InputError, match="not among the given nodes"):
        loc.operator(columns=sub[1:])


def test_vertices_and_shared_faces_get_one_cell_and_outside_points_are_named():
    msh, cells, X = _mesh()
    verts = np.unique(np.round(X, 12), axis=0)          # every node: on many cells
    loc = locate_points(msh, cells, X, verts)
    assert loc.owned.all()
    # a vertex is interpolated by its own node with weight 1
    assert np.abs(loc.operator() @ X - verts).max() < 1e-15
    out = np.array([[0.25, 0.15, 0.1], [0.6, 0.1, 0.1], [0.25, -1e-6, 0.1]])
    with pytest.raises(InputError, match="2 of 3 point"):
        locate_points(msh, cells, X, out)
    loc = locate_points(msh, cells, X, out, allow_outside=True)
    assert loc.outside.tolist() == [False, True, True]
    assert loc.owned.tolist() == [True, False, False]
    assert loc.operator()[1:].nnz == 0
    # within the tolerance of a boundary face (round-off) still inside
    near = np.array([[0.25, -1e-13, 0.1]])
    assert locate_points(msh, cells, X, near).owned.all()


def test_bad_points_are_refused():
    msh, cells, X = _mesh()
    with pytest.raises(InputError, match="shape"):
        locate_points(msh, cells, X, np.zeros((4, 2)))
    with pytest.raises(InputError, match="finite"):
        locate_points(msh, cells, X, np.array([[np.nan, 0, 0]]))


@pytest.mark.mpi
def test_two_ranks_own_every_point_once(tmp_path):
    if shutil.which("mpirun") is None:
        pytest.skip("mpirun not available")
    out = tmp_path / "locate.json"
    env = dict(os.environ, OMPI_MCA_rmaps_base_oversubscribe="1")
    subprocess.run(["mpirun", "--allow-run-as-root", "-n", "2", sys.executable,
                    str(HERE / "mpi_locate.py"), str(out)], check=True, env=env,
                   cwd=HERE.parent.parent, timeout=120)
    r = json.loads(out.read_text())
    assert r["ranks"] == 2
    assert r["owners_per_point_min"] == 1 and r["owners_per_point_max"] == 1
    assert r["points_on_each_rank_min"] > 0        # the partition splits the points
    assert r["max_error"] < 1e-13
