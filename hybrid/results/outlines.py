"""Outlines of :mod:`mca.shapes` in a plane, as closed polygons in metres (for the plots).

A plane is ``"xz"`` (a side section, normal y) or ``"xy"`` (a top view, normal z); a
polygon is an (m, 2) array of the plane's two coordinates (m). With an ``offset`` (m) the
outline is the shape's section by the plane at that normal coordinate, without, its
projection along the normal. Exact (to the vertex count of a circle) for Box, Sphere,
axis-aligned Cone and Cylinder, Union and Periodic; Periodic copies are clipped to the
bounds of ``within`` (exact when ``within`` is a Box). Any other shape (Difference,
Intersection, an oblique cone) is outlined by contouring its inside-test on a grid of
``GRID`` points per side.
"""
from __future__ import annotations

from itertools import product

import numpy as np

from mca.errors import InputError
from mca.shapes import Box, Cone, Periodic, Sphere, Union

PLANES = {"xz": ((0, 2), 1), "xy": ((0, 1), 2)}   # plane -> (its two axes, its normal)
CIRCLE_VERTICES = 96
PROFILE_SAMPLES = 33      # points along a cone's side
GRID = 160                # grid points per side for the sampled outline
MAX_COPIES = 10_000       # Periodic copies drawn at most


def outlines(shape, plane: str, offset: float | None = None) -> list[np.ndarray]:
    """Closed polygons (m, 2) (m) outlining ``shape`` in ``plane`` (see the module)."""
    if plane not in PLANES:
        raise InputError(f"plane: expected one of {sorted(PLANES)}, got {plane!r}")
    axes, normal = PLANES[plane]
    return _outlines(shape, axes, normal, None if offset is None else float(offset))


def _outlines(shape, axes, normal, offset) -> list[np.ndarray]:
    if isinstance(shape, Union):
        return [p for s in shape.shapes for p in _outlines(s, axes, normal, offset)]
    if isinstance(shape, Periodic):
        return _periodic(shape, axes, normal, offset)
    if isinstance(shape, Box):
        return _box(np.asarray(shape.lo), np.asarray(shape.hi), axes, normal, offset)
    if isinstance(shape, Sphere):
        c = np.asarray(shape.center)
        dist = 0.0 if offset is None else offset - c[normal]
        if abs(dist) > shape.radius:
            return []
        return [_circle(c[list(axes)], np.sqrt(shape.radius ** 2 - dist ** 2))]
    if isinstance(shape, Cone) and _aligned_axis(shape.axis) is not None:
        return _cone(shape, axes, normal, offset)
    return _sampled(shape, axes, normal, offset)


def _box(lo, hi, axes, normal, offset) -> list[np.ndarray]:
    if offset is not None and not lo[normal] <= offset <= hi[normal]:
        return []
    (a0, b0), (a1, b1) = lo[list(axes)], hi[list(axes)]
    return [np.array([[a0, b0], [a1, b0], [a1, b1], [a0, b1]])]


def _circle(center, radius) -> np.ndarray:
    phi = np.linspace(0.0, 2.0 * np.pi, CIRCLE_VERTICES, endpoint=False)
    return center + radius * np.column_stack([np.cos(phi), np.sin(phi)])


def _aligned_axis(axis) -> int | None:
    hits = np.flatnonzero(np.isclose(np.abs(axis), 1.0, rtol=0.0, atol=1e-12))
    return int(hits[0]) if len(hits) else None


def _cone(cone, axes, normal, offset) -> list[np.ndarray]:
    """Cone along a coordinate axis: a disk if the axis is the normal, else its profile."""
    k = _aligned_axis(cone.axis)
    sign = float(np.sign(cone.axis[k]))
    base = np.asarray(cone.base_center)
    r0, r1, h = cone.base_radius, cone.tip_radius, cone.height
    if k == normal:
        if offset is None:
            return [_circle(base[list(axes)], max(r0, r1))]
        t = (offset - base[normal]) * sign
        r = r0 + (r1 - r0) * t / h
        return [_circle(base[list(axes)], r)] if 0.0 <= t <= h and r > 0.0 else []
    dist = 0.0 if offset is None else abs(offset - base[normal])
    t_range = _where_radius_exceeds(r0, r1, h, dist)
    if t_range is None:
        return []
    t = np.linspace(*t_range, PROFILE_SAMPLES)
    half = np.sqrt(np.clip((r0 + (r1 - r0) * t / h) ** 2 - dist ** 2, 0.0, None))
    along, across = axes.index(k), 1 - axes.index(k)
    side = np.empty((2 * len(t), 2))
    side[:, along] = base[k] + sign * np.concatenate([t, t[::-1]])
    side[:, across] = base[axes[across]] + np.concatenate([half, -half[::-1]])
    return [side]


