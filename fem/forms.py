"""Shared small-strain elasticity forms: moduli conversion, strain, stress, K and M, lumped mass.

Plain floats in (SI units: Pa, kg/m^3), UFL forms or PETSc objects out; nothing here knows about
automata. Lumped mass: P1 row sum (exact row sum of the consistent mass, see
design/dolfinx-0.5-notes.md §1), HRZ diagonal scaling for P2 and higher (row sums of the P2
consistent mass are negative at the vertices).
"""
from __future__ import annotations

import math

from fem.errors import InputError

_MODULI = ("E", "nu", "K", "G")


def lame(K: float, G: float) -> tuple[float, float]:
    """Lamé constants from bulk and shear modulus.

    .. math:: \\lambda = K - \\tfrac{2}{3} G, \\quad \\mu = G

    Args:
        K: bulk modulus (Pa).
        G: shear modulus (Pa).

    Returns:
        ``(lmbda, mu)`` in Pa.
    """
    return K - 2.0 * G / 3.0, G


def _check_value(key: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{key}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{key}: must be finite, got {value!r}")
    if key == "nu":
        if not -1.0 < v < 0.5:
            raise InputError(f"nu: Poisson's ratio must lie in (-1, 0.5), got {v:g}")
    elif v <= 0.0:
        raise InputError(f"{key}: modulus must be positive, got {v:g} Pa")
    return v


def moduli_from(E=None, nu=None, K=None, G=None) -> tuple[float, float]:
    """Bulk and shear modulus from exactly two of E, nu, K, G (isotropic linear elasticity).

    Args:
        E: Young's modulus (Pa), > 0.
        nu: Poisson's ratio, in (-1, 0.5).
        K: bulk modulus (Pa), > 0.
        G: shear modulus (Pa), > 0.

    Returns:
        ``(K, G)`` in Pa.

    Raises:
        InputError: naming the key, if a value is missing, non-numeric, out of range, if not
            exactly two are given, or if the pair implies a non-positive K or G
            (e.g. E >= 3G, i.e. nu >= 0.5).
    """
    given = {k: v for k, v in zip(_MODULI, (E, nu, K, G)) if v is not None}
    if len(given) != 2:
        names = ", ".join(given) or "none"
        raise InputError(
            f"material: give exactly two elastic constants among E, nu, K, G (got {names}); "
            "e.g. E=210e9,nu=0.3 or K=175e9,G=80.8e9")
    vals = {k: _check_value(k, v) for k, v in given.items()}
    pair = frozenset(vals)
    E_, nu_, K_, G_ = (vals.get(k) for k in _MODULI)
    if pair == {"K", "G"}:
        K_out, G_out = K_, G_
    elif pair == {"E", "nu"}:
        K_out, G_out = E_ / (3.0 * (1.0 - 2.0 * nu_)), E_ / (2.0 * (1.0 + nu_))
    elif pair == {"E", "G"}:
        if E_ >= 3.0 * G_:
            raise InputError(f"E: E={E_:g} >= 3G={3 * G_:g} implies nu >= 0.5 (K not positive)")
        K_out, G_out = E_ * G_ / (3.0 * (3.0 * G_ - E_)), G_
    elif pair == {"K", "nu"}:
        K_out, G_out = K_, 3.0 * K_ * (1.0 - 2.0 * nu_) / (2.0 * (1.0 + nu_))
    elif pair == {"G", "nu"}:
        K_out, G_out = 2.0 * G_ * (1.0 + nu_) / (3.0 * (1.0 - 2.0 * nu_)), G_
    else:  # {"E", "K"}
        if E_ >= 9.0 * K_:
            raise InputError(f"E: E={E_:g} >= 9K={9 * K_:g} implies a non-positive shear modulus")
        K_out, G_out = K_, 3.0 * K_ * E_ / (9.0 * K_ - E_)
    return K_out, G_out


def strain(u):
    """Small-strain tensor ``sym(grad u)`` (UFL, dimensionless)."""
    import ufl

    return ufl.sym(ufl.grad(u))


def linear_stress(u, K: float, G: float):
    """Linear isotropic (Hooke) stress of displacement ``u`` (UFL, Pa).

    .. math:: \\sigma = \\lambda\\,\\mathrm{tr}(\\varepsilon) I + 2\\mu\\,\\varepsilon
    """
    import ufl

    lmbda, mu = lame(K, G)
    eps = strain(u)
    return lmbda * ufl.tr(eps) * ufl.Identity(len(u)) + 2.0 * mu * eps


def stiffness_form(V, K: float, G: float, weight=None):
    """Bilinear stiffness form ``weight inner(sigma(u), eps(w)) dx`` on vector space ``V``
    (UFL); ``weight`` a dimensionless UFL scalar (e.g. a P1 coefficient), default none."""
    import ufl

    u, w = ufl.TrialFunction(V), ufl.TestFunction(V)
    density = ufl.inner(linear_stress(u, K, G), strain(w))
    return (density if weight is None else weight * density) * ufl.dx


def mass_form(V, rho):
    """Consistent mass bilinear form ``rho inner(u, w) dx`` (UFL); rho in kg/m^3 (float or UFL)."""
    import ufl

    u, w = ufl.TrialFunction(V), ufl.TestFunction(V)
    return rho * ufl.inner(u, w) * ufl.dx


def lumped_mass(V, rho):
    """Diagonal (lumped) mass of vector space ``V`` as a ghosted PETSc Vec (kg per dof).

    Degree 1: row sum of the consistent mass, assembled as ``rho inner(1, w) dx``.
    Degree >= 2: HRZ lumping — the consistent diagonal scaled so that each displacement
    component carries the body's total mass (row sums would be negative at P2 vertices).

    Args:
        V: dolfinx vector FunctionSpace (Lagrange).
        rho: density in kg/m^3 (float, or a UFL expression e.g. a DG0 Function).

    Returns:
        PETSc Vec with ghosts, ghost values up to date (``ghostUpdate`` forward done):
        ``vec.array`` holds the owned dofs, ``vec.localForm().array`` owned + ghosts in the
        layout of ``Function.x.array`` of ``V``.
    """
    import numpy as np
    import ufl
    from dolfinx import fem
    from dolfinx.fem import petsc as fpetsc
    from petsc4py import PETSc

    if not isinstance(rho, ufl.core.expr.Expr):
        if not float(rho) > 0.0:
            raise InputError(f"rho: density must be positive, got {rho!r}")
    msh = V.mesh
    w = ufl.TestFunction(V)
    degree = V.ufl_element().degree()
    gdim = V.num_sub_spaces or 1
    if degree == 1:
        one = fem.Constant(msh, PETSc.ScalarType((1.0,) * gdim)) if gdim > 1 else 1.0
        form = fem.form(rho * ufl.inner(one, w) * ufl.dx)
        m = fpetsc.create_vector(form)
        with m.localForm() as ml:
            ml.set(0.0)
        fpetsc.assemble_vector(m, form)
        m.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    else:
        M = fpetsc.assemble_matrix(fem.form(mass_form(V, rho)))
        M.assemble()
        u_tmp = fem.Function(V)
        m = u_tmp.vector.copy()
        M.getDiagonal(m)
        M.destroy()
        total = msh.comm.allreduce(
            fem.assemble_scalar(fem.form(rho * ufl.dx(domain=msh))), op=_mpi_sum())
        diag_sum = m.sum()  # over owned dofs of all ranks, all components
        m.scale(gdim * total / diag_sum)
    m.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
    if not np.all(m.array_r[: V.dofmap.index_map.size_local * V.dofmap.index_map_bs] > 0.0):
        raise InputError("mesh: lumped mass has non-positive entries (degenerate cells?)")
    return m


def _mpi_sum():
    from mpi4py import MPI

    return MPI.SUM
