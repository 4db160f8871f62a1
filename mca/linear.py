"""The MCA lattice linearised about its reference state: sparse stiffness and diagonal mass.

For small motions about the unstressed lattice (positions ``reference_positions``, zero pair
history, every ξ̄ = 0) the step's generalised forces are ``f = −K x`` with x the displacement
u_i (m) and, with explicit rotation, the rotation θ_i (rad) of every automaton. ``K`` is
assembled here from the laws the compiled step uses (design/mca-model.md §3–5,
mca/kernels/sweep.py), each written as the step evaluates it, not from an energy, so that
its symmetry is a result (checked) and not an assumption:

* central many-body law: σ_p = −k_p δr_p + β_p B_a ξ̄_a + (1 − β_p) B_b ξ̄_b with the series
  stiffness k_p = c_a β_p, β_p = c_b/(c_a + c_b), δr_p = n_p·(u_b − u_a), and
  ξ̄_i = Σ_p m_ip ∂ξ⁰_ip/∂r δr_p / (N_i − n_free,i B_i/(2G_i)) (free directions at zero
  traction; m_ip the bond directions the pair stands for at i, 1 except for the interface
  bonds of a group, n_free,i = N_i − Σ_p m_ip); force S_p σ_p n_p on b, minus it on a, S_p
  the pair's contact area (the prestress term σ ∂n/∂x vanishes at σ = 0);
* shear of linked pairs (incremental law over one interval from zero history, which at
  linear order is the integrated law of any path): τ_p = −(G_a + G_b) s_p with the slip of
  the contact points s_p = P_p(u_b − u_a)/r_p + n_p × (w_a θ_a + w_b θ_b), P_p = 1 − n nᵀ,
  w_a = q_a/r, w_b = q_b/r; force S τ on b, −S τ on a, torques −q_a n × Sτ on a and
  −q_b n × Sτ on b;
* bending/torsion (explicit rotation): M_p = k_r (θ_b − θ_a), +M on a, −M on b.

Rotation modes (the DOF per automaton):

* ``explicit``: 6 (u, θ); mass m (3 rows) and the spherical-top inertia J (3 rows).
* ``none``: 3 (u); θ = 0 in the slip (the model's rotation-free variant, which also
  resists a rigid rotation: kept for comparison).
* ``averaged``: 3 (u). The step's ω_i is the least-squares spin of i's neighbourhood,
  ω_i = I_g⁻¹ Σ_j r_ij × Δv_ij, a linear map of the velocities, so θ_i = L_i u exactly at
  linear order (I_g, r_ij at the reference), and the step turns torques T into forces by
  the transpose of that map (kernels/step.py, pass 3). Hence K = [1 Lᵀ] K₆ [1; L] with K₆
  the 6-DOF stiffness without bending (bending needs explicit rotation). No rotational
  inertia: the averaged mode integrates no J dω/dt, so the mass is m on the 3 rows.

Removed DOF: those of ``fixed`` automata and every component the system prescribes
(``bc_mask``, a driven or fixed set), as the step does not let them move.

Not linearised (refused): contacts between bodies, overlap weights. Viscosity and local
damping are dissipative (no stiffness) and are left out.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .errors import InputError, NumericalError
from .kernels import kinds as KC

#: relative asymmetry of K above which the assembly is called inconsistent
SYMMETRY_TOLERANCE = 1e-10


@dataclass
class LinearModel:
    """The linearised lattice on its free DOF.

    Attributes:
        K: (ndof, ndof) scipy.sparse CSR stiffness (N/m, N/rad, N·m/m, N·m/rad blocks).
        M: (ndof,) diagonal mass (kg on translational rows, kg·m² on rotational rows).
        automaton: (ndof,) automaton index of each DOF.
        component: (ndof,) 0..2 translation x, y, z; 3..5 rotation about x, y, z.
        rotation: the system's rotation mode.
        dofs_per_automaton: 6 (explicit) or 3 (none, averaged).
        n_automata: automata of the system (fixed ones included).
        asymmetry: max |K − Kᵀ| / max |K| of the assembled matrix (before symmetrising).
    """

    K: object
    M: np.ndarray
    automaton: np.ndarray
    component: np.ndarray
    rotation: str
    dofs_per_automaton: int
    n_automata: int
    asymmetry: float

    @property
    def ndof(self) -> int:
        return len(self.M)

    def displacements(self, x: np.ndarray) -> np.ndarray:
        """(n_automata, 3) translational field of DOF vector(s) ``x`` (ndof,) — zeros on
        removed DOF; for (ndof, k) input the result is (k, n_automata, 3)."""
        x = np.asarray(x)
        cols = x if x.ndim == 2 else x[:, None]
        out = np.zeros((cols.shape[1], self.n_automata, 3))
        sel = self.component < 3
        out[:, self.automaton[sel], self.component[sel]] = cols[sel].T
        return out if x.ndim == 2 else out[0]


def _reference_bonds(system):
    """(d (npairs, 3) bond vectors b − a at the reference (m), r (npairs,), n (npairs, 3))."""
    X = system.reference_positions
    d = X[system.pair_j] - X[system.pair_i]
    if system.periodic is not None:
        d = d + system.shift[:, :3]
    r = np.linalg.norm(d, axis=1)
    return d, r, d / r[:, None]


def _pair_constants(system):
    """Per-pair kernel constants read from the kind table, as the sweep reads them."""
    kt, ka, kb = system.ktab, system.kind[system.pair_i], system.kind[system.pair_j]

    def pc(k1, k2, c):
        return kt[k1, KC.PAIR_BASE + k2 * KC.NP + c]

    delta = system.shift[:, 3] if system.shift.shape[0] == system.n_pairs else np.zeros(system.n_pairs)
    # the pair's own contact area and its weights at the two ends (interface bonds of a
    # group, System._bonds; the kind table's area and weights 1 elsewhere)
    S, m_a, m_b = system.pair_area_weights()
    a_a, a_b, gsum = kt[ka, KC.A], kt[kb, KC.A], pc(ka, kb, KC.P_GSUM)
    return dict(ka=ka, kb=kb, c_a=kt[ka, KC.C], B_a=kt[ka, KC.B], B_b=kt[kb, KC.B],
                a_a=a_a, a_b=a_b, inv_csum=pc(ka, kb, KC.P_INV_CSUM),
                beta=pc(ka, kb, KC.P_Q_BETA), alpha=pc(ka, kb, KC.P_Q_ALPHA),
                xi_a=pc(ka, kb, KC.P_XI_BETA), xi_b=pc(kb, ka, KC.P_XI_BETA),
                S=S, gsum=gsum, k_r=gsum * S * S / (12.0 * (a_a + a_b)), m_a=m_a, m_b=m_b,
                delta=delta)


def _cross_blocks(v: np.ndarray) -> np.ndarray:
    """(m, 3, 3) matrices [v×] (so that [v×] w = v × w)."""
    X = np.zeros((len(v), 3, 3))
    X[:, 0, 1], X[:, 0, 2] = -v[:, 2], v[:, 1]
    X[:, 1, 0], X[:, 1, 2] = v[:, 2], -v[:, 0]
    X[:, 2, 0], X[:, 2, 1] = -v[:, 1], v[:, 0]
    return X


def _block_matrix(rows, cols, blocks, shape):
    """Sparse matrix from 3×3 blocks placed at scalar offsets (rows[k], cols[k])."""
    a = np.arange(3)
    shape3 = (len(rows), 3, 3)
    r = np.broadcast_to(rows[:, None, None] + a[None, :, None], shape3)   # block row + i
    c = np.broadcast_to(cols[:, None, None] + a[None, None, :], shape3)   # block column + j
    return sp.csr_matrix((blocks.ravel(), (r.ravel(), c.ravel())), shape=shape)


def _central(system, p, n, nd, ndof):
    """K of the central many-body law, (ndof, ndof) CSR."""
    npairs, na = system.n_pairs, system.n
    pi, pj = system.pair_i.astype(np.int64), system.pair_j.astype(np.int64)
    kt, kind = system.ktab, system.kind
    rows = np.repeat(np.arange(npairs), 3)
    # δr = n·(u_b − u_a): (npairs, ndof)
    Gop = sp.csr_matrix((np.concatenate([-n.ravel(), n.ravel()]),
                         (np.concatenate([rows, rows]),
                          np.concatenate([(nd * pi[:, None] + np.arange(3)).ravel(),
                                          (nd * pj[:, None] + np.arange(3)).ravel()]))),
                        shape=(npairs, ndof))
    N = kt[kind, KC.NDIR]
    n_free = N - system.linked_weight()
    denom = N - n_free * kt[kind, KC.B] / kt[kind, KC.TWO_G]
    # ξ̄ (na,) from δr: each pair adds its geometric-split slope to both ends, times the
    # bond directions it stands for there (1 except at a group's interfaces)
    Wxi = sp.csr_matrix((np.concatenate([p["m_a"] * p["xi_a"] / denom[pi],
                                         p["m_b"] * p["xi_b"] / denom[pj]]),
                         (np.concatenate([pi, pj]), np.tile(np.arange(npairs), 2))),
                        shape=(na, npairs))
    # σ's mean-strain part from ξ̄: β B_a ξ̄_a + (1 − β) B_b ξ̄_b
    coef_a = p["B_a"] * (1.0 - p["c_a"] * p["inv_csum"])
    coef_b = p["B_b"] * p["c_a"] * p["inv_csum"]
    Wsig = sp.csr_matrix((np.concatenate([coef_a, coef_b]),
                          (np.tile(np.arange(npairs), 2), np.concatenate([pi, pj]))),
                         shape=(npairs, na))
    dsig = sp.diags(-p["c_a"] * p["beta"]) @ Gop + Wsig @ (Wxi @ Gop)   # ∂σ/∂x
    return -(Gop.T @ sp.diags(p["S"]) @ dsig)                          # f = Gᵀ S σ


def _slip_map(system, p, r, n, nd, ndof):
    """(3 npairs, ndof) CSR: the slip s_p of the contact points, and (ndof, 3 npairs) CSR:
    the generalised forces of a unit tangential force S·τ_p (force and torques)."""
    npairs = system.n_pairs
    pi, pj = system.pair_i.astype(np.int64), system.pair_j.astype(np.int64)
    P = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
    Xn = _cross_blocks(n)
    # contact point of the step at the reference: the equal-stress split at ξ̄ = 0
    q_a = p["alpha"] + p["beta"] * (r - p["delta"]) + p["delta"] * p["a_a"] / (p["a_a"] + p["a_b"])
    q_b = r - q_a
    prow = 3 * np.arange(npairs)
    rows, cols, blocks = [prow, prow], [nd * pi, nd * pj], [-P / r[:, None, None], P / r[:, None, None]]
    frows, fcols, fblocks = [nd * pi, nd * pj], [prow, prow], [-np.eye(3)[None].repeat(npairs, 0),
                                                               np.eye(3)[None].repeat(npairs, 0)]
    if nd == 6:
        rows += [prow, prow]
        cols += [nd * pi + 3, nd * pj + 3]
        blocks += [(q_a / r)[:, None, None] * Xn, (q_b / r)[:, None, None] * Xn]
        frows += [nd * pi + 3, nd * pj + 3]
        fcols += [prow, prow]
        fblocks += [-q_a[:, None, None] * Xn, -q_b[:, None, None] * Xn]
    T = _block_matrix(np.concatenate(rows), np.concatenate(cols), np.concatenate(blocks),
                      (3 * npairs, ndof))
    F = _block_matrix(np.concatenate(frows), np.concatenate(fcols), np.concatenate(fblocks),
                      (ndof, 3 * npairs))
    return T, F


def _shear(system, p, r, n, nd, ndof):
    """K of the shear law of linked pairs, (ndof, ndof) CSR."""
    T, F = _slip_map(system, p, r, n, nd, ndof)
    tau = sp.diags(np.repeat(-p["gsum"] * p["S"], 3)) @ T       # S τ = −S (G_a + G_b) s
    return -(F @ tau)


def _bending(system, p, ndof):
    """K of the bending/torsion resistance (explicit rotation), (ndof, ndof) CSR."""
    npairs = system.n_pairs
    pi, pj = system.pair_i.astype(np.int64), system.pair_j.astype(np.int64)
    prow = 3 * np.arange(npairs)
    eye = np.eye(3)[None].repeat(npairs, 0)
    R = _block_matrix(np.concatenate([prow, prow]), np.concatenate([6 * pi + 3, 6 * pj + 3]),
                      np.concatenate([-eye, eye]), (3 * npairs, ndof))        # θ_b − θ_a
    F = _block_matrix(np.concatenate([6 * pi + 3, 6 * pj + 3]), np.concatenate([prow, prow]),
                      np.concatenate([eye, -eye]), (ndof, 3 * npairs))        # +M on a, −M on b
    return -(F @ sp.diags(np.repeat(p["k_r"], 3)) @ R)


def averaged_spin_map(system):
    """(3n, 3n) CSR L with θ = L u: the least-squares spin of each neighbourhood,
    θ_i = I_g⁻¹ Σ_j r_ij × (u_j − u_i), I_g = Σ_j (r² 1 − r rᵀ) + 10⁻⁹ Σ r² 1 (the step's
    regularisation, kernels/step.py pass 1), at the reference."""
    d, _, _ = _reference_bonds(system)
    n = system.n
    pi, pj = system.pair_i.astype(np.int64), system.pair_j.astype(np.int64)
    # both directions of every bond: (i, j, r_ij)
    ii, jj, rr = np.concatenate([pi, pj]), np.concatenate([pj, pi]), np.concatenate([d, -d])
    r2 = np.einsum("ij,ij->i", rr, rr)
    Ig = np.zeros((n, 3, 3))
    np.add.at(Ig, ii, r2[:, None, None] * np.eye(3)[None] - rr[:, :, None] * rr[:, None, :])
    r2sum = np.bincount(ii, r2, n)
    Ig += (1e-9 * r2sum + 1e-300)[:, None, None] * np.eye(3)[None]
    Ginv = np.linalg.inv(Ig)
    blk = Ginv[ii] @ _cross_blocks(rr)                      # I_g,i⁻¹ [r_ij×]
    rows = np.concatenate([3 * ii, 3 * ii])
    cols = np.concatenate([3 * jj, 3 * ii])
    return _block_matrix(rows, cols, np.concatenate([blk, -blk]), (3 * n, 3 * n))


def _check_supported(system):
    cfg = system.physics().kernel
    if cfg.contact:
        raise InputError("linearize: contacts between bodies are not linearised; use one body "
                         "or one bonded group (System(..., contact=False))")
    if cfg.weights:
        raise InputError("linearize: a system with overlap weights (set_weights) is not linearised")
    return cfg


def full_stiffness(system):
    """(K (ndof_all, ndof_all) CSR, mass (ndof_all,), dofs per automaton) on every DOF,
    nothing removed; DOF ``nd*i + c``."""
    cfg = _check_supported(system)
    mode = cfg.rotation
    nd6 = 6 if mode != "none" else 3          # averaged: assembled on 6, reduced below
    n = system.n
    ndof = nd6 * n
    _, r, nvec = _reference_bonds(system)
    p = _pair_constants(system)
    K = _central(system, p, nvec, nd6, ndof)
    if cfg.shear:
        K = K + _shear(system, p, r, nvec, nd6, ndof)
    if cfg.bending:
        K = K + _bending(system, p, ndof)
    m = system.ktab[system.kind, KC.MASS]
    if mode == "averaged":
        L = averaged_spin_map(system)
        trans = np.ravel(6 * np.arange(n)[:, None] + np.arange(3))
        rot = trans + 3
        # P = [1; L] in the (u, θ) ordering of 6 DOF per automaton
        P = sp.vstack([sp.identity(3 * n, format="csr"), L]).tocsr()
        perm = np.argsort(np.concatenate([trans, rot]))
        P = P[perm]
        K = (P.T @ K @ P).tocsr()
        return K, np.repeat(m, 3), 3
    if mode == "explicit":
        J = system.ktab[system.kind, KC.INERTIA]
        mass = np.column_stack([np.repeat(m[:, None], 3, 1), np.repeat(J[:, None], 3, 1)]).ravel()
        return K.tocsr(), mass, 6
    return K.tocsr(), np.repeat(m, 3), 3


def linearize(system, fixed=None) -> LinearModel:
    """Stiffness and mass of ``system`` about its reference state on its free DOF.

    Args:
        system: an mca.system.System (one body or one bonded group; any packing).
        fixed: automaton indices whose every DOF is removed (a clamped face); the system's
            prescribed components (``bc_mask``) are removed too.

    Returns:
        LinearModel (K symmetrised by ½(K + Kᵀ) after the asymmetry was checked).

    Raises:
        InputError: contacts or overlap weights; a ``fixed`` index out of range.
        NumericalError: K not symmetric (an inconsistent law), naming the asymmetry.
    """
    K, mass, nd = full_stiffness(system)
    n = system.n
    keep = np.ones((n, nd), bool)
    if fixed is not None:
        idx = np.asarray(fixed, np.int64).ravel()
        if len(idx) and (idx.min() < 0 or idx.max() >= n):
            raise InputError(f"fixed: automaton indices must lie in [0, {n}), "
                             f"got [{idx.min()}, {idx.max()}]")
        keep[idx] = False
    if system.bc_mask.shape[0] == n:
        keep[:, :3] &= system.bc_mask[:, :3] == 0.0
        if nd == 6:
            keep[:, 3:] &= system.bc_mask[:, 3:] == 0.0
    free = np.flatnonzero(keep.ravel())
    Kf = K[free][:, free].tocsr()
    scale = abs(Kf).max() if Kf.nnz else 0.0
    asym = float(abs(Kf - Kf.T).max() / scale) if scale > 0 else 0.0
    if asym > SYMMETRY_TOLERANCE:
        raise NumericalError(f"linearize: assembled stiffness not symmetric (max |K − Kᵀ|/max |K| = "
                             f"{asym:.2e}); likely cause: bodies of different packings in one "
                             "group (pair area min(S_a, S_b) vs the automata's own areas)")
    Kf = (0.5 * (Kf + Kf.T)).tocsr()
    return LinearModel(K=Kf, M=mass[free], automaton=free // nd, component=free % nd,
                       rotation=system.physics().kernel.rotation, dofs_per_automaton=nd,
                       n_automata=n, asymmetry=asym)
