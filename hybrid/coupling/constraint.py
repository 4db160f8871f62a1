"""Velocity ties of overlap automata to the interpolated continuum, with exact multipliers.

For overlap automaton a (weighted inverse mass 1/m̃_a) hosted by continuum cell e with P1
weights N_I(X_a) (fixed, from the reference configuration), the constraint is
g_a = v_a − Σ_I N_I(X_a) v_I = 0 per component. With trial half-step velocities v*, the
multipliers (impulses per unit of dt, folded into λ') solve, per component c,

    A_c λ'_c = g*_c,     A_c = diag(1/m̃_a,c) + N diag(1/M̃_I,c) Nᵀ,

and the corrections are Δv_a = −λ'_a/m̃_a, Δv_I = +(Nᵀλ')_I/M̃_I, so g = 0 after them. A_c is
symmetric positive definite (1/m̃ > 0); it is factorised once (scipy sparse LU of the
assembled matrix: its bandwidth follows the automata's order) and reused every step.
A prescribed continuum dof has 1/M̃ = 0: the automata follow it and it does not move.
A prescribed automaton component (1/m̃ = 0) is held on both sides: its row is left out of
that component's system (λ = 0 there); the continuum near it must be held by its own
conditions (e.g. rollers on a lateral face of a bar, where the automaton's row would
otherwise carry the lattice's free-surface force into the continuum's interior nodes).

A lumped (row-sum) operator is not offered: design/coupling.md measured it dissipative
and not patch-test exact.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mca.errors import InputError


class VelocityTie:
    """Exact velocity constraints between an automaton subset and continuum nodes.

    Args:
        interpolation: (n_a, n_I) sparse P1 interpolation N (rows: automata, columns:
            overlap nodes); each row's weights sum to 1.
        inv_mass_a: (n_a, 3) inverse weighted automaton masses (1/kg), > 0, or 0 on a
            prescribed component (left out of the tie).
        inv_mass_I: (n_I, 3) inverse weighted nodal masses (1/kg), >= 0 (0 = prescribed).
    """

    def __init__(self, interpolation, inv_mass_a, inv_mass_I):
        self.N = sp.csr_matrix(interpolation, dtype=float)
        self.NT = self.N.T.tocsr()
        self.inv_a = np.ascontiguousarray(inv_mass_a, float)
        self.inv_I = np.ascontiguousarray(inv_mass_I, float)
        n_a, n_I = self.N.shape
        if self.inv_a.shape != (n_a, 3) or self.inv_I.shape != (n_I, 3):
            raise InputError(f"coupling: inverse masses of shape {self.inv_a.shape}, "
                             f"{self.inv_I.shape} do not match N {self.N.shape}")
        if not np.all(self.inv_a >= 0) or np.any(np.all(self.inv_a == 0, axis=1)):
            raise InputError("coupling: every tied automaton needs a positive weighted mass "
                             "(0 only on prescribed components)")
        self._rows = [np.flatnonzero(self.inv_a[:, c] > 0) for c in range(3)]
        rows = np.asarray(self.N.sum(axis=1)).ravel()
        if n_a and np.max(np.abs(rows - 1.0)) > 1e-9:
            raise InputError(f"coupling: interpolation rows must sum to 1 (worst "
                             f"{rows[np.argmax(np.abs(rows - 1))]:.6g})")
        held = self.inv_a == 0
        self._held = held if held.any() else None
        self._solvers = self._factorise()
        self._g = np.zeros((n_a, 3))
        self._lam = np.zeros((n_a, 3))
        self.dv_a = np.zeros((n_a, 3))
        self.dv_I = np.zeros((n_I, 3))

    @property
    def n_tied(self) -> int:
        return self.N.shape[0]

    def _operator(self, c: int):
        r = self._rows[c]
        Nr = self.N[r]
        A = sp.diags(self.inv_a[r, c]) + Nr @ sp.diags(self.inv_I[:, c]) @ Nr.T
        return A.tocsc()

    def _factorise(self):
        """One factorisation per distinct component operator (usually one for all three)."""
        solvers, seen = [], {}
        for c in range(3):
            key = (self.inv_a[:, c].tobytes(), self.inv_I[:, c].tobytes())
            if key not in seen:
                A = self._operator(c)
                if A.shape[0]:
                    seen[key] = ("lu", spla.splu(A))
                else:
                    seen[key] = ("diag", np.zeros(0))
            solvers.append(seen[key])
        return solvers

    def residual(self, v_a: np.ndarray, v_I: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """g = v_a − N v_I, (n_a, 3) (m/s)."""
        out = self._g if out is None else out
        out[:] = v_a
        out -= self.N @ v_I
        if self._held is not None:
            out[self._held] = 0.0              # held components are not tied
        return out

    def solve(self, v_a: np.ndarray, v_I: np.ndarray):
        """Velocity corrections (dv_a (n_a, 3), dv_I (n_I, 3)) that make g vanish.

        Returns views of internal buffers (valid until the next call).
        """
        g = self.residual(v_a, v_I)
        for c, (kind, op) in enumerate(self._solvers):
            r = self._rows[c]
            if kind == "diag":
                self._lam[:, c] = 0.0
            elif len(r) == self.n_tied:
                self._lam[:, c] = op.solve(g[:, c])
            else:
                self._lam[:, c] = 0.0
                self._lam[r, c] = op.solve(g[r, c])
        np.multiply(self._lam, self.inv_a, out=self.dv_a)
        np.negative(self.dv_a, out=self.dv_a)
        np.multiply(self.NT @ self._lam, self.inv_I, out=self.dv_I)
        return self.dv_a, self.dv_I
