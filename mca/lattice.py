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


INTERFACE_TOLERANCE = 0.35  # default: interface bonds up to ±35 % off a_i + a_j (see interface_bonds)
INTERFACE_MIN_AREA = 0.01   # interface bonds below this fraction of min(S_i, S_j) are dropped


def site_stars(packing: Packing) -> list:
    """Bond directions of every basis site of ``packing``: a list (one per site) of (N, 3)
    unit vectors to the site's neighbours in the unstressed lattice. HCP's two sites have
    mirrored stars; the cubic packings' sites share one."""
    cell = np.asarray(packing.cell, float)
    basis = np.asarray(packing.basis, float)
    rng = [range(-2, 3) if k < packing.dim else range(1) for k in range(3)]
    shifts = np.array([[a, b, c] for a in rng[0] for b in rng[1] for c in rng[2]], float) @ cell
    stars = []
    for s in range(len(basis)):
        v = (shifts[:, None, :] + basis[None, :, :] - basis[s]).reshape(-1, 3)
        dist = np.linalg.norm(v, axis=1)
        near = np.abs(dist - 1.0) < 1e-9
        stars.append(v[near] / dist[near, None])
        if len(stars[-1]) != packing.coordination:
            raise AssertionError(f"{packing.name}: site {s} has {len(stars[-1])} neighbours")
    return stars


def empty_directions(pos, body_of, anchors, packings, d, pair_i, pair_j, shift, candidates):
    """The bond directions each automaton's packing leaves empty (no bond inside its body).

    Args:
        pos: (n, 3) centres (m). body_of: (n,) body index. anchors: per body a lattice point
            (m) with basis site 0 on it (the fill origin). packings, d: per body.
        pair_i, pair_j, shift: the bonds inside the bodies (find_bonds; shift (m, 3) image).
        candidates: (c,) indices of the automata to do it for.

    Returns:
        (c, N_max, 3) unit vectors (rows beyond each count are zero) and (c,) counts.
    """
    n_max = max(pk.coordination for pk in packings)
    dirs = np.zeros((len(candidates), n_max, 3))
    count = np.zeros(len(candidates), np.int64)
    row = np.full(len(pos), -1, np.int64)
    row[candidates] = np.arange(len(candidates))
    # bond directions of the candidates' intra-body bonds, seen from each end
    vec = pos[pair_j] - pos[pair_i] + shift
    vec /= np.linalg.norm(vec, axis=1)[:, None]
    ends = np.concatenate([pair_i, pair_j])
    evec = np.concatenate([vec, -vec])
    keep = row[ends] >= 0
    ends, evec = ends[keep], evec[keep]
    order = np.argsort(ends, kind="stable")
    ends, evec = ends[order], evec[order]
    bounds = np.searchsorted(ends, candidates), np.searchsorted(ends, candidates, side="right")
    for b, pk in enumerate(packings):
        stars = site_stars(pk)
        cell = np.asarray(pk.cell, float)[:pk.dim, :pk.dim] * d[b]
        basis = np.asarray(pk.basis, float) * d[b]
        mine = np.flatnonzero(body_of[candidates] == b)
        if len(mine) == 0:
            continue
        rel = pos[candidates[mine]] - np.asarray(anchors[b], float)
        site = np.full(len(mine), -1)
        for s in range(len(basis)):
            f = np.linalg.solve(cell.T, (rel - basis[s])[:, :pk.dim].T).T
            on = np.all(np.abs(f - np.rint(f)) < 1e-6, axis=1) & (site < 0)
            site[on] = s
        if np.any(site < 0):
            raise AssertionError(f"body {b}: automata off their lattice")
        for k, s in zip(mine, site):
            star = stars[s]
            used = np.zeros(len(star), bool)
            lo, hi = bounds[0][k], bounds[1][k]
            if hi > lo:
                used[np.argmax(evec[lo:hi] @ star.T, axis=1)] = True
            free = star[~used]
            dirs[k, :len(free)] = free
            count[k] = len(free)
    return dirs, count


