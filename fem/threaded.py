"""The hypoelastic step on threads: the owned cells cut into contiguous parts, one per thread.

``fem.blocked.hypoelastic_step_force_blocked`` runs on one thread. Here the cells are cut
into ``T`` contiguous index ranges of equal size (dolfinx numbers cells with locality, so a
range is a compact piece of the mesh), and each thread runs the same SIMD-blocked arithmetic
(``fem.blocked``: gather, one loop per block, scatter) over its range in the natural order.
No two threads may add into one node at once, so the nodes are split once at set-up
(``split_parts``):

* a node whose cells all lie in one part is *exclusive* to that part: only its thread adds
  into it, straight into ``f``, in the same order as the one-thread kernel;
* a node on the cut between parts is *shared*: each thread adds its cells' share into its
  own row of a small buffer (``slot`` maps the node to its column), and after the parallel
  loop the rows are added into ``f`` in part order.

The step's two vector updates (velocity, then displacement with the energy sums) run on
the same threads (``velocity_update_parallel``, ``displacement_update_and_power_parallel``).
So there is one parallel region per pass, no atomics and no colouring, and the result is
deterministic for a given ``T``: exclusive nodes get bit-for-bit the one-thread sums, shared
nodes the same terms summed part by part (round-off apart from the one-thread kernel), the
energy is summed in part order. The buffer holds the cut's nodes only (a few per cent of the
nodes at 10⁴ cells, fewer as the mesh grows).

Why not a colouring of the cells (the textbook scheme): one parallel region per colour
(~10 per step) and a processing order that jumps across the mesh, losing the reuse of the
node data that neighbouring cells share.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from fem.blocked import (B, JIT, R, _block_step, _block_step_cells, _gather, _gather_lame,
                         step_constants)


def split_parts(cells: np.ndarray, n_nodes: int, n_parts: int):
    """Cut ``cells`` (nc, 4) into ``n_parts`` contiguous ranges and classify the nodes.

    Returns:
        bounds (n_parts + 1,) int64: part p holds cells ``bounds[p]:bounds[p + 1]``;
        slot (n_nodes,) int64: −1 for a node exclusive to one part (or in no cell), else its
            column in the shared buffer;
        shared (n_shared,) int64: the shared nodes, in column order.
    """
    nc = cells.shape[0]
    n_parts = max(1, min(int(n_parts), max(nc, 1)))
    bounds = np.linspace(0, nc, n_parts + 1).round().astype(np.int64)
    part = np.repeat(np.arange(n_parts), np.diff(bounds))
    lo = np.full(n_nodes, n_parts, dtype=np.int64)
    hi = np.full(n_nodes, -1, dtype=np.int64)
    flat = cells.reshape(-1).astype(np.int64)
    cell_part = np.repeat(part, 4)
    np.minimum.at(lo, flat, cell_part)
    np.maximum.at(hi, flat, cell_part)
    shared = np.flatnonzero((hi >= 0) & (lo != hi)).astype(np.int64)
    slot = np.full(n_nodes, -1, dtype=np.int64)
    slot[shared] = np.arange(shared.size)
    return bounds, slot, shared


@njit(**JIT)
def _scatter_parts(cf, ff, bt, slot, sf, S, F, first, nb):
    """``fem.blocked._scatter`` (forces and the new stress) with shared nodes redirected
    into this part's buffer row ``bt``."""
    for j in range(nb):
        c = first + j
        q = 4 * c
        f1x, f1y, f1z = F[j], F[R + j], F[2 * R + j]
        f2x, f2y, f2z = F[3 * R + j], F[4 * R + j], F[5 * R + j]
        f3x, f3y, f3z = F[6 * R + j], F[7 * R + j], F[8 * R + j]
        _add(ff, bt, slot, cf[q], -(f1x + f2x + f3x), -(f1y + f2y + f3y), -(f1z + f2z + f3z))
        _add(ff, bt, slot, cf[q + 1], f1x, f1y, f1z)
        _add(ff, bt, slot, cf[q + 2], f2x, f2y, f2z)
        _add(ff, bt, slot, cf[q + 3], f3x, f3y, f3z)
        s = 6 * c
        sf[s], sf[s + 1], sf[s + 2] = S[j], S[R + j], S[2 * R + j]
        sf[s + 3], sf[s + 4], sf[s + 5] = S[3 * R + j], S[4 * R + j], S[5 * R + j]


@njit(inline="always", **JIT)
def _add(ff, bt, slot, node, fx, fy, fz):
    k = slot[node]
    if k < 0:
        a = 3 * node
        ff[a] += fx
        ff[a + 1] += fy
        ff[a + 2] += fz
    else:
        a = 3 * k
        bt[a] += fx
        bt[a + 1] += fy
        bt[a + 2] += fz


