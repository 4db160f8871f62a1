"""Point location on the reference P1 mesh: host cell, its nodes and barycentric weights.

For arbitrary points (n, 3) given identically on every rank, ``locate_points`` finds, once,
the owned cell containing each point, the cell's four node (dof-block) indices and the P1
barycentric weights ``N_I(x)`` (the shape-function values: they sum to one and reproduce
linear fields exactly). Under MPI exactly one rank owns each point: among the ranks whose
owned cells contain it (a point on a partition face is inside cells of two ranks), the one
with the largest smallest barycentric weight, ties to the lowest rank.

Candidates come from a dolfinx bounding-box tree over the owned cells
(``compute_collisions``, boxes padded by ``tol`` times the mesh extent); the containing
cell is chosen by the barycentric test itself (the candidate whose smallest weight is
largest), so points on shared faces and edges get one cell and points within ``tol`` (in
barycentric weight, i.e. relative to the cell's height) outside the surface are still found. ``compute_colliding_cells`` would do the
exact test with GJK per candidate without saying how far outside a point is, and a
numpy barycentric test over all candidates is a single vectorised pass.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fem.errors import InputError

#: a point counts as inside a cell if its smallest barycentric weight is >= -TOL (it is
#: then at most TOL times the cell's height outside the cell's face)
TOL = 1e-10


@dataclass(frozen=True)
class PointLocation:
    """Where each of n points lies on this rank's part of the mesh.

    Attributes:
        owned: (n,) bool, True for the points this rank owns (each point is owned by
            exactly one rank; none if it lies outside the mesh).
        cells: (n,) int32 local owned cell index of the host cell, -1 where not owned.
        nodes: (n, 4) int32 local node (dof-block) indices of the host cell (owned or
            ghost nodes), -1 where not owned.
        weights: (n, 4) float64 barycentric (P1 shape-function) weights at the point,
            0 where not owned.
        outside: (n,) bool, True (on every rank) for points no rank's mesh contains.
        n_nodes: number of local nodes (owned + ghost): the column count of ``operator()``.
    """

    owned: np.ndarray
    cells: np.ndarray
    nodes: np.ndarray
    weights: np.ndarray
    outside: np.ndarray
    n_nodes: int

    def host_nodes(self) -> np.ndarray:
        """Sorted unique local nodes (int32) of the owned points' host cells: the node
        subset a coupling touches on this rank."""
        return np.unique(self.nodes[self.owned]).astype(np.int32)

    def operator(self, columns=None):
        """Interpolation operator N, scipy CSR (n_points, n_nodes): row p holds the P1
        weights of point p on its host cell's nodes (empty rows for points not owned here).
        Shared by the three components: ``v_points = N @ v.reshape(-1, 3)`` (m/s);
        its transpose spreads point forces onto nodes, ``f_nodes = N.T @ f_points``.

        Args:
            columns: optional (k,) local node indices: N restricted to them, column j
                being node ``columns[j]`` (e.g. ``host_nodes()``), shape (n_points, k).

        Raises:
            InputError: a host node of an owned point is missing from ``columns``.
        """
        from scipy import sparse

        sel = self.owned
        rows = np.repeat(np.flatnonzero(sel), 4)
        cols, n_cols = self.nodes[sel].ravel(), self.n_nodes
        if columns is not None:
            columns = np.asarray(columns, dtype=np.int64)
            where = np.full(self.n_nodes, -1, dtype=np.int64)
            where[columns] = np.arange(len(columns))
            cols, n_cols = where[cols], len(columns)
            if (cols < 0).any():
                raise InputError(f"columns: {int((cols < 0).sum())} host-node entries of "
                                 "owned points are not among the given nodes")
        return sparse.csr_matrix((self.weights[sel].ravel(), (rows, cols)),
                                 shape=(len(self.owned), n_cols))


def barycentric(P: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Barycentric coordinates of points x (k, 3) in tets P (k, 4, 3) (m): (k, 4).

    Solves ``sum_a N_a P_a = x``, ``sum_a N_a = 1`` through the edge matrix
    ``J = [P_1 - P_0, P_2 - P_0, P_3 - P_0]``: ``(N_1, N_2, N_3) = J^-1 (x - P_0)``.
    """
    J = np.stack([P[:, 1] - P[:, 0], P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]], axis=2)
    lam = np.linalg.solve(J, (x - P[:, 0])[:, :, None])[:, :, 0]
    return np.concatenate([1.0 - lam.sum(axis=1, keepdims=True), lam], axis=1)


