"""Partition of a box-shaped body into a discrete zone, an overlap shell and a continuum.

Geometry (all boxes axis-aligned, metres):

* body B = [lo, hi]: the whole sample;
* zone Z ⊂ B: resolved by automata only (where pores and sliding are);
* overlap Ω_b = ([Z_lo − δ, Z_hi + δ] ∩ B) \\ Z, δ = ``overlap_rows`` · d: both models;
* continuum B \\ (Z ∪ Ω_b): elements only.

The lattice fills Z ∪ Ω_b so that the automata's own volumes tile it: centres from the box
corners moved inwards by d/2 (the engine's ``fill`` puts centres on its region's faces).
With ``overlap_rows`` whole rows and a simple-cubic packing the zone's faces fall between
two rows of centres. The mesh is the body with Z as a hole and Ω_b as its own volume
(``meshes.builders.box_with_cavity``), elements of size ``h_overlap`` in the shell graded
to ``h`` in the continuum.

Mirror planes (``mirror``): a lower body face on a symmetry plane of the problem (the Lamb
problem's quarter cube) instead carries the first row of centres on the plane itself, as a
mirror plane of the lattice through a site must; the zone touches that face, and the plane
automata share their volume with their mirror images (hybrid.coupling.mirror: held normal
velocity, weight ½ per plane).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid.coupling.weights import BoxRamp
from mca.errors import InputError


def _box(value, key):
    try:
        lo, hi = (np.asarray(v, float) for v in value)
    except (TypeError, ValueError):
        raise InputError(f"{key}: expected two corners (lo, hi) of 3 numbers each") from None
    if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(np.r_[lo, hi])):
        raise InputError(f"{key}: expected two corners (lo, hi) of 3 finite numbers each")
    if not np.all(hi > lo):
        raise InputError(f"{key}: upper corner {hi.tolist()} must exceed lower {lo.tolist()}")
    return lo, hi


@dataclass(frozen=True)
class Layout:
    """Where the automata, the overlap and the elements are.

    Args:
        body: (lo, hi) of the sample (m).
        zone: (lo, hi) of the discrete zone (m), inside the body (faces may touch).
        d: automaton size (m).
        overlap_rows: overlap thickness in automaton sizes, δ = rows · d (≥ 2).
        h: element size in the continuum far from the overlap (m).
        h_overlap: element size in the overlap shell (m), ≤ δ (default: d, the only choice
            that keeps waves down to 4 d from reflecting off the mesh, design/coupling.md).
        grading: distance over which the size grows from h_overlap to h (m, default 2δ).
        mirror: axes (0, 1, 2) whose lower body face is a symmetry plane through the first
            row of centres (the zone must touch it); default none.
        layers: heights z (m) of material interfaces in the continuum (e.g. a coating's
            bottom on its substrate): the mesh is cut there so no cell straddles one; they
            must lie below the zone and its overlap (the automata are of one material).
    """

    body: tuple
    zone: tuple
    d: float
    overlap_rows: int
    h: float
    h_overlap: float | None = None
    grading: float | None = None
    mirror: tuple = ()
    layers: tuple = ()

    def __post_init__(self):
        b_lo, b_hi = _box(self.body, "body")
        z_lo, z_hi = _box(self.zone, "zone")
        tol = 1e-9 * float(np.max(b_hi - b_lo))
        if np.any(z_lo < b_lo - tol) or np.any(z_hi > b_hi + tol):
            raise InputError(f"zone: {np.r_[z_lo, z_hi].tolist()} must lie inside the body "
                             f"{np.r_[b_lo, b_hi].tolist()}")
        if not self.d > 0:
            raise InputError(f"d: automaton size must be > 0 m, got {self.d!r}")
        if int(self.overlap_rows) != self.overlap_rows or self.overlap_rows < 2:
            raise InputError(f"overlap_rows: the overlap needs at least 2 whole automaton rows, "
                             f"got {self.overlap_rows!r}")
        if not self.h > 0:
            raise InputError(f"h: element size must be > 0 m, got {self.h!r}")
        if self.h_overlap is not None and not self.h_overlap > 0:
            raise InputError(f"h_overlap: element size must be > 0 m, got {self.h_overlap!r}")
        if self.element_size > self.delta * (1 + 1e-9):
            raise InputError(f"h_overlap: elements of {self.element_size:g} m do not fit the "
                             f"overlap of {self.delta:g} m ({self.overlap_rows} rows of d = "
                             f"{self.d:g} m): the overlap must be at least one element thick")
        if self.h < self.element_size:
            raise InputError(f"h: the far-field size {self.h:g} m is finer than the overlap's "
                             f"{self.element_size:g} m")
        extent = self.shell_box[1] - self.shell_box[0]
        if np.any(extent < 3 * self.d - tol):
            raise InputError(f"d: the discrete region {extent.tolist()} m holds fewer than 3 "
                             f"automata of d = {self.d:g} m across")
        for ax in self.mirror:
            if ax not in (0, 1, 2) or list(self.mirror).count(ax) > 1:
                raise InputError(f"mirror: expected distinct axes among 0, 1, 2, got {self.mirror!r}")
            if abs(z_lo[ax] - b_lo[ax]) > tol:
                raise InputError(f"mirror: the zone must touch the symmetry plane "
                                 f"{'xyz'[ax]} = {b_lo[ax]:g} m (its lower face is at {z_lo[ax]:g} m)")
        for z in self.layers:
            if not b_lo[2] + tol < float(z) < self.shell_box[0][2] - tol:
                raise InputError(f"layers: a material interface at z = {float(z):g} m must lie "
                                 f"inside the body and below the overlap (z from {b_lo[2]:g} to "
                                 f"{self.shell_box[0][2]:g} m): the automata are of one material")
        if np.all(np.abs(self.shell_box[0] - b_lo) < tol) and np.all(np.abs(self.shell_box[1] - b_hi) < tol):
            raise InputError("zone: the zone and its overlap fill the whole body; no continuum left")

    @property
    def delta(self) -> float:
        """Overlap thickness δ (m)."""
        return float(self.overlap_rows) * float(self.d)

    @property
    def element_size(self) -> float:
        """Element size in the overlap (m)."""
        return float(self.d if self.h_overlap is None else self.h_overlap)

    @property
    def shell_box(self):
        """(lo, hi) of zone ∪ overlap: the zone grown by δ, clipped to the body (m)."""
        b_lo, b_hi = _box(self.body, "body")
        z_lo, z_hi = _box(self.zone, "zone")
        return np.maximum(b_lo, z_lo - self.delta), np.minimum(b_hi, z_hi + self.delta)

    @property
    def lattice_box(self):
        """(lo, hi) of the automata's centres: the shell box moved in by d/2 (m), except on
        a mirror plane, which carries the first row of centres."""
        lo, hi = self.shell_box
        lo = lo + 0.5 * self.d
        for ax in self.mirror:
            lo[ax] -= 0.5 * self.d
        return lo, hi - 0.5 * self.d

    def ramp(self, kind: str = "linear") -> BoxRamp:
        """The weight α(x) of this layout: 1 in the zone, 0 on the shell's outer faces; 1
        beyond a zone face that lies on the body's surface (outside the body: no overlap)."""
        b_lo, b_hi = _box(self.body, "body")
        z_lo, z_hi = _box(self.zone, "zone")
        tol = 1e-9 * float(np.max(b_hi - b_lo))
        return BoxRamp(tuple(z_lo), tuple(z_hi), self.delta, kind,
                       open_lo=tuple(bool(v) for v in np.abs(z_lo - b_lo) < tol),
                       open_hi=tuple(bool(v) for v in np.abs(z_hi - b_hi) < tol))

    def mesh_parameters(self) -> dict:
        """Arguments of ``fem.mesh_io.build_mesh("box-with-cavity", ...)``."""
        b_lo, b_hi = _box(self.body, "body")
        z_lo, z_hi = _box(self.zone, "zone")
        grading = 2.0 * self.delta if self.grading is None else float(self.grading)
        out = dict(size=tuple((b_hi - b_lo).tolist()), h=float(self.h),
                   cavity=(tuple(z_lo.tolist()), tuple(z_hi.tolist())), shell=self.delta,
                   h_fine=self.element_size, grading=grading, origin=tuple(b_lo.tolist()))
        if self.layers:
            out["layers"] = tuple(float(z) for z in self.layers)
        return out

    def volume_ratio(self) -> float:
        """Volume of the body over that of the discrete region (zone ∪ overlap)."""
        b_lo, b_hi = _box(self.body, "body")
        lo, hi = self.shell_box
        return float(np.prod(b_hi - b_lo) / np.prod(hi - lo))
