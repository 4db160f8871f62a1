"""Contact candidate search (numba cell list) against brute-force numpy and scipy's cKDTree.

Agreement is exact as sets: kernel and brute force use the same predicate with the same
floating-point operations (tolerance rule in mca/kernels/contacts.py: distances up to
(c_i + c_j)(1 + 1e-9) count as inside, so lattice ties at the cutoff are inside in both).
cKDTree is an independent implementation: it is queried at a radius 1e-6 larger and then
filtered with the same predicate, so it can only miss pairs by being wrong.
"""
import numba
import numpy as np
import pytest
from scipy.spatial import cKDTree

from mca.contacts import ContactList, fcc_points, linked_table
from mca.kernels.contacts import CUTOFF_RTOL, find_contact_candidates
from mca.reference_contacts import (adjacency_reference, candidate_pairs_reference,
                                    carry_history_reference)

# several numba threads: make test runs these apart from its parallel workers
pytestmark = pytest.mark.threads


def _as_set(i, j):
    return set(zip(np.asarray(i).tolist(), np.asarray(j).tolist()))


def _kdtree_pairs(pos, cutoff):
    tree = cKDTree(pos)
    raw = tree.query_pairs(2 * cutoff.max() * (1 + 1e-6), output_type="ndarray")
    d = pos[raw[:, 1]] - pos[raw[:, 0]]
    reach = (cutoff[raw[:, 0]] + cutoff[raw[:, 1]]) * (1 + CUTOFF_RTOL)
    keep = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2] <= reach * reach
    return _as_set(raw[keep, 0], raw[keep, 1])


def _cloud(n, seed, box=10.0):
    return np.random.default_rng(seed).uniform(0, box, (n, 3))


@pytest.mark.parametrize("seed, threads", [(0, 1), (1, 2)])
@pytest.mark.parametrize("capacity", [None, 7])
def test_random_cloud_matches_references(seed, threads, capacity):
    """Mixed sizes d ∈ {0.3, 0.6}; capacity 7 forces overflow and regrowth; the search on
    one and on two threads (output shares)."""
    pos = _cloud(3000, seed)
    size = np.where(np.random.default_rng(seed + 10).random(3000) < 0.5, 0.3, 0.6)
    cl = ContactList(size, skin=0.05, strain_margin=0.1, capacity=capacity, threads=threads)
    cl.build(pos)
    got = _as_set(cl.pair_i, cl.pair_j)
    assert len(got) == cl.count, "duplicate pairs"
    assert np.all(cl.pair_i < cl.pair_j)
    ref = candidate_pairs_reference(pos, cl.cutoff)
    assert got == _as_set(ref[:, 0], ref[:, 1])
    assert got == _kdtree_pairs(pos, cl.cutoff)
    assert cl.count > 1000
    assert (cl.n_regrowths >= 1) == (capacity is not None)


@pytest.mark.parametrize("transform", ["exact", "rotated"])
def test_lattice_ties_at_cutoff_are_inside(transform):
    """FCC with the cutoff exactly at the nearest shell (margin 0, skin 0): every one of
    the 12-neighbour bonds is a tie at r = d and must be found (6 per bulk automaton)."""
    pos = fcc_points(6, d=2.5e-3)
    if transform == "rotated":        # coordinates no longer exact in binary
        q, _ = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))
        pos = pos @ q.T + 0.1234567
    cl = ContactList(np.full(len(pos), 2.5e-3), skin=0.0, strain_margin=0.0, capacity=10)
    cl.build(pos)
    ref = candidate_pairs_reference(pos, cl.cutoff)
    assert _as_set(cl.pair_i, cl.pair_j) == _as_set(ref[:, 0], ref[:, 1])
    r = np.linalg.norm(pos[cl.pair_j] - pos[cl.pair_i], axis=1)
    np.testing.assert_allclose(r, 2.5e-3, rtol=1e-12)
    coordination = np.bincount(np.r_[cl.pair_i, cl.pair_j], minlength=len(pos))
    assert coordination.max() == 12
    assert cl.count == len(cKDTree(pos).query_pairs(2.5e-3 * 1.01))


def test_linked_and_same_group_exclusion_and_members():
    """Two FCC blocks stacked as one lattice with a 5 % gap: with linked pairs excluded only
    cross-gap pairs and none inside a block remain (FCC's 2nd shell 1.41 d > cutoff 1.2 d)."""
    d = 1.0
    block = fcc_points(5, d)
    top = block + [0.0, 0.0, block[:, 2].max() + d / np.sqrt(2) + 0.05 * d]
    pos = np.vstack([block, top])
    body = np.r_[np.zeros(len(block), np.int32), np.ones(len(top), np.int32)]
    table = linked_table(pos, d)
    linked = table >= 0
    owner = np.broadcast_to(body[:, None], table.shape)
    assert np.all(body[table[linked]] == owner[linked]), "no links across the gap"
    for exclude_group in (False, True):
        cl = ContactList(np.ones(len(pos)), skin=0.1, nbr=table, group=body,
                         exclude_same_group=exclude_group)
        cl.build(pos)
        ref = candidate_pairs_reference(pos, cl.cutoff, nbr=table, group=body,
                                        exclude_same_group=exclude_group)
        assert _as_set(cl.pair_i, cl.pair_j) == _as_set(ref[:, 0], ref[:, 1])
        assert np.all(body[cl.pair_i] != body[cl.pair_j])
        assert cl.count > 0
    surface = np.flatnonzero(np.abs(pos[:, 2] - block[:, 2].max() - 0.5 * d) < 0.6 * d)
    cl = ContactList(np.ones(len(pos)), skin=0.1, nbr=table, members=surface)
    cl.build(pos)
    ref = candidate_pairs_reference(pos, cl.cutoff, members=surface, nbr=table)
    assert _as_set(cl.pair_i, cl.pair_j) == _as_set(ref[:, 0], ref[:, 1])
    assert cl.count > 0 and set(np.r_[cl.pair_i, cl.pair_j]) <= set(surface)


