"""Volume physical groups of a gmsh mesh visible to the solver (cells_in / nodes_in), and
the point location on it: group volumes against dolfinx's own measure ``dx(tag)``, node
sets against the cells' dofmap, located centroids of overlap cells fall in the group."""
import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem.errors import InputError
from fem.explicit import STEEL, ExplicitSolver
from fem.mesh_io import build_mesh


@pytest.fixture(scope="module")
def cavity():
    tm = build_mesh("box-with-cavity", MPI.COMM_SELF, size=(0.25, 0.125, 0.1), h=0.025,
                    cavity=((0.1, 0.04, 0.08), (0.15, 0.085, 0.1)), shell=0.01)
    s = ExplicitSolver(tm.mesh, STEEL, cell_tags=tm.cell_tags, volume_ids=tm.volume_ids())
    return tm, s


def test_volume_groups_select_their_cells_and_nodes(cavity):
    tm, s = cavity
    assert sorted(tm.volume_names()) == ["continuum", "overlap"]
    dx = ufl.Measure("dx", domain=tm.mesh, subdomain_data=tm.cell_tags)
    total = 0
    for name in ("overlap", "continuum"):
        cells = s.cells_in(name)
        vol = np.abs(s.vol6[cells]).sum() / 6.0
        ref = fem.assemble_scalar(fem.form(1.0 * dx(tm.names[name])))
        assert vol == pytest.approx(ref, rel=1e-12)
        nodes = s.nodes_in(name)
        assert np.array_equal(nodes, np.unique(s.cells[cells]))
        total += len(cells)
    assert total == s.n_cells                       # the groups partition the mesh
    # overlap shell: 0.01 m around the cavity; its nodes lie within that of the cavity box
    X = s.X[s.nodes_in("overlap")]
    assert (X[:, 0] > 0.1 - 0.01 - 1e-9).all() and (X[:, 0] < 0.15 + 0.01 + 1e-9).all()


def test_located_overlap_points_fall_in_overlap_cells(cavity):
    tm, s = cavity
    cells = s.cells_in("overlap")
    pts = s.X[s.cells[cells]].mean(axis=1)          # centroids
    loc = s.locate_points(pts)
    assert np.array_equal(loc.cells, cells)
    cav = np.array([[0.125, 0.06, 0.09]])           # inside the cavity: not in the mesh
    with pytest.raises(InputError, match="1 of 1 point"):
        s.locate_points(cav)


def test_unknown_volume_is_named(cavity):
    _, s = cavity
    with pytest.raises(InputError, match="did you mean 'overlap'"):
        s.cells_in("overlp")