def interface_bonds(pos: np.ndarray, body: np.ndarray, group: np.ndarray, half: np.ndarray,
                    area: np.ndarray, empty_dirs, tol: float = INTERFACE_TOLERANCE, periodic=None):
    """Linked pairs across the interfaces of bodies of one group (a coating on its substrate),
    with the contact area each of them carries.

    Candidates: two automata of different bodies with the same ``group`` whose centre
    distance r is within ``tol`` of a_i + a_j, |r − (a_i + a_j)| ≤ tol (a_i + a_j), and that
    both have empty bond directions (their packing's directions without a bond inside the
    body). Each bond's rest length is its initial distance r0 (the interface is stress-free
    as built); the kernels see it as the offset r0 − (a_i + a_j).

    Contact area (the model's choice for two lattices that do not continue each other; the
    model specification is silent): an empty direction n_k of automaton i is a face of area
    S_i. It is shared by the candidate bonds u_p of i that face it (c_kp = n_k·u_p > 0), each
    share f_kp counted with its projection c_kp on the plane normal to the bond: i offers
    bond p the area A_ip = S_i Σ_k c_kp f_kp, and the bond's area is the smaller offer,
    S_p = min(A_ip, A_jp). The shares start in proportion to c_kp and are balanced so that
    what a bond cannot take goes to the face's other bonds (:func:`_share_faces`); bonds
    below INTERFACE_MIN_AREA of min(S_i, S_j) are dropped and the shares redone. So the
    interface bonds cover the faces the two bodies turn to each other (an FCC automaton
    sitting on an SC one gets its whole footprint d² instead of one FCC face d²/(2√2); small
    automata on a large face share it), and Σ_p A_ip ≤ S_i × (empty directions of i).

    The default tolerance reaches the partners a lattice of half or 1/√2 the size puts over
    the corners of a face (33.6 % off a_i + a_j at a 5 % gap) and stays below the lateral
    neighbours of equal lattices in registry (45 % off).

    Each end counts the bond as m = S_p/S_i of its bond directions in its mean strain and
    energy (mca-model §2 with weighted directions, kernels/step.py); with the equal-stress
    split the bond's force is S_p σ, the gradient of that energy (see System._bonds).

    Args:
        pos: (n, 3) centres (m). body: (n,) body index. group: (n,) link group index.
        half: (n,) half sizes a (m). area: (n,) the packing's pair area S of each automaton
        (m²). empty_dirs: (candidates (c,), dirs (c, N_max, 3), counts (c,)) from
        :func:`empty_directions`. tol: relative tolerance (−), 0 < tol < 1.
        periodic: optional (3,) box lengths (m), 0 for a non-periodic axis: bonds across a
        periodic face join the automaton and the image of its partner.

    Returns:
        (pair_i, pair_j, r0, S, shift): int32 (m,), int32 (m,) with i < j, float64 (m,) rest
        lengths (m), float64 (m,) contact areas (m²), float64 (m, 3) image shift to add to
        x_j − x_i (zero without periodicity).
    """
    from scipy.spatial import cKDTree
    if not 0.0 < tol < 1.0:
        raise InputError(f"interface_tolerance must be in (0, 1), got {tol}")
    n = len(pos)
    empty = (np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0), np.zeros(0),
             np.zeros((0, 3)))
    cand_idx, dirs, counts = empty_dirs
    if n < 2 or len(cand_idx) == 0:
        return empty
    row = np.full(n, -1, np.int64)
    row[cand_idx] = np.arange(len(cand_idx))
    cut = (1.0 + tol) * 2.0 * float(half.max())
    sub = cand_idx[counts > 0]
    if len(sub) < 1:
        return empty
    lo, hi, img = _candidate_pairs(pos, sub, cut, periodic)
    keep = (body[lo] != body[hi]) & (group[lo] == group[hi])
    lo, hi, img = lo[keep], hi[keep], img[keep]
    u = pos[hi] - pos[lo] + img
    r = np.linalg.norm(u, axis=1)
    ok = np.abs(r / (half[lo] + half[hi]) - 1.0) <= tol
    lo, hi, img, u, r = lo[ok], hi[ok], img[ok], u[ok] / r[ok, None], r[ok]
    # c_kp at both ends (zero for padding rows and faces turned away)
    c_lo = np.maximum(np.einsum("pkx,px->pk", dirs[row[lo]], u), 0.0)
    c_hi = np.maximum(np.einsum("pkx,px->pk", dirs[row[hi]], -u), 0.0)
    alive = np.ones(len(lo), bool)
    while True:                              # each pass drops at least one weak bond
        S = _share_faces(row, lo, hi, alive, c_lo, c_hi, area, len(cand_idx))
        weak = alive & (S < INTERFACE_MIN_AREA * np.minimum(area[lo], area[hi]))
        if not weak.any():
            break
        alive &= ~weak
    sel = np.flatnonzero(alive)
    sel = sel[np.lexsort((hi[sel], lo[sel]))]
    return (lo[sel].astype(np.int32), hi[sel].astype(np.int32), r[sel].astype(float),
            S[sel].astype(float), img[sel].astype(float))


