"""Tier 2/3: the compiled MCA step, built for one frozen set of active effects.

``make_kernels(cfg)`` closes over the effect flags of ``cfg`` (a ``mca.physics.KernelConfig``);
numba treats closure values as compile-time constants, so an effect that is off is not in
the machine code at all (no ``if`` in the hot loop). Built kernels are cached per config.

Step order (leapfrog / velocity-Verlet in its kick–drift form; state at step n holds
positions x^n, half-step velocities v^{n−1/2}, ω^{n−1/2}, pair history at t_{n−1}):

1. ``mean_strain_pass`` (per automaton, parallel): ξ̄_i from the geometric split of each
   linked pair plus the zero-traction free directions (mca-model §2, §5); with
   ``rotation = averaged`` also ω_i, the mean rotation of the surroundings (§4).
   — barrier —
1c. with contacts only (``cfg.contact``, a scene with ≥ 2 bodies that can touch):
   ``contact_step`` — the free-surface contact points q_ic from ξ̄ (§5), then
   ``mca.kernels.contact_pass.contact_force_pass`` over the contact list's CSR (compression
   only, Coulomb friction, rest length frozen at entry) into f_contact, t_contact and the
   dissipated energy; its history double-buffered (alternating every step). Pass 2 adds
   these to the force/torque before the kick and to ``diss``. Without contacts its three
   contact arguments are placeholders that the compiled code never reads.
   — barrier —
2. ``force_pass`` (kernels/sweep.py; parallel over blocks of automata): every linked pair
   evaluated once by its owner a = pair_i < b, its force applied to both (momentum
   conserved to round-off), the new pair history written; each automaton is kicked and
   drifted as soon as its sum is complete, in place (no pair of the step reads it later);
   the automata on block boundaries are finished by a short halo pass. With averaged
   rotation pass 2 only sums, and
3. ``averaged_rotation_pass`` turns the torques into forces and integrates into the other
   state buffer (it reads the neighbours' positions, so that state is double-buffered).

Where the time goes (FCC, explicit rotation, 10⁵ automata; ``hybrid bench mca``'s split):
pass 2 ≈ 87 %, pass 1 ≈ 13 %, halo < 1 % (1 and 2 threads). Pass 2 evaluates the tangential
law over chunks of gathered pairs in one vectorised loop (kernels/sweep.py): the law itself
≈ 50 ns per automaton on 1 thread (measured by leaving it out), the gather, the scatter and
the integration ≈ 170 ns — the scalar indexed loads and stores around the law, not the
memory traffic (≈ 12 % of the measured copy bandwidth), now bound the step.

Why the mean strains use the geometric split: the force of the equal-stress split with
these ξ̄ is exactly −∂U/∂r of the elastic energy U = Σ_i Ω0 D [G Var_i(ξ) + K D ξ̄_i²/2]
(Var over the N bond directions of i, free ones included), so the symplectic integrator
conserves energy with no drift. Re-splitting the mean strains self-consistently would need
an iteration per step (a lagged Jacobi sweep is unstable for the checkerboard mode once
|2G − K D|/(4G) > 1/2, i.e. for steel) and changes the force only at O((d ∇ξ̄)²).
"""
from __future__ import annotations

from math import sqrt

import numba
import numpy as np
from numba import prange

from . import kinds as KC
from . import contact_pass as _contact
from .jit import JIT_FLAGS
from .laws import mean_strain_with_free_faces
from .integrate import kick_drift
from .sweep import acc_width, bond_vector, build_sweep, sweep_layout

_CACHE: dict = {}
_NO_CONTACT = (np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1))  # unused contact inputs
_NO_BUF = np.zeros((1, 1))  # pair_buf of the step (written only by force evaluations)
#: weights of a configuration without overlap weights (never read): w_aut (1, 2), w_pair (1,)
NO_WEIGHTS = (np.ones((1, 2)), np.ones(1))


@numba.njit(**JIT_FLAGS)
def sym_apply(sym, i, x, y, z):
    """Row i of a packed symmetric 3×3 (xx yy zz xy xz yz) applied to (x, y, z)."""
    return (sym[i, 0] * x + sym[i, 3] * y + sym[i, 4] * z,
            sym[i, 3] * x + sym[i, 1] * y + sym[i, 5] * z,
            sym[i, 4] * x + sym[i, 5] * y + sym[i, 2] * z)


