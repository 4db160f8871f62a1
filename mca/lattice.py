"""Filling shapes with automata and building the linked-pair topology (once, from the packing).

Linked pairs are the neighbours of the unstressed packing inside one body: centre distance
``d`` (within a relative tolerance). Across bodies there are no links (contacts, unlinked).
"""
from __future__ import annotations

import numpy as np

from .errors import InputError
from .kernels.jit import jit
from .packings import Packing, lattice_points

BOND_TOLERANCE = 1e-6  # relative to d: lattice points are exact, any slack is round-off


def fill(region, packing: Packing, d: float, origin=None) -> np.ndarray:
    """Automaton centres of ``packing`` with size ``d`` (m) inside ``region``.

    Args:
        region: either a pair ``(lo, hi)`` of box corners (m) or a shape object with
            ``bounds() -> (lo, hi)`` and ``contains(points) -> bool mask`` (mca.shapes).
        packing: the packing.
        d: automaton size (m), > 0.
        origin: (3,) lattice origin (m); default: the region's lower corner.

    Returns:
        (n, 3) float64 centres; voids of the shape are left empty.
    """
    if not d > 0:
        raise InputError(f"automaton size d must be > 0, got {d}")
    if hasattr(region, "bounds"):
        lo, hi = (np.asarray(v, float) for v in region.bounds())
        contains = region.contains
    else:
        lo, hi = (np.asarray(v, float) for v in region)
        contains = None
    if np.any(hi < lo):
        raise InputError(f"region: upper corner {hi} below lower corner {lo}")
    start = lo if origin is None else _lattice_start(packing, d, np.asarray(origin, float), lo)
    pts = lattice_points(packing, d, start, hi)
    if origin is not None:
        pts = pts[np.all(pts >= lo - 1e-9 * d, axis=1)]
    if contains is not None:
        pts = pts[contains(pts)]
    if len(pts) == 0:
        raise InputError(f"region {region!r} holds no automaton of size d={d}: make d smaller")
    return pts


def _lattice_start(packing: Packing, d: float, origin: np.ndarray, lo: np.ndarray) -> np.ndarray:
    """A point of the lattice through ``origin`` at or below ``lo`` on every filled axis.

    The packings' cell rows are lower-triangular (row k has no component beyond k), so
    whole cells are stepped off axis by axis from the last: stepping along row k leaves the
    axes above k unchanged. Axes beyond the packing's dimension stay at ``lo``.
    """
    cell = np.asarray(packing.cell, float) * d
    p = np.array(origin, float)
    p[packing.dim:] = lo[packing.dim:]
    for k in reversed(range(packing.dim)):
        m = np.ceil((p[k] - lo[k]) / cell[k, k] - 1e-9)
        p -= m * cell[k]
    return p


