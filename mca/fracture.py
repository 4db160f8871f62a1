"""Bond breaking as an optional effect: criterion per linked pair, removal, and the log.

Created only when a material has a strength (architecture.md: fracture has its own
bookkeeping). Every ``check`` evaluates the pairs' tractions from their forces, marks the
pairs whose Drucker–Prager equivalent stress reaches the strength
(:func:`mca.kernels.contact_laws.bond_break_criterion`), removes them without holes
(surviving pairs keep their order and history), and logs (step, time, broken now, total).

After a check that broke bonds the caller rebuilds the neighbour table from the new pair
arrays (mca.lattice.neighbour_table), gives the contact list the new table and members
(:meth:`mca.contacts.ContactList.set_topology`) and switches same-body contacts on (crack
faces of one body can touch).
"""
from __future__ import annotations

import numpy as np

from mca.errors import InputError
from mca.kernels import kinds as KC
from mca.kernels.fracture import find_broken_bonds, pair_tractions


def strength_table(materials, compressive_ratio: float = 1.0) -> np.ndarray:
    """(n_kinds, 2) [σ_t, σ_c] (Pa) from ``Material.strength`` per kind (inf: unbreakable).

    Args:
        materials: one material per kind (per body), with ``strength`` (Pa) or None.
        compressive_ratio: σ_c/σ_t ≥ 1 (1: von Mises on the pair's stress intensity, the
            single-strength criterion; 8–10 is typical of ceramics).
    """
    if not compressive_ratio >= 1.0:
        raise InputError(f"compressive_ratio: σ_c/σ_t must be ≥ 1, got {compressive_ratio!r}")
    table = np.full((len(materials), 2), np.inf)
    for k, material in enumerate(materials):
        if material.strength is not None:
            table[k] = material.strength, compressive_ratio * material.strength
    return table


class BondBreaking:
    """Breaks linked pairs whose equivalent stress reaches their strength; keeps the log.

    Args:
        strength: (n_kinds, 2) [σ_t, σ_c] per kind, Pa (:func:`strength_table`).

    Attributes:
        total: bonds broken so far. log: list of (step, time_s, broken_now, total).
    """

    def __init__(self, strength):
        self.strength = np.ascontiguousarray(strength, dtype=np.float64)
        if self.strength.ndim != 2 or self.strength.shape[1] != 2:
            raise InputError(f"strength: expected an (n_kinds, 2) table, got {self.strength.shape}")
        self.total = 0
        self.log: list[tuple[int, float, int, int]] = []

    def check(self, pos, pair_i, pair_j, pair_force, kind, ktab, rows=(), step=0, time=0.0,
              area=None):
        """Find and remove the bonds that break now.

        Args:
            pos: (n, 3) positions, m. pair_i, pair_j: (npairs,) int32 linked pairs.
            pair_force: (npairs, 3) force on pair_j of each pair, N.
            kind: (n,) int32. ktab: kind table.
            rows: per-pair arrays to compact alongside (histories, (npairs, w)).
            step, time: for the log.
            area: (npairs,) the pairs' contact areas (m²) when some differ from the kinds'
                min(S_a, S_b) (interface bonds of a group), else None.

        Returns:
            (pair_i, pair_j, rows, broken) with the broken pairs removed (the inputs are
            returned unchanged when none broke) and ``broken (k, 2)`` their (i, j).
        """
        npairs = len(pair_i)
        sigma_n, tau_abs = np.empty(npairs), np.empty(npairs)
        pair_tractions(pos, pair_i, pair_j, np.ascontiguousarray(pair_force), kind, ktab,
                       sigma_n, tau_abs)
        if area is not None:            # tractions over the pair's own area
            scale = np.minimum(ktab[kind[pair_i], KC.AREA], ktab[kind[pair_j], KC.AREA]) / area
            sigma_n *= scale
            tau_abs *= scale
        broken = np.zeros(npairs, dtype=np.bool_)
        count = int(find_broken_bonds(sigma_n, tau_abs, pair_i, pair_j, kind, self.strength,
                                      broken))
        self.total += count
        self.log.append((int(step), float(time), count, self.total))
        if count == 0:
            return pair_i, pair_j, tuple(rows), np.zeros((0, 2), dtype=np.int32)
        keep = ~broken
        lost = np.c_[pair_i[broken], pair_j[broken]].astype(np.int32)
        kept_rows = tuple(np.ascontiguousarray(r[keep]) for r in rows)
        return (np.ascontiguousarray(pair_i[keep]), np.ascontiguousarray(pair_j[keep]),
                kept_rows, lost)

    def history(self) -> np.ndarray:
        """(checks, 4) array of the log: step, time (s), broken at that check, total."""
        return np.array(self.log, dtype=np.float64).reshape(-1, 4)
