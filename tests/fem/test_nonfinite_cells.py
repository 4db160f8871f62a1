"""A NaN in the geometry is reported as a bad cell by every hypoelastic kernel.

Regression (issue 7, item 8): the kernels were compiled with ``fastmath=True``, whose
``nnan`` flag lets LLVM fold the cell test ``not (det > 0)`` into ``det <= 0``, false for a
NaN. With a NaN position the SIMD-blocked kernel the solver runs returned ``bad = -1``
(no bad cell) on the old code; the scalar kernels happened to keep the test. The flags are
now fast-math without nnan/ninf (fem.blocked.FASTMATH).
"""
import numpy as np
import pytest
from mpi4py import MPI

from fem import bcs, blocked, kernels
from fem.errors import NumericalError
from fem.explicit import STEEL, ExplicitSolver


def _solver():
    from dolfinx import mesh

    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array([0.2, 0.1, 0.1])], [8, 4, 4])
    ft, ids = bcs.box_facet_tags(msh)
    return ExplicitSolver(msh, STEEL, [bcs.Fixed("x-min")], ft, ids, kinematics="hypoelastic",
                          initial_stress=np.eye(3) * 1e7)


def _first_cell_of(s, node):
    return int(np.flatnonzero((s.cells == node).any(axis=1))[0])


def test_flags_exclude_the_no_nan_assumptions():
    assert not {"nnan", "ninf", "fast"} & blocked.FASTMATH


@pytest.mark.parametrize("where", ["position", "velocity"])
def test_every_kernel_flags_the_cell_of_a_nan_node(where):
    s = _solver()
    node = s.n_nodes // 2
    cell = _first_cell_of(s, node)
    assert cell >= blocked.B                    # not in the first block
    x, v = s.X.copy(), np.zeros_like(s.X)
    (x if where == "position" else v)[node, 1] = np.nan
    dt = 1e-7
    bad, _ = blocked.hypoelastic_step_force_blocked(
        s._cells_u, x, v, dt, s.lmbda, s.mu, s.sign6, s.sigma.copy(), np.zeros_like(x), True)
    assert bad == cell
    bad, _ = kernels.hypoelastic_step_force(
        s.cells, x, v, dt, s.lmbda, s.mu, s.sign6, s.sigma.copy(), np.zeros_like(x), True)
    assert bad == cell
    assert kernels.stress_update_jaumann(s.cells, s.X, x - s.X, v, dt, s.lmbda, s.mu,
                                         s.sign6, s.sigma.copy(), True, True) == cell


def test_solver_reports_a_nan_position_with_step_and_cell():
    """A restored state with a NaN node position: the force evaluation names the step and
    the first cell of that node (old code: no report at all from the blocked kernel)."""
    s = _solver()
    dt = 0.5 * s.stable_dt()
    s.advance(dt, 4)
    state = s.state()
    node = s.n_nodes // 2
    state["x"][node, 2] = np.nan
    with pytest.raises(NumericalError, match=rf"step 4: cell {_first_cell_of(s, node)} "
                                             r"\(rank 0\) .*non-finite"):
        s.set_state(state)
