"""Lowest eigenpairs of a symmetric pencil K x = λ M x given as a scipy CSR matrix and a
diagonal: SLEPc Krylov–Schur with shift-and-invert through a MUMPS Cholesky factorisation,
serial (PETSc.COMM_SELF).

For operators assembled outside dolfinx (hybrid/ hands it other discretisations' pencils):
the solver of :mod:`fem.modal` without the mesh. Measured on a 63 882-DOF pencil of a
1 × 0.1 × 0.1 m bar (a lattice, 80 nonzeros per row; machine shared): 33 s and 0.9 GB against
74 s and 2.2 GB for scipy's SuperLU shift-and-invert.
"""
from __future__ import annotations

import numpy as np

from fem.errors import NumericalError


def available() -> bool:
    """True when slepc4py (and petsc4py) import."""
    try:
        import petsc4py  # noqa: F401
        import slepc4py  # noqa: F401
    except ImportError:
        return False
    return True


def _petsc_aij(A):
    from petsc4py import PETSc

    A = A.tocsr()
    mat = PETSc.Mat().createAIJ(size=A.shape, comm=PETSc.COMM_SELF,
                                csr=(A.indptr.astype(PETSc.IntType), A.indices.astype(PETSc.IntType),
                                     np.ascontiguousarray(A.data, dtype=PETSc.ScalarType)))
    mat.assemble()
    return mat


def lowest_eigenpairs(K, M_diag, nev: int, shift: float = 0.0, tol: float = 1e-10):
    """The ``nev`` eigenpairs nearest ``shift`` (1/s² for a stiffness/mass pencil).

    Args:
        K: (n, n) scipy.sparse symmetric matrix; M_diag: (n,) positive diagonal of M.
        nev: number of pairs; shift: σ of the shift-and-invert (K − σM must be definite
            for the Cholesky: σ below the lowest eigenvalue); tol: SLEPc relative tolerance.

    Returns:
        (λ (nev,) ascending, X (n, nev) M-orthonormal columns).

    Raises:
        NumericalError: fewer than ``nev`` pairs converged.
    """
    import scipy.sparse as sp
    from petsc4py import PETSc

    from fem.modal import _solve as solve_shift_invert

    Kp = _petsc_aij(K)
    Kp.setOption(PETSc.Mat.Option.SYMMETRIC, True)
    Mp = _petsc_aij(sp.diags(np.asarray(M_diag, float)))
    eps = solve_shift_invert(Kp, Mp, nev, shift, tol)   # the modal analysis' solver
    nconv = eps.getConverged()
    if nconv < nev:
        raise NumericalError(f"eigen: SLEPc converged {nconv} of {nev} pairs (shift {shift:g}); "
                             "try fewer modes")
    vr, _ = Kp.createVecs()
    pairs = []
    for i in range(nconv):
        lam = eps.getEigenpair(i, vr).real
        pairs.append((lam, vr.getArray().copy()))
    for obj in (eps, Kp, Mp, vr):
        obj.destroy()
    pairs.sort(key=lambda p: p[0])
    pairs = pairs[:nev]
    return np.array([p[0] for p in pairs]), np.column_stack([p[1] for p in pairs])
