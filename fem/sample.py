"""Point values of a vector Function (P1 or P2) at arbitrary points, e.g. a mode shape at the
automata's reference positions.

The points are located once on the mesh's P1 node numbering (fem.locate.locate_points:
host cell, barycentric weights, exactly one owning rank per point). A P1 field is then the
barycentric combination of its four host-node values (``N @ u``, exact for the P1 space);
a P2 field is evaluated by dolfinx (``Function.eval``) in the same host cell. Under MPI each
rank fills the points it owns and the values are summed over the ranks, so every rank gets
the whole (n, 3) array.
"""
from __future__ import annotations

import numpy as np

from fem.errors import InputError
from fem.locate import locate_points


class PointSampler:
    """Where ``points`` (n, 3) lie on ``msh``; :meth:`values` samples vector Functions there.

    Args:
        msh: dolfinx mesh (affine tetrahedra).
        points: (n, 3) coordinates (m), the same on every rank.
        allow_outside: False raises InputError for points outside the mesh; True samples
            them as zero (and lists them in ``outside``).
    """

    def __init__(self, msh, points, allow_outside: bool = False):
        from dolfinx import fem

        self.msh = msh
        V1 = fem.VectorFunctionSpace(msh, ("Lagrange", 1))
        nc = msh.topology.index_map(3).size_local
        cells = V1.dofmap.list.array.reshape(-1, 4)[:nc]
        imap = V1.dofmap.index_map
        X = V1.tabulate_dof_coordinates()[: imap.size_local + imap.num_ghosts]
        self.points = np.ascontiguousarray(points, dtype=float)
        self.location = locate_points(msh, cells, X, self.points, allow_outside=allow_outside)
        self._N = self.location.operator()
        self.outside = self.location.outside

    def values(self, u) -> np.ndarray:
        """(n, 3) values of the vector Function ``u`` (P1 or P2 Lagrange) at the points
        (collective; zeros at points outside the mesh)."""
        from mpi4py import MPI

        element = u.function_space.ufl_element()
        degree = element.degree()
        if u.function_space.dofmap.index_map_bs != 3:
            raise InputError("sample: expected a 3-component vector Function")
        loc = self.location
        local = np.zeros((len(self.points), 3))
        if degree == 1:
            n_nodes = loc.n_nodes
            local = self._N @ u.x.array.reshape(-1, 3)[:n_nodes]
        elif degree == 2:
            sel = np.flatnonzero(loc.owned)
            if len(sel):
                local[sel] = u.eval(self.points[sel], loc.cells[sel]).reshape(-1, 3)
        else:
            raise InputError(f"sample: degree {degree} not handled (P1 or P2)")
        comm = self.msh.comm
        if comm.size == 1:
            return np.asarray(local, dtype=float)
        out = np.empty_like(local)
        comm.Allreduce(np.ascontiguousarray(local), out, op=MPI.SUM)
        return out


def sample_function(u, points, allow_outside: bool = False) -> np.ndarray:
    """(n, 3) values of the vector Function ``u`` (P1 or P2) at ``points`` (n, 3) (collective)."""
    return PointSampler(u.function_space.mesh, points, allow_outside).values(u)
