"""PNG plots of a run (matplotlib, Agg canvas; no pyplot state): the sample and series.

Lengths are given in metres and drawn in nm; times in seconds and drawn scaled (ns by
default). Every plot refuses to overwrite and is written atomically (hybrid.results.folder).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mca.errors import InputError
from mca.shapes import Shape
from hybrid.results.folder import atomic_write
from hybrid.results.outlines import outlines

NM = 1e9                  # drawn length unit per metre
WIDTH_IN = 9.0            # figure width (inch)
AXES_WIDTH = 0.88         # fraction of the width the panels take
TRACK_COLOR = "red"


@dataclass(frozen=True)
class Panel:
    """Where a panel landed in the PNG: ``box_px = (left, top, right, bottom)`` pixel
    coordinates (column, row; row 0 at the top) and its data limits ``xlim_m, ylim_m`` (m)."""

    box_px: tuple
    xlim_m: tuple
    ylim_m: tuple

    def to_pixels(self, xy) -> np.ndarray:
        """(m, 2) plane coordinates (m) -> (m, 2) PNG (column, row) (pixels)."""
        xy = np.atleast_2d(xy)
        left, top, right, bottom = self.box_px
        u = (xy[:, 0] - self.xlim_m[0]) / (self.xlim_m[1] - self.xlim_m[0])
        v = (xy[:, 1] - self.ylim_m[0]) / (self.ylim_m[1] - self.ylim_m[0])
        return np.column_stack([left + u * (right - left), bottom - v * (bottom - top)])


@dataclass(frozen=True)
class SampleFigure:
    """What :func:`plot_sample` drew: the pore outlines (lists of (m, 2) polygons, m) of
    the side section (x, z) and the top view (x, y), the section plane ``section_y_m`` and
    its half thickness ``slab_m`` (m), and the two panels' pixel geometry."""

    path: Path
    side: list
    top: list
    section_y_m: float
    slab_m: float
    panels: dict


def _spacing(positions) -> float:
    """Mean automaton spacing estimate (m): (volume of the bounding box / n)^(1/k) over the
    k axes of non-zero extent (at least the spacing of lattice planes along any axis)."""
    extent = np.ptp(positions, axis=0)
    extent = extent[extent > 0.0]
    return float((np.prod(extent) / len(positions)) ** (1.0 / len(extent))) if len(extent) else 1.0


def _check_sample(positions, body_id, body_names, pores, track):
    pts = np.asarray(positions, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise InputError(f"positions: expected a finite (n, 3) array, got shape {pts.shape}")
    ids = np.asarray(body_id)
    if ids.shape != (len(pts),) or not np.issubdtype(ids.dtype, np.integer) \
            or ids.min() < 0 or ids.max() >= len(body_names):
        raise InputError(f"body_id: expected ({len(pts)},) integers in [0, {len(body_names)})")
    pores = [] if pores is None else list(pores)
    if not all(isinstance(p, Shape) for p in pores):
        raise InputError("pores: expected a list of mca.shapes shapes")
    if track is not None:
        track = np.asarray(track, dtype=np.float64)
        if track.shape != (2, 3):
            raise InputError(f"track: expected ((x0, y0, z0), (x1, y1, z1)) in m, got {track.shape}")
    return pts, ids, pores, track


def _limits(lo, hi, pad):
    span = max(hi - lo, pad)
    return lo - 0.03 * span - pad / 2, hi + 0.03 * span + pad / 2


def plot_sample(path, positions, body_id, body_names, pores=None, track=None, *,
                section_y=None, slab=None, dpi: int = 100) -> SampleFigure:
    """Draw the sample as two panels and save the PNG ``path``; return what was drawn.

    Top panel: the side section (x–z) of the automata with |y − section_y| ≤ ``slab``
    (m; default the spacing estimate, i.e. about one lattice layer each side), coloured by
    body, with the pores' sections. Bottom panel: the top view (x–y) of all automata (the
    highest drawn last) with the pores' projections. The ``track`` ((x0, y0, z0),
    (x1, y1, z1)) (m) is an arrow in both.

    Args:
        positions: (n, 3) automaton centres (m). body_id: (n,) ints indexing ``body_names``.
        pores: list of mca.shapes (Box, Sphere, Cylinder, Periodic, Union, …) or None.
        section_y: y of the side section (m); default the middle of the automata's y range.
    """
    pts, ids, pores, track = _check_sample(positions, body_id, body_names, pores, track)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    spacing = _spacing(pts)
    y_sec = 0.5 * (lo[1] + hi[1]) if section_y is None else float(section_y)
    slab = spacing if slab is None else float(slab)
    side = [p for s in pores for p in outlines(s, "xz", y_sec)]
    top = [p for s in pores for p in outlines(s, "xy")]
    if track is not None:   # the drawing also holds the track (it may run above the sample)
        lo, hi = np.minimum(lo, track.min(axis=0)), np.maximum(hi, track.max(axis=0))
    lims = [_limits(lo[a], hi[a], spacing) for a in range(3)]

    fig, (ax_side, ax_top) = _sample_axes(lims, dpi)
    size = (0.9 * spacing * _points_per_metre(lims)) ** 2
    colors = [_body_color(k) for k in range(len(body_names))]
    in_slab = np.abs(pts[:, 1] - y_sec) <= slab
    order = np.argsort(pts[:, 2], kind="stable")
    for ax, sel, (a, b), polys in ((ax_side, np.flatnonzero(in_slab), (0, 2), side),
                                   (ax_top, order, (0, 1), top)):
        ax.scatter(pts[sel, a] * NM, pts[sel, b] * NM, s=size, c=[colors[i] for i in ids[sel]],
                   marker="o", linewidths=0, zorder=1)
        _draw_outlines(ax, polys)
        if track is not None:
            ax.annotate("", xy=track[1, [a, b]] * NM, xytext=track[0, [a, b]] * NM, zorder=4,
                        arrowprops=dict(arrowstyle="-|>", color=TRACK_COLOR, lw=2))
        ax.set_xlim(*(np.array(lims[a]) * NM))
        ax.set_ylim(*(np.array(lims[b]) * NM))
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (nm)")
        ax.set_ylabel(f"{'xyz'[b]} (nm)")
    ax_side.set_title(f"side section at y = {y_sec * NM:.1f} nm (± {slab * NM:.1f} nm)")
    ax_top.set_title("top view (x–y), pores projected")
    _legend(fig, body_names, colors, bool(pores), track is not None)
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi))
    panels = {"side": _panel(fig, ax_side, lims[0], lims[2]),
              "top": _panel(fig, ax_top, lims[0], lims[1])}
    return SampleFigure(Path(path), side, top, y_sec, slab, panels)


