"""A scene as frozen dataclasses, validated from its TOML tables before anything is built
(design/scenes.md). Units are SI throughout (m, s, Pa, kg/m³, m/s, Hz).

``parse_scene(data, source)`` reads the tables with :class:`hybrid.scenes.reader.Table`, so
an unknown key, a missing value, a wrong type or a value out of range is one
:class:`SceneError` naming the file, the key and the reason. Checks that need geometry but
no lattice are made here too (a pore outside its body, a feature thinner than three
automata); checks that need the built lattice (the stable step) are made by
:mod:`hybrid.scenes.build`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hybrid.scenes.reader import SceneError, Table
from mca.errors import InputError

PACKINGS = ("sc", "fcc", "hcp")
MODELS = ("mca", "fem", "auto")
ROTATIONS = ("explicit", "averaged", "none")
FACE_NAMES = ("x-min", "x-max", "y-min", "y-max", "z-min", "z-max", "bottom", "top")
BOUNDARY_TYPES = ("fixed", "roller", "velocity", "pressure", "absorbing")
RECORD_TYPES = ("reaction", "energy", "probe", "broken_bonds")
MIN_AUTOMATA_ACROSS = 3     # a body thinner than this many automata is refused


@dataclass(frozen=True)
class SceneInfo:
    name: str
    description: str
    duration: float            # simulated time of the run phase, s
    dt_factor: float           # time step / stable step
    dt: float | None           # an explicit step, s (checked against the stable one)
    preload_steps: int         # relaxation with local damping before the run, drives at rest
    preload_damping: float     # local damping coefficient of the preload (0 … 1)
    chunk_steps: int           # steps between progress updates, interrupt checks, energies
    checkpoint_every: int      # chunks between checkpoints written during the run
    snapshot_interval: float   # simulated time between field snapshots, s (0 = none)
    output: str                # default results folder (relative to the working directory)


@dataclass(frozen=True)
class MaterialSpec:
    name: str
    K: float
    G: float
    rho: float
    friction: float | None
    eta_n: float
    eta_t: float
    strength: float | None

    def material(self):
        from mca.materials import Material
        return Material(K=self.K, G=self.G, rho=self.rho, name=self.name, eta_n=self.eta_n,
                        eta_t=self.eta_t, friction=self.friction, strength=self.strength)


@dataclass(frozen=True)
class ShapeSpec:
    kind: str                  # box, sphere, cylinder, cone
    params: tuple              # ((name, value), ...) as the mca.shapes constructor takes them

    def shape(self):
        from mca import shapes
        kw = dict(self.params)
        if self.kind == "box":
            return shapes.Box(kw["lo"], kw["hi"])
        if self.kind == "sphere":
            return shapes.Sphere(kw["center"], kw["radius"])
        if self.kind == "cylinder":
            return shapes.Cylinder(kw["base_center"], kw["axis"], kw["radius"], kw["height"])
        return shapes.Cone(kw["base_center"], kw["axis"], kw["base_radius"], kw["height"],
                           kw.get("tip_radius", 0.0))


@dataclass(frozen=True)
class PoreSpec:
    shape: ShapeSpec
    period: tuple              # (3,) m, 0 = not repeated along that axis
    count: tuple               # (3,) copies per axis

    def region(self):
        from mca.shapes import Periodic
        base = self.shape.shape()
        if self.count == (1, 1, 1):
            return base
        return Periodic(base, self.period, count=self.count)


@dataclass(frozen=True)
class PlaceSpec:
    on: str                    # the body this one is set on (moved rigidly along −z)
    gap: float                 # nearest centre distance / (a_i + a_j); < 1 presses it in


@dataclass(frozen=True)
class BodySpec:
    name: str
    shape: ShapeSpec
    material: str
    model: str
    packing: str
    d: float
    mesh_size: float | None    # auto: element size far from the overlap (m; default 2 d)
    group: str | None
    pores: tuple               # PoreSpec, ...
    place: PlaceSpec | None
    velocity: tuple            # initial velocity, m/s
    zone_rows: int | None = None      # auto: automaton rows of the discrete zone under the top
    overlap_rows: int | None = None   # auto: automaton rows of the overlap beneath the zone
    overlap_mesh_size: float | None = None   # auto: element edge in the overlap (m; default d)


@dataclass(frozen=True)
class PulseSpec:
    kind: str                  # "sine-dome": v(t) = amplitude·sin(π t / duration) for t < duration
    duration: float            # s
    amplitude: float           # m/s, along the boundary's velocity direction


@dataclass(frozen=True)
class BoundarySpec:
    name: str
    body: str
    face: str
    type: str
    velocity: tuple | None     # m/s (velocity)
    components: str            # held components ("xyz", "z", ...)
    pulse: PulseSpec | None
    pressure: float | None     # Pa (pressure), compressive positive, on the face's area
    start_moving: bool         # velocity: the whole body starts the run at the drive velocity


@dataclass(frozen=True)
class EffectsSpec:
    rotation: str
    shear: bool
    bending: bool | None       # None: derived (on with explicit rotation)
    contact: bool | None       # None: derived (on when bodies can touch)
    parallel: object           # True, False or "auto" (threads from PARALLEL_MIN_AUTOMATA on)


@dataclass(frozen=True)
class RecordSpec:
    name: str
    type: str
    boundary: str | None       # reaction: the boundary whose reaction is recorded
    body: str | None           # probe: the body of the probed automaton
    point: tuple | None        # probe: the automaton nearest to this point (m)
    interval: int              # steps between samples (reaction: every step)


@dataclass(frozen=True)
class LineSpec:
    name: str
    frequency_hz: float


@dataclass(frozen=True)
class AnalysisSpec:
    name: str
    record: str
    component: str             # x, y, z (reaction/probe) or a column name
    skip: float                # leading fraction of the record left out (run-in)
    window: str
    detrend: str
    pad: int
    band: tuple | None         # (f_lo, f_hi) Hz
    expected: tuple            # LineSpec, ...
    harmonics: int
    period_line: str | None    # the expected line whose period is estimated
    period_speed: float | None # m/s: period = speed / frequency


@dataclass(frozen=True)
class Scene:
    source: str
    info: SceneInfo
    materials: dict
    bodies: tuple
    boundaries: tuple
    effects: EffectsSpec
    records: tuple
    analyses: tuple
    raw: dict = field(compare=False, repr=False, default=None)

    def body(self, name: str) -> BodySpec:
        return next(b for b in self.bodies if b.name == name)

    def hash(self) -> str:
        """SHA-256 of the canonical JSON of the scene as written (overrides applied)."""
        import hashlib
        import json
        return hashlib.sha256(json.dumps(self.raw, sort_keys=True).encode()).hexdigest()


def parse_scene(data: dict, source: str) -> Scene:
    """Validate the tables of one scene (see the module docstring)."""
    top = Table(data, source)
    info = _info(top.table("scene"))
    materials = _materials(top.table("materials"))
    bodies = tuple(_body(t, materials) for t in top.tables("bodies"))
    if not bodies:
        raise top.error("bodies", "at least one [[bodies]] table is needed")
    _unique([b.name for b in bodies], top, "bodies", "name")
    names = {b.name: b for b in bodies}
    auto = [b.name for b in bodies if b.model == "auto"]
    if len(auto) > 1:
        raise top.error("bodies", f"bodies {', '.join(map(repr, auto))} are of model 'auto': "
                                  "one coupled body per scene")
    for t, b in zip(top.tables("bodies"), bodies):
        if b.place is not None and b.place.on not in names:
            raise t.error("place.on", _unknown("body", b.place.on, names))
        if b.place is not None and b.place.on == b.name:
            raise t.error("place.on", "a body cannot be placed on itself")
        if b.place is not None and names[b.place.on].model == "fem":
            raise t.error("place.on", f"body {b.place.on!r} is model 'fem' (no automata to "
                                      "place on); place it on the auto body above it")
    _fem_stack(top.tables("bodies"), bodies)
    boundaries = tuple(_boundary(t, names) for t in top.tables("boundaries"))
    _unique([b.name for b in boundaries], top, "boundaries", "name")
    _stack_faces(top.tables("boundaries"), boundaries, bodies)
    effects = _effects(top.table("effects", {}))
    records = tuple(_record(t, names, {b.name: b for b in boundaries}) for t in top.tables("records"))
    _unique([r.name for r in records], top, "records", "name")
    analyses = tuple(_analysis(t, {r.name: r for r in records}, boundaries, info.duration)
                     for t in top.tables("analysis"))
    top.close()
    return Scene(source, info, materials, bodies, boundaries, effects, records, analyses, raw=data)


def stack(bodies) -> list:
    """The auto body and the 'fem' bodies beneath it, top down (one continuum); [] without
    an auto body."""
    auto = next((b for b in bodies if b.model == "auto"), None)
    if auto is None:
        return []
    fem = sorted((b for b in bodies if b.model == "fem"),
                 key=lambda b: -b.shape.shape().bounds()[1][2])
    return [auto, *fem]


def _fem_stack(tables, bodies) -> None:
    """A body of model 'fem' is continuum only: a box bonded (one group) under the auto
    body, or under another 'fem' body of its stack, with the same x and y extent (e.g. the
    substrate under an auto coating); its cells take its own material. Each way to get
    that wrong is one message naming the key."""
    fem = [(t, b) for t, b in zip(tables, bodies) if b.model == "fem"]
    if not fem:
        return
    auto = next((b for b in bodies if b.model == "auto"), None)
    for t, b in fem:
        if auto is None:
            raise t.error("model", "a body of model 'fem' is the continuum beneath an 'auto' "
                                   "body (e.g. the substrate under an auto coating), and the "
                                   "scene has none: make the body above it 'auto', or this "
                                   "one 'mca'")
        if b.shape.kind != "box":
            raise t.error("model", f"a body of model 'fem' must be a box (it extends the auto "
                                   f"body's continuum downwards), got a {b.shape.kind}")
        if b.group is None or b.group != auto.group:
            raise t.error("group", f"a body of model 'fem' is bonded to the auto body "
                                   f"{auto.name!r}: give it the same group "
                                   f"({auto.group!r}), got {b.group!r}")
        if b.pores:
            raise t.error("pores", "pores lie in the discrete zone of the auto body, not in a "
                                   "body of model 'fem'")
        if b.place is not None:
            raise t.error("place", "a body of model 'fem' is not placed: it is stacked under "
                                   "the auto body")
        if any(v != 0.0 for v in b.velocity):
            raise t.error("velocity", "a body of model 'fem' starts at rest (it is bonded to "
                                      "the auto body)")
    a_lo, a_hi = (np.asarray(v, float) for v in auto.shape.shape().bounds())
    tol = 1e-9 * float(np.max(a_hi - a_lo))
    floor = a_lo[2]
    by_body = {id(b): t for t, b in fem}
    for b in stack(bodies)[1:]:
        t = by_body[id(b)]
        lo, hi = (np.asarray(v, float) for v in b.shape.shape().bounds())
        if np.any(np.abs(lo[:2] - a_lo[:2]) > tol) or np.any(np.abs(hi[:2] - a_hi[:2]) > tol):
            raise t.error("shape", f"a body of model 'fem' spans x, y {lo[:2].tolist()} … "
                                   f"{hi[:2].tolist()} m; it must have the auto body "
                                   f"{auto.name!r}'s {a_lo[:2].tolist()} … {a_hi[:2].tolist()} m")
        if abs(hi[2] - floor) > tol:
            raise t.error("shape", f"a body of model 'fem' must lie right under the auto body "
                                   f"{auto.name!r} or the 'fem' body above it: its top is at "
                                   f"z = {hi[2]:g} m, the body above ends at {floor:g} m")
        floor = lo[2]


def _stack_faces(tables, boundaries, bodies) -> None:
    """Faces of one continuum made of an auto body and the 'fem' bodies beneath it: the
    bottom is the lowest body's (the others' bottoms are bonded interfaces), and a side
    face spans them all, so an absorbing side is declared on every body of the stack."""
    st = stack(bodies)
    if len(st) < 2:
        return
    names = [b.name for b in st]
    for t, b in zip(tables, boundaries):
        if b.body in names[:-1] and b.face in ("bottom", "z-min"):
            raise t.error("face", f"the bottom of body {b.body!r} is bonded to the 'fem' body "
                                  f"beneath it; the continuum's bottom is {names[-1]!r}'s")
    sides = {}
    for b in boundaries:
        if b.body in names and b.face not in ("top", "z-max", "bottom", "z-min"):
            sides.setdefault(b.face, set()).add(b.body)
    for face, on in sides.items():
        if on != set(names):
            t = next(t for t, b in zip(tables, boundaries) if b.face == face and b.body in on)
            missing = ", ".join(repr(n) for n in names if n not in on)
            raise t.error("face", f"the continuum's face {face!r} spans the bodies "
                                  f"{', '.join(map(repr, names))}: declare it on each (missing: "
                                  f"{missing})")


def _unknown(what: str, name: str, known) -> str:
    import difflib
    close = difflib.get_close_matches(str(name), list(known), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else f"; known: {', '.join(known) or 'none'}"
    return f"no {what} named {name!r}{hint}"


def _unique(names, table: Table, key: str, field_name: str) -> None:
    seen = set()
    for i, n in enumerate(names):
        if n in seen:
            raise SceneError(table.source, f"{key}[{i}].{field_name}", f"duplicate name {n!r}")
        seen.add(n)


def _info(t: Table) -> SceneInfo:
    info = SceneInfo(
        name=t.string("name"), description=t.string("description", ""),
        duration=t.number("duration", lo=0.0, lo_open=True, unit="s"),
        dt_factor=t.number("dt_factor", 0.5, lo=0.0, hi=1.0, lo_open=True),
        dt=t.number("dt", None, lo=0.0, lo_open=True, unit="s"),
        preload_steps=t.integer("preload_steps", 0, lo=0),
        preload_damping=t.number("preload_damping", 0.7, lo=0.0, hi=1.0),
        chunk_steps=t.integer("chunk_steps", 500, lo=1),
        checkpoint_every=t.integer("checkpoint_every", 20, lo=1),
        snapshot_interval=t.number("snapshot_interval", 0.0, lo=0.0, unit="s"),
        output=t.string("output", ""))
    t.close()
    return info


def _materials(t: Table) -> dict:
    out = {}
    for name in list(t.data):
        m = t.table(name)
        out[name] = _material(m, name)
    if not out:
        raise t.error("", "at least one material is needed")
    return out


def _material(t: Table, name: str) -> MaterialSpec:
    from mca.materials import Material
    pairs = [("K", "G"), ("E", "nu"), ("vp", "vs")]
    given = [p for p in pairs if t.has(p[0]) or t.has(p[1])]
    if len(given) != 1:
        raise t.error("", "give exactly one pair of elastic constants: (K, G), (E, nu) or (vp, vs); "
                          f"got {', '.join('/'.join(p) for p in given) or 'none'}")
    a, b = given[0]
    rho = t.number("rho", lo=0.0, lo_open=True, unit="kg/m³")
    kw = dict(friction=t.number("friction", None, lo=0.0, unit="(−)"),
              eta_n=t.number("eta_n", 0.0, lo=0.0, unit="Pa·s·m"),
              eta_t=t.number("eta_t", 0.0, lo=0.0, unit="Pa·s·m"),
              strength=t.number("strength", None, lo=0.0, lo_open=True, unit="Pa"))
    if a == "K":
        K = t.number("K", lo=0.0, lo_open=True, unit="Pa")
        G = t.number("G", lo=0.0, lo_open=True, unit="Pa")
    elif a == "E":
        E = t.number("E", lo=0.0, lo_open=True, unit="Pa")
        nu = t.number("nu", lo=-1.0, hi=0.5, lo_open=True, hi_open=True)
        m = Material.from_E_nu(E, nu, rho)
        K, G = m.K, m.G
    else:
        vp = t.number("vp", lo=0.0, lo_open=True, unit="m/s")
        vs = t.number("vs", lo=0.0, lo_open=True, unit="m/s")
        try:
            m = Material.from_waves(vp, vs, rho)
        except InputError as err:
            raise t.error("vs", str(err)) from None
        K, G = m.K, m.G
    t.close()
    spec = MaterialSpec(name, K, G, rho, **kw)
    try:
        spec.material()
    except InputError as err:
        raise t.error("", str(err)) from None
    return spec


_SHAPE_KEYS = {
    "box": (("lo", "v"), ("hi", "v")),
    "sphere": (("center", "v"), ("radius", "l")),
    "cylinder": (("base_center", "v"), ("axis", "v"), ("radius", "l"), ("height", "l")),
    "cone": (("base_center", "v"), ("axis", "v"), ("base_radius", "l"), ("height", "l"),
             ("tip_radius", "l0")),
}


def _shape(t: Table) -> ShapeSpec:
    kind = t.string("type", choices=tuple(_SHAPE_KEYS))
    params = []
    for key, how in _SHAPE_KEYS[kind]:
        if how == "v":
            params.append((key, t.vector(key, unit="m")))
        elif how == "l":
            params.append((key, t.number(key, lo=0.0, lo_open=True, unit="m")))
        else:
            params.append((key, t.number(key, 0.0, lo=0.0, unit="m")))
    t.close()
    spec = ShapeSpec(kind, tuple(params))
    try:
        spec.shape()
    except InputError as err:
        raise t.error("", str(err)) from None
    if kind == "box" and any(h <= l for l, h in zip(dict(params)["lo"], dict(params)["hi"])):
        raise t.error("hi", f"every component must exceed lo: lo {dict(params)['lo']}, "
                            f"hi {dict(params)['hi']}")
    return spec


def _body(t: Table, materials: dict) -> BodySpec:
    name = t.string("name")
    shape = _shape(t.table("shape"))
    material = t.string("material")
    if material not in materials:
        raise t.error("material", _unknown("material", material, materials))
    model = t.string("model", "mca", choices=MODELS)
    # a continuum body needs no automaton size (kept when given: --set ...model=mca twins)
    d = (t.number("d", None, lo=0.0, hi=1.0, lo_open=True, unit="m") if model == "fem"
         else t.number("d", lo=0.0, hi=1.0, lo_open=True, unit="m"))
    lo, hi = (np.asarray(v) for v in shape.shape().bounds())
    thinnest = float(np.min(hi - lo))
    if d is not None and thinnest < MIN_AUTOMATA_ACROSS * d * (1 - 1e-9):   # 30e-9 - 21e-9 < 9e-9 in floats
        raise t.error("d", f"automaton size {d:g} m leaves fewer than {MIN_AUTOMATA_ACROSS} "
                           f"automata across the body (its thinnest extent is {thinnest:g} m)")
    pores = tuple(_pore(p, lo, hi, d) for p in t.tables("pores"))
    place = None
    if t.has("place"):
        p = t.table("place")
        place = PlaceSpec(p.string("on"), p.number("gap", 0.95, lo=0.7, hi=1.5))
        p.close()
    body = BodySpec(
        name=name, shape=shape, material=material, model=model,
        packing=t.string("packing", "sc", choices=PACKINGS), d=d,
        mesh_size=t.number("mesh_size", None, lo=0.0, lo_open=True, unit="m"),
        group=t.string("group", None), pores=pores, place=place,
        velocity=t.vector("velocity", (0.0, 0.0, 0.0), unit="m/s"),
        **_auto_keys(t, model, shape, d, pores))
    t.close()
    return body


AUTO_OVERLAP_ROWS = 4        # default overlap of an auto body (bench hybrid: 0.9 % probe error)
AUTO_FAR_SIZE = 2.0          # default far-field element size of an auto body (d)


def _auto_keys(t: Table, model: str, shape, d: float, pores) -> dict:
    """``zone_rows``/``overlap_rows`` of a body of model 'auto' (refused on other models)
    and its ``overlap_mesh_size``.

    An auto body is a box, discrete in a slab under its top face (``zone_rows`` rows of
    automata: the sliding surface and every pore of the body lie there), tied through
    ``overlap_rows`` rows beneath to a continuum that fills the rest (hybrid.coupling).
    Default zone: the deepest pore's bottom plus two rows, at least two rows. The overlap's
    elements have the edge ``overlap_mesh_size`` (default d; at least d; at most the
    overlap's thickness and ``mesh_size``, checked by the layout at build): P1 tetrahedra
    of edge d have a stable step below the automata's (0.75 of it for SC steel), so a
    larger edge can make the coupled step the automata's. Like ``mesh_size`` it is a mesh
    setting, validated on any body and used where the body has a continuum, so that
    ``--set bodies.NAME.model=mca`` runs an auto scene's all-automata twin unchanged."""
    h_overlap = (t.number("overlap_mesh_size", d, lo=d * (1 - 1e-9), unit="m") if d is not None
                 else t.number("overlap_mesh_size", None, lo=0.0, lo_open=True, unit="m"))
    if model != "auto":
        for key in ("zone_rows", "overlap_rows"):
            if t.has(key):
                raise t.error(key, f"only for a body of model 'auto' (this one is {model!r})")
        return {}
    if shape.kind != "box":
        raise t.error("model", f"a body of model 'auto' must be a box (its discrete zone is a "
                               f"slab under the top face), got a {shape.kind}")
    lo, hi = (np.asarray(v) for v in shape.shape().bounds())
    rows_total = int(round((hi[2] - lo[2]) / d))
    deepest = max((hi[2] - p.region().bounds()[0][2] for p in pores), default=0.0)
    need = int(np.ceil(deepest / d - 1e-9))
    zone = t.integer("zone_rows", max(2, need + 2), lo=1)
    overlap = t.integer("overlap_rows", AUTO_OVERLAP_ROWS, lo=2)
    if zone < need:
        raise t.error("zone_rows", f"{zone} rows ({zone * d:g} m) do not reach the deepest pore "
                                   f"{deepest:g} m under the top face: pores must lie in the "
                                   f"discrete zone (at least {need} rows)")
    if zone + overlap >= rows_total:
        raise t.error("zone_rows", f"{zone} zone and {overlap} overlap rows of d = {d:g} m fill "
                                   f"the body's {hi[2] - lo[2]:g} m height: no continuum left "
                                   "beneath (make the body deeper, or the model 'mca')")
    # at most the overlap's thickness and the far elements' size: the layout refuses those
    # at build (hybrid.coupling.partition.Layout), naming the body
    return {"zone_rows": zone, "overlap_rows": overlap, "overlap_mesh_size": h_overlap}


def _pore(t: Table, body_lo, body_hi, d: float) -> PoreSpec:
    shape = _shape(t.table("shape"))
    period = t.vector("period", (0.0, 0.0, 0.0), unit="m", lo=0.0)
    count = t.raw("count", [1, 1, 1])
    if (not isinstance(count, list) or len(count) != 3
            or any(isinstance(c, bool) or not isinstance(c, int) or c < 1 for c in count)):
        raise t.error("count", f"expected 3 integers >= 1 (copies along x, y, z), got {count!r}")
    for axis, (p, c) in enumerate(zip(period, count)):
        if c > 1 and p <= 0:
            raise t.error("period", f"{c} copies along {'xyz'[axis]} need period[{axis}] > 0")
    t.close()
    spec = PoreSpec(shape, period, tuple(count))
    lo, hi = (np.asarray(v) for v in spec.region().bounds())
    slack = 1e-9 * float(np.max(body_hi - body_lo))
    if np.any(lo < body_lo - slack) or np.any(hi > body_hi + slack):
        raise t.error("shape", f"the pore (with its copies) spans {lo.tolist()} … {hi.tolist()} m, "
                               f"outside its body {body_lo.tolist()} … {body_hi.tolist()} m")
    plo, phi = (np.asarray(v) for v in shape.shape().bounds())
    if float(np.min(phi - plo)) < d * (1 - 1e-9):
        raise t.error("shape", f"the pore's thinnest extent {float(np.min(phi - plo)):g} m is "
                               f"below the automaton size {d:g} m: it would remove no layer")
    return spec


def _boundary(t: Table, bodies: dict) -> BoundarySpec:
    body = t.string("body")
    if body not in bodies:
        raise t.error("body", _unknown("body", body, bodies))
    face = t.string("face", choices=FACE_NAMES)
    kind = t.string("type", choices=BOUNDARY_TYPES)
    name = t.string("name", f"{body}.{face}")
    velocity = pulse = pressure = None
    components = t.string("components", "xyz" if kind != "roller" else None) if kind in (
        "velocity", "fixed") else None
    if kind == "roller":
        components = {"x-min": "x", "x-max": "x", "y-min": "y", "y-max": "y"}.get(face, "z")
    if components is not None and (not components or set(components) - set("xyz")
                                   or len(set(components)) != len(components)):
        raise t.error("components", f"expected distinct letters of 'xyz', got {components!r}")
    if kind == "velocity":
        velocity = t.vector("velocity", unit="m/s")
        if t.has("pulse"):
            p = t.table("pulse")
            pulse = PulseSpec(p.string("kind", "sine-dome", choices=("sine-dome",)),
                              p.number("duration", lo=0.0, lo_open=True, unit="s"),
                              p.number("amplitude", lo=0.0, lo_open=True, unit="m/s"))
            p.close()
    if kind == "pressure":
        pressure = t.number("pressure", unit="Pa")
    if kind == "absorbing" and bodies[body].model == "mca":
        raise t.error("type", f"absorbing faces need a continuum body; body {body!r} is "
                              "model 'mca' (make it 'fem' or 'auto', or fix the face)")
    if bodies[body].model == "auto":
        _auto_face(t, body, face, kind)
    if bodies[body].model == "fem":
        allowed = (("fixed", "roller", "absorbing") if face in ("bottom", "z-min")
                   else () if face in ("top", "z-max") else ("absorbing",))
        if kind not in allowed:
            what = ("bonded to the body above it" if not allowed
                    else f"the continuum's: it takes {', '.join(map(repr, allowed))}")
            raise t.error("type", f"face {face!r} of the 'fem' body {body!r} is {what}, not "
                                  f"{kind!r}")
    start = t.boolean("start_moving", kind == "velocity")
    t.close()
    return BoundarySpec(name, body, face, kind, velocity, components or "", pulse, pressure, start)


def _auto_face(t: Table, body: str, face: str, kind: str) -> None:
    """What a face of an auto body can carry: its top is the discrete zone's (automata:
    any type but absorbing), its bottom the continuum's (fixed, roller, absorbing), its sides
    span both (absorbing only, on the continuum's part; the zone's part stays free)."""
    part = {"top": "zone", "z-max": "zone", "bottom": "continuum", "z-min": "continuum"}.get(face, "sides")
    allowed = {"zone": ("fixed", "roller", "velocity", "pressure"),
               "continuum": ("fixed", "roller", "absorbing"), "sides": ("absorbing",)}[part]
    if kind not in allowed:
        where = {"zone": "the discrete zone's (automata)", "continuum": "the continuum's",
                 "sides": "shared by the discrete zone and the continuum"}[part]
        raise t.error("type", f"face {face!r} of the auto body {body!r} is {where}: it takes "
                              f"{', '.join(map(repr, allowed))}, not {kind!r}")


def _effects(t: Table) -> EffectsSpec:
    parallel = t.raw("parallel", "auto")
    if parallel != "auto" and not isinstance(parallel, bool):
        raise t.error("parallel", f"expected true, false or \"auto\", got {parallel!r}")
    e = EffectsSpec(rotation=t.string("rotation", "explicit", choices=ROTATIONS),
                    shear=t.boolean("shear", True), bending=t.boolean("bending", None),
                    contact=t.boolean("contact", None), parallel=parallel)
    t.close()
    return e


def _record(t: Table, bodies: dict, boundaries: dict) -> RecordSpec:
    kind = t.string("type", choices=RECORD_TYPES)
    name = t.string("name", kind)
    boundary = body = point = None
    if kind == "reaction":
        boundary = t.string("boundary")
        if boundary not in boundaries:
            raise t.error("boundary", _unknown("boundary", boundary, boundaries))
        b = boundaries[boundary]
        if bodies[b.body].model != "mca" and b.face not in ("top", "z-max"):
            raise t.error("boundary", f"boundary {boundary!r} is on face {b.face!r} of the "
                                      f"{bodies[b.body].model} body {b.body!r}, the continuum's: "
                                      "reactions are recorded on automata (a face of an 'mca' "
                                      "body or the top of an 'auto' body)")
    if kind == "probe":
        body = t.string("body")
        if body not in bodies:
            raise t.error("body", _unknown("body", body, bodies))
        if bodies[body].model == "fem":
            raise t.error("body", f"body {body!r} is model 'fem': probes record automata")
        point = t.vector("point", unit="m")
    interval = t.integer("interval", 1 if kind in ("reaction", "probe") else 100, lo=1)
    t.close()
    return RecordSpec(name, kind, boundary, body, point, interval)


#: fewest frequencies of the (zero-padded) spectrum an analysis band must hold
BAND_MIN_FREQUENCIES = 4


def _analysis(t: Table, records: dict, boundaries, duration: float) -> AnalysisSpec:
    record = t.string("record")
    if record not in records:
        raise t.error("record", _unknown("record", record, records))
    if records[record].type not in ("reaction", "probe"):
        raise t.error("record", f"record {record!r} is of type {records[record].type!r}; "
                                "spectra are taken of reaction and probe records")
    component = t.string("component", "x", choices=("x", "y", "z"))
    band = t.vector("band", None, size=2, unit="Hz", lo=0.0)
    if band is not None and not band[0] < band[1]:
        raise t.error("band", f"expected [f_lo, f_hi] with f_lo < f_hi, got {list(band)}")
    lines = []
    for i, line in enumerate(t.tables("expected")):
        lname = line.string("name")
        if line.has("frequency"):
            f = line.number("frequency", lo=0.0, lo_open=True, unit="Hz")
        else:
            speed = line.number("speed", lo=0.0, lo_open=True, unit="m/s")
            f = speed / line.number("length", lo=0.0, lo_open=True, unit="m")
        line.close()
        lines.append(LineSpec(lname, f))
    names = [ln.name for ln in lines]
    period_line = period_speed = None
    if t.has("period"):
        p = t.table("period")
        period_line = p.string("line")
        if period_line not in names:
            raise p.error("line", _unknown("expected line", period_line, names))
        period_speed = p.number("speed", lo=0.0, lo_open=True, unit="m/s")
        p.close()
    spec = AnalysisSpec(
        name=t.string("name", f"{record}-spectrum"), record=record, component=component,
        skip=t.number("skip", 0.1, lo=0.0, hi=0.9), window=t.string("window", "hann",
                                                                     choices=("hann", "rect", "blackman")),
        detrend=t.string("detrend", "linear", choices=("linear", "constant", "none")),
        pad=t.integer("pad", 8, lo=1, hi=64), band=band, expected=tuple(lines),
        harmonics=t.integer("harmonics", 3, lo=1, hi=20), period_line=period_line,
        period_speed=period_speed)
    if spec.band is not None:
        # the spectrum's spacing is at most 1/(pad T) over the record T after the skip
        record = duration * (1.0 - spec.skip)
        held = (spec.band[1] - spec.band[0]) * spec.pad * record
        if held < BAND_MIN_FREQUENCIES:
            raise t.error("band", f"[{spec.band[0]:g}, {spec.band[1]:g}] Hz holds about "
                                  f"{held:.2g} frequencies of the spectrum of a {record:.3g} s "
                                  f"record (scene.duration after the skip, padded {spec.pad}x): "
                                  f"fewer than {BAND_MIN_FREQUENCIES}; lengthen scene.duration "
                                  "or widen the band")
    t.close()
    return spec
