"""PNG figures of the Lamb study (matplotlib, Agg canvas; no pyplot state; never overwritten):
the velocity magnitude of the automata in the plane Y = 0 (the seed's fig. 3.8) and the
vertical surface displacement against the closed form."""
from __future__ import annotations

from pathlib import Path

import numpy as np

MM = 1e3    # drawn length unit per metre
US = 1e6    # drawn time unit per second


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def snapshot_png(path, study, result) -> Path:
    """|v| (m/s) of the automata on Y = 0 at the snapshot time, x right and z up (mm) (the
    continuum's nodes instead where the model has them: fem, hybrid beyond the overlap's
    middle)."""
    from hybrid.results.folder import atomic_write
    rec = study.record
    x, z, speed = rec.snapshot_xyz[:, 0] * MM, rec.snapshot_xyz[:, 2] * MM, rec.snapshot_speed
    fig = _figure(6.4, 5.6)
    ax = fig.add_subplot(111)
    from matplotlib.colors import PowerNorm
    # √ scale: the body-wave fronts stay visible beside the much stronger surface wave
    art = ax.tripcolor(x, z, speed, shading="gouraud", cmap="viridis",
                       norm=PowerNorm(0.5, vmin=0.0, vmax=float(speed.max()) or 1.0))
    fig.colorbar(art, ax=ax, label="|v| (m/s)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_title(f"{result['packing']} rotation {result['rotation']}: |v| on Y = 0 at "
                 f"t = {rec.snapshot_time * US:.1f} µs")
    return atomic_write(Path(path), lambda tmp: fig.savefig(tmp))


def surface_png(path, study, result) -> Path:
    """Vertical displacement along the load (m) at the surface probes: automata and the
    closed form, the end of the clean record marked."""
    from hybrid.results.folder import atomic_write
    rec = study.record
    probes = [p for p in study.model.probes if p.kind == "surface"]
    fig = _figure(7.0, 2.6 * len(probes))
    for k, p in enumerate(probes):
        ax = fig.add_subplot(len(probes), 1, k + 1)
        label = {"fem": "P1 continuum", "hybrid": f"hybrid ({result.get('probe_sources', {}).get(p.name, 'automaton')})"}
        ax.plot(rec.t * US, -study.component(p, (0, 0, 1)),
                label=label.get(result["model"], "automata"))
        ax.plot(rec.t * US, study.closed[p.name], "--", label="closed form (Kausel 2013)")
        ax.axvline(study.clean[p.name] * US, color="grey", lw=0.8, label="first reflection")
        ax.set_ylabel("u along load (m)")
        ax.set_title(f"{p.name}: r = {p.r * MM:.1f} mm", fontsize=9)
        ax.legend(fontsize=7)
    ax.set_xlabel("t (µs)")
    fig.tight_layout()
    return atomic_write(Path(path), lambda tmp: fig.savefig(tmp))
