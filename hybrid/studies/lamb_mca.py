"""Lamb's problem on automata: a quarter cube with two symmetry planes, a point pulse at the
corner of its top face, probes on the surface and in depth (seed §3.2, mca-model §8).

Geometry (automaton centres, m). The source automaton sits at the origin; the top layer at
z = 0, the body below it (z ≤ 0). The symmetry planes X = 0 and Y = 0 pass through the
centres of the first layers (for SC and FCC they are mirror planes of the lattice through a
site; for HCP the plane Y = 0 is not, so its quarter is an approximation). The other faces
are free: their outer layer lies half an automaton inside the quarter cube's edge ``size``,
so that centres fill [0, size − d/2] along x and y and [−(size − d/2), 0] along z.

Symmetry planes. The mirror image of the quarter across X = 0 moves with u_x → −u_x and
ω → (ω_x, −ω_y, −ω_z), so on the plane u_x = 0 and ω_y = ω_z = 0 (prescribed, zero); the
same with the axes exchanged on Y = 0. An automaton on a plane is shared with its image:
with ``symmetry_weights`` the quarter integrates the energy of a quarter of the full body,
H = Σ w_a (½ m v² + ½ J ω²) + Σ w_ab P_ab + Σ w_a Φ_a, with w_a = ½ per plane the
automaton lies on (¼ on the axis X = Y = 0) and w_ab = ½ per plane both ends of a bond lie
on (System.set_weights): the plane automata then receive their in-plane forces with the
mass the full body gives them. What the weights cannot restore: the mean strain of a plane
automaton counts its directions across the plane with the free-surface strain (mca-model
§5) instead of its mirror neighbour's. Without the weights the plane layers carry twice
their mass against the forces they feel (the axis four times): rollers on the first
layers, the seed's "symmetry conditions".

Load. A vertical force −F(t) ẑ/4 on the source automaton (a quarter of the full body's
point force F, which the symmetry shares among four quarters), F the sine dome
F₀ sin(π t/T) on [0, T]; the step from t_n to t_{n+1} kicks with F(t_n).

Probes (nearest automata to the targets, their actual positions reported): surface probes
on the diagonal x = y (away from both planes) at distances ``surface_fractions``·size, and
depth probes on the ray (1, 1, −3) (25.2° from the vertical, in the same diagonal plane) at
distances ``depth_fractions``·size. Each probe records its displacement u = x − x_ref (m)
at every step.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from mca.errors import InputError

#: default probe distances as fractions of the quarter cube's edge (see lamb.clean_time)
SURFACE_FRACTIONS = (0.25, 0.5)
DEPTH_FRACTIONS = (0.35, 0.6, 0.95)
#: probe rays from the source: the surface diagonal (away from both symmetry planes) and a
#: ray 25.2° from the vertical in the same diagonal plane, below the critical angle
#: asin(v_S/v_P) = 32.4° of steel (no S-P head wave ahead of the S front there)
SURFACE_RAY = (1.0, 1.0, 0.0)
DEPTH_RAY = (1.0, 1.0, -3.0)
PLANE_TOL = 1e-6                # of d: a centre on a symmetry plane


@dataclass(eq=False)
class Probe:
    """One probe automaton: ``kind`` 'surface' or 'depth', its index, its reference position
    (3,) (m), distance ``r`` (m) from the source centre and polar angle ``theta`` (rad) from
    the downward vertical."""

    name: str
    kind: str
    index: int
    position: np.ndarray
    r: float
    theta: float


@dataclass
class QuarterCube:
    """The built model: ``system`` (mca.system.System), ``source`` index, ``probes``,
    the plane sets ``x_plane``/``y_plane`` (indices), and the set-up figures."""

    system: object
    source: int
    probes: list
    x_plane: np.ndarray
    y_plane: np.ndarray
    size: float
    d: float
    packing: str
    rotation: str
    weighted: bool
    build_s: float
    extra: dict = field(default_factory=dict)


def build_quarter(material, packing: str = "sc", rotation: str = "explicit",
                  size: float = 0.25, d: float = 2.5e-3, symmetry_weights: bool = True,
                  surface_fractions=SURFACE_FRACTIONS, depth_fractions=DEPTH_FRACTIONS,
                  parallel=None) -> QuarterCube:
    """Build the quarter cube of edge ``size`` (m) filled with ``packing`` automata of size
    ``d`` (m), its symmetry planes, the source and the probes (module docstring)."""
    from mca.packings import get_packing
    from mca.shapes import Box
    from mca.system import Body, System
    from mca.limits import system_memory
    t0 = time.perf_counter()
    pk = get_packing(packing)
    if pk.dim != 3:
        raise InputError(f"--packing: the Lamb problem needs a 3D packing (sc, fcc, hcp), got {packing!r}")
    if rotation not in ("explicit", "averaged", "none"):
        raise InputError(f"--rotation: explicit, averaged or none, got {rotation!r}")
    if not (d > 0 and size > 0):
        raise InputError(f"--size/--d: must be > 0 m, got size {size}, d {d}")
    layers = (size - 0.5 * d) / d
    if layers < 8:
        raise InputError(f"--size: the quarter cube needs at least 8.5 automata per edge "
                         f"(size/d = {size / d:.3g})")
    edge = size - 0.5 * d
    eps = PLANE_TOL * d
    region = Box((-eps, -eps, -edge - eps), (edge + eps, edge + eps, eps))
    body = Body("half-space", region, material, pk.name, d, origin=(0.0, 0.0, 0.0))
    if parallel is None:
        parallel = system_memory([body])["automata"] >= 20000
    system = System([body], rotation=rotation, parallel=bool(parallel))
    pos = system.positions
    x_plane = np.flatnonzero(np.abs(pos[:, 0]) <= eps)
    y_plane = np.flatnonzero(np.abs(pos[:, 1]) <= eps)
    source = int(np.argmin(np.linalg.norm(pos, axis=1)))
    if np.linalg.norm(pos[source]) > eps:
        raise InputError(f"--packing: no automaton of {pk.name} at the origin")
    _symmetry_planes(system, x_plane, y_plane, rotation)
    if symmetry_weights:
        _symmetry_weights(system, x_plane, y_plane)
    system.declare_loads(external_force=True)
    probes = _probes(pos, size, d, surface_fractions, depth_fractions)
    return QuarterCube(system=system, source=source, probes=probes, x_plane=x_plane,
                       y_plane=y_plane, size=float(size), d=float(d), packing=pk.name,
                       rotation=rotation, weighted=bool(symmetry_weights),
                       build_s=time.perf_counter() - t0,
                       extra={"parallel": bool(parallel)})


def _symmetry_planes(system, x_plane, y_plane, rotation) -> None:
    """u_x = 0 (and ω_y = ω_z = 0) on X = 0; u_y = 0 (and ω_x = ω_z = 0) on Y = 0
    (hybrid.coupling.mirror.hold_planes, shared with the hybrid variant)."""
    from hybrid.coupling.mirror import hold_planes
    hold_planes(system, [(0, x_plane), (1, y_plane)], rotation)


def _symmetry_weights(system, x_plane, y_plane) -> None:
    """w_a = ½ per symmetry plane through automaton a, w_ab = ½ per plane holding both ends
    of bond ab (the fraction of its mirror orbit the quarter holds; hybrid.coupling.mirror)."""
    from hybrid.coupling.mirror import plane_weights
    w_a, w_ab = plane_weights(system.n, [(0, x_plane), (1, y_plane)], system.pair_i,
                              system.pair_j)
    system.set_weights(w_a, w_ab, many_body_weight=w_a)


def _probes(pos, size, d, surface_fractions, depth_fractions) -> list:
    """Probe automata on the surface diagonal and on the depth ray: the lattice sites on the
    ray nearest to the target distances (SC and FCC have sites on both rays; HCP has none off
    the origin, its probes are the automata nearest to the targets)."""
    out = []
    for kind, direction, fractions in (("surface", SURFACE_RAY, surface_fractions),
                                       ("depth", DEPTH_RAY, depth_fractions)):
        e = np.asarray(direction, float) / np.linalg.norm(direction)
        along = pos @ e
        off = np.linalg.norm(pos - along[:, None] * e, axis=1)
        on_ray = np.flatnonzero((off <= 1e-6 * d) & (along > 0))
        for f in fractions:
            target = f * size * e
            if len(on_ray):
                k = int(on_ray[np.argmin(np.abs(along[on_ray] - f * size))])
            else:
                k = int(np.argmin(np.linalg.norm(pos - target, axis=1)))
            p = pos[k].copy()
            r = float(np.linalg.norm(p))
            out.append(Probe(name=f"{kind}_{f:g}", kind=kind, index=k, position=p, r=r,
                             theta=float(np.arccos(np.clip(-p[2] / r, -1.0, 1.0)))))
    names = [p.index for p in out]
    if len(set(names)) != len(names):
        raise InputError("probes: two probe targets fall on one automaton: make d smaller")
    return out


@dataclass
class Record:
    """Probe displacements ``u`` (steps+1, probes, 3) (m) at times ``t`` (s), the velocity
    snapshot (automata of the plane Y = 0: positions (k, 3) m, |v| (k,) m/s) and timings."""

    t: np.ndarray
    u: np.ndarray
    snapshot_time: float | None
    snapshot_xyz: np.ndarray | None
    snapshot_speed: np.ndarray | None
    steps: int
    dt: float
    run_s: float


def run_pulse(model: QuarterCube, amplitude: float, duration: float, t_end: float,
              snapshot_time: float | None = None, dt_factor: float = 0.5) -> Record:
    """Apply the quarter of the sine-dome force (``amplitude`` N of the full body over
    ``duration`` s) and run to ``t_end`` (s), recording the probes every step; a snapshot of
    the velocity magnitude of the automata on Y = 0 is taken at the first step at or after
    ``snapshot_time``."""
    from hybrid.studies.lamb_analytic import sine_dome
    if not (0 < dt_factor <= 1):
        raise InputError(f"--dt-factor: must be in (0, 1], got {dt_factor}")
    system = model.system
    system.set_dt(dt_factor * system.stable_dt())
    dt = system.dt
    steps = int(np.ceil(t_end / dt))
    idx = np.array([p.index for p in model.probes], np.int64)
    ref = system.reference_positions[idx].copy()
    u = np.zeros((steps + 1, len(idx), 3))
    t = np.arange(steps + 1) * dt
    force = np.zeros(3)
    snap = (None, None, None)
    t0 = time.perf_counter()
    for n in range(steps):
        force[2] = -0.25 * float(sine_dome(t[n], amplitude, duration))
        system.apply_force([model.source], force)
        system.advance(1, check=(n % 50 == 49))
        u[n + 1] = system.positions[idx] - ref
        if snapshot_time is not None and snap[0] is None and t[n + 1] >= snapshot_time:
            v = system.velocities()
            snap = (float(t[n + 1]), system.positions[model.y_plane].copy(),
                    np.linalg.norm(v[model.y_plane], axis=1))
    system.check_finite()
    return Record(t=t, u=u, snapshot_time=snap[0], snapshot_xyz=snap[1], snapshot_speed=snap[2],
                  steps=steps, dt=dt, run_s=time.perf_counter() - t0)
