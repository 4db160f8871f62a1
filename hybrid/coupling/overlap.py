"""Overlap weights of the automata and the set of automata tied to the continuum.

Given the ramp α(x) and the lattice (reference centres X_a, linked pairs (i, j)):

* pair weight w_ab = α at the pair's midpoint (its force, torques and dissipation);
* many-body weight w̄_a = the mean of a's pair weights (the engine's default,
  ``System.set_weights``: α(X_a) in the bulk of a linear ramp);
* mass weight w_a = α(X_a), floored at ``MASS_FLOOR`` so no automaton has zero mass;
* tied automata: every automaton on which a weighted term acts — its own mass or one of its
  pairs weighted below 1, or the many-body term of itself or of a neighbour (the mean-strain
  energy Φ_j of automaton j pulls on all of j's neighbours) weighted below 1. Any other
  automaton feels exactly the unweighted forces and is left free; every weighted one
  carries a ghost force of the weighting and must be tied, or the patch test fails (an
  untied automaton at the zone edge took 1.3 % of the bond force in the 1-D prototype, and
  its missing many-body share gave the 3-D zone a 0.5 % low stress under hydrostatic
  strain). The closure reaches half a row into the zone (its boundary row, whose
  neighbours' many-body terms are weighted): those automata lie in the cavity of the mesh
  and are tied through the extrapolated P1 field of the nearest overlap cell.

With the lattice of ``partition.Layout`` the lowest own weight is d/(2δ) (centres lie d/2
inside the shell's outer faces), so the floor only guards odd lattices.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MASS_FLOOR = 0.01   # smallest mass weight (its automata are tied, so they follow the mesh)


@dataclass(frozen=True)
class AutomataWeights:
    """Weights of n automata with npairs linked pairs.

    Attributes:
        alpha: (n,) α(X_a).
        mass: (n,) mass weight max(α, MASS_FLOOR).
        pair: (npairs,) α at the pair midpoints.
        tied: (n_t,) int64 indices of the tied automata, ascending.
        n_floored: automata whose mass weight was raised to the floor.
    """

    alpha: np.ndarray
    mass: np.ndarray
    pair: np.ndarray
    tied: np.ndarray
    n_floored: int


def automata_weights(ramp, X: np.ndarray, pair_i: np.ndarray, pair_j: np.ndarray) -> AutomataWeights:
    """Weights and tied set from the ramp and the reference lattice (X (n, 3) m)."""
    X = np.asarray(X, float)
    alpha = ramp(X)
    pair = ramp(0.5 * (X[pair_i] + X[pair_j])) if len(pair_i) else np.zeros(0)
    n = len(X)
    links = np.bincount(pair_i, minlength=n) + np.bincount(pair_j, minlength=n)
    total = np.bincount(pair_i, pair, n) + np.bincount(pair_j, pair, n)
    many_body = np.divide(total, links, out=alpha.copy(), where=links > 0)
    weak_mb = many_body < 1.0
    below = (alpha < 1.0) | weak_mb
    weak = (pair < 1.0) | weak_mb[pair_i] | weak_mb[pair_j]
    below[pair_i[weak]] = True
    below[pair_j[weak]] = True
    mass = np.maximum(alpha, MASS_FLOOR)
    return AutomataWeights(alpha, mass, pair, np.flatnonzero(below).astype(np.int64),
                           int(np.count_nonzero(alpha < MASS_FLOOR)))
