"""A mock participant: a lumped-mass linear network M a = f_ext − K u, leapfrog, 1-D in x.

Two factories build the sides of the 1-D prototype of design/coupling.md: a weighted chain
of automata (spacing d, spring E A / d scaled by α at the midpoint, mass ρ A d scaled by α)
and a weighted P1 bar (element stiffness scaled by the mean of (1 − α) over the element
with 2-point Gauss quadrature, lumped mass ∫(1 − α) ρ A N_I). Motion is along x only; the y
and z dofs carry the same masses and stay at rest.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp


class LinearNetwork:
    """Leapfrog participant over the protocol (hybrid.coupling.protocol.Participant)."""

    def __init__(self, X, mass, K, overlap, fixed=()):
        self.X = np.asarray(X, float)                 # (n,) reference positions (m)
        self.m = np.asarray(mass, float)              # (n,) weighted masses (kg)
        self.K = sp.csr_matrix(K)                     # (n, n) weighted stiffness (N/m)
        self.idx = np.asarray(overlap, np.int64)      # overlap subset
        self.free = np.ones(len(self.X), bool)
        self.free[list(fixed)] = False
        self.u = np.zeros(len(self.X))
        self.v = np.zeros(len(self.X))                # half-step velocity
        self._u_n = self.u.copy()
        self._v_old = self.v.copy()
        self.f_ext = np.zeros(len(self.X))

    def stable_dt(self) -> float:
        lam = sp.linalg.eigsh(sp.diags(1 / self.m) @ self.K, k=1, which="LM",
                              return_eigenvectors=False)[0]
        return 2.0 / np.sqrt(lam)

    def request_energies(self):
        """Energies are always at hand."""

    def kick(self, dt):
        self._u_n[:] = self.u
        self._v_old[:] = self.v
        a = (self.f_ext - self.K @ self.u) / self.m
        self.v += dt * a * self.free

    def overlap_velocity(self, out):
        out[:] = 0.0
        out[:, 0] = self.v[self.idx]
        return out

    def correct_overlap_velocity(self, dv):
        self.v[self.idx] += dv[:, 0] * self.free[self.idx]

    def drift(self, dt):
        self.u += dt * self.v

    def overlap_inverse_mass(self):
        inv = (1.0 / self.m[self.idx]) * self.free[self.idx]
        return np.repeat(inv[:, None], 3, axis=1)

    def energies(self):
        """Energies at the level of the last kick, t_n, in the form leapfrog conserves exactly
        for a linear system: ½ v_{n−½}·M v_{n+½} + ½ u_n·K u_n (also under linear ties)."""
        kin = 0.5 * float(np.sum(self.m * self._v_old * self.v))
        pot = 0.5 * float(self._u_n @ (self.K @ self._u_n))
        return {"kinetic": kin, "elastic": pot, "total": kin + pot}

    def checkpoint(self):
        return {k: getattr(self, k).copy() for k in ("u", "v", "_u_n", "_v_old")}

    def restore(self, state):
        for k, val in state.items():
            getattr(self, k)[:] = val


def weighted_chain(n, d, E, rho, area, alpha, x0=0.0):
    """Automata at X = x0 + a d, a = 0..n−1; ``alpha(X)`` the overlap weight (on arrays)."""
    X = x0 + np.arange(n) * d
    w = alpha(X)
    k = E * area / d * alpha(0.5 * (X[1:] + X[:-1]))
    K = sp.diags([np.r_[k, 0] + np.r_[0, k], -k, -k], [0, 1, -1], shape=(n, n))
    return X, rho * area * d * w, K


def weighted_bar(x0, n_el, h, E, rho, area, alpha):
    """P1 bar of ``n_el`` elements of length ``h`` from ``x0``, weights 1 − α at 2 Gauss points."""
    X = x0 + np.arange(n_el + 1) * h
    gp = np.array([0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0)])
    rows, cols, vals = [], [], []
    mass = np.zeros(n_el + 1)
    for e in range(n_el):
        xq = X[e] + gp * h
        beta = 1.0 - alpha(xq)
        ke = E * area / h * beta.mean()
        for (i, j, s) in ((e, e, 1), (e + 1, e + 1, 1), (e, e + 1, -1), (e + 1, e, -1)):
            rows.append(i), cols.append(j), vals.append(s * ke)
        N = np.stack([1 - gp, gp])                     # (2 nodes, 2 points)
        mass[e:e + 2] += rho * area * h * 0.5 * (N * beta).sum(axis=1)
    K = sp.csr_matrix((vals, (rows, cols)), shape=(n_el + 1, n_el + 1))
    return X, mass, K


def p1_interpolation(points, nodes):
    """(n_points, n_nodes) linear interpolation from 1-D ``nodes`` (sorted) to ``points``."""
    e = np.clip(np.searchsorted(nodes, points, side="right") - 1, 0, len(nodes) - 2)
    t = (points - nodes[e]) / (nodes[e + 1] - nodes[e])
    rows = np.r_[np.arange(len(points)), np.arange(len(points))]
    return sp.csr_matrix((np.r_[1 - t, t], (rows, np.r_[e, e + 1])),
                         shape=(len(points), len(nodes)))
