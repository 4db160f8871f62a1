"""Eigenfrequencies of the linearised lattice: K φ = ω² M φ by shift-and-invert Lanczos.

scipy.sparse.linalg.eigsh with a sparse LU of K − σM (SuperLU on the reverse Cuthill–McKee
order: a lattice bar factorises as a band); another solver of the same pencil can be
passed in (hybrid/ passes fem.eigen's SLEPc + MUMPS Cholesky when it is there). σ = 0
when DOF are removed (a clamped face makes K definite); for a free body σ is slightly
negative so that the rigid modes (ω = 0) are found without factorising a singular matrix.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError, NumericalError


@dataclass
class Modes:
    """Result of :func:`eigenmodes` (ascending frequency).

    Attributes:
        frequencies_hz: (k,) ω/2π (Hz).
        omega2: (k,) eigenvalues ω² (1/s²).
        vectors: (ndof, k) M-orthonormal eigenvectors on the model's DOF.
        residuals: (k,) backward errors ‖K φ − ω² M φ‖ / ((‖K‖∞ + ω² ‖M‖∞) ‖φ‖).
        shift: σ used (1/s²).
        wall_s: {"factorise+solve": s}.
    """

    frequencies_hz: np.ndarray
    omega2: np.ndarray
    vectors: np.ndarray
    residuals: np.ndarray
    shift: float
    wall_s: dict = field(default_factory=dict)


def _operator_inverse(A):
    """LinearOperator applying A⁻¹ (A symmetric) through one SuperLU factorisation.

    The DOF are first put in reverse Cuthill–McKee order and factorised in that order
    (``NATURAL``): a lattice bar then factorises as a band of the section's width. Measured
    (FCC bar 1 × 0.1 × 0.1 m, d = 1/70 m, 29 400 DOF): 7.5 s and fill 4.2e7 against 27 s /
    5.6e7 for COLAMD and 68 s / 4.7e7 for the symmetric minimum-degree mode.
    """
    from scipy.sparse.csgraph import reverse_cuthill_mckee
    from scipy.sparse.linalg import LinearOperator, splu

    perm = reverse_cuthill_mckee(A.tocsr(), symmetric_mode=True)
    lu = splu(A.tocsr()[perm][:, perm].tocsc(), permc_spec="NATURAL")

    def solve(b):
        x = np.empty_like(b)
        x[perm] = lu.solve(np.ascontiguousarray(b[perm]))
        return x

    return LinearOperator(A.shape, matvec=solve, dtype=float), lu


def eigenmodes(model, n_modes: int, free_body: bool | None = None, tol: float = 1e-10,
               solver=None) -> Modes:
    """The ``n_modes`` lowest modes of a :class:`mca.linear.LinearModel`.

    Args:
        model: the linearised lattice (mca.linear.linearize).
        n_modes: number of modes (< ndof).
        free_body: True if nothing is fixed (rigid modes expected; a negative shift);
            default: True when the model kept every DOF of the system.
        tol: Lanczos relative tolerance.
        solver: None (scipy, here) or a callable ``(K, M_diag, k, shift, tol) -> (λ (k,),
            X (ndof, k))`` solving the same pencil (e.g. fem.eigen.lowest_eigenpairs, which
            hybrid/ may pass: mca/ imports no PETSc).

    Raises:
        InputError: n_modes out of range. NumericalError: K − σM singular (a mechanism: a
        free body with σ = 0, or a part connected by nothing) or no convergence.
    """
    import scipy.sparse as sp

    k = int(n_modes)
    if not 1 <= k < model.ndof:
        raise InputError(f"modes: must be between 1 and {model.ndof - 1} (the free DOF), got {n_modes}")
    if free_body is None:
        free_body = model.ndof == model.n_automata * model.dofs_per_automaton
    M = sp.diags(model.M).tocsr()
    shift = 0.0
    if free_body:
        shift = -1e-8 * float(abs(model.K).sum(axis=1).max()) / float(model.M.max())
    t0 = time.perf_counter()
    if solver is not None:
        lam, vec = solver(model.K, model.M, k, shift, tol)
    else:
        lam, vec = _scipy_pairs(model, M, k, shift, tol)
    wall = time.perf_counter() - t0
    order = np.argsort(lam)
    lam, vec = lam[order], vec[:, order]
    # backward error ‖Kφ − λMφ‖ / ((‖K‖∞ + |λ| ‖M‖∞) ‖φ‖): meaningful for rigid modes too
    k_norm = float(abs(model.K).sum(axis=1).max())
    res = np.linalg.norm(model.K @ vec - (model.M[:, None] * vec) * lam, axis=0) / (
        (k_norm + np.abs(lam) * model.M.max()) * np.linalg.norm(vec, axis=0))
    freqs = np.sqrt(np.maximum(lam, 0.0)) / (2.0 * math.pi)
    return Modes(frequencies_hz=freqs, omega2=lam, vectors=vec, residuals=res, shift=shift,
                 wall_s={"factorise+solve": wall})


def _scipy_pairs(model, M, k: int, shift: float, tol: float):
    """(λ, X) by ARPACK shift-and-invert with the SuperLU factorisation of K − σM."""
    from scipy.sparse.linalg import ArpackNoConvergence, eigsh

    try:
        op, _ = _operator_inverse((model.K - shift * M).tocsc())
    except RuntimeError as exc:         # SuperLU: "Factor is exactly singular"
        raise NumericalError(f"modal: K − σM is singular at σ = {shift:g} ({exc}); likely cause: "
                             "a free body without --fixed faces, or automata bonded to nothing") from None
    v0 = np.random.default_rng(0).standard_normal(model.ndof)   # reproducible start
    try:
        return eigsh(model.K, k=k, M=M, sigma=shift, which="LM", OPinv=op, tol=tol, v0=v0)
    except ArpackNoConvergence as exc:
        raise NumericalError(f"modal: ARPACK did not converge ({len(exc.eigenvalues)} of {k} "
                             "modes); try fewer modes") from None