def locate_points(msh, cells: np.ndarray, X: np.ndarray, points, tol: float = TOL,
                  allow_outside: bool = False) -> PointLocation:
    """Host cells and P1 weights of ``points`` on the reference mesh (collective under MPI).

    Args:
        msh: dolfinx mesh (its cell numbering is that of ``cells``).
        cells: (nc, 4) int node (dof-block) indices of the owned cells (P1 dofmap).
        X: (nn, 3) reference coordinates of the local nodes (owned + ghost) (m).
        points: (n, 3) reference positions (m), the same on every rank.
        tol: a point is inside a cell if its smallest barycentric weight is >= -tol.
        allow_outside: False raises InputError if a point lies outside the mesh.

    Returns:
        PointLocation.

    Raises:
        InputError: points not of shape (n, 3) or not finite; points outside the mesh
            (unless ``allow_outside``), naming how many and the first ones (on every rank).
    """
    from mpi4py import MPI

    pts = _check_points(points)
    comm = msh.comm
    score, cell = _best_local_cells(msh, cells, X, pts, tol, comm)
    best = _allreduce(comm, score, MPI.MAX)
    inside = best >= -tol
    mine = inside & (score == best)
    if comm.size > 1:
        rank = np.where(mine, comm.rank, comm.size).astype(np.int32)
        mine &= _allreduce(comm, rank, MPI.MIN) == comm.rank
    outside = ~inside
    if outside.any() and not allow_outside:
        first = np.round(pts[outside][:3], 9).tolist()
        raise InputError(f"points: {int(outside.sum())} of {len(pts)} point(s) lie outside "
                         f"the mesh (barycentric tolerance {tol:g}), first {first}")
    out_cells = np.where(mine, cell, -1).astype(np.int32)
    nodes = np.full((len(pts), 4), -1, dtype=np.int32)
    weights = np.zeros((len(pts), 4))
    if mine.any():
        c = out_cells[mine]
        nodes[mine] = cells[c]
        weights[mine] = barycentric(X[cells[c]], pts[mine])
    return PointLocation(mine, out_cells, nodes, weights, outside, len(X))


def _allreduce(comm, arr: np.ndarray, op) -> np.ndarray:
    """Element-wise reduction of a numpy array over the ranks (a copy on one process)."""
    if comm.size == 1:
        return arr.copy()
    out = np.empty_like(arr)
    comm.Allreduce(np.ascontiguousarray(arr), out, op=op)
    return out


def _check_points(points) -> np.ndarray:
    try:
        pts = np.ascontiguousarray(points, dtype=float)
    except (TypeError, ValueError):
        raise InputError("points: expected an (n, 3) array of coordinates (m)") from None
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"points: expected shape (n, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError("points: coordinates must be finite")
    return pts


def _best_local_cells(msh, cells, X, pts, tol, comm):
    """Per point: the largest smallest-barycentric-weight over this rank's owned cells whose
    padded bounding box contains it (-inf if none), and that cell (-1 if none)."""
    from mpi4py import MPI
    from dolfinx import geometry

    n = len(pts)
    score = np.full(n, -np.inf)
    cell = np.full(n, -1, dtype=np.int64)
    lo = _allreduce(comm, X.min(axis=0) if len(X) else np.full(3, np.inf), MPI.MIN)
    hi = _allreduce(comm, X.max(axis=0) if len(X) else np.full(3, -np.inf), MPI.MAX)
    extent = float(np.max(hi - lo))
    if not len(cells) or not n:
        return score, cell
    owned = np.arange(len(cells), dtype=np.int32)
    tree = geometry.BoundingBoxTree(msh, 3, owned, padding=tol * extent)
    cand = geometry.compute_collisions(tree, pts)
    counts = np.diff(cand.offsets)
    point_of = np.repeat(np.arange(n), counts)
    cand_cells = cand.array.astype(np.int64)
    if not len(cand_cells):
        return score, cell
    w = barycentric(X[cells[cand_cells]], pts[point_of])
    s = w.min(axis=1)
    # largest score per point: sort by (point, -score), keep each point's first entry
    order = np.lexsort((-s, point_of))
    first = order[np.r_[True, point_of[order][1:] != point_of[order][:-1]]]
    score[point_of[first]] = s[first]
    cell[point_of[first]] = cand_cells[first]
    return score, cell
