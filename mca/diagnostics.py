"""Observables of an MCA system that are not in the hot step: a force evaluation at the
current state, energies, automaton stress, and a power-iteration estimate of the largest
eigenvalue (a lower estimate, for comparison only: the stable step uses the rigorous upper
bound of mca/stable.py).

These use the *same* compiled pair code as the step (``force_eval``, the non-integrating
variant), so what is reported is what is integrated.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .kernels import kinds as KC
from .kernels.step import make_kernels


@dataclass
class Snapshot:
    """Forces and derived quantities at the current state x^n (arrays are copies).

    Attributes:
        force: (n, 3) internal (+ applied) force on each automaton (N).
        torque: (n, 3) torque (N·m) (zeros without explicit rotation).
        xi_bar: (n,) mean strains (−).
        pair_force: (npairs, 3) force on pair_j from pair_i (N).
        pair_q: (npairs,) distance from pair_i's centre to the contact point (m).
        history: (npairs, 6) pair history [τ, M] at time t_n.
        velocity: (n, 3) synchronised velocities v^n (m/s).
        omega: (n, 3) synchronised angular velocities, or None without rotation.
        contact_history: (contact pairs, 5) contact history [τ (Pa), rest q^free (m)] at
            t_n, or None without contacts. contact_sigma: (contact pairs,) normal stress
            of each listed contact pair (Pa, 0 when apart), or None.
        contact_force: (n, 3) the contact part of ``force`` (N), or None.
    """

    force: np.ndarray
    torque: np.ndarray
    xi_bar: np.ndarray
    pair_force: np.ndarray
    pair_q: np.ndarray
    history: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray | None
    contact_history: np.ndarray | None = None
    contact_sigma: np.ndarray | None = None
    contact_force: np.ndarray | None = None


def _eval_args(system, pos, vel, omg, hist, width):
    n = system.n
    force = np.zeros((n, 3))
    torque = np.zeros((n, 3))
    hist_out = np.zeros_like(hist)
    buf = np.zeros((system.n_pairs, width))
    scratch_diss = np.zeros(n)
    return force, torque, hist_out, buf, scratch_diss


def _force_at(k, system, pos, vel, omg, xi, force, torque, hist, hist_out, bc_mask, bc_vel, f_ext,
              damping, sd, dt, buf, dt_hist=None, contact=None):
    """Passes 1–2 (and the averaged-rotation torque redistribution) without integration.

    ``contact``: None, or (contact tuple, hist_in, hist_out) of the system's contact list —
    then the contact pass runs between pass 1 and pass 2 like in the step.
    """
    rot_inv = np.zeros((system.n, 6))
    dth = dt if dt_hist is None else dt_hist
    k.mean_strain_pass(pos, vel, xi, omg, rot_inv, system.nbr, system.nbr_pair, system.n_nbr,
                       system.kind, system.ktab, system.shift, dt)
    weights = system.weight_arrays()
    extra = {}
    if contact is not None:
        args, c_in, c_out = contact
        extra = dict(contact_out=k.contact_step(pos, vel, omg, xi, system.kind, system.ktab, dth,
                                                args, c_in, c_out))
    k.force_eval(pos, vel, omg, pos, vel, omg, force, torque, xi, system.nbr, system.nbr_pair,
                 system.n_nbr, system.kind, system.ktab, hist, hist_out, system.shift,
                 bc_mask, bc_vel, f_ext, damping, sd, dt, dth, buf,
                 system.pair_i, system.pair_j, weights=weights, **extra)
    if k.averaged:
        # dt = 0 and scratch outputs: only the force redistribution takes effect
        k.averaged_rotation_pass(pos, vel, np.empty_like(pos), np.empty_like(vel), force, torque,
                                 rot_inv, system.nbr, system.nbr_pair, system.n_nbr, system.kind,
                                 system.ktab, system.shift, bc_mask, bc_vel, weights[0], 0.0,
                                 np.zeros(system.n), 0.0, 0.0)


def evaluate(system) -> Snapshot:
    """Evaluate forces at the current state without advancing or changing it."""
    k = system.kernels()
    pos, vel, omg, hist = system._x[0], system._v[0], system._w[0].copy(), system._h[0]
    force, torque, hist_out, buf, sd = _eval_args(system, pos, vel, omg, hist, k.pair_width)
    xi = np.zeros(system.n)
    # the stored v^{n−1/2} is half the *previous* step behind t_n (the step may have changed)
    dt = system.previous_dt
    contact = c_out = c_sigma = c_force = None
    if k.contact:
        cl = system.contacts
        cl.update(pos)
        n = system.n
        c_out = np.zeros((max(cl.count, 1), cl.history_width))
        c_sigma = np.zeros(max(cl.count, 1))
        c_force = np.zeros((n, 3))
        args = (np.zeros(n), system.mu_table, cl.ptr, cl.idx, cl.pair, c_force,
                np.zeros((n, 3)), np.zeros(n), c_sigma)
        contact = (args, np.ascontiguousarray(cl.history_all), c_out)
    _force_at(k, system, pos, vel, omg, xi, force, torque, hist, hist_out, system.bc_mask,
              system.bc_vel, system.f_ext, system.damping, sd, dt, buf,
              dt_hist=0.0 if system._history_current else dt, contact=contact)
    inv_m = 1.0 / system.mass
    v = vel + 0.5 * dt * force * inv_m[:, None]
    if system.bc_mask.shape[0] == system.n:
        m3 = system.bc_mask[:, :3]
        v = v * (1.0 - m3) + m3 * system.bc_vel[:, :3]
    w = None
    if k.explicit:
        w = omg + 0.5 * dt * torque / system.inertia[:, None]
        if system.bc_mask.shape[0] == system.n:
            m3 = system.bc_mask[:, 3:]
            w = w * (1.0 - m3) + m3 * system.bc_vel[:, 3:]
    elif k.averaged:
        w = omg
    if not k.hist:
        hist_out = hist.copy()
    if c_out is not None:
        count = system.contacts.count
        c_out, c_sigma = c_out[:count], c_sigma[:count]
    return Snapshot(force, torque, xi, buf[:, 0:3].copy(), buf[:, k.col_q].copy(), hist_out, v, w,
                    c_out, c_sigma, c_force)


def _pair_geometry(system, pos):
    d = pos[system.pair_j] - pos[system.pair_i]
    if system.periodic is not None:
        d = d + system.shift[:, :3]
    r = np.linalg.norm(d, axis=1)
    return d, r


def _rest_offset(system):
    """(npairs,) δ = r0 − (a_i + a_j) of each linked pair (m; 0 except interface bonds)."""
    if system.shift.shape[0] == system.n_pairs and system._per_pair_shift:
        return system.shift[:, 3]
    return 0.0


def energies(system, snap: Snapshot) -> dict:
    """Energy terms (J) at the current state.

    Elastic central energy of automaton i (the potential the central law derives from,
    see kernels/step.py): U_i = Ω0 D [G Var_i(ξ) + K D ξ̄_i²/2], Var over the N bond
    directions with the zero-traction strain in the empty ones (an interface bond of a
    group counts as m = S_p/S_i directions, System.pair_area_weights). Tangential: per pair
    |τ|² S r / (2 (G_a + G_b)) (spring k_t = (G_a+G_b) S / r on the slip). Bending:
    |M|²/(2 k_r) with k_r = (G_a+G_b) S²/(12 (a_a + a_b)); S the pair's contact area.

    With overlap weights (System.set_weights) every term is the weighted one: kinetic with
    m̃ = w m, J̃ = w J; the central energy split as U_i = Σ_j P_ij + Φ_i with the bond part
    P_ij = Ω0 D G ξ_ij²/N weighted by its pair's w_ab and the mean-strain part
    Φ_i = Ω0 D [G n_f ξ_free²/N − G ξ̄² + K D ξ̄²/2] by the automaton's many-body weight;
    tangential and bending springs by w_ab; dissipation as integrated.
    """
    with np.errstate(under="ignore"):    # squares of decayed springs (~1e-170) underflow
        return _energies(system, snap)


def _energies(system, snap: Snapshot) -> dict:
    kt = system.ktab
    ka = system.kind[system.pair_i]
    kb = system.kind[system.pair_j]
    _, r = _pair_geometry(system, system.positions)
    r_s = r - _rest_offset(system)          # the length the central law sees
    a_a, c_a, a_b, c_b = kt[ka, KC.A], kt[ka, KC.C], kt[kb, KC.A], kt[kb, KC.C]
    q0 = (c_a * a_a + c_b * (r_s - a_b)) / (c_a + c_b)
    xa = (q0 - a_a) / a_a
    xb = (r_s - q0 - a_b) / a_b
    n = system.n
    w_aut, w_pair = system.weight_arrays() if system.weighted else (None, 1.0)
    # each bond counts as m of its ends' bond directions (1 except at a group's interfaces)
    S, m_a, m_b = system.pair_area_weights()
    sumsq = np.bincount(system.pair_i, m_a * xa * xa, n) + np.bincount(system.pair_j, m_b * xb * xb, n)
    ki = system.kind
    N = kt[ki, KC.NDIR]
    xi = snap.xi_bar
    xi_free = xi * kt[ki, KC.B] / kt[ki, KC.TWO_G]
    n_free = N - system.linked_weight()
    mean_sq = (sumsq + n_free * xi_free**2) / N
    D = kt[ki, KC.DIM]
    u_central = kt[ki, KC.OMEGA0] * D * (kt[ki, KC.G] * (mean_sq - xi**2) + 0.5 * kt[ki, KC.K] * D * xi**2)
    if w_aut is not None:
        bond = kt[ki, KC.OMEGA0] * D * kt[ki, KC.G] / N     # P_ij = bond ξ_ij²
        pair_part = m_a * bond[system.pair_i] * xa * xa + m_b * bond[system.pair_j] * xb * xb
        mean_part = u_central - bond * sumsq                 # Φ_i
        u_central = np.bincount(system.pair_i, w_pair * pair_part, n) + w_aut[:, 1] * mean_part
    Gs = kt[ka, KC.G] + kt[kb, KC.G]
    tau2 = (snap.history[:, :3] ** 2).sum(axis=1)
    u_tan = w_pair * tau2 * S * r / (2.0 * Gs)
    k_r = Gs * S * S / (12.0 * (a_a + a_b))
    u_bend = w_pair * (snap.history[:, 3:] ** 2).sum(axis=1) / (2.0 * k_r)
    m = system.mass
    e = {
        "kinetic_translational": 0.5 * float((m[:, None] * snap.velocity**2).sum()),
        "kinetic_rotational": 0.0,
        "elastic_central": float(u_central.sum()),
        "elastic_tangential": float(u_tan.sum()) if system.kernels().hist else 0.0,
        "elastic_bending": float(u_bend.sum()) if system.kernels().hist else 0.0,
        "dissipated": float(system.diss.sum()),
    }
    if snap.omega is not None and system.kernels().explicit:
        e["kinetic_rotational"] = 0.5 * float((system.inertia[:, None] * snap.omega**2).sum())
    e["kinetic"] = e["kinetic_translational"] + e["kinetic_rotational"]
    e["elastic_contact"] = contact_energy(system, snap)
    e["elastic"] = (e["elastic_central"] + e["elastic_tangential"] + e["elastic_bending"]
                    + e["elastic_contact"])
    e["total"] = e["kinetic"] + e["elastic"]
    return e


def contact_energy(system, snap: Snapshot) -> float:
    """Elastic energy in the unlinked contacts (J): Σ S σ²/(2 c_eff) + S |τ|² r/(2 (G_a+G_b))
    (σ = c_eff × overlap against the rest length of entry, c_eff = c_a c_b/(c_a + c_b);
    tangential spring k_t = (G_a + G_b)/r on the slip); 0 without contacts."""
    if snap.contact_sigma is None or len(snap.contact_sigma) == 0:
        return 0.0
    cl = system.contacts
    kt = system.ktab
    ka, kb = kt[system.kind[cl.pair_i]], kt[system.kind[cl.pair_j]]
    area = np.minimum(ka[:, KC.AREA], kb[:, KC.AREA])
    c_eff = ka[:, KC.C] * kb[:, KC.C] / (ka[:, KC.C] + kb[:, KC.C])
    r = np.linalg.norm(system.positions[cl.pair_j] - system.positions[cl.pair_i], axis=1)
    k_t = (ka[:, KC.G] + kb[:, KC.G]) / r
    tau2 = (snap.contact_history[:, :3] ** 2).sum(axis=1)
    return float((area * (snap.contact_sigma ** 2 / (2 * c_eff) + tau2 / (2 * k_t))).sum())


def stress(system, snap: Snapshot) -> np.ndarray:
    """(n, 3, 3) automaton stress σ_i = (1/Ω0_i) Σ_j q_ij n_ij ⊗ F_{j→i} (Pa, tension +).

    Row index: the bond direction (plane normal); column: the force component, so for
    rotation 'none' in simple shear σ_xy = 0 and σ_yx = 2Gγ (mca-model §4).
    """
    d, r = _pair_geometry(system, system.positions)
    nvec = d / r[:, None]
    F = snap.pair_force
    q_a = snap.pair_q
    q_b = r - q_a
    # both automata: q n ⊗ (−F) with n from a to b, F the force on b
    outer = -nvec[:, :, None] * F[:, None, :]
    s = np.zeros((system.n, 3, 3))
    np.add.at(s, system.pair_i, q_a[:, None, None] * outer)
    np.add.at(s, system.pair_j, q_b[:, None, None] * outer)
    return s / system.volume[:, None, None]


def largest_eigenvalue(system, tol: float = 1e-8, seed: int = 0) -> float:
    """λ_max of M^{-1/2} K M^{-1/2} (1/s²), converged by Lanczos (scipy's ARPACK eigsh,
    relative tolerance ``tol``) on Hessian-vector products of the compiled step.

    The converged largest eigenvalue, the reference the stable bound (mca/stable.py) is
    measured against at sizes a dense eigensolve cannot take; not used for the time step.
    Contacts left out.

    K·v is exact to first order: positions x + h v_t, the rates of the incremental laws
    from velocities h v_t and spins h v_r over a unit step starting from zero history,
    with viscosity, damping and applied loads compiled out. Constrained DOFs are excluded.
    """
    from scipy.sparse.linalg import LinearOperator, eigsh

    cfg = replace(system.physics().kernel, viscous_normal=False, viscous_tangential=False,
                  damping=False, constraints=False, external_force=False, contact=False)
    k = make_kernels(cfg)
    n = system.n
    x0 = system.positions.copy()
    sqm = np.sqrt(system.mass)[:, None]
    sqj = np.sqrt(system.inertia)[:, None]
    free = np.ones((n, 3))
    free_rot = np.ones((n, 3))
    if system.bc_mask.shape[0] == n:
        free = 1.0 - system.bc_mask[:, :3]
        free_rot = 1.0 - system.bc_mask[:, 3:]
    rot = k.explicit
    nd = 6 if rot else 3
    scale_len = float(system.ktab[:, KC.A].min())
    zero_hist = np.zeros((system.n_pairs, 6))
    dummy3 = np.zeros((1, 3))
    dummy6 = np.zeros((1, 6))
    xi = np.zeros(n)
    pos, vel, omg = np.empty((n, 3)), np.empty((n, 3)), np.zeros((n, 3))
    args = _eval_args(system, x0, x0, omg, zero_hist, k.pair_width)
    f, t, ho, buf, sd = args
    out_t, out_r = np.empty((2, n, 3)), np.empty((2, n, 3))

    def matvec(y):
        y = np.asarray(y).reshape(-1)
        yt = y[:3 * n].reshape(n, 3) * free
        yr = y[3 * n:].reshape(n, 3) * free_rot if rot else None
        vt = yt / sqm
        vr = yr / sqj if rot else None
        big = max(np.abs(vt).max(), np.abs(vr).max() * scale_len if rot else 0.0, 1e-300)
        h = 1e-7 * scale_len / big
        for m, hh in enumerate((h, -h)):
            np.multiply(vt, hh, out=vel)
            np.add(x0, vel, out=pos)
            if rot:
                np.multiply(vr, hh, out=omg)
            f[:] = 0.0
            t[:] = 0.0
            xi[:] = 0.0
            _force_at(k, system, pos, vel, omg, xi, f, t, zero_hist, ho, dummy6, dummy6, dummy3,
                      0.0, sd, 1.0, buf)
            out_t[m] = f
            out_r[m] = t
        # central difference in h cancels the prestress force F(x0)
        At = -(out_t[0] - out_t[1]) / (2 * h) / sqm * free
        if not rot:
            return At.ravel()
        Ar = -(out_r[0] - out_r[1]) / (2 * h) / sqj * free_rot
        return np.concatenate([At.ravel(), Ar.ravel()])

    op = LinearOperator((nd * n, nd * n), matvec=matvec, dtype=float)
    v0 = np.random.default_rng(seed).standard_normal(nd * n)
    return float(eigsh(op, k=1, which="LA", tol=tol, v0=v0, return_eigenvectors=False)[0])