@njit(parallel=True, **JIT)
def hypoelastic_step_force_parts(cells, x, v, dt, lmbda, mu, sign6, sigma, f, jaumann,
                                 bounds, slot, shared, buf, energy_p, bad_p, lame=None):
    """``fem.blocked.hypoelastic_step_force_blocked`` over the parts of ``split_parts``, one
    per thread: stress sigma^n -> sigma^{n+1} in place, ``f += f_int``.

    ``buf`` (n_parts, 3 n_shared), ``energy_p`` (n_parts,), ``bad_p`` (n_parts,) int64:
    scratch owned by the caller (overwritten). Returns (first inverted/degenerate cell or
    −1, complementary elastic energy (J)) as the one-thread kernel does. ``lame``: the
    several-material (table, index) of fem.blocked.cell_lame, or None.
    """
    n_parts = bounds.shape[0] - 1
    cf, xf, vf = cells.reshape(-1), x.reshape(-1), v.reshape(-1)
    sf, ff = sigma.reshape(-1), f.reshape(-1)
    h, hw, ldt, m1, m2, r2k, r4m = step_constants(dt, lmbda, mu, jaumann)
    for p in prange(n_parts):
        G = np.empty(22 * R)      # rows 18-21: the several-material path's constants
        S = np.empty(6 * R)
        F = np.zeros(11 * R)
        sg = np.empty(R)
        bt = buf[p]
        bt[:] = 0.0
        energy = 0.0
        bad = -1
        stop = bounds[p + 1]
        for first in range(bounds[p], stop, B):
            nb = min(B, stop - first)
            _gather(cf, xf, vf, sf, sign6, G, S, sg, first, nb)
            if lame is not None:
                _gather_lame(lame, G, first, nb)
                energy += _block_step_cells(G, S, F, sg, nb, h, hw, dt)
            else:
                energy += _block_step(G, S, F, sg, nb, h, hw, ldt, m1, m2, r2k, r4m)
            if bad < 0:
                for j in range(nb):
                    if not (F[10 * R + j] > 0.0 and F[9 * R + j] > 0.0):
                        bad = first + j
                        break
            _scatter_parts(cf, ff, bt, slot, sf, S, F, first, nb)
        energy_p[p] = energy
        bad_p[p] = bad
    for k in range(shared.shape[0]):
        a, b = 3 * shared[k], 3 * k
        for p in range(n_parts):
            ff[a] += buf[p, b]
            ff[a + 1] += buf[p, b + 1]
            ff[a + 2] += buf[p, b + 2]
    total = 0.0
    first_bad = -1
    for p in range(n_parts):
        total += energy_p[p]
        if first_bad < 0 and bad_p[p] >= 0:
            first_bad = bad_p[p]
    return first_bad, total / 6.0


@njit(parallel=True, **JIT)
def velocity_update_parallel(v, v_old, f_int, f_ext, f_visc, inv_m, dt, c_old, c_new):
    """``fem.kernels.velocity_update`` over threads (elementwise: the same bits)."""
    for i in prange(v.shape[0]):
        vo = v[i]
        v_old[i] = vo
        v[i] = (c_old * vo + dt * (f_ext[i] - f_int[i] - f_visc[i]) * inv_m[i]) * c_new


@njit(parallel=True, **JIT)
def displacement_update_and_power_parallel(u, x, v, v_old, f_int, f_ext, f_visc, m, dt_old, dt,
                                           alpha, n_owned):
    """``fem.kernels.displacement_update_and_power`` over threads: the same updates, the
    sums reduced per thread (round-off apart from the one-thread sums; deterministic for a
    given thread count)."""
    ke = 0.0
    vv = 0.0
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    w3 = 0.0
    w4 = 0.0
    w5 = 0.0
    ho, h = 0.5 * dt_old, 0.5 * dt
    for i in prange(n_owned):
        vi = v[i]
        vo = v_old[i]
        fd = f_visc[i] + alpha * m[i] * 0.5 * (vo + vi)
        ke += 0.5 * m[i] * vo * vi
        w0 += ho * vo * f_int[i]
        w1 += h * vi * f_int[i]
        w2 += ho * vo * f_ext[i]
        w3 += h * vi * f_ext[i]
        w4 += ho * vo * fd
        w5 += h * vi * fd
        vv += vi * vi
    for i in prange(u.shape[0]):
        u[i] += dt * v[i]
        x[i] += dt * v[i]
    w = np.empty(6)
    w[0], w[1], w[2], w[3], w[4], w[5] = w0, w1, w2, w3, w4, w5
    return ke, w, vv


class Threads:
    """``with Threads(n):`` numba's thread count set to ``n`` (at most NUMBA_NUM_THREADS)
    for the block, the previous count restored after it."""

    def __init__(self, n: int):
        self.n = int(n)

    def __enter__(self):
        import numba

        self.outer = numba.get_num_threads()
        self.want = min(self.n, numba.config.NUMBA_NUM_THREADS)
        if self.outer != self.want:
            numba.set_num_threads(self.want)
        return self

    def __exit__(self, *exc):
        import numba

        if self.outer != self.want:
            numba.set_num_threads(self.outer)
        return False


class PartedStep:
    """The threaded hypoelastic step's set-up and scratch for one solver's cells.

    Args:
        cells: (nc, 4) node indices of the owned cells; n_nodes: owned + ghost nodes;
        threads: parts (= threads, ≥ 2).
    """

    def __init__(self, cells: np.ndarray, n_nodes: int, threads: int):
        self.threads = int(threads)
        self.bounds, self.slot, self.shared = split_parts(cells, n_nodes, self.threads)
        n = self.bounds.size - 1
        self.buf = np.zeros((n, 3 * self.shared.size))
        self.energy = np.zeros(n)
        self.bad = np.zeros(n, dtype=np.int64)

    @property
    def shared_fraction(self) -> float:
        """Shared nodes over all nodes."""
        return self.shared.size / max(self.slot.size, 1)

    def __call__(self, cells, x, v, dt, lmbda, mu, sign6, sigma, f, jaumann, lame=None):
        with Threads(self.threads):
            return hypoelastic_step_force_parts(cells, x, v, dt, lmbda, mu, sign6, sigma, f,
                                                jaumann, self.bounds, self.slot, self.shared,
                                                self.buf, self.energy, self.bad, lame)

    def velocity_update(self, *args):
        """``fem.kernels.velocity_update`` on this step's threads."""
        with Threads(self.threads):
            velocity_update_parallel(*args)

    def displacement_update_and_power(self, *args):
        """``fem.kernels.displacement_update_and_power`` on this step's threads."""
        with Threads(self.threads):
            return displacement_update_and_power_parallel(*args)