def make_kernels(cfg):
    """Return the compiled kernels for ``cfg`` (cached per config).

    Returns:
        A namespace with ``mean_strain_pass``, ``force_pass`` (integrates),
        ``force_eval`` (forces/history only, no integration) and ``run_steps``.
    """
    key = cfg.key()
    if key not in _CACHE:
        _CACHE[key] = _build(cfg)
    return _CACHE[key]


class _Kernels:
    def __init__(self, **kw):
        self.__dict__.update(kw)


def _build(cfg):
    ROT_EXPLICIT = cfg.rotation == "explicit"
    ROT_AVERAGED = cfg.rotation == "averaged"
    USE_OMEGA = ROT_EXPLICIT or ROT_AVERAGED
    SHEAR = cfg.shear
    BENDING = cfg.bending and ROT_EXPLICIT
    VISC_N = cfg.viscous_normal
    VISC_T = cfg.viscous_tangential and SHEAR
    DISSIPATION = VISC_N or VISC_T or cfg.damping
    DAMPING = cfg.damping
    CONSTRAINTS = cfg.constraints
    EXTERNAL = cfg.external_force
    PERIODIC = cfg.periodic
    CONTACT = cfg.contact
    WEIGHTS = cfg.weights
    HIST = SHEAR or BENDING
    COL_Q = 9 if USE_OMEGA else 3
    PAIR_WIDTH = COL_Q + 1 + (1 if DISSIPATION else 0)
    REST_OFFSET = cfg.rest_offset
    P_EXT = 0.0   # free surfaces are traction-free (mca-model §5 with P_ext = 0)
    par = dict(JIT_FLAGS, parallel=cfg.parallel)
    if cfg.parallel:
        free_surface_contact_points = _contact.free_surface_contact_points
        contact_force_pass = _contact.contact_force_pass
    else:        # serial twins: no thread launch per pass (see contact_pass._build_passes)
        free_surface_contact_points = _contact.free_surface_contact_points_serial
        contact_force_pass = _contact.contact_force_pass_serial
    # numba keys its on-disk cache on the bytecode and the closure's values, not on the jit
    # options: each parallel-or-serial pass reads PARALLEL so that the two variants of one
    # configuration get distinct cache entries (else the first compiled serves both)
    PARALLEL = cfg.parallel

    @numba.njit(**par)
    def mean_strain_pass(pos, vel, xi_bar, omg, rot_inv, nbr, nbr_pair, n_nbr, kind, ktab, shift, dt):
        """Pass 1: ξ̄_i (n,) and, for averaged rotation, ω_i (n, 3) and the inverse of the
        neighbourhood's rotational tensor I_g (n, 6: xx yy zz xy xz yz, 1/m²), kept for the
        torque redistribution of pass 3. ``dt`` (s): the interval [t_{n−1}, t_n] of
        v^{n−1/2} (the previous step; its midpoint carries the bonds of ω_i)."""
        _cache_key = PARALLEL  # noqa: F841 (see PARALLEL)
        n = pos.shape[0]
        for i in prange(n):
            ki = kind[i]
            sum_xi = 0.0
            ax = 0.0
            ay = 0.0
            az = 0.0
            r2sum = 0.0
            txx = 0.0
            tyy = 0.0
            tzz = 0.0
            txy = 0.0
            txz = 0.0
            tyz = 0.0
            m = n_nbr[i]
            linked = 0.0 + m    # bond directions the links fill (weighted at interfaces)
            if REST_OFFSET:
                linked = 0.0
            for k in range(m):
                j = nbr[i, k]
                kj = kind[j]
                dx, dy, dz = bond_vector(pos, i, j, nbr_pair[i, k], shift, PERIODIC)
                r = sqrt(dx * dx + dy * dy + dz * dz)
                # geometric split (laws.geometric_split) as a multiply-add: ξ⁰ = α + β r
                col = KC.PAIR_BASE + kj * KC.NP
                if REST_OFFSET:
                    # a bond whose rest length is not a_i + a_j (interface), counted as the
                    # m = S_p/S_i bond directions of i it stands for (lattice.interface_bonds)
                    p = nbr_pair[i, k]
                    r -= shift[p, 3]
                    w = shift[p, 5] if i < j else shift[p, 6]
                    linked += w
                    sum_xi += w * (ktab[ki, col + KC.P_XI_ALPHA] + ktab[ki, col + KC.P_XI_BETA] * r)
                else:
                    sum_xi += ktab[ki, col + KC.P_XI_ALPHA] + ktab[ki, col + KC.P_XI_BETA] * r
                if ROT_AVERAGED:
                    dvx = vel[j, 0] - vel[i, 0]
                    dvy = vel[j, 1] - vel[i, 1]
                    dvz = vel[j, 2] - vel[i, 2]
                    # r² ω_ij = r_ij × Δv on the mid-step bond x^{n−1/2} (v is v^{n−1/2})
                    hx = dx - 0.5 * dt * dvx
                    hy = dy - 0.5 * dt * dvy
                    hz = dz - 0.5 * dt * dvz
                    ax += hy * dvz - hz * dvy
                    ay += hz * dvx - hx * dvz
                    az += hx * dvy - hy * dvx
                    r2sum += hx * hx + hy * hy + hz * hz
                    txx += hx * hx
                    tyy += hy * hy
                    tzz += hz * hz
                    txy += hx * hy
                    txz += hx * hz
                    tyz += hy * hz
            xi_bar[i] = mean_strain_with_free_faces(sum_xi, linked, ktab[ki, KC.NDIR], ktab[ki, KC.B],
                                                    ktab[ki, KC.TWO_G], P_EXT)
            if ROT_AVERAGED:
                # least-squares rigid spin of the neighbourhood: I_g ω = Σ r × Δv with
                # I_g = Σ (r² 1 − r rᵀ). For the packings' isotropic stars I_g = (2/3) Σ r² 1
                # and this is the model's ω_i = Σ r² ω_ij / Σ |n_ω × r|²; at free surfaces
                # the tensor form keeps a rigid rotation exact.
                gxx = r2sum - txx
                gyy = r2sum - tyy
                gzz = r2sum - tzz
                gxy = -txy
                gxz = -txz
                gyz = -tyz
                # a collinear neighbourhood (a chain) has no spin about its axis
                reg = 1e-9 * r2sum + 1e-300
                gxx += reg
                gyy += reg
                gzz += reg
                cxx = gyy * gzz - gyz * gyz
                cxy = gxz * gyz - gxy * gzz
                cxz = gxy * gyz - gxz * gyy
                det = gxx * cxx + gxy * cxy + gxz * cxz
                inv = 1.0 / det
                ixx = cxx * inv
                ixy = cxy * inv
                ixz = cxz * inv
                iyy = (gxx * gzz - gxz * gxz) * inv
                iyz = (gxy * gxz - gxx * gyz) * inv
                izz = (gxx * gyy - gxy * gxy) * inv
                rot_inv[i, 0] = ixx
                rot_inv[i, 1] = iyy
                rot_inv[i, 2] = izz
                rot_inv[i, 3] = ixy
                rot_inv[i, 4] = ixz
                rot_inv[i, 5] = iyz
                omg[i, 0] = ixx * ax + ixy * ay + ixz * az
                omg[i, 1] = ixy * ax + iyy * ay + iyz * az
                omg[i, 2] = ixz * ax + iyz * ay + izz * az

    flags = dict(PERIODIC=PERIODIC, REST_OFFSET=REST_OFFSET, SHEAR=SHEAR, USE_OMEGA=USE_OMEGA, BENDING=BENDING,
                 VISC_N=VISC_N, VISC_T=VISC_T, ROT_EXPLICIT=ROT_EXPLICIT,
                 ROT_AVERAGED=ROT_AVERAGED, DISSIPATION=DISSIPATION, DAMPING=DAMPING,
                 CONSTRAINTS=CONSTRAINTS, EXTERNAL=EXTERNAL, CONTACT=CONTACT, WEIGHTS=WEIGHTS,
                 COL_Q=COL_Q, parallel=cfg.parallel)
    sweep_step, halo_step = build_sweep(INTEGRATE=True, RECORD=False, **flags)
    sweep_eval, halo_eval = build_sweep(INTEGRATE=False, RECORD=True, **flags)
    ACC_WIDTH = acc_width(USE_OMEGA, DISSIPATION)
    # without averaged rotation pass 2 integrates each automaton in place once no pair of
    # the step reads it any more (kernels/sweep.py); pass 3 of averaged rotation reads the
    # neighbours' positions, so there the state stays double-buffered
    IN_PLACE = not ROT_AVERAGED
    layouts = {}   # id(pair_i) -> layout, for the systems of this config (a few)

    def layout_for(n, pair_i, pair_j, n_blocks=None):
        """The sweep layout for these pairs, cut into ``n_blocks`` blocks; cached while
        ``pair_i`` is the same array (bond breaking replaces it). Default: the cached layout,
        else one block per numba thread (one without ``parallel``)."""
        hit = layouts.get(id(pair_i))
        if (hit is not None and hit.pair_i is pair_i
                and (n_blocks is None or hit.n_blocks == min(n_blocks, n))):
            return hit
        if n_blocks is None:
            n_blocks = numba.get_num_threads() if cfg.parallel else 1
        if len(layouts) >= 16:
            layouts.pop(next(iter(layouts)))
        lay = sweep_layout(n, pair_i, pair_j, n_blocks, ACC_WIDTH)
        layouts[id(pair_i)] = lay
        return lay

    def pass2(sweep, halo, p, v, w, po, vo, wo, force, torque, xi_bar, kind, ktab, h, ho, shift,
              bc_mask, bc_vel, f_ext, weights, damping, diss, dt_kick, dt, dt_hist, pair_j, lay,
              pair_buf, contact_out):
        f_c, t_c, d_c = contact_out
        w_aut, w_pair = weights
        sweep(p, v, w, po, vo, wo, force, torque, xi_bar, kind, ktab, h, ho, shift, bc_mask,
              bc_vel, f_ext, w_aut, w_pair, damping, diss, dt_kick, dt, dt_hist, pair_j,
              lay.own_ptr, lay.own_pair, lay.block_lo, lay.cross_ptr, lay.is_halo, lay.acc,
              lay.cross_buf, lay.chunk_buf, pair_buf, f_c, t_c, d_c)
        if lay.halo.shape[0]:
            halo(p, v, w, po, vo, wo, force, torque, kind, ktab, bc_mask, bc_vel, f_ext, w_aut,
                 damping, diss, dt_kick, dt, lay.halo, lay.halo_ptr, lay.halo_slot, lay.acc,
                 lay.cross_buf, f_c, t_c, d_c)

    def make_force_pass(INTEGRATE):
        sweep, halo = (sweep_step, halo_step) if INTEGRATE else (sweep_eval, halo_eval)

        def force_pass(pos, vel, omg, pos_out, vel_out, omg_out, force, torque, xi_bar,
                       nbr, nbr_pair, n_nbr, kind, ktab, hist, hist_out, shift,
                       bc_mask, bc_vel, f_ext, damping, diss, dt, dt_hist, pair_buf, pair_i, pair_j,
                       contact_out=_NO_CONTACT, layout=None, weights=NO_WEIGHTS, dt_kick=None):
            """Pass 2 (kernels/sweep.py): pair forces and history, each pair once; with
            INTEGRATE kick + drift into the ``*_out`` arrays (which may be the inputs),
            else (a force evaluation) ``pair_buf (npairs, PAIR_WIDTH)`` is filled.

            ``dt_hist`` is the length of the interval [t_{n−1}, t_n] the history is advanced
            over: dt, or 0 for the first step after the history was set at t_n (a start, a
            stop, user initial conditions). ``contact_out``: (f_contact, t_contact,
            diss_contact) of the contact pass (read only when the config has contacts).
            ``weights``: (w_aut (n, 2), w_pair (npairs,)) with overlap weights (read only
            when the config has them). ``dt_kick``: the kick's span (default dt).
            ``nbr``, ``nbr_pair``, ``n_nbr`` are not used (kept for the callers)."""
            lay = layout if layout is not None else layout_for(pos.shape[0], pair_i, pair_j)
            pass2(sweep, halo, pos, vel, omg, pos_out, vel_out, omg_out, force, torque, xi_bar,
                  kind, ktab, hist, hist_out, shift, bc_mask, bc_vel, f_ext, weights, damping,
                  diss, dt if dt_kick is None else dt_kick, dt, dt_hist, pair_j, lay,
                  pair_buf if not INTEGRATE else _NO_BUF, contact_out)

        return force_pass

    force_pass = make_force_pass(True)
    force_eval = make_force_pass(False)

    def contact_step(pos, vel, omg, xi_bar, kind, ktab, dt_hist, contact, hist_in, hist_out):
        """The contact pass (between pass 1 and pass 2): q_ic from ξ̄, then the contact
        forces/torques/dissipation into ``contact``'s f, t, diss arrays; returns them.

        ``contact`` = (q_free, mu_table, ptr, idx, pair, f_contact, t_contact, diss_contact,
        pair_sigma); ``hist_in``/``hist_out`` the contact history (width 5, rest length of
        entry frozen: a conservative spring per contact episode)."""
        q_free, mu, ptr, idx, pair, f_c, t_c, d_c, sigma = contact
        free_surface_contact_points(xi_bar, kind, ktab, q_free)
        contact_force_pass(pos, vel, omg, q_free, kind, ktab, mu, ptr, idx, pair, hist_in,
                           hist_out, dt_hist, f_c, t_c, d_c, sigma, True)
        return f_c, t_c, d_c

    @numba.njit(**par)
    def averaged_rotation_pass(pos, vel, pos_out, vel_out, force, torque, rot_inv, nbr, nbr_pair,
                               n_nbr, kind, ktab, shift, bc_mask, bc_vel, w_aut, damping, diss,
                               dt_kick, dt):
        """Pass 3 (rotation = averaged): turn the torques into forces, then kick + drift.

        ω_i = I_g⁻¹ Σ_j r_ij × Δv_ij is a linear map of the velocities, so the power T_i·ω_i
        of the contact-point torques is delivered exactly by forces (I_g⁻¹T_i) × r_ij on
        each neighbour j and minus their sum on i (I_g frozen within the step): the
        averaged mode then conserves energy like the explicit one. The kick spans
        ``dt_kick``, the drift ``dt`` (s); ``w_aut[i, 0]`` = 1/w_i with overlap weights.
        """
        _cache_key = PARALLEL  # noqa: F841 (see PARALLEL)
        n = pos.shape[0]
        for i in prange(n):
            fx = force[i, 0]
            fy = force[i, 1]
            fz = force[i, 2]
            ti_x, ti_y, ti_z = sym_apply(rot_inv, i, torque[i, 0], torque[i, 1], torque[i, 2])
            for k in range(n_nbr[i]):
                j = nbr[i, k]
                dx, dy, dz = bond_vector(pos, i, j, nbr_pair[i, k], shift, PERIODIC)
                # from i's own torque: −(I_g⁻¹ T_i) × r_ij
                fx -= ti_y * dz - ti_z * dy
                fy -= ti_z * dx - ti_x * dz
                fz -= ti_x * dy - ti_y * dx
                # from j's torque, i being j's neighbour (r_ji = −r_ij): (I_g⁻¹ T_j) × r_ji
                tj_x, tj_y, tj_z = sym_apply(rot_inv, j, torque[j, 0], torque[j, 1], torque[j, 2])
                fx -= tj_y * dz - tj_z * dy
                fy -= tj_z * dx - tj_x * dz
                fz -= tj_x * dy - tj_y * dx
            force[i, 0] = fx
            force[i, 1] = fy
            force[i, 2] = fz
            inv_m = ktab[kind[i], KC.INV_MASS]
            if WEIGHTS:
                inv_m *= w_aut[i, 0]
            d = kick_drift(i, fx, fy, fz, pos, vel, pos_out, vel_out, force, inv_m, bc_mask,
                           bc_vel, damping, dt_kick, dt, DAMPING, CONSTRAINTS)
            if DISSIPATION:
                diss[i] += dt_kick * d

    def run_steps(n_steps, dt, first_dt_hist, pos0, vel0, omg0, pos1, vel1, omg1, force, torque, xi_bar, rot_inv,
                  nbr, nbr_pair, n_nbr, kind, ktab, hist0, hist1, shift, bc_mask, bc_vel,
                  f_ext, damping, diss, pair_buf, pair_i, pair_j, contact=None, contact_hist=None,
                  layout=None, weights=NO_WEIGHTS, dt_prev=None, after_step=None):
        """Advance n_steps; returns 1 if the caller must swap the state buffers (the state is
        then in pos1, vel1, omg1, hist1). The contact history alternates every step: after
        an odd n_steps it is in contact_hist[1].

        With contacts: ``contact`` as in :func:`contact_step` (the contact CSR fixed over the
        n_steps: the caller bounds n_steps by the Verlet skin) and ``contact_hist`` = (h0, h1)
        the double-buffered contact history, alternating every step.

        Without averaged rotation the state and pair history are updated in place, in the
        0 buffers, for any count (returns 0: nothing to swap or copy back; a one-step call,
        as a coupled loop makes every step, moves no state); with averaged rotation the
        buffers alternate 0→1→0…. ``layout``: the
        sweep layout (:func:`layout_for`; looked up when None). ``pair_buf`` is not used.
        ``weights``: as in ``force_pass``.

        ``dt_prev``: the step before this run's first (s; default dt). A leapfrog whose step
        changes from dt_prev to dt kicks v^{n−1/2} → v^{n+1/2} over (dt_prev + dt)/2 (the
        span between the two half steps), and ``first_dt_hist`` is then dt_prev (the
        history's interval [t_{n−1}, t_n]) or 0 for a history set at t_n.

        ``after_step``: optional callable of the step's index in the run (0 …), called after
        each step with the step's forces F(x^n) in ``force`` (e.g. a reaction recorder).

        The loop is Python: a jitted driver would hold the pass dispatchers in its closure,
        which numba's on-disk cache cannot key, so every process would recompile it. The
        passes themselves are cached; the loop costs ~10 µs per step.
        """
        src = (pos0, vel0, omg0, hist0)
        dst = (pos1, vel1, omg1, hist1)
        if CONTACT:
            c_src, c_dst = contact_hist
        contact_out = _NO_CONTACT
        lay = layout if layout is not None else layout_for(pos0.shape[0], pair_i, pair_j)
        in_place = IN_PLACE
        if in_place:
            dst = src
        dt_kick = dt if dt_prev is None else 0.5 * (dt_prev + dt)
        dt_mid = dt if dt_prev is None else dt_prev
        for step in range(n_steps):
            if step == 1:
                dt_kick = dt_mid = dt
            dt_hist = first_dt_hist if step == 0 else dt
            p, v, w, h = src
            po, vo, wo, ho = dst
            mean_strain_pass(p, v, xi_bar, w, rot_inv, nbr, nbr_pair, n_nbr, kind, ktab, shift,
                             dt_mid)
            if CONTACT:
                contact_out = contact_step(p, v, w, xi_bar, kind, ktab, dt_hist, contact, c_src,
                                           c_dst)
                c_src, c_dst = c_dst, c_src
            pass2(sweep_step, halo_step, p, v, w, po, vo, wo, force, torque, xi_bar, kind, ktab,
                  h, ho, shift, bc_mask, bc_vel, f_ext, weights, damping, diss, dt_kick, dt,
                  dt_hist, pair_j, lay, _NO_BUF, contact_out)
            if ROT_AVERAGED:
                averaged_rotation_pass(p, v, po, vo, force, torque, rot_inv, nbr, nbr_pair, n_nbr,
                                       kind, ktab, shift, bc_mask, bc_vel, weights[0], damping,
                                       diss, dt_kick, dt)
            if after_step is not None:
                after_step(step)
            if not in_place:
                src, dst = dst, src
        return 0 if in_place else n_steps % 2

    return _Kernels(mean_strain_pass=mean_strain_pass, force_pass=force_pass,
                    force_eval=force_eval, run_steps=run_steps, contact_step=contact_step,
                    contact=CONTACT,
                    averaged_rotation_pass=averaged_rotation_pass, hist=HIST,
                    use_omega=USE_OMEGA, explicit=ROT_EXPLICIT, averaged=ROT_AVERAGED,
                    weights=WEIGHTS,
                    pair_width=PAIR_WIDTH, col_q=COL_Q, layout_for=layout_for,
                    sweep_pass=sweep_step, halo_pass=halo_step, in_place=IN_PLACE,
                    acc_width=ACC_WIDTH)