def _new_figure(height_in: float, dpi: int = 100):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(WIDTH_IN, height_in), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _sample_axes(lims, dpi: int):
    """Figure and the side/top axes, sized so that both panels keep x, y, z to one scale."""
    spans = [lim[1] - lim[0] for lim in lims]
    width = AXES_WIDTH * WIDTH_IN
    panels = [width * spans[2] / spans[0], width * spans[1] / spans[0]]   # inch
    top, bottom, gap = 0.9, 0.55, 0.8                                     # margins (inch)
    height = float(np.clip(sum(panels) + top + bottom + gap, 3.0, 14.0))
    fig = _new_figure(height, dpi)
    grid = fig.add_gridspec(2, 1, height_ratios=panels, left=0.09, right=0.09 + AXES_WIDTH,
                            bottom=bottom / height, top=1.0 - top / height,
                            hspace=gap / (0.5 * sum(panels)))
    return fig, (fig.add_subplot(grid[0]), fig.add_subplot(grid[1]))


def _points_per_metre(lims) -> float:
    """Drawing scale (pt/m) of the x axis, for marker sizes near the automaton size."""
    return AXES_WIDTH * WIDTH_IN * 72.0 / (lims[0][1] - lims[0][0])


def _body_color(k: int):
    from matplotlib import colormaps

    return colormaps["tab10"](k % 10)


def _draw_outlines(ax, polygons) -> None:
    from matplotlib.patches import Polygon

    for poly in polygons:
        ax.add_patch(Polygon(poly * NM, closed=True, fill=False, edgecolor="black", lw=1.0,
                             zorder=3))


def _legend(fig, body_names, colors, pores: bool, track: bool) -> None:
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], ls="", marker="o", color=c, label=name)
               for name, c in zip(body_names, colors)]
    if pores:
        handles.append(Line2D([], [], color="black", lw=1.0, label="pores"))
    if track:
        handles.append(Line2D([], [], color=TRACK_COLOR, lw=2, label="track"))
    fig.legend(handles=handles, loc="upper center", ncol=min(len(handles), 6), frameon=False)


def _panel(fig, ax, xlim, ylim) -> Panel:
    box = ax.get_window_extent(fig.canvas.get_renderer())
    height = fig.bbox.height
    return Panel((box.x0, height - box.y1, box.x1, height - box.y0), tuple(xlim), tuple(ylim))


def plot_series(path, t, columns: dict, ylabel: str, xlabel: str = "t (ns)", *,
                x_scale: float = 1e9, marks: dict | None = None, logy: bool = False,
                dpi: int = 100) -> Path:
    """Plot ``columns`` (``{label: (m,) array}``) against ``t (m,)`` and save the PNG ``path``.

    ``t`` is in SI (s, or Hz for a spectrum) and drawn as ``t * x_scale`` (default ns; a
    spectrum in GHz: ``xlabel="f (GHz)", x_scale=1e-9``). ``ylabel`` names the quantity and
    its unit. ``marks`` ``{label: x}`` (same unit as ``t``) are drawn as labelled vertical
    lines (expected spectral lines V/d, V/P, …). ``logy`` draws y on a log scale.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or not columns:
        raise InputError(f"{path}: expected t (m,) and at least one column")
    for label, y in columns.items():
        if np.shape(y) != t.shape:
            raise InputError(f"{path}: column {label!r} has shape {np.shape(y)}, t {t.shape}")
    fig = _new_figure(4.5, dpi)
    ax = fig.add_subplot(1, 1, 1)
    for label, y in columns.items():
        ax.plot(t * x_scale, np.asarray(y, dtype=np.float64), lw=1.0, label=str(label))
    for k, (label, x) in enumerate((marks or {}).items()):
        ax.axvline(float(x) * x_scale, color=_body_color(k + len(columns)), ls=":", lw=1.2,
                   label=str(label))
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi))
