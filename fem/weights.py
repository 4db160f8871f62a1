"""Energy weight of the continuum in an overlap (bridging domain): one P1 field w(x) in [0, 1].

The continuum's Hamiltonian becomes ``∫ w (½ ρ |v|² + W(ε)) dΩ``; in the solver this is

* lumped mass ``M̃_I = ∫ w ρ N_I dΩ`` (assembled with w as a P1 coefficient: exact);
* internal force and stored energy weighted per cell by the cell mean of w, which is
  ``∫_e w dΩ / V_e`` for P1 w: exact for the one-point P1 stress (constant per cell);
* stiffness ``K̃ = ∫ w σ(u):ε(v) dΩ`` for the linear path, the stable step and β damping;
* dashpots (absorbing faces) scaled by the nodal w (impedance w ρ c; exact for w constant
  over the face, first order otherwise).

For the coupling w = 1 - α with α the discrete side's weight. **Floor:** nodal values are
raised to at least ``floor`` (default 1e-6). A node whose whole support has w = 0 would
otherwise get zero mass (a division by zero in the step and an infinite entry in the
coupling's constraint matrix). Mass and force share the floored field, so where w = floor
everywhere both scale by the same factor: the stable step stays that of the unweighted
mesh, and the continuum keeps only 1e-6 of its energy there. Where w reaches 0 only at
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
    """The floored P1 weight on one rank.

    Attributes:
        nodal: (nn,) nodal values of w, owned + ghost nodes, floored.
        cell: (nc,) per owned cell, the mean of its four nodal values (= cell mean of w).
        function: dolfinx Function of the vector P1 space with every component equal to w
            (UFL coefficient ``function[0]`` in the weighted forms).
        floor: the floor applied; n_floored: nodes raised to it (global count).
    """

    nodal: np.ndarray
    cell: np.ndarray
    function: object
    floor: float
    n_floored: int


def continuum_weight(V, cells: np.ndarray, X: np.ndarray, weight, floor: float = WEIGHT_FLOOR,
                     ) -> ContinuumWeight:
    """Evaluate and floor the weight on the local nodes (collective under MPI).

    Args:
        V: the solver's P1 vector FunctionSpace. cells: (nc, 4) owned cells (node indices).
        X: (nn, 3) reference node coordinates (m), owned + ghost.
        weight: callable ``w(x)`` with x of shape (3, k) (m) returning (k,) values in
            [0, 1]; or an array (nn,) of nodal values (local nodes, owned + ghost); or a
            number (a constant weight).
        floor: smallest nodal weight kept, in (0, 1].

    Raises:
        InputError: weight not callable or of the wrong shape, non-finite, outside [0, 1];
            floor outside (0, 1].
    """
    from dolfinx import fem
    from mpi4py import MPI

    if not (isinstance(floor, (int, float)) and 0.0 < floor <= 1.0):
        raise InputError(f"weight_floor: must lie in (0, 1], got {floor!r}")
    if callable(weight):
        values = np.asarray(weight(np.ascontiguousarray(X.T)), dtype=float)
        values = np.broadcast_to(values, (len(X),)) if values.ndim == 0 else values
    else:
        values = np.asarray(weight, dtype=float)
        values = np.full(len(X), float(values)) if values.ndim == 0 else values
    if values.shape != (len(X),):
        raise InputError(f"weight: expected {len(X)} nodal values (or a callable of x (3, k) "
                         f"returning (k,)), got shape {values.shape}")
    if not np.all(np.isfinite(values)):
        raise InputError("weight: values must be finite")
    if values.min(initial=0.0) < 0.0 or values.max(initial=0.0) > 1.0:
        raise InputError(f"weight: values must lie in [0, 1], got [{values.min():.6g}, "
                         f"{values.max():.6g}]")
    n_owned = V.dofmap.index_map.size_local
    n_floored = V.mesh.comm.allreduce(int((values[:n_owned] < floor).sum()), op=MPI.SUM)
    nodal = np.maximum(values, floor)
    fun = fem.Function(V, name="continuum_weight")
    fun.x.array[:] = np.repeat(nodal, 3)
    return ContinuumWeight(nodal, nodal[cells].mean(axis=1), fun, float(floor), n_floored)
