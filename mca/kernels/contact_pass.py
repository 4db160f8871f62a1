"""Tier 2: the contact-pair pass — forces of unlinked pairs in contact, with dry friction.

Runs between the mean-strain pass (which gives ξ̄ and hence the free-surface contact points
q_ic) and the linked-pair force pass, which adds ``f_contact``/``t_contact`` to each
automaton's force/torque before the kick (like an applied force). Per-automaton gather over
the contact CSR of mca.contacts.ContactList; each pair is evaluated in canonical order
(a < b) by one call site, so both automata get the same force to the last bit (momentum
conserved to round-off), and only the owner a writes the pair's new history.

Pair law (design/mca-model.md §3–5), with q_a^free, q_b^free the free-surface contact points:

- gap g = r − (q_a^free + q_b^free); no contact for g ≥ 0 (the stored τ is released);
- normal stress by the MCA central law with the equal-stress split; because each side's
  stress is c (q^free − q) (c = 2G/a), this is σ = −g c_a c_b/(c_a + c_b) ≥ 0:
  zero at entry (smooth), compression only;
- tangential: :func:`mca.kernels.contact_laws.friction_coulomb` with k_t = (G_a + G_b)/r
  (the stiffness of the linked pairs' shear law for slip W, §4), μ = mu_table[kind_a, kind_b],
  twist spin ½(ω_a + ω_b), slip rate W = Δv_t − (q_a ω_a + q_b ω_b) × n;
- force on b: F = (σ n + τ) S, −F on a, S = min of the two kinds' contact areas; torques
  −q_a n × F_t on a, −q_b n × F_t on b (the force acts at the contact point).

No many-body pressure term (a decision): a contact is a pair spring; its compression does
not enter the automata's mean strains ξ̄ (the contact direction still counts as a free
surface with the zero-traction strain), so it raises no pressure P = −K D ξ̄. A pressed,
unbonded interface is therefore c_a c_b/(c_a + c_b) per unit overlap and area stiff normal
to it — 2G/d for equal automata — against (K + 4G/3)/d for a bonded layer (steel: 0.57 of
it; measured 0.93·2G/d on a pressed SC column, tests/mca/test_contact_stiffness.py). The
contact eigenfrequencies scale with the square root of that stiffness. Why: the model
defines the pressure for bonded neighbourhoods (mca-model §3); counting contacts in ξ̄ would
couple every contact to all its automata's bonds inside the contact pass (a many-body
contact potential, with its own energy and stable-step terms), which the entry/exit
smoothness argument of §5 does not need.

Rest length (``freeze_rest``): the entry test always uses the current q^free. With
``freeze_rest = False`` the contact keeps following q_a^free + q_b^free, which move with the
automata's mean strains; that force is not the gradient of the contact energy (measured:
~0.3–0.4 % of the energy created in a head-on impact of two blocks). With ``freeze_rest =
True`` the two q^free at entry are stored in history columns 3–4 and used until the pair
separates: a central spring of fixed rest length per contact episode — conservative,
still zero force at entry and at exit (history width 5).
"""
from math import sqrt

import numpy as np
from numba import prange

from . import kinds as KC
from .contact_laws import contact_entry_gap, friction_coulomb, tangential_spring_energy
from .jit import jit




@jit
def _contact_pair(a, b, p, pos, vel, omg, q_free, kind, ktab, mu_table, hist_in, dt,
                  freeze_rest):
    """The canonical evaluation of pair p = (a, b), a < b.

    Returns (F (3), torque on a (3), torque on b (3), τ_new (3), (q_a^free, q_b^free) in
    use, σ, D·S) — F acts on b; the q^free pair is (0, 0) when apart.
    """
    ka, kb = kind[a], kind[b]
    dx = pos[b, 0] - pos[a, 0]
    dy = pos[b, 1] - pos[a, 1]
    dz = pos[b, 2] - pos[a, 2]
    r = sqrt(dx * dx + dy * dy + dz * dz)
    nx, ny, nz = dx / r, dy / r, dz / r
    S = min(ktab[ka, KC.AREA], ktab[kb, KC.AREA])
    k_t = (ktab[ka, KC.G] + ktab[kb, KC.G]) / r
    qa_free, qb_free = q_free[a], q_free[b]
    if freeze_rest and hist_in[p, 3] > 0.0:
        qa_free, qb_free = hist_in[p, 3], hist_in[p, 4]
    gap, overlap = contact_entry_gap(r, qa_free, qb_free)
    if gap >= 0.0:
        released = tangential_spring_energy(hist_in[p, 0], hist_in[p, 1], hist_in[p, 2], k_t)
        z = (0.0, 0.0, 0.0)
        return z, z, z, z, (0.0, 0.0), 0.0, released * S
    c_a, c_b = ktab[ka, KC.C], ktab[kb, KC.C]
    sigma = overlap * c_a * c_b / (c_a + c_b)
    q_a = qa_free - sigma / c_a            # the equal-stress split: σ = c_a (q_a^free − q_a)
    q_b = r - q_a
    sx = q_a * omg[a, 0] + q_b * omg[b, 0]
    sy = q_a * omg[a, 1] + q_b * omg[b, 1]
    sz = q_a * omg[a, 2] + q_b * omg[b, 2]
    dvx = vel[b, 0] - vel[a, 0]
    dvy = vel[b, 1] - vel[a, 1]
    dvz = vel[b, 2] - vel[a, 2]
    slip = (dvx - (sy * nz - sz * ny), dvy - (sz * nx - sx * nz), dvz - (sx * ny - sy * nx))
    spin = (0.5 * (omg[a, 0] + omg[b, 0]), 0.5 * (omg[a, 1] + omg[b, 1]),
            0.5 * (omg[a, 2] + omg[b, 2]))
    tau, dissipated = friction_coulomb(hist_in[p], (nx, ny, nz), spin, slip, k_t, sigma,
                                       mu_table[ka, kb], dt)
    ftx, fty, ftz = tau[0] * S, tau[1] * S, tau[2] * S
    force = (sigma * S * nx + ftx, sigma * S * ny + fty, sigma * S * nz + ftz)
    cx, cy, cz = ny * ftz - nz * fty, nz * ftx - nx * ftz, nx * fty - ny * ftx
    return (force, (-q_a * cx, -q_a * cy, -q_a * cz), (-q_b * cx, -q_b * cy, -q_b * cz),
            tau, (qa_free, qb_free), sigma, dissipated * S)