SHARE_ITERATIONS = 50   # passes of the face-share balance (converged to < 1e-3 by ~30)


def _share_faces(row, lo, hi, alive, c_lo, c_hi, area, n_rows):
    """Contact areas (m²) of the candidate bonds ``alive`` (0 for the others).

    Face k of automaton i goes to its bonds p in shares f_kp (Σ_p f_kp = 1), each counted
    with its projection c_kp: i offers A_ip = S_i Σ_k c_kp f_kp and the bond takes
    S_p = min(A_ip, A_jp). The shares start in proportion to c_kp; then, pass by pass, the
    share a bond cannot use (its partner offers less) goes to the face's other bonds
    (f ← f S_p/A_ip, renormalised per face), so that a large face split among partners
    that take little does not leave area unused while another partner could take it.
    """
    c_lo = np.where(alive[:, None], c_lo, 0.0)
    c_hi = np.where(alive[:, None], c_hi, 0.0)
    r_lo, r_hi = row[lo], row[hi]

    def normalised(f_lo, f_hi):
        total = np.zeros((n_rows, c_lo.shape[1]))
        np.add.at(total, r_lo, f_lo)
        np.add.at(total, r_hi, f_hi)
        with np.errstate(invalid="ignore", divide="ignore"):
            return (np.where(f_lo > 0, f_lo / total[r_lo], 0.0),
                    np.where(f_hi > 0, f_hi / total[r_hi], 0.0))

    f_lo, f_hi = normalised(c_lo, c_hi)
    S = np.zeros(len(lo))
    for _ in range(SHARE_ITERATIONS):
        off_lo = area[lo] * (c_lo * f_lo).sum(axis=1)
        off_hi = area[hi] * (c_hi * f_hi).sum(axis=1)
        S = np.minimum(off_lo, off_hi)
        with np.errstate(invalid="ignore", divide="ignore"):
            u_lo = np.where(off_lo > 0, S / off_lo, 0.0)
            u_hi = np.where(off_hi > 0, S / off_hi, 0.0)
        f_lo, f_hi = normalised(f_lo * u_lo[:, None], f_hi * u_hi[:, None])
    return np.where(alive, S, 0.0)


def _candidate_pairs(pos, sub, cut, periodic):
    """Pairs (lo < hi, image shift (m, 3) added to x_hi − x_lo) of the automata ``sub``
    closer than ``cut`` (m), across periodic faces too; each bond once."""
    from scipy.spatial import cKDTree
    tree = cKDTree(pos[sub])
    found = tree.query_pairs(cut, output_type="ndarray")
    a, b = sub[found[:, 0]], sub[found[:, 1]]
    los, his, imgs = [np.minimum(a, b)], [np.maximum(a, b)], [np.zeros((len(a), 3))]
    if periodic is not None:
        import itertools
        per = np.asarray(periodic, float)
        axes = [k for k in range(3) if per[k] > 0]
        for combo in itertools.product((-1, 0, 1), repeat=len(axes)):
            if not any(combo):
                continue
            s = np.zeros(3)
            for k, c in zip(axes, combo):
                s[k] = c * per[k]
            near = tree.query_ball_tree(cKDTree(pos[sub] + s), cut)
            a = np.repeat(np.arange(len(sub)), [len(x) for x in near])
            b = np.fromiter((x for lst in near for x in lst), np.int64, len(a))
            a, b = sub[a], sub[b]
            # (a, b, s) and (b, a, −s) are one bond: keep it from its smaller end
            keep = a < b
            los.append(a[keep]), his.append(b[keep]), imgs.append(np.tile(s, (keep.sum(), 1)))
    return np.concatenate(los), np.concatenate(his), np.concatenate(imgs)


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