def _where_radius_exceeds(r0, r1, h, dist):
    """The heights t ∈ [0, h] where R(t) = r0 + (r1 − r0) t/h ≥ dist, or None."""
    if r0 == r1:
        return (0.0, h) if r0 >= dist else None
    t_star = (dist - r0) * h / (r1 - r0)
    lo, hi = (max(0.0, t_star), h) if r1 > r0 else (0.0, min(h, t_star))
    return (lo, hi) if hi > lo else None


def _periodic(shape, axes, normal, offset) -> list[np.ndarray]:
    period = np.asarray(shape.period)
    lo, hi = shape.shape.bounds()
    within = None if shape.within is None else shape.within.bounds()
    if within is not None and offset is not None and not within[0][normal] <= offset <= within[1][normal]:
        return []
    if shape.count is not None:
        ranges = [range(c) for c in shape.count]
    else:   # copies whose bounds meet within's
        ranges = [range(int(np.ceil((wl - h) / p)), int(np.floor((wh - l) / p)) + 1) if p > 0
                  else range(1) for p, l, h, wl, wh in zip(period, lo, hi, *within)]
    if np.prod([len(r) for r in ranges]) > MAX_COPIES:
        raise InputError(f"Periodic: more than {MAX_COPIES} copies to draw")
    polygons = []
    for k in product(*ranges):
        shift = np.asarray(k) * period
        if within is not None and (np.any(lo + shift > within[1]) or np.any(hi + shift < within[0])):
            continue
        copy_offset = None if offset is None else offset - shift[normal]
        for poly in _outlines(shape.shape, axes, normal, copy_offset):
            poly = poly + shift[list(axes)]
            if within is not None:
                poly = _clip(poly, within[0][list(axes)], within[1][list(axes)])
            if poly is not None:
                polygons.append(poly)
    return polygons


def _clip(poly, lo, hi) -> np.ndarray | None:
    """Sutherland–Hodgman: ``poly`` (m, 2) cut to the rectangle lo ≤ p ≤ hi, or None."""
    pts = list(poly)
    for dim, bound, sign in ((0, lo[0], 1), (0, hi[0], -1), (1, lo[1], 1), (1, hi[1], -1)):
        out = []
        for p, q in zip(pts[-1:] + pts[:-1], pts):
            p_in, q_in = sign * (p[dim] - bound) >= 0, sign * (q[dim] - bound) >= 0
            if p_in != q_in:
                out.append(p + (bound - p[dim]) / (q[dim] - p[dim]) * (q - p))
            if q_in:
                out.append(q)
        pts = out
        if len(pts) < 3:
            return None
    return np.array(pts)


def _sampled(shape, axes, normal, offset) -> list[np.ndarray]:
    """Contours of the inside-test on a grid over the shape's bounds (any shape)."""
    import contourpy

    lo, hi = shape.bounds()
    if offset is not None and not lo[normal] <= offset <= hi[normal]:
        return []
    grids = []
    for a in axes:   # one empty cell beyond each side, so that every contour closes
        step = (hi[a] - lo[a]) / (GRID - 1)
        grids.append(np.linspace(lo[a] - step, hi[a] + step, GRID + 2))
    depth = [offset] if offset is not None else np.linspace(lo[normal], hi[normal], GRID // 3)
    mesh = np.meshgrid(grids[0], grids[1], depth, indexing="ij")
    pts = np.empty(mesh[0].shape + (3,))
    for a, coords in zip((*axes, normal), mesh):
        pts[..., a] = coords
    inside = shape.contains(pts.reshape(-1, 3)).reshape(pts.shape[:3]).any(axis=2)
    inside[[0, -1], :] = False
    inside[:, [0, -1]] = False
    gen = contourpy.contour_generator(grids[0], grids[1], inside.T.astype(np.float64))
    return [line for line in gen.lines(0.5) if len(line) >= 3]
