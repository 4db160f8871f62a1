"""Contact (unlinked-pair) list with a Verlet skin, regrowth on overflow and history carry.

The list holds every pair that could enter contact (r_ij ≤ q_ic + q_jc, design/mca-model.md
§5) before the next rebuild. Soundness of the skin: a pair absent at the build was farther
apart than ``c_i + c_j`` with ``c = d/2·(1 + strain_margin) + skin/2``; while no automaton
has moved more than skin/2, the pair is still farther apart than
``d_i/2·(1 + margin) + d_j/2·(1 + margin)`` ≥ ``q_ic + q_jc`` — provided every free-surface
strain ξ_ic stays below ``strain_margin`` (the step should check that, or call
:meth:`ContactList.invalidate`). Bond breaking changes the linked table: call ``invalidate``.

Kernels: :mod:`mca.kernels.contacts`.
"""
from __future__ import annotations

import time

import numba
import numpy as np

from mca.errors import InputError
from mca.kernels.contacts import (carry_pair_history, contact_adjacency,
                                  find_contact_candidates, max_displacement,
                                  max_displacement_exceeds)

GROWTH = 1.5          # capacity factor on regrowth
GROWTH_MARGIN = 1024  # pairs added on regrowth, so that small lists do not regrow often
PARALLEL_MEMBERS = 16384  # fewer members: search on one thread (waking threads costs more)


