"""Plain-numpy reference of the MCA step's passes (slow, vectorised over pairs).

It is written pair by pair (not automaton by automaton) from the formulas of
design/mca-model.md §2–5, so a test comparing the two checks the kernels' gather, the
canonical ordering, the history update and the torques. It is NOT independent of the
kernels' modelling choices where the spec leaves one open; there it copies them, and an
agreement says nothing about the choice itself:

- mixed pairs (interface bonds of a group): viscosities averaged, bending stiffness
  (G_a + G_b) S²/(12 (a_a + a_b)) with the pair's area S;
- the shear-rate form (G_a + G_b)(ω_ab − (q_a ω_a + q_b ω_b)/r) × n (lever-weighted, equal
  to the spec's −(G_a γ̇_a + G_b γ̇_b) only for equal automata), evaluated on the mid-step
  axis x − dt/2 Δv, and the objective, time-reversible carry of τ and M (τ turned from the
  pair axis at t_{n-1} to the mid-step axis, half the increment, the Cayley twist about
  that axis, the other half, turned to the axis at t_n; M: half the increment, the Cayley
  turn by the pair frame's spin, the other half);
- the normal pull −S |τ|² / (2 (G_a + G_b)) of the tangential spring (its energy's
  dependence on r at a fixed shear angle, which the spec leaves out);
- free directions counted with the zero-traction strain ξ̄ B/(2G) (§5 at P_ext = 0);
- averaged rotation as the least-squares spin I_g⁻¹ Σ r × Δv (with a 1e-9 regularisation);
- interface bonds: the law at r − δ, the gap δ shared in proportion to the sizes, the
  contact area S_p of lattice.interface_bonds and each end counting the bond as
  m = S_p/S_i of its bond directions in ξ̄ (System.pair_area_weights).

Spec-level checks written from the formulas alone (no kernel choice involved) are in
tests/mca/test_spec_laws.py.
"""
from __future__ import annotations

import numpy as np

from .kernels import kinds as KC


def _rest_offset(system):
    """(npairs,) δ = r0 − (a_i + a_j) of the interface bonds, 0 elsewhere (m).

    Kernel's choice copied: the central law of a bond of rest length r0 is the §3 law at
    r − δ (the spec defines bonds at a_i + a_j only).
    """
    if getattr(system, "_per_pair_shift", False) and system.shift.shape[0] == system.n_pairs:
        return system.shift[:, 3]
    return 0.0


def mean_strain(system, pos, vel, dt=0.0):
    """ξ̄ (n,) and, for averaged rotation, ω (n, 3) at positions/velocities (n, 3)."""
    kt, kind = system.ktab, system.kind
    i, j = system.pair_i, system.pair_j
    dx = pos[j] - pos[i] + (system.shift[:, :3] if system.periodic is not None else 0.0)
    r = np.linalg.norm(dx, axis=1) - _rest_offset(system)
    ai, ci, aj, cj = kt[kind[i], KC.A], kt[kind[i], KC.C], kt[kind[j], KC.A], kt[kind[j], KC.C]
    q0 = (ci * ai + cj * (r - aj)) / (ci + cj)
    n = system.n
    _, mi, mj = system.pair_area_weights()
    sum_xi = np.bincount(i, mi * (q0 - ai) / ai, n) + np.bincount(j, mj * (r - q0 - aj) / aj, n)
    N = kt[kind, KC.NDIR]
    nf = N - system.linked_weight()
    xi = sum_xi / (N - nf * kt[kind, KC.B] / kt[kind, KC.TWO_G])
    # averaged rotation: least-squares spin ω_i = I_g⁻¹ Σ_j r_ij × Δv_ij
    dv = vel[j] - vel[i]
    dx = dx - 0.5 * dt * dv  # the mid-step bond (v is v^{n−1/2})
    c = np.cross(dx, dv)  # the same for both ends: (−r) × (−Δv)
    A = np.zeros((n, 3))
    np.add.at(A, i, c)
    np.add.at(A, j, c)
    T = np.zeros((n, 3, 3))
    rr = dx[:, :, None] * dx[:, None, :]
    np.add.at(T, i, rr)
    np.add.at(T, j, rr)
    r2 = np.trace(T, axis1=1, axis2=2)
    Ig = r2[:, None, None] * np.eye(3) - T + (1e-9 * r2 + 1e-300)[:, None, None] * np.eye(3)
    inv = np.linalg.inv(Ig)
    omega = np.einsum("nij,nj->ni", inv, A)
    return xi, omega, inv


