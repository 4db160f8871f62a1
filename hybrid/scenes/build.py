"""From a validated scene to the objects a run advances: the MCA system, its face sets,
drives and loads.

Geometry convention (stated once): a box body's shape is its *physical* extent. Its
automata are spheres of diameter d that fill it, so their centres lie at least d/2 inside
every face: the lattice is filled in ``[lo + d/2, hi − d/2]`` with a lattice point at
``lo + d/2``. Other shapes (cone, cylinder, sphere) hold the centres of their automata,
with a lattice point at the cone's apex, the cylinder's base centre, the sphere's centre. A coating box that starts where its
substrate box ends is then bonded to it at the centre distance d across the interface,
and a box of n·d holds n layers of SC automata.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hybrid.scenes.reader import SceneError
from hybrid.scenes.schema import Scene

_AXIS = {"x": 0, "y": 1, "z": 2}
_OUTWARD = {"x-min": "-x", "x-max": "+x", "y-min": "-y", "y-max": "+y", "z-min": "-z",
            "z-max": "+z", "bottom": "-z", "top": "+z"}


@dataclass
class Built:
    """The built scene: the system and the named sets the run needs."""

    system: object
    body_index: dict                       # body name -> index in system.bodies
    faces: dict = field(default_factory=dict)   # boundary name -> (k,) int indices
    drives: list = field(default_factory=list)  # (BoundarySpec, indices) of velocity drives
    probes: dict = field(default_factory=dict)  # record name -> automaton index
    wall_s: float = 0.0
    warnings: list = field(default_factory=list)
    threads: dict = field(default_factory=dict)  # {"on": bool, "why": str}
    model: object = None                   # hybrid.coupling.HybridModel of an auto body
    names: list = field(default_factory=list)   # body names in the system's order
    preload_mass_damping: float = 0.0      # 1/s: the continuum's while the preload damps

    @property
    def stepper(self):
        """What advances the scene: the coupled model, or the system itself."""
        return self.model if self.model is not None else self.system


def _lattice_region(shape, d: float):
    """The region the centres of a body's automata fill (the shape shrunk by d/2) and the
    lattice origin; a tolerance of 1e-6 d keeps the layer on a shrunk face."""
    from mca.shapes import Box
    a, eps = 0.5 * d, 1e-6 * d
    if isinstance(shape, Box):
        lo = np.asarray(shape.lo) + a - eps
        hi = np.asarray(shape.hi) - a + eps
        return Box(tuple(lo), tuple(hi)), tuple(np.asarray(shape.lo) + a)
    return shape, _anchor(shape)


def _anchor(shape):
    """A lattice point of a non-box shape: a cone's apex (its tip automaton then sits on
    the axis), a sphere's centre, a cylinder's base centre."""
    from mca.shapes import Cone, Cylinder, Sphere
    if isinstance(shape, Cylinder):
        return tuple(shape.base_center)
    if isinstance(shape, Cone):
        return tuple(np.asarray(shape.base_center) + shape.height * np.asarray(shape.axis))
    if isinstance(shape, Sphere):
        return tuple(shape.center)
    return None


def _body(scene: Scene, spec):
    from mca.shapes import Difference
    from mca.system import Body
    shape = spec.shape.shape()
    region, origin = _lattice_region(shape, spec.d)
    if spec.pores:
        region = Difference(region, *(p.region() for p in spec.pores))
    material = scene.materials[spec.material].material()
    return Body(spec.name, region, material, spec.packing, spec.d, velocity=spec.velocity,
                group=spec.group, origin=origin)


def build(scene: Scene) -> Built:
    """Build the system of ``scene`` with its boundaries (drives at rest: the run phase sets
    their velocities) and probes; SceneError naming the key for what only the lattice shows
    (an empty body, a pore that removes nothing, a step above the stable one)."""
    from mca.system import System
    t0 = time.perf_counter()
    fx = scene.effects
    auto = next((b for b in scene.bodies if b.model == "auto"), None)
    specs = [b for b in scene.bodies if b is auto]  # the coupled body first (build_hybrid)
    specs += [b for b in scene.bodies if b is not auto and b.model != "fem"]  # fem: no automata
    bodies = [_body(scene, b) for b in specs if b is not auto]
    model = None
    if auto is None:
        parallel, why = _threads(fx.parallel, bodies)
        system = System(bodies, rotation=fx.rotation, shear=fx.shear, bending=fx.bending,
                        contact=fx.contact, parallel=parallel)
    else:
        model, parallel, why = _coupled(scene, auto, bodies)
        system = model.system
    index = {b.name: i for i, b in enumerate(specs)}
    built = Built(system, index, threads={"on": parallel, "why": why}, model=model,
                  names=[b.name for b in specs],
                  preload_mass_damping=getattr(model, "preload_mass_damping", 0.0))
    for i, spec in enumerate(specs):
        if not np.any(system.body_of == i):
            raise SceneError(scene.source, f"bodies.{spec.name}.shape",
                             f"no automaton of size {spec.d:g} m fits in the shape")
        _check_pores(scene, spec, system, i, built)
    for spec in scene.bodies:
        if spec.place is not None:
            _place(system, index[spec.name], index[spec.place.on], spec.place.gap)
    _check_overlaps(scene, system, specs)
    _boundaries(scene, built)
    _probes(scene, built)
    _time_step(scene, system, model)
    built.wall_s = time.perf_counter() - t0
    return built


PARALLEL_MIN_AUTOMATA = 20000   # "auto": numba threads from this many automata on


def _threads(setting, bodies) -> tuple:
    """(parallel, why): a parallel region costs a thread launch per pass, which small
    systems do not repay (and which waits for a scheduler quantum on a loaded machine)."""
    if setting != "auto":
        return bool(setting), "set by the scene (effects.parallel)"
    from mca.limits import system_memory
    n = int(system_memory(bodies)["automata"])
    if n >= PARALLEL_MIN_AUTOMATA:
        return True, f"about {n} automata >= {PARALLEL_MIN_AUTOMATA}: numba threads"
    return False, f"about {n} automata < {PARALLEL_MIN_AUTOMATA}: serial (thread launches cost more than they save)"


def _check_pores(scene, spec, system, i, built) -> None:
    """Each pore (every copy) must remove at least one automaton of its body."""
    if not spec.pores:
        return
    from mca.lattice import fill
    from mca.packings import get_packing
    shape = spec.shape.shape()
    region, origin = _lattice_region(shape, spec.d)
    full = fill(region, get_packing(spec.packing), spec.d, origin=origin)
    for k, pore in enumerate(spec.pores):
        removed = int(np.count_nonzero(pore.region().contains(full)))
        if removed == 0:
            raise SceneError(scene.source, f"bodies.{spec.name}.pores[{k}]",
                             "the pore removes no automaton (it lies between lattice points)")


def _coupled(scene, spec, extra):
    """(HybridModel, parallel, why) of the auto body ``spec`` (its top ``zone_rows`` rows
    discrete, ``overlap_rows`` rows of overlap beneath with elements of ``overlap_mesh_size``,
    the rest P1 elements graded to ``mesh_size``) with the scene's other bodies as extra bodies of automata; the auto body's
    continuum faces get their fixed/roller/absorbing conditions here."""
    from fem.bcs import Absorbing, Fixed, Roller
    from hybrid.coupling.build import build_hybrid
    from hybrid.coupling.partition import Layout
    from hybrid.scenes.schema import AUTO_FAR_SIZE
    from fem.errors import InputError as FemInputError
    from mca.errors import InputError
    from mca.system import Body

    from hybrid.scenes.schema import stack

    lo, hi = (np.asarray(v, float) for v in spec.shape.shape().bounds())
    d = spec.d
    key = f"bodies.{spec.name}"
    below = stack(scene.bodies)[1:]          # 'fem' bodies under the auto body, top down
    bottom = float(below[-1].shape.shape().bounds()[0][2]) if below else lo[2]
    # material interfaces: the auto body's bottom, then each fem body's but the lowest's
    layers = tuple(float(b.shape.shape().bounds()[1][2]) for b in below)
    try:
        layout = Layout(body=((lo[0], lo[1], bottom), tuple(hi)),
                        zone=((lo[0], lo[1], hi[2] - spec.zone_rows * d), tuple(hi)), d=d,
                        overlap_rows=spec.overlap_rows, h=spec.mesh_size or AUTO_FAR_SIZE * d,
                        h_overlap=spec.overlap_mesh_size or d, layers=layers)
    except InputError as err:
        raise SceneError(scene.source, key, str(err)) from None
    material = scene.materials[spec.material].material()
    layer_materials = [scene.materials[b.material].material() for b in below]
    names = {spec.name, *(b.name for b in below)}
    discrete = Body(spec.name, layout.lattice_box, material, spec.packing, d, group=spec.group)
    parallel, why = _threads(scene.effects.parallel, [discrete, *extra])
    conditions, seen = [], set()
    for b in scene.boundaries:
        if b.body not in names or (b.body == spec.name and b.face in ("top", "z-max")):
            continue                              # the discrete zone's: on the automata
        face = {"bottom": "z-min"}.get(b.face, b.face)
        if face in seen:
            continue          # a side of the stack, declared on each of its bodies (schema)
        seen.add(face)
        if b.type == "absorbing":
            conditions.append(Absorbing(face))
        elif b.components == "xyz":
            conditions.append(Fixed(face))
        else:
            conditions += [Roller(face, _AXIS[c]) for c in b.components]
    fx = scene.effects
    try:
        model = build_hybrid(layout, material, spec.packing, rotation=fx.rotation,
                             conditions=conditions, extra_bodies=extra,
                             origin=tuple(lo + 0.5 * d), group=spec.group,
                             holes=[p.region() for p in spec.pores],
                             layer_materials=layer_materials,
                             system_options=dict(shear=fx.shear, bending=fx.bending,
                                                 contact=fx.contact, parallel=parallel))
    except (InputError, FemInputError) as err:     # the continuum's (its mesh) too
        reason = str(err)
        if "degenerate or slivers" in reason:
            reason += ("; in a scene: another overlap_mesh_size, overlap_rows or mesh_size "
                       "of this body changes the mesh")
        raise SceneError(scene.source, key, reason) from None
    # preload: mass damping alpha = 2 omega_1, critical for the body's thickness mode
    # (omega_1 = pi v_P / (2 H), bottom held), as the lab's hybrid sliding rig does
    vp = np.sqrt((material.K + 4.0 * material.G / 3.0) / material.rho)
    model.preload_mass_damping = float(np.pi * vp / (hi[2] - bottom))
    return model, parallel, why


def _check_overlaps(scene, system, specs) -> None:
    """Bodies that are not bonded (not one group) must not interpenetrate: two such bodies
    whose nearest centres are closer than 0.7 (a_i + a_j) — a contact compressed by more
    than 30 %, beyond the small-strain laws' range (mca.limits) — are refused (a scene
    error, not a violent first step)."""
    from scipy.spatial import cKDTree

    from mca.kernels import kinds as KC
    a = system.ktab[system.kind, KC.A]
    for i in range(len(specs)):
        for j in range(i + 1, len(specs)):
            if specs[i].group is not None and specs[i].group == specs[j].group:
                continue
            pi, pj = system.body_of == i, system.body_of == j
            r, k = cKDTree(system.positions[pj]).query(system.positions[pi])
            m = int(np.argmin(r))
            limit = 0.7 * (a[pi][m] + a[pj][k[m]])
            if r[m] < limit:
                raise SceneError(scene.source, f"bodies.{specs[j].name}.shape",
                                 f"bodies {specs[i].name!r} and {specs[j].name!r} overlap "
                                 f"(nearest automata {r[m]:.3g} m apart, below {limit:.3g} m): "
                                 "move one, give it `place`, or bond them with one `group`")


def _place(system, upper: int, lower: int, gap: float) -> None:
    """Move body ``upper`` rigidly along z so that its nearest pair with body ``lower`` is
    ``gap``·(a_i + a_j) apart (before the first step)."""
    from scipy.spatial import cKDTree

    from mca.kernels import kinds as KC
    pos = system.positions
    up, low = system.body_of == upper, system.body_of == lower
    a = system.ktab[system.kind, KC.A]
    target = gap * (a[up].max() + a[low].max())
    tree = cKDTree(pos[low])
    for _ in range(30):
        r, j = tree.query(pos[up])
        k = int(np.argmin(r))
        rel = pos[up][k] - pos[low][j[k]]
        if abs(r[k] - target) <= 1e-9 * target:
            break
        lateral2 = max(r[k] ** 2 - rel[2] ** 2, 0.0)
        dz = np.sqrt(max(target ** 2 - lateral2, 0.0)) - rel[2]
        pos[up, 2] += dz
    system.reference_positions[:] = pos


def acts_on_automata(scene, boundary) -> bool:
    """Whether a boundary holds or drives automata: any face of an 'mca' body, only the top
    of an 'auto' body (its other faces are the continuum's: a fixed bottom must hold the
    continuum's nodes, not the lowest row of the overlap's automata, which the ties keep
    moving with the continuum); no face of a 'fem' body."""
    spec = next(b for b in scene.bodies if b.name == boundary.body)
    return spec.model == "mca" or (spec.model == "auto" and boundary.face in ("top", "z-max"))


def _boundaries(scene, built: Built) -> None:
    from mca.kernels import kinds as KC
    from mca.selection import select_face
    system = built.system
    pos = system.positions
    d = 2.0 * system.ktab[system.kind, KC.A]
    for b in scene.boundaries:
        if not acts_on_automata(scene, b):
            continue                    # the continuum's (set on the solver by _coupled)
        among = system.body_of == built.body_index[b.body]
        idx = select_face(pos, b.face, d, among=among).astype(np.int64)
        if len(idx) == 0:
            raise SceneError(scene.source, f"boundaries.{b.name}.face",
                             f"no automaton of body {b.body!r} on face {b.face!r}")
        built.faces[b.name] = idx
        comps = tuple(_AXIS[c] for c in b.components)
        if b.type in ("fixed", "roller"):
            system.prescribe_velocity(idx, (0.0, 0.0, 0.0), components=comps)
        elif b.type == "velocity":
            system.prescribe_velocity(idx, (0.0, 0.0, 0.0), components=comps)
            built.drives.append((b, idx))
        elif b.type == "pressure":
            system.apply_pressure(idx, b.pressure, _OUTWARD[b.face])


def _probes(scene, built: Built) -> None:
    pos = built.system.positions
    for r in scene.records:
        if r.type != "probe":
            continue
        among = np.flatnonzero(built.system.body_of == built.body_index[r.body])
        k = among[np.argmin(np.linalg.norm(pos[among] - np.asarray(r.point), axis=1))]
        built.probes[r.name] = int(k)


def _time_step(scene, system, model=None) -> None:
    stable = system.stable_dt() if model is None else model.stable_dt()
    dt = scene.info.dt
    if dt is not None and dt > stable:
        what = "this lattice" if model is None else "the coupled model (automata and elements)"
        raise SceneError(scene.source, "scene.dt", f"{dt:g} s is above the stable step "
                                                   f"{stable:g} s of {what}")
    dt = dt if dt is not None else scene.info.dt_factor * stable
    system.set_dt(dt)
    if model is not None:
        model.step.dt = float(dt)


def drive_velocity(spec, t: float) -> np.ndarray:
    """(3,) prescribed velocity (m/s) of a velocity boundary at time ``t`` (s) of the run:
    constant, or the sine dome ``amplitude·sin(π t / duration)`` (0 after it) along the
    direction of ``velocity``."""
    v = np.asarray(spec.velocity, float)
    if spec.pulse is None:
        return v
    norm = np.linalg.norm(v)
    direction = v / norm if norm > 0 else np.array([0.0, 0.0, -1.0])
    p = spec.pulse
    return direction * (p.amplitude * np.sin(np.pi * t / p.duration) if 0 <= t < p.duration else 0.0)