class ContactList:
    """Candidate contact pairs of a set of automata, rebuilt when they moved ``skin/2``.

    Args:
        size: (n,) automaton sizes d_i, m (or a scalar for all).
        skin: Verlet skin, m (> 0 for fewer rebuilds; 0 rebuilds at every move).
        strain_margin: largest free-surface strain ξ_ic the list must cover (−).
        nbr: (n, NMAX) int32 linked neighbours, −1 padded (None: no linked pairs).
        group: (n,) int group per automaton (e.g. body id), used with ``exclude_same_group``.
        exclude_same_group: drop pairs inside one group (same-body contacts impossible).
        members: indices of the automata that take part (default all), e.g. the free
            surfaces of the bodies that can meet.
        history_width: columns of per-pair history carried across rebuilds (3 for a
            tangential-spring vector; 0 for none).
        capacity: initial pair capacity (default 8 per member).
        threads: numba threads for the search; default: numba's current count when there
            are at least PARALLEL_MEMBERS members, else 1.

    Attributes after :meth:`build`: ``pair_i, pair_j`` (count,) int32 views (i < j),
    ``ptr (n+1,)``, ``idx``, ``pair`` int32 CSR (row a lists a's partners and pair indices),
    ``history (count, history_width)`` float64 view; stats ``n_builds``, ``n_regrowths``,
    ``build_seconds`` (wall time spent in builds, s), ``carried`` (rows kept at the last build).
    """

    def __init__(self, size, skin: float, strain_margin: float = 0.1, nbr=None, group=None,
                 exclude_same_group: bool = False, members=None, history_width: int = 0,
                 capacity: int | None = None, threads: int | None = None):
        size = np.asarray(size, dtype=np.float64)
        if skin < 0 or strain_margin < 0:
            raise InputError(f"skin, strain_margin: must be ≥ 0, got {skin!r}, {strain_margin!r}")
        n = len(size) if size.ndim else (len(nbr) if nbr is not None else len(group))
        self.n = int(n)
        self.size = np.broadcast_to(size, (self.n,)).copy()
        if np.any(~(self.size > 0)):
            raise InputError("size: automaton sizes must be positive lengths in metres")
        self.skin = float(skin)
        self.strain_margin = float(strain_margin)
        self.cutoff = self.size / 2 * (1.0 + strain_margin) + self.skin / 2
        self.nbr = self._table(nbr)
        self.group = (np.zeros(self.n, np.int32) if group is None
                      else np.ascontiguousarray(group, dtype=np.int32))
        self.exclude_same_group = bool(exclude_same_group)
        self.members = (np.arange(self.n, dtype=np.int32) if members is None
                        else np.ascontiguousarray(members, dtype=np.int32))
        self.history_width = int(history_width)
        self.threads = threads
        self._allocate(capacity if capacity is not None else 8 * len(self.members) + 64)
        self.count = 0
        self.ptr = np.zeros(self.n + 1, np.int32)
        self.history_all = np.zeros((0, self.history_width))
        self.pos_at_build = None
        self.n_builds = self.n_regrowths = self.carried = 0
        self.build_seconds = 0.0

    def _table(self, nbr) -> np.ndarray:
        if nbr is None:
            return np.full((self.n, 1), -1, np.int32)
        nbr = np.ascontiguousarray(nbr, dtype=np.int32)
        if nbr.ndim != 2 or nbr.shape[0] != self.n:
            raise InputError(f"nbr: expected an ({self.n}, NMAX) table, got {nbr.shape}")
        return nbr

    def _allocate(self, capacity: int) -> None:
        self.capacity = int(capacity)
        self._pair_i = np.empty(self.capacity, np.int32)
        self._pair_j = np.empty(self.capacity, np.int32)

    # -- the list -------------------------------------------------------------------------
    @property
    def pair_i(self) -> np.ndarray:
        return self._pair_i[:self.count]

    @property
    def pair_j(self) -> np.ndarray:
        return self._pair_j[:self.count]

    @property
    def history(self) -> np.ndarray:
        return self.history_all[:self.count]

    def needs_rebuild(self, pos) -> bool:
        """True before the first build or when a member moved more than skin/2 since."""
        if self.pos_at_build is None:
            return True
        return bool(max_displacement_exceeds(pos, self.pos_at_build, self.members,
                                             self.skin / 2))

    def remaining_travel(self, pos) -> float:
        """How far (m) every member may still move before the list must be rebuilt:
        skin/2 − the largest displacement since the last build (≤ 0: rebuild now).

        A run loop can advance ``floor(remaining_travel / (v_max · dt))`` steps in compiled
        code without checking, with v_max a bound of the members' speed over those steps.
        """
        if self.pos_at_build is None:
            return 0.0
        return self.skin / 2 - float(max_displacement(pos, self.pos_at_build, self.members))

    def set_topology(self, nbr=None, members=None, exclude_same_group=None) -> None:
        """Change the linked table, the members or the same-group rule (e.g. after bonds
        broke: new table, the freed automata added to the members, crack faces of one body
        allowed to touch); the next :meth:`update` rebuilds."""
        if nbr is not None:
            self.nbr = self._table(nbr)
        if members is not None:
            self.members = np.ascontiguousarray(members, dtype=np.int32)
        if exclude_same_group is not None:
            self.exclude_same_group = bool(exclude_same_group)
        self.invalidate()

    def set_strain_margin(self, strain_margin: float) -> None:
        """Cover free-surface strains up to ``strain_margin`` (−) from the next build on (the
        cutoff grows with it); the next :meth:`update` rebuilds."""
        if not strain_margin >= 0:
            raise InputError(f"strain_margin: must be ≥ 0, got {strain_margin!r}")
        self.strain_margin = float(strain_margin)
        self.cutoff = self.size / 2 * (1.0 + self.strain_margin) + self.skin / 2
        self.invalidate()

    def invalidate(self) -> None:
        """Force a rebuild at the next :meth:`update` (e.g. bonds broke, nbr changed)."""
        self.pos_at_build = None

    def update(self, pos) -> bool:
        """Rebuild if needed; returns whether it did."""
        if self.needs_rebuild(pos):
            self.build(pos)
            return True
        return False

    def build(self, pos) -> int:
        """Search the candidates at ``pos (n, 3)`` (m), regrowing on overflow; carry history.

        Returns:
            the number of candidate pairs.
        """
        start = time.perf_counter()
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        old = (self.ptr, self._idx_pair(), self.history_all)
        outer = numba.get_num_threads()
        threads = self.threads or (outer if len(self.members) >= PARALLEL_MEMBERS else 1)
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        try:
            self.count = self._search(pos)
            self.ptr = np.empty(self.n + 1, np.int32)
            self.idx = np.empty(max(2 * self.count, 1), np.int32)
            self.pair = np.empty(max(2 * self.count, 1), np.int32)
            contact_adjacency(self.n, self._pair_i, self._pair_j, self.count, self.ptr,
                              self.idx, self.pair)
            self._carry(old)
        finally:
            numba.set_num_threads(outer)
        self.pos_at_build = pos.copy()
        self.n_builds += 1
        self.build_seconds += time.perf_counter() - start
        return self.count

    def _search(self, pos) -> int:
        while True:
            count, overflow = find_contact_candidates(
                pos, self.cutoff, self.members, self.nbr, self.group, self.exclude_same_group,
                self._pair_i, self._pair_j, numba.get_num_threads())
            if not overflow:
                return int(count)
            self.n_regrowths += 1
            self._allocate(int(GROWTH * count) + GROWTH_MARGIN)

    def _idx_pair(self):
        return (getattr(self, "idx", np.zeros(1, np.int32)),
                getattr(self, "pair", np.zeros(1, np.int32)))

    def _carry(self, old) -> None:
        old_ptr, (old_idx, old_pair), old_history = old
        self.history_all = np.empty((max(self.count, 1), self.history_width))
        if self.history_width == 0 or len(old_history) == 0:
            self.history_all[:] = 0.0
            self.carried = 0
            return
        self.carried = int(carry_pair_history(old_ptr, old_idx, old_pair, old_history,
                                              self._pair_i, self._pair_j, self.count,
                                              self.history_all))

    def stats(self) -> dict:
        """Counters for the run summary: pairs, capacity, builds, regrowths, seconds."""
        return {"pairs": self.count, "capacity": self.capacity, "builds": self.n_builds,
                "regrowths": self.n_regrowths, "build_seconds": self.build_seconds,
                "carried_at_last_build": self.carried}