def forces(system, pos, vel, omega, hist, dt, dt_hist=None):
    """Forces (n, 3), torques (n, 3) and new history (npairs, 6) of one step.

    Args:
        pos, vel, omega: (n, 3) x^n, v^{n−1/2}, ω^{n−1/2} (ω ignored with rotation 'none';
            for 'averaged' it is recomputed here).
        hist: (npairs, 6) history at t_{n−1}.
        dt: time step (s) of v^{n−1/2}'s interval [t_{n−1}, t_n].
        dt_hist: the interval the history is advanced over (default dt; 0 for a history
            already at t_n).

    With overlap weights (System.set_weights) the pair's forces and torques are scaled by
    w_ab and the mean-strain terms of the central stress by the ends' own weights
    (mca-model §3 split: σ = −2G_a ξ⁰ + β_q B_a ξ̄_a + (1 − β_q) B_b ξ̄_b, β_q = c_b/(c_a + c_b)).
    """
    dt_hist = dt if dt_hist is None else dt_hist
    cfg = system.physics().kernel
    kt, kind = system.ktab, system.kind
    i, j = system.pair_i, system.pair_j
    ka, kb = kind[i], kind[j]
    xi, om_avg, inv = mean_strain(system, pos, vel, dt)
    if cfg.rotation == "averaged":
        omega = om_avg
    elif cfg.rotation == "none":
        omega = np.zeros_like(pos)
    d = pos[j] - pos[i] + (system.shift[:, :3] if system.periodic is not None else 0.0)
    r = np.linalg.norm(d, axis=1)
    n = d / r[:, None]
    aa, ca, Ba = kt[ka, KC.A], kt[ka, KC.C], kt[ka, KC.B]
    ab, cb, Bb = kt[kb, KC.A], kt[kb, KC.C], kt[kb, KC.B]
    delta = _rest_offset(system)
    r_s = r - delta                      # the length the central law sees (rest r0 = a_a + a_b + δ)
    qa = (ca * aa + cb * (r_s - ab) + Ba * xi[i] - Bb * xi[j]) / (ca + cb)
    sig = -ca * (qa - aa) + Ba * xi[i]
    sig_other = -cb * (r_s - qa - ab) + Bb * xi[j]
    # lever arms: the gap δ shared in proportion to the sizes, q_a + q_b = r (kernel's choice)
    qa = qa + delta * aa / (aa + ab)
    qb = r - qa
    assert np.allclose(sig, sig_other, rtol=1e-9, atol=1e-12 * (ca * aa).max())  # equal-stress split
    S = system.pair_area_weights()[0]
    dv = vel[j] - vel[i]
    if cfg.viscous_normal:
        eta = 0.5 * (kt[ka, KC.ETA_N] + kt[kb, KC.ETA_N])
        sig = sig - eta * np.einsum("pk,pk->p", dv, n) / r
    wp = np.ones(len(i))
    if system.weighted:
        w_aut, wp = system.weight_arrays()
        beta = cb / (ca + cb)
        sig = (wp * sig + (w_aut[i, 1] - wp) * beta * Ba * xi[i]
               + (w_aut[j, 1] - wp) * (1.0 - beta) * Bb * xi[j])
    F = (sig * S)[:, None] * n
    new_hist = hist.copy()
    ta = np.zeros_like(F)
    tb = np.zeros_like(F)
    if cfg.shear:
        h = d - 0.5 * dt_hist * dv
        rh = np.linalg.norm(h, axis=1)
        m = h / rh[:, None]
        w = np.cross(m, dv) / rh[:, None]
        oa, ob = omega[i], omega[j]
        Ga, Gb = kt[ka, KC.G][:, None], kt[kb, KC.G][:, None]
        # lever-weighted shear angles (equal automata: −(G_a γ̇_a + G_b γ̇_b) exactly)
        rate = np.cross((Ga + Gb) * (w - (qa / r)[:, None] * oa - (qb / r)[:, None] * ob), m)
        spin_n = 0.5 * np.einsum("pk,pk->p", oa + ob, m)
        prev = h - 0.5 * dt_hist * dv                    # the axis at t_{n-1}
        prev = prev / np.linalg.norm(prev, axis=1)[:, None]
        # carried reversibly: to the mid axis, half the increment, the twist, the other
        # half, to the new axis (kernel's order)
        twist = (0.5 * spin_n * dt_hist)[:, None] * m
        tau = _turn_between(hist[:, :3], prev, m) - 0.5 * dt_hist * rate
        tau = _turn_between(_cayley(tau, twist) - 0.5 * dt_hist * rate, m, n)
        new_hist[:, :3] = tau
        # the pull −∂U/∂r of the spring's energy |τ|² S r / (2 (G_a + G_b)) at a fixed angle
        pull = -np.einsum("pk,pk->p", tau, tau) * S / (2.0 * (Ga + Gb)[:, 0])
        F = F + (wp * pull)[:, None] * n
        if cfg.viscous_tangential:
            eta = 0.5 * (kt[ka, KC.ETA_T] + kt[kb, KC.ETA_T])
            vn = np.einsum("pk,pk->p", dv, n)
            W = dv - vn[:, None] * n - np.cross(qa[:, None] * oa + qb[:, None] * ob, n)
            tau = tau - (eta / r)[:, None] * W
        Ft = tau * (wp * S)[:, None]
        F = F + Ft
        c = np.cross(n, Ft)
        ta = -qa[:, None] * c
        tb = -qb[:, None] * c
        if cfg.bending:
            kr = (kt[ka, KC.G] + kt[kb, KC.G]) * S * S / (12.0 * (aa + ab))
            spin = w + spin_n[:, None] * m
            half_inc = (0.5 * dt_hist * kr)[:, None] * (ob - oa)
            M = _cayley(hist[:, 3:] + half_inc, 0.5 * dt_hist * spin) + half_inc
            new_hist[:, 3:] = M
            ta = ta + wp[:, None] * M
            tb = tb - wp[:, None] * M
    f = np.zeros_like(pos)
    t = np.zeros_like(pos)
    np.add.at(f, i, -F)
    np.add.at(f, j, F)
    np.add.at(t, i, ta)
    np.add.at(t, j, tb)
    if cfg.rotation == "averaged":
        # torques delivered as forces through ω_i = I_g⁻¹ Σ r_ij × Δv_ij
        tw = np.einsum("nij,nj->ni", inv, t)
        for p, q, sgn in ((i, j, 1.0), (j, i, -1.0)):
            rvec = sgn * d  # r from p to q
            g = np.cross(tw[p], rvec)
            np.add.at(f, q, g)
            np.add.at(f, p, -g)
    return f, t, new_hist


def _turn_between(v, a, b):
    """Rows of v turned by the smallest rotation taking unit a to unit b (about a × b)."""
    w = np.cross(a, b)
    k = 1.0 / (1.0 + np.einsum("pk,pk->p", a, b))
    c = np.cross(w, v)
    return v + c + k[:, None] * np.cross(w, c)


def _cayley(v, a):
    """Rows of v turned by the Cayley rotation of a = tan(φ/2)·axis."""
    c = np.cross(a, v)
    k = 2.0 / (1.0 + np.einsum("pk,pk->p", a, a))
    return v + k[:, None] * (c + np.cross(a, c))
