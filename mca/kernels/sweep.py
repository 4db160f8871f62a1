"""Tier 2: pass 2 of the step — every linked pair evaluated once, its force summed into both
automata, and each automaton integrated as soon as its sum is complete; no per-pair buffer.

Why: a split pass 2 (pairs → per-pair buffer → per-automaton gather) writes and reads back
80 bytes per pair per step plus the buffer's write-allocate, more memory traffic than the
state and the pair history together; at 10⁵ automata the step was bound by it.

How (owner computes, Newton's third law, no atomics): automaton a owns its pairs (a, b) with
a = pair_i < b = pair_j (``own_ptr``/``own_pair``: CSR of the owned pairs). The automata are
cut into ``nb`` contiguous blocks, one per thread. A thread sweeps its block in index order;
at automaton i it evaluates the pairs i owns, keeps −F on i in registers and adds +F to the
accumulator ``acc[b]`` of the partner. When the sweep leaves i every pair of i has been
evaluated (pairs (k, i), k < i, were done at k), so i is complete and is integrated *in
place*: no later pair of the step reads i (all remaining pairs have both ends > i).
``acc[i]`` is reset as it is consumed, so it is zero between steps.

Pairs with ends in different blocks (*cross* pairs: a few % with blocks of 10⁴–10⁵
automata) are evaluated by the owner's thread too, but their force on the far end goes to
``cross_buf`` (one row per cross pair, in sweep order); the ends of cross pairs (*halo*
automata) are not integrated in the sweep (another thread may still read them) but by
:func:`halo_pass` afterwards, which adds the cross rows.

Chunks (the tangential law). With shear the pair law is ~200 scalar operations with three
square roots and two divisions per pair, and evaluated pair by pair it bound the step. The
sweep takes the owned pairs of consecutive automata in chunks of at most ``CHUNK``: it
gathers each pair's inputs into the rows of a per-block scratch (``chunk_buf``: relative
position and velocity, spins, mean strains, history, the kinds' constants — filled once per
chunk when all its pairs join the same two kinds), evaluates :func:`law_chunk` over the rows
in one loop without indirection, which LLVM vectorises (8 pairs per AVX-512 instruction:
packed ``vsqrtpd``/``vdivpd`` in ``sweep_pass.inspect_asm()`` of a freshly compiled
configuration), then scatters in pair order: the history, −F into the owner's sums, +F into
the partner's accumulator (or the cross row), and finishes each automaton once its own
pairs are in. The sums are formed in the same order as pair by pair. Measured (FCC 10⁵,
explicit rotation, 1 thread, alternating processes): 1.3–1.5x the pair-by-pair sweep.
Without shear (central-only) the law is a few operations and is evaluated where the pair is
read (chunking it measured 1.2x slower).

The loop ``law_chunk`` is a module function with the effect flags as arguments: the sweeps
call it with their closure constants and LLVM inlines it and folds them (an effect that is
off is not in the machine code); as a closure it would make the sweeps uncacheable. Two
variants of the sweep are built per configuration: the step's (INTEGRATE) and the
diagnostics' (RECORD: forces only, plus the per-pair buffer ``pair_buf`` that diagnostics
reads).

Round-off: each pair is evaluated once and its force applied with both signs (momentum
conserved to round-off); the order of the per-automaton sums depends on the block cut.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import sqrt

import numba
import numpy as np
from numba import prange

from . import kinds as KC
from .integrate import finish
from .jit import JIT_FLAGS
from .laws import central_stress


#: pairs per chunk of the sweep: the owned pairs of consecutive automata, at most CHUNK
#: (an automaton owning more is refused by sweep_layout); the chunk's rows (N_ROWS × CHUNK
#: float64, 28 kB) stay in the first-level cache
CHUNK = 64
# rows of the chunk buffer: the pair law's inputs (R_*) and results (O_*)
(R_DX, R_DY, R_DZ, R_DVX, R_DVY, R_DVZ, R_OAX, R_OAY, R_OAZ, R_OBX, R_OBY, R_OBZ, R_XA, R_XB,
 R_AA, R_CA, R_BA, R_BB, R_QAL, R_QBE, R_ICS, R_S, R_KR, R_GS, R_ETAN, R_ETAT, R_AB, R_DELTA,
 R_WP, R_WA, R_WB, R_H0, R_H1, R_H2, R_H3, R_H4, R_H5,
 O_FX, O_FY, O_FZ, O_TAX, O_TAY, O_TAZ, O_TBX, O_TBY, O_TBZ, O_H0, O_H1, O_H2, O_H3, O_H4,
 O_H5, O_QA, O_DISS, N_ROWS) = range(55)


@numba.njit(**JIT_FLAGS)
def bond_vector(pos, i, j, p, shift, periodic):
    """x_j − x_i (+ the pair's periodic image shift, seen from the smaller index), metres.

    ``shift`` (npairs or 1, 7): columns 0..2 the periodic image shift (m); read by the pair
    law only, with interface bonds: 3 the rest offset δ = r0 − (a_i + a_j) (m), 4 the pair's
    contact area S_p (m²), 5 and 6 its weights m_i, m_j at pair_i and pair_j (System._bonds).

    ``periodic`` is a compile-time constant of the caller; LLVM folds the branch away.
    """
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    dz = pos[j, 2] - pos[i, 2]
    if periodic:
        s = 1.0 if i < j else -1.0
        dx += s * shift[p, 0]
        dy += s * shift[p, 1]
        dz += s * shift[p, 2]
    return dx, dy, dz


@dataclass
class SweepLayout:
    """Blocks, cross pairs and halo of the sweep for one pair topology.

    Attributes:
        pair_i: the (npairs,) pair array the layout was built for (identity = validity).
        own_ptr: (n+1,) int64; own_pair[own_ptr[i]:own_ptr[i+1]] (int32) are i's pairs.
        block_lo: (nb+1,) int64 automaton index bounds of the blocks.
        cross_ptr: (nb+1,) int64 first ``cross_buf`` row of each block's cross pairs.
        is_halo: (n,) uint8, 1 for an end of a cross pair.
        halo: (h,) int64 halo automata (ascending); halo_ptr (h+1,) int64 and halo_slot
            (c,) int64: the cross rows whose far end is halo[k] are
            halo_slot[halo_ptr[k]:halo_ptr[k+1]].
        acc: (n, width) float64 accumulators, zero between steps.
        cross_buf: (max(c, 1), width) float64 scratch.
        chunk_buf: (nb, N_ROWS * CHUNK) float64, each block's chunk rows (scratch).
    """

    pair_i: np.ndarray
    own_ptr: np.ndarray
    own_pair: np.ndarray
    block_lo: np.ndarray
    cross_ptr: np.ndarray
    is_halo: np.ndarray
    halo: np.ndarray
    halo_ptr: np.ndarray
    halo_slot: np.ndarray
    acc: np.ndarray
    cross_buf: np.ndarray
    chunk_buf: np.ndarray

    @property
    def n_blocks(self) -> int:
        return len(self.block_lo) - 1

    @property
    def n_cross(self) -> int:
        return int(self.cross_ptr[-1])


def sweep_layout(n: int, pair_i: np.ndarray, pair_j: np.ndarray, n_blocks: int,
                 width: int) -> SweepLayout:
    """Layout for ``n_blocks`` blocks balanced by work (owned pairs + 1 per automaton).

    Pairs must have pair_i < pair_j; sorted by pair_i (as the lattice builds them) the owned
    pairs are read in storage order.
    """
    pi = np.asarray(pair_i, np.int64)
    pj = np.asarray(pair_j, np.int64)
    if np.any(pi >= pj):
        raise ValueError("sweep_layout: pairs must be stored with pair_i < pair_j")
    own_pair = np.argsort(pi, kind="stable").astype(np.int32)
    counts = np.bincount(pi, minlength=n)
    if counts.size and counts.max() > CHUNK:
        raise ValueError(f"sweep_layout: automaton {int(np.argmax(counts))} owns "
                         f"{int(counts.max())} pairs, more than a sweep chunk's {CHUNK}")
    own_ptr = np.zeros(n + 1, np.int64)
    np.cumsum(counts, out=own_ptr[1:])
    nb = max(1, min(int(n_blocks), n))
    work = np.cumsum(counts + 1)
    cuts = np.searchsorted(work, work[-1] * np.arange(1, nb) / nb)
    block_lo = np.unique(np.r_[0, cuts, n]).astype(np.int64)
    nb = len(block_lo) - 1
    block_of = np.repeat(np.arange(nb), np.diff(block_lo))
    po = pi[own_pair]
    qo = pj[own_pair]
    cross = np.flatnonzero(block_of[po] != block_of[qo])   # in sweep order
    cross_ptr = np.searchsorted(block_of[po[cross]], np.arange(nb + 1)).astype(np.int64)
    is_halo = np.zeros(n, np.uint8)
    is_halo[po[cross]] = 1
    is_halo[qo[cross]] = 1
    halo = np.flatnonzero(is_halo).astype(np.int64)
    rank = np.full(n, -1, np.int64)
    rank[halo] = np.arange(len(halo))
    far = rank[qo[cross]]
    halo_ptr = np.zeros(len(halo) + 1, np.int64)
    np.cumsum(np.bincount(far, minlength=len(halo)), out=halo_ptr[1:])
    halo_slot = np.argsort(far, kind="stable").astype(np.int64)
    return SweepLayout(pair_i=pair_i, own_ptr=own_ptr, own_pair=own_pair, block_lo=block_lo,
                       cross_ptr=cross_ptr, is_halo=is_halo, halo=halo, halo_ptr=halo_ptr,
                       halo_slot=halo_slot, acc=np.zeros((n, width)),
                       cross_buf=np.zeros((max(len(cross), 1), width)),
                       chunk_buf=np.zeros((nb, N_ROWS * CHUNK)))


@numba.njit(**JIT_FLAGS)
def weighted_central_stress(sig, w_pair, w_a, w_b, mean_a, mean_b, beta_q):
    """Central specific stress (Pa) of an overlap-weighted pair.

    The pair's stress σ = −2G_a ξ⁰_ab + β_q B_a ξ̄_a + (1 − β_q) B_b ξ̄_b (the equal-stress
    split with β_q = c_b/(c_a + c_b)) is −(1/S) ∂U/∂r of the central energy split as
    U = Σ_pairs P_ab + Σ_i Φ_i: a pair part P (the bond strains) and each automaton's
    mean-strain part Φ_i(ξ̄_i) (see mca.diagnostics). The weighted energy
    Σ w_ab P_ab + Σ w_i Φ_i gives w_ab σ with the mean-strain terms re-weighted from w_ab to
    the ends' own weights w_a, w_b. Per automaton, because Φ_i couples all bonds of i: a
    per-pair weight of it would give forces that are not a gradient (energy not conserved).
    ``mean_a`` = B_a ξ̄_a, ``mean_b`` = B_b ξ̄_b (Pa).
    """
    return (w_pair * sig + (w_a - w_pair) * beta_q * mean_a
            + (w_b - w_pair) * (1.0 - beta_q) * mean_b)


@numba.njit(**JIT_FLAGS)
def owner_sums(acc, ia, USE_OMEGA, DISSIPATION, COL_D):
    """Automaton ia's sums so far (force, torque, dissipation rate) from its accumulator:
    the pairs (k, ia), k < ia, already evaluated in the sweep."""
    tx = ty = tz = dsum = 0.0
    if USE_OMEGA:
        tx, ty, tz = acc[ia, 3], acc[ia, 4], acc[ia, 5]
    if DISSIPATION:
        dsum = acc[ia, COL_D]
    return acc[ia, 0], acc[ia, 1], acc[ia, 2], tx, ty, tz, dsum


@numba.njit(**JIT_FLAGS)
def to_partner(acc, cross_buf, c, ib, hi, Fx, Fy, Fz, tbx, tby, tbz, half_diss, USE_OMEGA,
               DISSIPATION, COL_D):
    """+F (and the partner's torque, half the dissipation) on ib: into its accumulator when
    it is in the block (ib < hi), else into cross row c; returns the next cross row."""
    if ib < hi:
        acc[ib, 0] += Fx
        acc[ib, 1] += Fy
        acc[ib, 2] += Fz
        if USE_OMEGA:
            acc[ib, 3] += tbx
            acc[ib, 4] += tby
            acc[ib, 5] += tbz
        if DISSIPATION:
            acc[ib, COL_D] += half_diss
        return c
    cross_buf[c, 0] = Fx
    cross_buf[c, 1] = Fy
    cross_buf[c, 2] = Fz
    if USE_OMEGA:
        cross_buf[c, 3] = tbx
        cross_buf[c, 4] = tby
        cross_buf[c, 5] = tbz
    if DISSIPATION:
        cross_buf[c, COL_D] = half_diss
    return c + 1


@numba.njit(**JIT_FLAGS)
def store_sums(acc, i, fx, fy, fz, tx, ty, tz, dsum, USE_OMEGA, DISSIPATION, COL_D):
    """Write automaton i's sums into its accumulator row (0 to reset it)."""
    acc[i, 0] = fx
    acc[i, 1] = fy
    acc[i, 2] = fz
    if USE_OMEGA:
        acc[i, 3] = tx
        acc[i, 4] = ty
        acc[i, 5] = tz
    if DISSIPATION:
        acc[i, COL_D] = dsum


@numba.njit(**JIT_FLAGS)
def fill_kind_constants(buf, j0, j1, ktab, ka, kb, SHEAR, BENDING, VISC_N, VISC_T,
                        REST_OFFSET):
    """Rows R_AA … R_AB of chunk columns j0 … j1−1: the constants of a pair of kinds
    (ka, kb) (owner, partner); a broadcast over a uniform chunk, one column otherwise."""
    col = KC.PAIR_BASE + kb * KC.NP
    a_a, c_a, B_a, B_b = ktab[ka, KC.A], ktab[ka, KC.C], ktab[ka, KC.B], ktab[kb, KC.B]
    q_al, q_be = ktab[ka, col + KC.P_Q_ALPHA], ktab[ka, col + KC.P_Q_BETA]
    ics, S = ktab[ka, col + KC.P_INV_CSUM], ktab[ka, col + KC.P_AREA]
    gs, kr, a_b = ktab[ka, col + KC.P_GSUM], ktab[ka, col + KC.P_KR], ktab[kb, KC.A]
    eta_n = 0.5 * (ktab[ka, KC.ETA_N] + ktab[kb, KC.ETA_N])
    eta_t = 0.5 * (ktab[ka, KC.ETA_T] + ktab[kb, KC.ETA_T])
    for j in range(j0, j1):
        buf[R_AA * CHUNK + j] = a_a
        buf[R_CA * CHUNK + j] = c_a
        buf[R_BA * CHUNK + j] = B_a
        buf[R_BB * CHUNK + j] = B_b
        buf[R_QAL * CHUNK + j] = q_al
        buf[R_QBE * CHUNK + j] = q_be
        buf[R_ICS * CHUNK + j] = ics
        buf[R_S * CHUNK + j] = S
        if SHEAR:
            buf[R_GS * CHUNK + j] = gs
        if BENDING:
            buf[R_KR * CHUNK + j] = kr
        if VISC_N:
            buf[R_ETAN * CHUNK + j] = eta_n
        if VISC_T:
            buf[R_ETAT * CHUNK + j] = eta_t
        if REST_OFFSET:
            buf[R_AB * CHUNK + j] = a_b


@numba.njit(**JIT_FLAGS)
def law_chunk(m, buf, dt_hist, SHEAR, USE_OMEGA, BENDING, VISC_N, VISC_T, REST_OFFSET, WEIGHTS,
              RECORD, DISSIPATION):
    """The pair law (design/mca-model.md §3–4) over the first ``m`` pairs of a sweep chunk.

    ``buf`` (N_ROWS × CHUNK): the inputs in rows R_* (gathered by the sweep), the results
    written to rows O_*. One loop with no indirection and no branch that the flags (the
    sweep's compile-time constants, folded once LLVM has inlined this into the sweep) leave
    in it, so the compiler evaluates CHUNK/8 pairs per vector instruction (packed square
    roots and divisions: check with ``sweep_pass.inspect_asm()``); the arithmetic is the
    one law, written once here.
    """
    for j in range(m):
        dx = buf[R_DX * CHUNK + j]
        dy = buf[R_DY * CHUNK + j]
        dz = buf[R_DZ * CHUNK + j]
        r = sqrt(dx * dx + dy * dy + dz * dz)
        dvx = 0.0
        dvy = 0.0
        dvz = 0.0
        if VISC_N or SHEAR:
            dvx = buf[R_DVX * CHUNK + j]
            dvy = buf[R_DVY * CHUNK + j]
            dvz = buf[R_DVZ * CHUNK + j]
        if SHEAR:
            # rates over [t_{n-1}, t_n] use v^{n-1/2} and the mid-step axis
            # (x^{n-1/2} = x^n − dt_hist/2 v^{n-1/2}): second order, no energy
            # drift; the interval is the previous step's (dt may have changed)
            hx = dx - 0.5 * dt_hist * dvx
            hy = dy - 0.5 * dt_hist * dvy
            hz = dz - 0.5 * dt_hist * dvz
            rh = sqrt(hx * hx + hy * hy + hz * hz)
            # one division for both reciprocals (saves one of the pair's three)
            inv_prod = 1.0 / (r * rh)
            inv_r = rh * inv_prod
            inv_rh = r * inv_prod
        else:
            inv_r = 1.0 / r
        nx = dx * inv_r
        ny = dy * inv_r
        nz = dz * inv_r
        a_a = buf[R_AA * CHUNK + j]
        c_a = buf[R_CA * CHUNK + j]
        B_a = buf[R_BA * CHUNK + j]
        xa = buf[R_XA * CHUNK + j]
        beta_q = buf[R_QBE * CHUNK + j]
        # laws.equal_stress_split as multiply-adds with the kind-pair constants
        q_a = (buf[R_QAL * CHUNK + j] + beta_q * r
               + (B_a * xa - buf[R_BB * CHUNK + j] * buf[R_XB * CHUNK + j])
               * buf[R_ICS * CHUNK + j])
        if REST_OFFSET:
            # an interface bond of rest length r0 = a_a + a_b + δ (δ from
            # shift[p, 3]): the law sees r − δ
            q_a -= beta_q * buf[R_DELTA * CHUNK + j]
        q_b = r - q_a
        sig = central_stress(q_a, a_a, c_a, B_a, xa)
        if REST_OFFSET:
            # the contact point keeps q_a + q_b = r (the gap δ shared in proportion
            # to the sizes), so the tangential torques stay balanced
            q_a += buf[R_DELTA * CHUNK + j] * a_a / (a_a + buf[R_AB * CHUNK + j])
            q_b = r - q_a
        S = buf[R_S * CHUNK + j]
        pair_diss = 0.0
        if VISC_N:
            eta_n = buf[R_ETAN * CHUNK + j]
            vn = dvx * nx + dvy * ny + dvz * nz
            sig -= eta_n * vn * inv_r
            pair_diss += eta_n * S * vn * vn * inv_r
        w_p = 1.0
        if WEIGHTS:
            w_p = buf[R_WP * CHUNK + j]
            sig = weighted_central_stress(sig, w_p, buf[R_WA * CHUNK + j],
                                          buf[R_WB * CHUNK + j], B_a * xa,
                                          buf[R_BB * CHUNK + j] * buf[R_XB * CHUNK + j],
                                          beta_q)
        Fx = sig * S * nx
        Fy = sig * S * ny
        Fz = sig * S * nz
        tqa_x = 0.0
        tqa_y = 0.0
        tqa_z = 0.0
        tqb_x = 0.0
        tqb_y = 0.0
        tqb_z = 0.0
        if SHEAR:
            mx_h = hx * inv_rh
            my_h = hy * inv_rh
            mz_h = hz * inv_rh
            # rotation rate of the pair axis ω_ab = n × Δv / r
            wx = (my_h * dvz - mz_h * dvy) * inv_rh
            wy = (mz_h * dvx - mx_h * dvz) * inv_rh
            wz = (mx_h * dvy - my_h * dvx) * inv_rh
            if USE_OMEGA:
                oax = buf[R_OAX * CHUNK + j]
                oay = buf[R_OAY * CHUNK + j]
                oaz = buf[R_OAZ * CHUNK + j]
                obx = buf[R_OBX * CHUNK + j]
                oby = buf[R_OBY * CHUNK + j]
                obz = buf[R_OBZ * CHUNK + j]
            else:
                oax = 0.0
                oay = 0.0
                oaz = 0.0
                obx = 0.0
                oby = 0.0
                obz = 0.0
            # τ̇ = −Σ G γ̇ with the shear angles weighted by the lever arms:
            # (G_a + G_b) (ω_ab − (q_a ω_a + q_b ω_b)/r) × n = (G_a + G_b) W / r, W the
            # slip of the contact points. For equal automata (q = r/2) this is exactly
            # −(G_a γ̇_a + G_b γ̇_b) (mca-model §4); for a mixed pair it is the one form
            # whose work balances the contact-point torques (energy conserved).
            gs = buf[R_GS * CHUNK + j]
            wa = q_a * inv_r
            wb = q_b * inv_r
            ux = gs * (wx - wa * oax - wb * obx)
            uy = gs * (wy - wa * oay - wb * oby)
            uz = gs * (wz - wa * oaz - wb * obz)
            rate_x = uy * mz_h - uz * my_h
            rate_y = uz * mx_h - ux * mz_h
            rate_z = ux * my_h - uy * mx_h
            spin_n = 0.5 * ((oax + obx) * mx_h + (oay + oby) * my_h + (oaz + obz) * mz_h)
            # the stored τ is carried time-reversibly: from the axis at t_{n-1}
            # (p = h − dt_hist Δv/2) to the mid-step axis m, half the increment
            # (⊥ m), the twist about m, the other half, to the axis n at t_n.
            # Each turn is an exact rotation undone by its reverse (the smallest
            # turn between two axes and a Cayley twist: mca/reference.py's
            # _turn_between and _cayley, written here for vectors ⊥ the axis).
            # The former carry (project on the new plane, twist, add) was not
            # reversible at O(dt²·rotation·τ): the energy of a free vibrating
            # block grew secularly (+3.5 % in 10⁶ steps at 1 m/s, +41 % in 4·10⁶)
            rpx = hx - 0.5 * dt_hist * dvx
            rpy = hy - 0.5 * dt_hist * dvy
            rpz = hz - 0.5 * dt_hist * dvz
            rp = sqrt(rpx * rpx + rpy * rpy + rpz * rpz)
            d1 = rp + rpx * mx_h + rpy * my_h + rpz * mz_h    # |p| (1 + p̂·m)
            d2 = 1.0 + mx_h * nx + my_h * ny + mz_h * nz      # 1 + m·n
            qt = 0.5 * spin_n * dt_hist                      # tan of half the twist
            d3 = 1.0 + qt * qt
            inv_c = 1.0 / (d1 * d2 * d3)      # one division for the three
            c3 = inv_c * d1 * d2
            ct = (1.0 - qt * qt) * c3          # cos, sin of the twist
            st = 2.0 * qt * c3
            t0x = buf[R_H0 * CHUNK + j]
            t0y = buf[R_H1 * CHUNK + j]
            t0z = buf[R_H2 * CHUNK + j]
            g = (t0x * mx_h + t0y * my_h + t0z * mz_h) * inv_c * d2 * d3
            hdt = 0.5 * dt_hist
            t0x -= g * (rpx + rp * mx_h) + hdt * rate_x
            t0y -= g * (rpy + rp * my_h) + hdt * rate_y
            t0z -= g * (rpz + rp * mz_h) + hdt * rate_z
            cx = my_h * t0z - mz_h * t0y
            cy = mz_h * t0x - mx_h * t0z
            cz = mx_h * t0y - my_h * t0x
            t0x = ct * t0x + st * cx - hdt * rate_x
            t0y = ct * t0y + st * cy - hdt * rate_y
            t0z = ct * t0z + st * cz - hdt * rate_z
            g = (t0x * nx + t0y * ny + t0z * nz) * inv_c * d1 * d3
            taux = t0x - g * (mx_h + nx)
            tauy = t0y - g * (my_h + ny)
            tauz = t0z - g * (mz_h + nz)
            buf[O_H0 * CHUNK + j] = taux
            buf[O_H1 * CHUNK + j] = tauy
            buf[O_H2 * CHUNK + j] = tauz
            # the spring's energy |τ|² S r / (2 (G_a + G_b)) (τ = −(G_a + G_b) × the
            # shear angle) grows with r at a fixed angle: the pull −∂U/∂r =
            # −S |τ|² / (2 (G_a + G_b)) along n on b makes the law conservative.
            # Without it a vibrating lattice pumped energy into the spring (two
            # FCC blocks after a 1000 m/s impact: +1.2e-2 of E0 whatever the
            # step, tests/hybrid/test_hard_cases.py)
            pull = -(taux * taux + tauy * tauy + tauz * tauz) * S / (2.0 * gs)
            if WEIGHTS:
                pull *= w_p
            Fx += pull * nx
            Fy += pull * ny
            Fz += pull * nz
            if VISC_T:
                eta_t = buf[R_ETAT * CHUNK + j]
                # W = Δv_t − (q_a ω_a + q_b ω_b) × n  (slip rate of the contact points)
                vn = dvx * nx + dvy * ny + dvz * nz
                sx = q_a * oax + q_b * obx
                sy = q_a * oay + q_b * oby
                sz = q_a * oaz + q_b * obz
                Wx = dvx - vn * nx - (sy * nz - sz * ny)
                Wy = dvy - vn * ny - (sz * nx - sx * nz)
                Wz = dvz - vn * nz - (sx * ny - sy * nx)
                taux -= eta_t * Wx * inv_r
                tauy -= eta_t * Wy * inv_r
                tauz -= eta_t * Wz * inv_r
                pair_diss += eta_t * S * (Wx * Wx + Wy * Wy + Wz * Wz) * inv_r
            S_t = S
            if WEIGHTS:
                S_t = S * w_p
            Ftx = taux * S_t
            Fty = tauy * S_t
            Ftz = tauz * S_t
            Fx += Ftx
            Fy += Fty
            Fz += Ftz
            # both torques are −q (n × F_t): the force acts at the contact point
            cx = ny * Ftz - nz * Fty
            cy = nz * Ftx - nx * Ftz
            cz = nx * Fty - ny * Ftx
            tqa_x = -q_a * cx
            tqa_y = -q_a * cy
            tqa_z = -q_a * cz
            tqb_x = -q_b * cx
            tqb_y = -q_b * cy
            tqb_z = -q_b * cz
            if BENDING:
                # resistance to relative rotation: M' = k_r (ω_b − ω_a), +M on ia, −M on ib
                if REST_OFFSET:   # (G_a + G_b) S_p²/(12 (a_a + a_b))
                    k_r = gs * S * S / (12.0 * (a_a + buf[R_AB * CHUNK + j]))
                else:
                    k_r = buf[R_KR * CHUNK + j]
                spx = wx + spin_n * mx_h
                spy = wy + spin_n * my_h
                spz = wz + spin_n * mz_h
                # carried time-reversibly like τ: half the increment, the pair
                # frame's turn (Cayley), the other half
                ax = 0.5 * dt_hist * spx         # Cayley vector of the turn
                ay = 0.5 * dt_hist * spy
                az = 0.5 * dt_hist * spz
                kc = 2.0 / (1.0 + ax * ax + ay * ay + az * az)
                hk = 0.5 * dt_hist * k_r
                ix = hk * (obx - oax)
                iy = hk * (oby - oay)
                iz = hk * (obz - oaz)
                m0x = buf[R_H3 * CHUNK + j] + ix
                m0y = buf[R_H4 * CHUNK + j] + iy
                m0z = buf[R_H5 * CHUNK + j] + iz
                cx = ay * m0z - az * m0y
                cy = az * m0x - ax * m0z
                cz = ax * m0y - ay * m0x
                mx = m0x + kc * (cx + ay * cz - az * cy) + ix
                my = m0y + kc * (cy + az * cx - ax * cz) + iy
                mz = m0z + kc * (cz + ax * cy - ay * cx) + iz
                buf[O_H3 * CHUNK + j] = mx
                buf[O_H4 * CHUNK + j] = my
                buf[O_H5 * CHUNK + j] = mz
                if WEIGHTS:
                    mx *= w_p
                    my *= w_p
                    mz *= w_p
                tqa_x += mx
                tqa_y += my
                tqa_z += mz
                tqb_x -= mx
                tqb_y -= my
                tqb_z -= mz
        if WEIGHTS:
            pair_diss *= w_p
        buf[O_FX * CHUNK + j] = Fx
        buf[O_FY * CHUNK + j] = Fy
        buf[O_FZ * CHUNK + j] = Fz
        if USE_OMEGA:
            buf[O_TAX * CHUNK + j] = tqa_x
            buf[O_TAY * CHUNK + j] = tqa_y
            buf[O_TAZ * CHUNK + j] = tqa_z
            buf[O_TBX * CHUNK + j] = tqb_x
            buf[O_TBY * CHUNK + j] = tqb_y
            buf[O_TBZ * CHUNK + j] = tqb_z
        if RECORD:
            buf[O_QA * CHUNK + j] = q_a
        if DISSIPATION:
            buf[O_DISS * CHUNK + j] = pair_diss


def acc_width(use_omega: bool, dissipation: bool) -> int:
    """Columns of the accumulators: force (3), torque (3, with rotation), dissipation (1)."""
    return 3 + (3 if use_omega else 0) + (1 if dissipation else 0)


def build_sweep(*, PERIODIC, REST_OFFSET, SHEAR, USE_OMEGA, BENDING, VISC_N, VISC_T, ROT_EXPLICIT,
                ROT_AVERAGED, DISSIPATION, DAMPING, CONSTRAINTS, EXTERNAL, CONTACT, WEIGHTS,
                INTEGRATE, RECORD, COL_Q, parallel):
    """``sweep_pass`` and ``halo_pass`` specialised for the flags (closure constants).

    INTEGRATE: kick + drift each automaton (not with averaged rotation: pass 3 does) and
    add the step's dissipated energy to ``diss`` (J); else ``diss`` gets the rate (W).
    RECORD: also write ``pair_buf (npairs, ≥ COL_Q + 1 [+1])``: force on b (0:3, N), with
    rotation the torques on a (3:6) and b (6:9) (N·m), q_ab (COL_Q, m), with dissipation
    its rate (COL_Q + 1, W).
    WEIGHTS (overlap coupling): the pair's forces, torques and dissipation are scaled by its
    weight ``w_pair[p]`` except the mean-strain (many-body) part of the central stress, which
    is scaled by each end's own weight ``w_aut[i, 1]`` (see :func:`weighted_central_stress`);
    ``w_aut[i, 0]`` = 1/w_i scales the inverse mass and inertia in the kick.
    """
    COL_D = acc_width(USE_OMEGA, DISSIPATION) - 1
    COL_DISS = COL_Q + 1
    par = dict(JIT_FLAGS, parallel=parallel)
    # the on-disk cache key must tell the parallel and serial variants apart (closure value
    # read by each pass; see kernels/step.py, PARALLEL)
    PARALLEL = parallel

    @numba.njit(**par)
    def sweep_pass(pos, vel, omg, pos_out, vel_out, omg_out, force, torque, xi_bar, kind, ktab,
                   hist, hist_out, shift, bc_mask, bc_vel, f_ext, w_aut, w_pair, damping, diss,
                   dt_kick, dt, dt_hist, pair_j, own_ptr, own_pair, block_lo, cross_ptr, is_halo,
                   acc, cross_buf, chunk_buf, pair_buf, f_contact, t_contact, diss_contact):
        """Pass 2: the pairs of each block in owner order, a chunk of ≤ CHUNK pairs (the
        owned pairs of consecutive automata) at a time — gathered into the chunk's rows,
        the pair law evaluated over them in one loop the compiler vectorises, the results
        scattered in pair order —; the chunk's non-halo automata then finished (and
        integrated in place when ``pos_out`` is ``pos`` etc.).
        ``dt_hist`` (s): the interval [t_{n−1}, t_n] the pair history is advanced over and
        whose midpoint carries the rates' pair axis (0 for the first step after the history
        was set at t_n); ``dt_kick`` (s) the kick's span, ``dt`` the drift's. ``hist_out`` may
        be ``hist`` (a chunk's rows are read before they are written)."""
        _cache_key = PARALLEL  # noqa: F841 (see PARALLEL)
        for blk in prange(block_lo.shape[0] - 1):
            hi = block_lo[blk + 1]
            c = cross_ptr[blk]
            if SHEAR:
                # the tangential law's arithmetic pays for the gather: chunked, vectorised
                buf = chunk_buf[blk]
                g0 = block_lo[blk]
                while g0 < hi:
                    k0 = own_ptr[g0]
                    g1 = g0 + 1
                    while g1 < hi and own_ptr[g1 + 1] - k0 <= CHUNK:
                        g1 += 1
                    m = own_ptr[g1] - k0
                    # ---- gather: the pair law's inputs, one row per quantity; the kinds'
                    # constants filled once for the chunk when all its pairs join the same two
                    # kinds (one body: every chunk), else per pair ----
                    ka0 = kind[g0]
                    kb0 = kind[pair_j[own_pair[k0]]] if m > 0 else 0   # (m = 0: no pair)
                    uniform = True
                    for ia in range(g0, g1):
                        if kind[ia] != ka0:
                            uniform = False
                        for k in range(own_ptr[ia], own_ptr[ia + 1]):
                            if kind[pair_j[own_pair[k]]] != kb0:
                                uniform = False
                    if uniform:
                        fill_kind_constants(buf, 0, m, ktab, ka0, kb0, SHEAR, BENDING, VISC_N,
                                            VISC_T, REST_OFFSET)
                    for ia in range(g0, g1):
                        ka = kind[ia]
                        xa = xi_bar[ia]
                        for k in range(own_ptr[ia], own_ptr[ia + 1]):
                            j = k - k0
                            p = own_pair[k]
                            ib = pair_j[p]
                            kb = kind[ib]
                            dx, dy, dz = bond_vector(pos, ia, ib, p, shift, PERIODIC)
                            buf[R_DX * CHUNK + j] = dx
                            buf[R_DY * CHUNK + j] = dy
                            buf[R_DZ * CHUNK + j] = dz
                            if VISC_N or SHEAR:
                                buf[R_DVX * CHUNK + j] = vel[ib, 0] - vel[ia, 0]
                                buf[R_DVY * CHUNK + j] = vel[ib, 1] - vel[ia, 1]
                                buf[R_DVZ * CHUNK + j] = vel[ib, 2] - vel[ia, 2]
                            if SHEAR and USE_OMEGA:
                                buf[R_OAX * CHUNK + j] = omg[ia, 0]
                                buf[R_OAY * CHUNK + j] = omg[ia, 1]
                                buf[R_OAZ * CHUNK + j] = omg[ia, 2]
                                buf[R_OBX * CHUNK + j] = omg[ib, 0]
                                buf[R_OBY * CHUNK + j] = omg[ib, 1]
                                buf[R_OBZ * CHUNK + j] = omg[ib, 2]
                            buf[R_XA * CHUNK + j] = xa
                            buf[R_XB * CHUNK + j] = xi_bar[ib]
                            if SHEAR:
                                buf[R_H0 * CHUNK + j] = hist[p, 0]
                                buf[R_H1 * CHUNK + j] = hist[p, 1]
                                buf[R_H2 * CHUNK + j] = hist[p, 2]
                            if BENDING:
                                buf[R_H3 * CHUNK + j] = hist[p, 3]
                                buf[R_H4 * CHUNK + j] = hist[p, 4]
                                buf[R_H5 * CHUNK + j] = hist[p, 5]
                            if not uniform:
                                fill_kind_constants(buf, j, j + 1, ktab, ka, kb, SHEAR, BENDING,
                                                    VISC_N, VISC_T, REST_OFFSET)
                            if REST_OFFSET:
                                buf[R_DELTA * CHUNK + j] = shift[p, 3]
                                buf[R_S * CHUNK + j] = shift[p, 4]  # an interface bond's own area
                            if WEIGHTS:
                                buf[R_WP * CHUNK + j] = w_pair[p]
                                buf[R_WA * CHUNK + j] = w_aut[ia, 1]
                                buf[R_WB * CHUNK + j] = w_aut[ib, 1]
                    law_chunk(m, buf, dt_hist, SHEAR, USE_OMEGA, BENDING, VISC_N, VISC_T,
                              REST_OFFSET, WEIGHTS, RECORD, DISSIPATION)
                    # ---- scatter, in pair order: history, −F on the owner (summed from its
                    # accumulator in registers), +F on the partner; an automaton is complete
                    # once its own pairs are in (pairs (k, i), k < i, came before): finished ----
                    for ia in range(g0, g1):
                        fx, fy, fz, tx, ty, tz, dsum = owner_sums(acc, ia, USE_OMEGA, DISSIPATION, COL_D)
                        for k in range(own_ptr[ia], own_ptr[ia + 1]):
                            j = k - k0
                            p = own_pair[k]
                            ib = pair_j[p]
                            Fx = buf[O_FX * CHUNK + j]
                            Fy = buf[O_FY * CHUNK + j]
                            Fz = buf[O_FZ * CHUNK + j]
                            if SHEAR:
                                hist_out[p, 0] = buf[O_H0 * CHUNK + j]
                                hist_out[p, 1] = buf[O_H1 * CHUNK + j]
                                hist_out[p, 2] = buf[O_H2 * CHUNK + j]
                            if BENDING:
                                hist_out[p, 3] = buf[O_H3 * CHUNK + j]
                                hist_out[p, 4] = buf[O_H4 * CHUNK + j]
                                hist_out[p, 5] = buf[O_H5 * CHUNK + j]
                            half_diss = 0.0
                            if DISSIPATION:
                                half_diss = 0.5 * buf[O_DISS * CHUNK + j]
                            if RECORD:
                                pair_buf[p, 0] = Fx
                                pair_buf[p, 1] = Fy
                                pair_buf[p, 2] = Fz
                                if USE_OMEGA:
                                    pair_buf[p, 3] = buf[O_TAX * CHUNK + j]
                                    pair_buf[p, 4] = buf[O_TAY * CHUNK + j]
                                    pair_buf[p, 5] = buf[O_TAZ * CHUNK + j]
                                    pair_buf[p, 6] = buf[O_TBX * CHUNK + j]
                                    pair_buf[p, 7] = buf[O_TBY * CHUNK + j]
                                    pair_buf[p, 8] = buf[O_TBZ * CHUNK + j]
                                pair_buf[p, COL_Q] = buf[O_QA * CHUNK + j]
                                if DISSIPATION:
                                    pair_buf[p, COL_DISS] = buf[O_DISS * CHUNK + j]
                            fx -= Fx
                            fy -= Fy
                            fz -= Fz
                            if USE_OMEGA:
                                tx += buf[O_TAX * CHUNK + j]
                                ty += buf[O_TAY * CHUNK + j]
                                tz += buf[O_TAZ * CHUNK + j]
                            if DISSIPATION:
                                dsum += half_diss
                            c = to_partner(acc, cross_buf, c, ib, hi, Fx, Fy, Fz, buf[O_TBX * CHUNK + j],
                                           buf[O_TBY * CHUNK + j], buf[O_TBZ * CHUNK + j], half_diss,
                                           USE_OMEGA, DISSIPATION, COL_D)
                        if is_halo[ia]:
                            # the halo pass adds its cross rows and finishes it
                            store_sums(acc, ia, fx, fy, fz, tx, ty, tz, dsum, USE_OMEGA, DISSIPATION,
                                       COL_D)
                            continue
                        store_sums(acc, ia, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, USE_OMEGA, DISSIPATION,
                                   COL_D)
                        finish(ia, fx, fy, fz, tx, ty, tz, dsum, pos, vel, omg, pos_out, vel_out,
                               omg_out, force, torque, kind, ktab, bc_mask, bc_vel, f_ext, w_aut,
                               damping, diss, dt_kick, dt, f_contact, t_contact, diss_contact,
                               INTEGRATE, USE_OMEGA, ROT_EXPLICIT, ROT_AVERAGED, DISSIPATION,
                               DAMPING, CONSTRAINTS, EXTERNAL, CONTACT, WEIGHTS)
                    g0 = g1
            else:
                # central law only: cheaper evaluated where the pair is read (chunking it
                # was 1.2x slower: its few operations do not pay for the gather and scatter)
                for ia in range(block_lo[blk], hi):
                    fx, fy, fz, tx, ty, tz, dsum = owner_sums(acc, ia, USE_OMEGA, DISSIPATION, COL_D)
                    for k in range(own_ptr[ia], own_ptr[ia + 1]):
                        p = own_pair[k]
                        ib = pair_j[p]
                        ka = kind[ia]
                        kb = kind[ib]
                        # ---- the pair law (mca-model §3–4) ----
                        dx, dy, dz = bond_vector(pos, ia, ib, p, shift, PERIODIC)
                        r = sqrt(dx * dx + dy * dy + dz * dz)
                        dvx = 0.0
                        dvy = 0.0
                        dvz = 0.0
                        if VISC_N:
                            dvx = vel[ib, 0] - vel[ia, 0]
                            dvy = vel[ib, 1] - vel[ia, 1]
                            dvz = vel[ib, 2] - vel[ia, 2]
                        inv_r = 1.0 / r
                        nx = dx * inv_r
                        ny = dy * inv_r
                        nz = dz * inv_r
                        a_a = ktab[ka, KC.A]
                        c_a = ktab[ka, KC.C]
                        B_a = ktab[ka, KC.B]
                        xa = xi_bar[ia]
                        col = KC.PAIR_BASE + kb * KC.NP
                        # laws.equal_stress_split as multiply-adds with the kind-pair constants
                        q_a = (ktab[ka, col + KC.P_Q_ALPHA] + ktab[ka, col + KC.P_Q_BETA] * r
                               + (B_a * xa - ktab[kb, KC.B] * xi_bar[ib]) * ktab[ka, col + KC.P_INV_CSUM])
                        if REST_OFFSET:
                            # an interface bond of rest length r0 = a_a + a_b + δ (shift[p, 3] = δ):
                            # the law sees r − δ
                            q_a -= ktab[ka, col + KC.P_Q_BETA] * shift[p, 3]
                        q_b = r - q_a
                        sig = central_stress(q_a, a_a, c_a, B_a, xa)
                        if REST_OFFSET:
                            # the contact point keeps q_a + q_b = r (the gap δ shared in proportion
                            # to the sizes), so the tangential torques stay balanced
                            q_a += shift[p, 3] * a_a / (a_a + ktab[kb, KC.A])
                            q_b = r - q_a
                        S = ktab[ka, col + KC.P_AREA]
                        if REST_OFFSET:
                            S = shift[p, 4]   # an interface bond's own area (lattice.interface_bonds)
                        pair_diss = 0.0
                        if VISC_N:
                            eta_n = 0.5 * (ktab[ka, KC.ETA_N] + ktab[kb, KC.ETA_N])
                            vn = dvx * nx + dvy * ny + dvz * nz
                            sig -= eta_n * vn * inv_r
                            pair_diss += eta_n * S * vn * vn * inv_r
                        w_p = 1.0
                        if WEIGHTS:
                            w_p = w_pair[p]
                            sig = weighted_central_stress(sig, w_p, w_aut[ia, 1], w_aut[ib, 1],
                                                          B_a * xa, ktab[kb, KC.B] * xi_bar[ib],
                                                          ktab[ka, col + KC.P_Q_BETA])
                        Fx = sig * S * nx
                        Fy = sig * S * ny
                        Fz = sig * S * nz
                        tqa_x = 0.0
                        tqa_y = 0.0
                        tqa_z = 0.0
                        tqb_x = 0.0
                        tqb_y = 0.0
                        tqb_z = 0.0
                        if WEIGHTS:
                            pair_diss *= w_p
                        if RECORD:
                            pair_buf[p, 0] = Fx
                            pair_buf[p, 1] = Fy
                            pair_buf[p, 2] = Fz
                            if USE_OMEGA:
                                pair_buf[p, 3] = tqa_x
                                pair_buf[p, 4] = tqa_y
                                pair_buf[p, 5] = tqa_z
                                pair_buf[p, 6] = tqb_x
                                pair_buf[p, 7] = tqb_y
                                pair_buf[p, 8] = tqb_z
                            pair_buf[p, COL_Q] = q_a
                            if DISSIPATION:
                                pair_buf[p, COL_DISS] = pair_diss
                        fx -= Fx
                        fy -= Fy
                        fz -= Fz
                        if USE_OMEGA:
                            tx += tqa_x
                            ty += tqa_y
                            tz += tqa_z
                        if DISSIPATION:
                            dsum += 0.5 * pair_diss
                        c = to_partner(acc, cross_buf, c, ib, hi, Fx, Fy, Fz, tqb_x, tqb_y, tqb_z,
                                       0.5 * pair_diss, USE_OMEGA, DISSIPATION, COL_D)
                    if is_halo[ia]:
                        store_sums(acc, ia, fx, fy, fz, tx, ty, tz, dsum, USE_OMEGA, DISSIPATION,
                                   COL_D)
                    else:
                        store_sums(acc, ia, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, USE_OMEGA, DISSIPATION,
                                   COL_D)
                        finish(ia, fx, fy, fz, tx, ty, tz, dsum, pos, vel, omg, pos_out, vel_out,
                               omg_out, force, torque, kind, ktab, bc_mask, bc_vel, f_ext, w_aut,
                               damping, diss, dt_kick, dt, f_contact, t_contact, diss_contact,
                               INTEGRATE, USE_OMEGA, ROT_EXPLICIT, ROT_AVERAGED, DISSIPATION,
                               DAMPING, CONSTRAINTS, EXTERNAL, CONTACT, WEIGHTS)

    @numba.njit(**par)
    def halo_pass(pos, vel, omg, pos_out, vel_out, omg_out, force, torque, kind, ktab, bc_mask,
                  bc_vel, f_ext, w_aut, damping, diss, dt_kick, dt, halo, halo_ptr, halo_slot,
                  acc, cross_buf, f_contact, t_contact, diss_contact):
        """After the sweep: the halo automata's own sums plus their cross rows, finished."""
        _cache_key = PARALLEL  # noqa: F841 (see PARALLEL)
        for h in prange(halo.shape[0]):
            i = halo[h]
            fx = acc[i, 0]
            fy = acc[i, 1]
            fz = acc[i, 2]
            acc[i, 0] = 0.0
            acc[i, 1] = 0.0
            acc[i, 2] = 0.0
            tx = 0.0
            ty = 0.0
            tz = 0.0
            dsum = 0.0
            if USE_OMEGA:
                tx = acc[i, 3]
                ty = acc[i, 4]
                tz = acc[i, 5]
                acc[i, 3] = 0.0
                acc[i, 4] = 0.0
                acc[i, 5] = 0.0
            if DISSIPATION:
                dsum = acc[i, COL_D]
                acc[i, COL_D] = 0.0
            for s in range(halo_ptr[h], halo_ptr[h + 1]):
                c = halo_slot[s]
                fx += cross_buf[c, 0]
                fy += cross_buf[c, 1]
                fz += cross_buf[c, 2]
                if USE_OMEGA:
                    tx += cross_buf[c, 3]
                    ty += cross_buf[c, 4]
                    tz += cross_buf[c, 5]
                if DISSIPATION:
                    dsum += cross_buf[c, COL_D]
            finish(i, fx, fy, fz, tx, ty, tz, dsum, pos, vel, omg, pos_out, vel_out, omg_out,
                   force, torque, kind, ktab, bc_mask, bc_vel, f_ext, w_aut, damping, diss,
                   dt_kick, dt, f_contact, t_contact, diss_contact, INTEGRATE, USE_OMEGA,
                   ROT_EXPLICIT, ROT_AVERAGED, DISSIPATION, DAMPING, CONSTRAINTS, EXTERNAL,
                   CONTACT, WEIGHTS)

    return sweep_pass, halo_pass
