"""Energy weight of the continuum in an overlap (bridging domain): one P1 field w(x) in [0, 1].

The continuum's Hamiltonian becomes ``∫ w (½ ρ |v|² + W(ε)) dΩ``; in the solver this is

* lumped mass ``M̃_I = ∫ w ρ N_I dΩ``;
* internal force and stored energy weighted per cell by the cell mean ``∫_e w dΩ / V_e``:
  exact for the one-point P1 stress (stress and shape-function gradients are constant per
  cell, so ``∫_e w σ:∇N_I = w̄_e V_e σ:∇N_I``);
* stiffness ``K̃ = ∫ w σ(u):ε(v) dΩ`` (a DG0 coefficient w̄_e: exact for the same reason)
  for the linear path, the stable step and β damping;
* dashpots (absorbing faces) scaled by the nodal w (impedance w ρ c; exact for w constant
  over the face, first order otherwise).

Two ways to evaluate w (``quadrature_degree``):

* None (default): w is the P1 interpolant of the given values at the nodes; the mass is
  assembled with it as a P1 coefficient. Exact for w linear (within each cell).
* q >= 1: a callable w is evaluated at the degree-q Gauss points of every cell (in numpy,
  no form compiled); mass ``Σ_q w(x_q) ρ N_I(x_q) ω_q`` and cell means by the same rule,
  exact for w polynomial of degree q - 1 in each cell and convergent for kinked ramps
  (e.g. a max-norm distance ramp, whose kinks cross cells).

For the coupling w = 1 - α with α the discrete side's weight. **Floor:** nodal values are
raised to at least ``floor`` (default 1e-6). A node whose whole support has w = 0 would
otherwise get zero mass (a division by zero in the step and an infinite entry in the
coupling's constraint matrix). Mass and force share the floored field, so where w = floor
everywhere both scale by the same factor: the stable step stays that of the unweighted
mesh, and the continuum keeps only 1e-6 of its energy there. (With quadrature the floor
applies at the quadrature points.) Where w reaches 0 only at
some nodes (a linear ramp ending on a node layer), each nodal mass stays positive without
the floor: ``M̃_I = ρ Σ_e V_e (2 w_I + Σ_{J≠I} w_J) / 20``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fem.errors import InputError

WEIGHT_FLOOR = 1e-6


@dataclass(frozen=True)
class ContinuumWeight:
    """The floored weight on one rank.

    Attributes:
        nodal: (nn,) w at the nodes, owned + ghost, floored (dashpots).
        cell: (nc,) cell mean of w per owned cell (forces, stored energy).
        cell_function: dolfinx DG0 Function of the cell means (ghost cells too), the UFL
            coefficient of the weighted stiffness.
        p1_function: vector P1 Function with every component w (nodal mode: the mass
            form's coefficient ``p1_function[0]``), or None (quadrature mode).
        node_volume: None (nodal mode) or (nn,) ``∫ w N_I dΩ`` (m^3) summed over the ranks
            (quadrature mode): the lumped mass is ``rho * node_volume``.
        floor: the floor applied; n_floored: nodes (or quadrature points) raised to it
            (global count); quadrature_degree: None or q.
    """

    nodal: np.ndarray
    cell: np.ndarray
    cell_function: object
    p1_function: object
    node_volume: object
    floor: float
    n_floored: int
    quadrature_degree: object = None


def continuum_weight(V, cells: np.ndarray, X: np.ndarray, weight, floor: float = WEIGHT_FLOOR,
                     quadrature_degree=None) -> ContinuumWeight:
    """Evaluate and floor the weight (collective under MPI).

    Args:
        V: the solver's P1 vector FunctionSpace. cells: (nc, 4) owned cells (node indices).
        X: (nn, 3) reference node coordinates (m), owned + ghost.
        weight: callable ``w(x)`` with x of shape (3, k) (m) returning (k,) values in
            [0, 1]; or an array (nn,) of nodal values (local nodes, owned + ghost); or a
            number (a constant weight). Quadrature mode needs the callable (or a number).
        floor: smallest weight kept, in (0, 1].
        quadrature_degree: None (P1 interpolant) or q >= 1 (see module docstring).

    Raises:
        InputError: weight not callable or of the wrong shape, non-finite, outside [0, 1];
            floor outside (0, 1]; quadrature without a callable; q not an integer >= 1.
    """
    from mpi4py import MPI

    if not (isinstance(floor, (int, float)) and 0.0 < floor <= 1.0):
        raise InputError(f"weight_floor: must lie in (0, 1], got {floor!r}")
    comm = V.mesh.comm
    n_owned = V.dofmap.index_map.size_local
    values = _values_at(weight, X, "weight")
    n_floored = comm.allreduce(int((values[:n_owned] < floor).sum()), op=MPI.SUM)
    nodal = np.maximum(values, floor)
    if quadrature_degree is None:
        from dolfinx import fem

        fun = fem.Function(V, name="continuum_weight")
        fun.x.array[:] = np.repeat(nodal, 3)
        cell = nodal[cells].mean(axis=1)
        return ContinuumWeight(nodal, cell, _dg0(V.mesh, cell), fun, None, float(floor),
                               n_floored)
    q = quadrature_degree
    if not (isinstance(q, int) and q >= 1):
        raise InputError(f"weight_quadrature: degree must be an integer >= 1, got {q!r}")
    if not callable(weight) and np.ndim(weight) != 0:
        raise InputError("weight: quadrature mode needs a callable w(x) (or a constant)")
    cell, node_volume, n_q = _quadrature(V, cells, X, weight, floor, q)
    return ContinuumWeight(nodal, cell, _dg0(V.mesh, cell), None, node_volume, float(floor),
                           comm.allreduce(n_q, op=MPI.SUM), q)


def _values_at(weight, X, key):
    """w at points X (k, 3): (k,) checked values."""
    if callable(weight):
        values = np.asarray(weight(np.ascontiguousarray(X.T)), dtype=float)
        values = np.broadcast_to(values, (len(X),)) if values.ndim == 0 else values
    else:
        values = np.asarray(weight, dtype=float)
        values = np.full(len(X), float(values)) if values.ndim == 0 else values
    if values.shape != (len(X),):
        raise InputError(f"{key}: expected {len(X)} nodal values (or a callable of x (3, k) "
                         f"returning (k,)), got shape {values.shape}")
    if not np.all(np.isfinite(values)):
        raise InputError(f"{key}: values must be finite")
    if values.min(initial=0.0) < 0.0 or values.max(initial=0.0) > 1.0:
        raise InputError(f"{key}: values must lie in [0, 1], got [{values.min():.6g}, "
                         f"{values.max():.6g}]")
    return values


def _quadrature(V, cells, X, weight, floor, q):
    """Cell means (nc,) and nodal ``∫ w N_I dΩ`` (nn,) (m^3, summed over ranks) from w at
    the degree-q points of every owned cell; and the count of floored points."""
    import basix

    from fem.bcs import sum_to_owners

    xi, omega = basix.make_quadrature(basix.CellType.tetrahedron, q)   # (nq, 3), sum 1/6
    N = np.concatenate([1.0 - xi.sum(axis=1, keepdims=True), xi], axis=1)   # (nq, 4)
    P = X[cells]                                                           # (nc, 4, 3)
    E = P[:, 1:] - P[:, :1]                                                # (nc, 3, 3)
    det = np.abs(np.linalg.det(E))                                         # 6 V
    xq = P[:, :1] + np.einsum("qa,cai->cqi", xi, E)                        # (nc, nq, 3)
    w = _values_at(weight, xq.reshape(-1, 3), "weight").reshape(len(cells), len(omega))
    n_floored = int((w < floor).sum())
    w = np.maximum(w, floor)
    cell = (w * omega).sum(axis=1) / omega.sum()
    contrib = np.einsum("cq,q,qa->ca", w, omega, N) * det[:, None]         # (nc, 4)
    node_volume = np.zeros((len(X), 3))
    np.add.at(node_volume[:, 0], cells.ravel(), contrib.ravel())
    if V.mesh.comm.size > 1:
        node_volume = sum_to_owners(V, node_volume)
    return cell, node_volume[:, 0].copy(), n_floored


def _dg0(msh, cell):
    """DG0 Function holding the owned cells' values ``cell`` (nc,), ghosts updated."""
    from dolfinx import fem

    D = fem.FunctionSpace(msh, ("DG", 0))
    f = fem.Function(D, name="continuum_weight_cell")
    f.x.array[D.dofmap.list.array[: len(cell)]] = cell
    f.x.scatter_forward()
    return f
