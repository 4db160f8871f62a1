"""Reference (dolfinx form/Expression) path of the hypoelastic internal force — slow, for tests.

The same step as fem/kernels.py, computed the dolfinx way: the mesh geometry is moved to the
mid-step (then current) configuration, ``grad v`` is evaluated by a compiled
``fem.Expression`` at the one-point quadrature, the Jaumann/Hughes–Winget update is plain
numpy (``jaumann_update_numpy``, the reference of the numba kernel), and the force is
``assemble_vector(inner(sigma, grad w) dx)`` with sigma in a Quadrature space
(design/dolfinx-0.5-notes.md §1). The mesh geometry is restored after each call.
"""
from __future__ import annotations

import numpy as np

from fem.explicit import _tensor, _voigt


def jaumann_update_numpy(sigma6, L, dt, lmbda, mu, jaumann=True):
    """Hughes–Winget update ``Q_h (Q_h sigma Q_h^T + dt C:D) Q_h^T`` in numpy.

    ``Q = (I - dt/2 W)^-1 (I + dt/2 W)`` turns by theta with ``tan(theta/2) = |dt/2 w|``;
    ``Q_h``, the Cayley transform of the same skew scaled to ``tan(theta/4)``, is its half
    (``Q_h Q_h = Q``): the increment, measured on the mid-step configuration, is turned by
    the second half to the end configuration (fem/kernels.py).

    Args:
        sigma6: (nc, 6) stress (Pa), Voigt xx yy zz yz xz xy. L: (nc, 3, 3) velocity
        gradient (1/s). dt: s. lmbda, mu: Pa. jaumann: False drops Q.

    Returns:
        (nc, 6) updated stress (Pa).
    """
    D = 0.5 * (L + L.transpose(0, 2, 1))
    W = 0.5 * (L - L.transpose(0, 2, 1))
    S = _tensor(sigma6)
    trD = np.trace(D, axis1=1, axis2=2)
    dS = dt * (lmbda * trD[:, None, None] * np.eye(3) + 2.0 * mu * D)
    if not jaumann:
        return _voigt(S + dS)
    eye = np.eye(3)
    A = 0.5 * dt * W
    t = np.sqrt(0.5 * np.einsum("kij,kij->k", A, A))          # |a| = tan(theta/2)
    Ah = A * (1.0 / (1.0 + np.sqrt(1.0 + t * t)))[:, None, None]   # tan(theta/4)
    Qh = np.linalg.solve(eye - Ah, eye + Ah)
    QhT = Qh.transpose(0, 2, 1)
    return _voigt(Qh @ (Qh @ S @ QhT + dS) @ QhT)


class FormPath:
    """dolfinx Expression + assembled-form implementation for an ExplicitSolver."""

    def __init__(self, solver):
        import basix
        import ufl
        from dolfinx import fem

        self.s = solver
        msh = solver.msh
        self.geom0 = msh.geometry.x.copy()
        self.node_of_geom = solver.geom_to_node
        pts, _ = basix.make_quadrature(basix.CellType.tetrahedron, 1)
        self.v_fun = fem.Function(solver.V)
        self.grad_v = fem.Expression(ufl.grad(self.v_fun), pts)
        Qe = ufl.TensorElement("Quadrature", msh.ufl_cell(), degree=1, quad_scheme="default",
                               shape=(3, 3))
        self.sq = fem.Function(fem.FunctionSpace(msh, Qe))
        md = {"quadrature_degree": 1, "quadrature_scheme": "default"}
        w = ufl.TestFunction(solver.V)
        self.f_form = fem.form(ufl.inner(self.sq, ufl.grad(w)) * ufl.dx(metadata=md))
        DG0 = fem.FunctionSpace(msh, ("DG", 0))
        self.vol_form = fem.form(ufl.TestFunction(DG0) * ufl.dx)
        self.dg_of_cell = DG0.dofmap.list.array[: solver.n_cells]
        self.cells = np.arange(solver.n_cells, dtype=np.int32)

    def _move(self, disp):
        """Place the mesh geometry at X + disp (disp: (nn, 3) nodal, m)."""
        self.s.msh.geometry.x[:] = self.geom0 + disp[self.node_of_geom]

    def _restore(self):
        self.s.msh.geometry.x[:] = self.geom0

    def stress_update(self, dt, sigma6):
        """sigma^n -> sigma^{n+1} in place; returns -1 (inversion is checked by the kernels)."""
        s = self.s
        u2, v2 = s.u.x.array.reshape(-1, 3), s.v.x.array.reshape(-1, 3)
        self.v_fun.x.array[:] = s.v.x.array
        self._move((u2 - 0.5 * dt * v2) if s.updated else 0.0 * u2)
        try:
            L = self.grad_v.eval(self.cells).reshape(-1, 3, 3)
        finally:
            self._restore()
        sigma6[:] = jaumann_update_numpy(sigma6, L, dt, s.lmbda, s.mu, s.objective)
        return -1

    def internal_force(self, sigma6, f):
        """Assemble ``inner(w_c sigma, grad w) dx`` on the current configuration into Function f
        (local part, ghosts not yet summed; w_c the cell weight, 1 without a weight); returns
        the (weighted) complementary energy (J)."""
        from dolfinx import fem

        s = self.s
        u2 = s.u.x.array.reshape(-1, 3)
        S = _tensor(sigma6)
        # continuum weight (fem/weights.py): the cell mean of w multiplies force and energy
        w = np.ones(s.n_cells) if s.weight is None else s.weight.cell
        self.sq.x.array[: 9 * s.n_cells] = (w[:, None, None] * S).reshape(-1)
        self._move(u2 if s.updated else 0.0 * u2)
        try:
            f.x.array[:] = 0.0
            fem.assemble_vector(f.x.array, self.f_form)
            vol = fem.assemble_vector(self.vol_form).array[self.dg_of_cell]
        finally:
            self._restore()
        K = s.lmbda + 2.0 * s.mu / 3.0
        p = np.trace(S, axis1=1, axis2=2) / 3.0
        dev = S - p[:, None, None] * np.eye(3)
        return float(np.sum(w * vol * (p * p / (2 * K)
                                       + np.einsum("kij,kij->k", dev, dev) / (4 * s.mu))))