@jit
def _grid_bonds(pos, body, half, cell, tol, out_i, out_j):
    """Pairs (i<j) of the same body with |r_ij − (a_i + a_j)| ≤ tol·(a_i + a_j).

    A counting-sort cell grid of edge ``cell`` (m); returns the count (may exceed the
    capacity of out_i/out_j, in which case the caller retries with more room).
    """
    n = pos.shape[0]
    lo0 = pos[:, 0].min()
    lo1 = pos[:, 1].min()
    lo2 = pos[:, 2].min()
    nx = int((pos[:, 0].max() - lo0) / cell) + 1
    ny = int((pos[:, 1].max() - lo1) / cell) + 1
    nz = int((pos[:, 2].max() - lo2) / cell) + 1
    cid = np.empty(n, np.int64)
    for i in range(n):
        cx = int((pos[i, 0] - lo0) / cell)
        cy = int((pos[i, 1] - lo1) / cell)
        cz = int((pos[i, 2] - lo2) / cell)
        cid[i] = (cz * ny + cy) * nx + cx
    order = np.argsort(cid, kind="mergesort")
    ncell = nx * ny * nz
    start = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        start[cid[i] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    count = 0
    cap = out_i.shape[0]
    for i in range(n):
        cx = int((pos[i, 0] - lo0) / cell)
        cy = int((pos[i, 1] - lo1) / cell)
        cz = int((pos[i, 2] - lo2) / cell)
        for ez in range(max(cz - 1, 0), min(cz + 2, nz)):
            for ey in range(max(cy - 1, 0), min(cy + 2, ny)):
                for ex in range(max(cx - 1, 0), min(cx + 2, nx)):
                    c = (ez * ny + ey) * nx + ex
                    for s in range(start[c], start[c + 1]):
                        j = order[s]
                        if j <= i or body[j] != body[i]:
                            continue
                        dx = pos[j, 0] - pos[i, 0]
                        dy = pos[j, 1] - pos[i, 1]
                        dz = pos[j, 2] - pos[i, 2]
                        r = np.sqrt(dx * dx + dy * dy + dz * dz)
                        r0 = half[i] + half[j]
                        if abs(r - r0) <= tol * r0:
                            if count < cap:
                                out_i[count] = i
                                out_j[count] = j
                            count += 1
    return count


def find_bonds(pos: np.ndarray, body: np.ndarray, half: np.ndarray, periodic=None):
    """Linked pairs of the packing: same body, centre distance a_i + a_j.

    Args:
        pos: (n, 3) centres (m).
        body: (n,) int body index; only automata of one body are linked.
        half: (n,) half sizes a = d/2 (m).
        periodic: optional (3,) box lengths (m), 0 for a non-periodic axis; bonds across a
            periodic face are found between the automaton and the image of its neighbour.

    Returns:
        (pair_i, pair_j, shift): int32 (m,), int32 (m,), float64 (m, 3) image shift to add
        to x_j − x_i (zero without periodicity); pairs are unique with i < j.
    """
    n = len(pos)
    cell = 2.0 * float(half.max()) * (1.0 + 10 * BOND_TOLERANCE)
    images = [np.zeros(3)]
    if periodic is not None:
        per = np.asarray(periodic, float)
        axes = [k for k in range(3) if per[k] > 0]
        import itertools
        for combo in itertools.product((-1, 0, 1), repeat=len(axes)):
            if any(combo):
                s = np.zeros(3)
                for k, c in zip(axes, combo):
                    s[k] = c * per[k]
                images.append(s)
    all_i, all_j, all_s = [], [], []
    for s in images:
        if np.any(s):
            # pairs between originals (first n) and shifted copies (last n)
            p2 = np.concatenate([pos, pos + s])
            b2 = np.concatenate([body, body])
            h2 = np.concatenate([half, half])
        else:
            p2, b2, h2 = pos, body, half
        cap = 8 * len(p2)
        while True:
            oi = np.empty(cap, np.int32)
            oj = np.empty(cap, np.int32)
            cnt = _grid_bonds(p2, b2, h2, cell, BOND_TOLERANCE, oi, oj)
            if cnt <= cap:
                break
            cap = cnt
        oi, oj = oi[:cnt], oj[:cnt]
        if np.any(s):
            keep = (oi < n) & (oj >= n)
            oi, oj = oi[keep], oj[keep] - n
            # record each periodic bond once, as (min, max) with the shift seen from min
            sw = oi > oj
            shift = np.where(sw[:, None], -s, s)
            oi, oj = np.where(sw, oj, oi), np.where(sw, oi, oj)
            all_i.append(oi), all_j.append(oj), all_s.append(shift)
        else:
            all_i.append(oi), all_j.append(oj), all_s.append(np.zeros((cnt, 3)))
    pi = np.concatenate(all_i).astype(np.int32)
    pj = np.concatenate(all_j).astype(np.int32)
    ps = np.concatenate(all_s)
    if periodic is not None and len(pi):
        # each periodic bond is found from both images (s and −s): keep unique (i, j, image)
        per = np.asarray(periodic, float)
        image = np.rint(ps / np.where(per > 0, per, 1.0)).astype(np.int64)
        key = np.column_stack([pi, pj, image])
        _, uniq = np.unique(key, axis=0, return_index=True)
        uniq.sort()
        pi, pj, ps = pi[uniq], pj[uniq], ps[uniq]
    return pi, pj, ps


def neighbour_table(n: int, pair_i: np.ndarray, pair_j: np.ndarray, width: int):
    """Per-automaton gather table of linked neighbours.

    Returns:
        nbr (n, width) int32 neighbour index (−1 padded), nbr_pair (n, width) int32 pair
        index, n_nbr (n,) int32 count. Raises InputError if an automaton has more linked
        neighbours than ``width`` (the packing's N): that means overlapping automata.
    """
    counts = np.bincount(np.concatenate([pair_i, pair_j]), minlength=n)
    if len(counts) and counts.max() > width:
        worst = int(np.argmax(counts))
        raise InputError(f"automaton {worst} has {counts[worst]} linked neighbours, more than the "
                         f"packing's coordination {width}: automata overlap (two bodies filling the same space?)")
    nbr = np.full((n, width), -1, np.int32)
    nbr_pair = np.full((n, width), -1, np.int32)
    _fill_table(pair_i, pair_j, nbr, nbr_pair)
    n_nbr = counts.astype(np.int32)
    return nbr, nbr_pair, n_nbr


@jit
def _fill_table(pair_i, pair_j, nbr, nbr_pair):
    fill = np.zeros(nbr.shape[0], np.int32)
    for p in range(pair_i.shape[0]):
        i = pair_i[p]
        j = pair_j[p]
        nbr[i, fill[i]] = j
        nbr_pair[i, fill[i]] = p
        fill[i] += 1
        nbr[j, fill[j]] = i
        nbr_pair[j, fill[j]] = p
        fill[j] += 1


INTERFACE_TOLERANCE = 0.2   # default: interface bonds up to ±20 % off a_i + a_j


def interface_bonds(pos: np.ndarray, body: np.ndarray, group: np.ndarray, half: np.ndarray,
                    free_slots: np.ndarray, tol: float = INTERFACE_TOLERANCE):
    """Linked pairs across the interfaces of bodies of one group (a coating on its substrate).

    Two automata of different bodies with the same ``group`` are candidates when their centre
    distance r is within ``tol`` of a_i + a_j: |r − (a_i + a_j)| ≤ tol (a_i + a_j). The
    candidates are accepted nearest first (by |r/(a_i + a_j) − 1|, ties by index), each
    automaton taking at most ``free_slots`` of them (the bond directions its own packing left
    empty), so no automaton has more neighbours than its packing's N and the mean strain of
    mca-model §2 keeps its meaning. Each bond's rest length is its initial distance r0 (the
    interface is stress-free as built); the kernels see it as the offset r0 − (a_i + a_j).

    Args:
        pos: (n, 3) centres (m). body: (n,) body index. group: (n,) link group index.
        half: (n,) half sizes a (m). free_slots: (n,) int, N − (bonds inside the body).
        tol: relative tolerance (−), 0 < tol < 1.

    Returns:
        (pair_i, pair_j, r0): int32 (m,), int32 (m,) with i < j, float64 (m,) rest lengths (m);
        periodic images are not searched (interface bonds across a periodic face are absent).
    """
    from scipy.spatial import cKDTree
    if not 0.0 < tol < 1.0:
        raise InputError(f"interface_tolerance must be in (0, 1), got {tol}")
    n = len(pos)
    empty = (np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0))
    if n < 2:
        return empty
    cut = (1.0 + tol) * 2.0 * float(half.max())
    cand = cKDTree(pos).query_pairs(cut, output_type="ndarray")
    if len(cand) == 0:
        return empty
    i, j = cand[:, 0], cand[:, 1]
    keep = (body[i] != body[j]) & (group[i] == group[j]) & (free_slots[i] > 0) & (free_slots[j] > 0)
    i, j = i[keep], j[keep]
    r = np.linalg.norm(pos[j] - pos[i], axis=1)
    dev = np.abs(r / (half[i] + half[j]) - 1.0)
    ok = dev <= tol
    i, j, r, dev = i[ok], j[ok], r[ok], dev[ok]
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    order = np.lexsort((hi, lo, dev))
    slots = np.asarray(free_slots, np.int64).copy()
    take = np.zeros(len(order), bool)
    for k in order:                          # greedy: nearest first, while both have room
        a, b = lo[k], hi[k]
        if slots[a] > 0 and slots[b] > 0:
            slots[a] -= 1
            slots[b] -= 1
            take[k] = True
    sel = np.flatnonzero(take)
    sel = sel[np.lexsort((hi[sel], lo[sel]))]
    return lo[sel].astype(np.int32), hi[sel].astype(np.int32), r[sel].astype(float)


def group_connectivity(n_bodies: int, body_group: np.ndarray, body_a: np.ndarray,
                       body_b: np.ndarray) -> list:
    """Bodies of a group that no interface bond connects to the rest of it.

    Args:
        n_bodies: number of bodies. body_group: (n_bodies,) group index of each body.
        body_a, body_b: (m,) body index of the two ends of each interface bond.

    Returns:
        list of (group index, [body indices of the pieces not connected to the first body]).
    """
    parent = list(range(n_bodies))

    def root(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a, b in set(zip(np.asarray(body_a).tolist(), np.asarray(body_b).tolist())):
        parent[root(a)] = root(b)
    out = []
    for g in np.unique(body_group):
        members = np.flatnonzero(body_group == g)
        if len(members) < 2:
            continue
        first = root(int(members[0]))
        apart = [int(m) for m in members if root(int(m)) != first]
        if apart:
            out.append((int(g), apart))
    return out