def _build_passes(parallel: bool):
    """The two contact passes, parallel (prange over automata) or serial. A system built
    with ``parallel=False`` gets the serial twins: a parallel region costs a thread
    launch per call, which on a loaded machine waits for a scheduler quantum (measured:
    20 ms per step of a 3615-automaton scene with 4 contacts, against 2 ms for the rest of
    the step). Each pass reads ``PARALLEL`` so that numba's on-disk cache, keyed on the
    bytecode and the closure values (not on the jit options), keeps the twins apart."""
    PARALLEL = parallel

    @jit(parallel=parallel)
    def free_surface_contact_points(xi_bar, kind, ktab, q_free):
        """q_ic = a_i (1 + ξ̄_i B_i / (2 G_i)) (m) for every automaton (§5 with P_ext = 0).

        Args:
            xi_bar: (n,) mean strains ξ̄ (−). kind: (n,) int32. ktab: kind table (kinds.py).
            q_free: (n,) float64 output, m.
        """
        _cache_key = PARALLEL  # noqa: F841 (see _build_passes)
        for i in prange(xi_bar.shape[0]):
            k = kind[i]
            q_free[i] = ktab[k, KC.A] * (1.0 + xi_bar[i] * ktab[k, KC.B] / ktab[k, KC.TWO_G])

    @jit(parallel=parallel)
    def contact_force_pass(pos, vel, omg, q_free, kind, ktab, mu_table, ptr, idx, pair,
                           hist_in, hist_out, dt, f_contact, t_contact, diss_contact, pair_sigma,
                           freeze_rest):
        """Contact forces, torques, friction history and dissipation of one step.

        Args:
            pos: (n, 3) positions x^n, m. vel: (n, 3) velocities v^{n−1/2}, m/s.
            omg: (n, 3) angular velocities ω^{n−1/2}, rad/s (zeros without rotation).
            q_free: (n,) free-surface contact points, m (free_surface_contact_points).
            kind: (n,) int32; ktab: (n_kinds, NCOL) kind table; mu_table: (n_kinds, n_kinds)
                friction coefficients μ (−).
            ptr (n+1,), idx, pair: int32 contact CSR (ContactList.ptr/idx/pair).
            hist_in: (npairs, w) history: τ (Pa) in columns 0–2 and, with freeze_rest (w ≥ 5),
                q_a^free, q_b^free at entry (m, 0 when apart); hist_out: same shape, output.
            dt: time step, s.
            f_contact, t_contact: (n, 3) outputs: the contact force (N) and torque (N·m) on each
                automaton (overwritten, not accumulated).
            diss_contact: (n,) output: energy dissipated this step by friction and by released
                tangential springs, J, half of each pair's to each automaton (overwritten).
            pair_sigma: (npairs,) output: normal stress of each pair, Pa (0 when apart).
            freeze_rest: bool, keep the rest length of entry during a contact (see module).
        """
        _cache_key = PARALLEL  # noqa: F841 (see _build_passes)
        n = pos.shape[0]
        for i in prange(n):
            i_signed = np.int64(i)
            fx = fy = fz = tx = ty = tz = dsum = 0.0
            for k in range(ptr[i], ptr[i + 1]):
                j = np.int64(idx[k])
                p = pair[k]
                a, b = min(i_signed, j), max(i_signed, j)
                force, torque_a, torque_b, tau, rest, sigma, dissipated = _contact_pair(
                    a, b, p, pos, vel, omg, q_free, kind, ktab, mu_table, hist_in, dt, freeze_rest)
                if i_signed == a:
                    hist_out[p, 0], hist_out[p, 1], hist_out[p, 2] = tau[0], tau[1], tau[2]
                    if freeze_rest:
                        hist_out[p, 3], hist_out[p, 4] = rest[0], rest[1]
                    pair_sigma[p] = sigma
                    fx, fy, fz = fx - force[0], fy - force[1], fz - force[2]
                    tx, ty, tz = tx + torque_a[0], ty + torque_a[1], tz + torque_a[2]
                else:
                    fx, fy, fz = fx + force[0], fy + force[1], fz + force[2]
                    tx, ty, tz = tx + torque_b[0], ty + torque_b[1], tz + torque_b[2]
                dsum += 0.5 * dissipated
            f_contact[i, 0], f_contact[i, 1], f_contact[i, 2] = fx, fy, fz
            t_contact[i, 0], t_contact[i, 1], t_contact[i, 2] = tx, ty, tz
            diss_contact[i] = dsum

    return free_surface_contact_points, contact_force_pass


free_surface_contact_points, contact_force_pass = _build_passes(True)
free_surface_contact_points_serial, contact_force_pass_serial = _build_passes(False)