def test_output_independent_of_thread_shares():
    pos = _cloud(2000, 5)
    cutoff = np.full(2000, 0.4)
    members = np.arange(2000, dtype=np.int32)
    none, group = np.full((2000, 1), -1, np.int32), np.zeros(2000, np.int32)
    outputs = []
    for shares in (1, 2, 3, 8):
        pi, pj = np.empty(40000, np.int32), np.empty(40000, np.int32)
        count, overflow = find_contact_candidates(pos, cutoff, members, none, group, False,
                                                  pi, pj, shares)
        assert not overflow
        outputs.append(np.c_[pi[:count], pj[:count]])
    for other in outputs[1:]:
        np.testing.assert_array_equal(other, outputs[0])


def test_overflow_reports_sufficient_capacity():
    pos = _cloud(2000, 6)
    cutoff = np.full(2000, 0.4)
    args = (pos, cutoff, np.arange(2000, dtype=np.int32), np.full((2000, 1), -1, np.int32),
            np.zeros(2000, np.int32), False)
    shares = numba.get_num_threads()
    exact, overflow = find_contact_candidates(*args, np.empty(10 ** 5, np.int32),
                                              np.empty(10 ** 5, np.int32), shares)
    assert not overflow
    need, overflow = find_contact_candidates(*args, np.empty(10, np.int32),
                                             np.empty(10, np.int32), shares)
    assert overflow and need >= exact
    again, overflow = find_contact_candidates(*args, np.empty(need, np.int32),
                                              np.empty(need, np.int32), shares)
    assert not overflow and again == exact


def test_adjacency_matches_reference():
    pos = _cloud(1500, 7)
    cl = ContactList(np.full(1500, 0.8), skin=0.1)
    cl.build(pos)
    ref = adjacency_reference(1500, cl.pair_i, cl.pair_j)
    for a in range(1500):
        row = np.c_[cl.idx[cl.ptr[a]:cl.ptr[a + 1]], cl.pair[cl.ptr[a]:cl.ptr[a + 1]]]
        np.testing.assert_array_equal(row[np.lexsort((row[:, 1], row[:, 0]))], ref[a])
    assert cl.ptr[-1] == 2 * cl.count


def test_history_carried_by_key_across_rebuild():
    rng = np.random.default_rng(8)
    pos = _cloud(2000, 8)
    cl = ContactList(np.full(2000, 0.6), skin=0.1, history_width=3)
    cl.build(pos)
    cl.history[:] = rng.normal(size=cl.history.shape)
    old = (cl.pair_i.copy(), cl.pair_j.copy(), cl.history.copy())
    cl.build(pos + rng.normal(0, 0.05, pos.shape))
    expected = carry_history_reference(*old, cl.pair_i, cl.pair_j)
    np.testing.assert_array_equal(cl.history, expected)
    persisting = len(_as_set(*old[:2]) & _as_set(cl.pair_i, cl.pair_j))
    assert cl.carried == persisting and 0 < persisting < cl.count


def test_skin_rebuild_criterion_and_soundness():
    """No rebuild while every automaton moved ≤ skin/2; then every pair within the bare
    reach d(1 + margin) at the new positions is still in the old list (Verlet soundness)."""
    rng = np.random.default_rng(9)
    d, skin, margin = 1.0, 0.2, 0.1
    pos = _cloud(3000, 9, box=12.0)
    cl = ContactList(np.full(3000, d), skin=skin, strain_margin=margin)
    assert cl.update(pos) and cl.n_builds == 1
    step = rng.normal(size=pos.shape)
    step *= (0.999 * skin / 2) / np.linalg.norm(step, axis=1).max()
    moved = pos + step
    assert not cl.needs_rebuild(moved) and not cl.update(moved)
    assert cl.remaining_travel(moved) == pytest.approx(0.001 * skin / 2, rel=1e-6)
    bare = candidate_pairs_reference(moved, np.full(3000, d / 2 * (1 + margin)))
    assert _as_set(bare[:, 0], bare[:, 1]) <= _as_set(cl.pair_i, cl.pair_j)
    moved[17] = pos[17] + [0.0, 0.0, 0.51 * skin]
    assert cl.needs_rebuild(moved) and cl.update(moved) and cl.n_builds == 2
    cl.invalidate()
    assert cl.needs_rebuild(moved)


def test_set_topology_after_bonds_broke():
    """Unlinking some pairs and allowing same-body contacts makes them candidates, and the
    history of pairs that were already candidates survives the rebuild."""
    pos = fcc_points(4, 1.0)
    table = linked_table(pos, 1.0)
    cl = ContactList(np.ones(len(pos)), skin=0.1, nbr=table, history_width=3)
    cl.build(pos)
    assert cl.count == 0                      # all nearest pairs linked, 2nd shell too far
    broken = table.copy()
    lost = table[0][table[0] >= 0]
    broken[0] = -1
    for j in lost:
        broken[j][broken[j] == 0] = -1
    cl.set_topology(nbr=broken, members=np.arange(len(pos)))
    assert cl.needs_rebuild(pos)
    cl.update(pos)
    assert _as_set(cl.pair_i, cl.pair_j) == {(0, int(j)) for j in lost}
