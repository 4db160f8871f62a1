"""Symmetry (mirror) planes through a row of automaton centres, alone or in an overlap.

A body cut by a symmetry plane of its problem (the Lamb problem's quarter cube: X = 0 and
Y = 0) is modelled by one side of the plane. Its mirror image moves with u_n → −u_n and the
spin components along the plane reversed, so on a plane of normal axis k: u_k = 0 and
ω_j = 0 for the two axes j ≠ k (``hold_planes``). An automaton centred on the plane is
shared with its image (half its volume lies beyond the plane), and so is a bond with both
ends on it: the modelled side integrates the energy of its part of the whole,

    H = Σ_a s_a α_a (½ m v² + ½ J ω²) + Σ_ab s_ab α_ab P_ab + Σ_a s_a ᾱ_a Φ_a,

with s_a = ½ per plane the automaton lies on (¼ on the axis of two planes), s_ab = ½ per
plane holding both ends of bond ab (``plane_weights``), and α the overlap weights of a
coupling (1 everywhere without one).

Why the product s · α (``combined_weights``): the overlap weight is the partition of the
energy between the two models, the symmetry weight the fraction of a mirror orbit the
modelled side holds; a zone that touches the plane has α independent of the coordinate
along the normal (its face there is open, weights.BoxRamp), so α is the same on an
automaton and on its image, and the weighted energy of the whole restricted to one side is
the sum above. The plane automata then receive their in-plane forces with the mass the
whole body gives them, in the overlap as in the zone. The continuum needs neither: its
nodes on the plane carry the half mass the plane cuts, and a roller holds them.

What the weights cannot restore: the mean strain of a plane automaton counts its directions
across the plane with the free-surface strain (mca-model §5) instead of its mirror
neighbour's.
"""
from __future__ import annotations

import numpy as np


def plane_sets(X: np.ndarray, planes, d: float, among=None) -> list:
    """[(axis, indices)] of the automata centred on each plane.

    Args:
        X: (n, 3) reference centres (m).
        planes: [(axis, coordinate m)] of the symmetry planes.
        d: automaton size (m): a centre within 1e-6 d of the plane lies on it.
        among: optional (n,) bool: only these automata (e.g. the coupled body's).
    """
    X = np.asarray(X, float)
    out = []
    for axis, where in planes:
        on = np.abs(X[:, int(axis)] - float(where)) <= 1e-6 * d
        if among is not None:
            on &= np.asarray(among, bool)
        out.append((int(axis), np.flatnonzero(on).astype(np.int64)))
    return out


def hold_planes(system, sets, rotation: str) -> None:
    """u_k = 0 on a plane of normal k, and with explicit rotation the in-plane spin
    components ω_j = 0 (j ≠ k): the motion of a point on a mirror plane."""
    for axis, idx in sets:
        system.prescribe_velocity(idx, (0.0, 0.0, 0.0), components=(axis,))
        if rotation == "explicit":
            # bc_mask columns 3..5 are the spin components (mca kernels/integrate.kick)
            spins = [3 + j for j in range(3) if j != axis]
            system.bc_mask[np.ix_(idx, spins)] = 1.0
            system.bc_vel[np.ix_(idx, spins)] = 0.0


def plane_weights(n: int, sets, pair_i: np.ndarray, pair_j: np.ndarray) -> tuple:
    """(s_a (n,), s_ab (npairs,)): ½ per plane the automaton, resp. both ends of the bond,
    lie on (the fraction of the mirror orbit the modelled side holds)."""
    on = np.zeros((n, max(len(sets), 1)), bool)
    for k, (_, idx) in enumerate(sets):
        on[idx, k] = True
    s_a = 0.5 ** on.sum(axis=1)
    both = on[pair_i] & on[pair_j]
    s_ab = 0.5 ** both.sum(axis=1)
    return s_a, s_ab


def combined_weights(overlap, s_a: np.ndarray, s_ab: np.ndarray, pair_i: np.ndarray,
                     pair_j: np.ndarray) -> tuple:
    """(mass, pair, many-body) weights of ``System.set_weights``: the overlap's
    (``overlap.AutomataWeights``: floored α at the centre, α at the pair midpoint, ᾱ the
    mean of a's pair weights, the engine's default) times the symmetry weights."""
    n = len(s_a)
    links = np.bincount(pair_i, minlength=n) + np.bincount(pair_j, minlength=n)
    total = np.bincount(pair_i, overlap.pair, n) + np.bincount(pair_j, overlap.pair, n)
    many_body = np.divide(total, links, out=overlap.mass.copy(), where=links > 0)
    return s_a * overlap.mass, s_ab * overlap.pair, s_a * many_body