def fcc_points(cells: int, d: float = 1.0) -> np.ndarray:
    """FCC lattice of ``cells³`` cubic cells (4 automata each), nearest distance d (m)."""
    a = d * np.sqrt(2.0)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    g = np.stack(np.meshgrid(*(np.arange(cells),) * 3, indexing="ij"), -1).reshape(-1, 3)
    return ((g[:, None, :] + basis[None]) * a).reshape(-1, 3)


def linked_table(pos, d: float, nmax: int = 12) -> np.ndarray:
    """(n, nmax) int32 table of the neighbours at distance ≈ d (within 1 %), −1 padded."""
    n = len(pos)
    cutoff = np.full(n, 0.505 * d)
    members = np.arange(n, dtype=np.int32)
    none = np.full((n, 1), -1, np.int32)
    cap = 8 * n
    while True:
        pi, pj = np.empty(cap, np.int32), np.empty(cap, np.int32)
        count, overflow = find_contact_candidates(pos, cutoff, members, none,
                                                  np.zeros(n, np.int32), False, pi, pj,
                                                  numba.get_num_threads())
        if not overflow:
            break
        cap = int(count)
    ptr, idx, pair = np.empty(n + 1, np.int32), np.empty(2 * count, np.int32), np.empty(
        2 * count, np.int32)
    contact_adjacency(n, pi, pj, count, ptr, idx, pair)
    table = np.full((n, nmax), -1, np.int32)
    for a in range(n):
        row = idx[ptr[a]:ptr[a + 1]]
        table[a, :len(row)] = row
    return table


def _time_builds(cl: ContactList, pos, repeats: int) -> float:
    """Best wall time (s) of ``repeats`` rebuilds after one untimed (load/compile) build."""
    cl.build(pos)
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        cl.build(pos)
        best = min(best, time.perf_counter() - start)
    return best


def _two_blocks(n: int, d: float = 1.0):
    """Two FCC blocks of ≈ n/2 automata each, the upper one a 5 % gap above the lower
    (a sliding interface): positions, body id, linked table."""
    cells = max(1, round((n / 8) ** (1 / 3)))
    block = fcc_points(cells, d)
    top = block + [0.0, 0.0, block[:, 2].max() + d / np.sqrt(2) + 0.05 * d]
    pos = np.vstack([block, top])
    body = np.r_[np.zeros(len(block), np.int32), np.ones(len(top), np.int32)]
    return pos, body, linked_table(pos, d)


def benchmark_search(n: int = 50000, strain_margin: float = 0.1, skin: float = 0.1,
                     repeats: int = 20) -> dict:
    """Print and return the wall time of a rebuild of ≈ n automata (d = 1, FCC).

    Cases: ``bulk_linked_excluded`` — one FCC block, all automata members, linked pairs
    excluded (no candidate in the bulk: the cost of the search itself); ``bulk_no_exclusion``
    — the same with the 6 nearest pairs per automaton as candidates (dense worst case);
    ``sliding_interface`` — two blocks, only the 2 layers either side of the interface are
    members, same-body pairs excluded (what a sliding scene needs). The rebuild includes the
    CSR and the history carry (width 3). Uses numba's current thread count.
    """
    cells = max(1, round((n / 4) ** (1 / 3)))
    pos = fcc_points(cells)
    table = linked_table(pos, 1.0)
    two, body, two_table = _two_blocks(n)
    from mca.selection import select_face          # local: selection is optional here
    interface = np.union1d(select_face(two, "top", 1.0, 2.0, among=body == 0),
                           select_face(two, "bottom", 1.0, 2.0, among=body == 1))
    cases = {
        "bulk_linked_excluded": (pos, dict(nbr=table)),
        "bulk_no_exclusion": (pos, {}),
        "sliding_interface": (two, dict(nbr=two_table, group=body, exclude_same_group=True,
                                        members=interface)),
    }
    figures = {"threads": numba.get_num_threads()}
    for name, (points, options) in cases.items():
        cl = ContactList(np.ones(len(points)), skin=skin, strain_margin=strain_margin,
                         history_width=3, **options)
        best = _time_builds(cl, points, repeats)
        figures[name] = {"automata": len(points), "members": len(cl.members),
                         "pairs": cl.count, "rebuild_ms": 1e3 * best,
                         "ns_per_automaton": 1e9 * best / len(points)}
        print(f"{name:22s} automata={len(points)} members={len(cl.members)} pairs={cl.count} "
              f"rebuild={1e3 * best:.2f} ms ({1e9 * best / len(points):.0f} ns/automaton)")
    probe = ContactList(np.ones(len(pos)), skin=skin, nbr=table)
    probe.build(pos)
    start = time.perf_counter()
    for _ in range(repeats):
        probe.needs_rebuild(pos)
    check = (time.perf_counter() - start) / repeats
    figures["needs_rebuild_ms"] = 1e3 * check
    print(f"needs_rebuild (every step) {1e3 * check:.3f} ms for {len(pos)} automata")
    return figures


if __name__ == "__main__":
    benchmark_search()
