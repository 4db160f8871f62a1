"""The overlap weight α(x): 1 in the discrete zone, a ramp across the overlap, 0 beyond.

The discrete zone is an axis-aligned box; the overlap is the shell of thickness δ around it
(clipped to the body), the box [lo − δ, hi + δ] minus the zone — the same shell the mesh
builder makes (meshes.builders.box_with_cavity). α depends on the distance s from the zone
measured in the max-norm (s = max over axes of the excess beyond the box, 0 inside), so
that s = δ is exactly the shell's outer faces, corners included: linear ``α = 1 − s/δ`` or
C¹ ``α = 1 − 3σ² + 2σ³`` with σ = s/δ, both 0 for s ≥ δ. The linear ramp is the default: design/coupling.md reports that a C¹ (cubic) ramp
reflects no less and breaks the patch test unless the quadrature samples the automata.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mca.errors import InputError

RAMPS = ("linear", "cubic")


@dataclass(frozen=True)
class BoxRamp:
    """α(x) of a box zone [lo, hi] with an overlap of thickness ``delta`` (m).

    A zone face on the body's free surface (a sliding track on top) has no overlap beyond
    it: no point of the body lies there, and whatever does (a counterbody of automata in
    contact with the zone) is not part of the coupling. ``open_lo``/``open_hi`` (3 bools
    each) mark such faces; the distance ignores the excess beyond them, so α = 1 there.
    """

    lo: tuple
    hi: tuple
    delta: float
    ramp: str = "linear"
    open_lo: tuple = (False, False, False)
    open_hi: tuple = (False, False, False)

    def __post_init__(self):
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi > lo):
            raise InputError(f"zone: corners lo={self.lo!r} hi={self.hi!r} must be 3 values each "
                             "with hi > lo")
        if not self.delta > 0:
            raise InputError(f"overlap: thickness must be > 0 m, got {self.delta!r}")
        if self.ramp not in RAMPS:
            raise InputError(f"overlap.ramp: expected one of {RAMPS}, got {self.ramp!r}")

    def distance(self, x: np.ndarray) -> np.ndarray:
        """(n,) max-norm distance (m) of points ``x`` (n, 3) from the zone box (0 inside)."""
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        below = np.where(np.asarray(self.open_lo, bool), 0.0, lo - x)
        above = np.where(np.asarray(self.open_hi, bool), 0.0, x - hi)
        excess = np.maximum(np.maximum(below, above), 0.0)
        return excess.max(axis=1)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(n,) weight α in [0, 1] at points ``x`` (n, 3)."""
        s = np.clip(self.distance(np.atleast_2d(np.asarray(x, float))) / self.delta, 0.0, 1.0)
        if self.ramp == "linear":
            return 1.0 - s
        return 1.0 - 3.0 * s * s + 2.0 * s ** 3

    def in_overlap(self, x: np.ndarray) -> np.ndarray:
        """(n,) bool: strictly outside the zone and closer than δ to it."""
        s = self.distance(np.atleast_2d(np.asarray(x, float)))
        return (s > 0.0) & (s < self.delta)
