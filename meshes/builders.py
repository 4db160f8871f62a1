"""gmsh builders: box, box with a refined zone, box with a cavity and an overlap shell, cylinder, cone.

Each builder works on the current model of an open :func:`meshes.session.gmsh_session`,
creates the OCC geometry, names faces and volumes with physical groups, meshes in 3D with
linear tetrahedra and returns ``{name: (dim, tag)}``. Lengths are in metres (any consistent
unit works). Face names:

* boxes: ``x-min, x-max, y-min, y-max, z-min, z-max`` (aliases ``bottom``/``top`` for z);
* cylinder and cone (axis +z from the base centre): ``bottom``, ``top`` (absent for a sharp
  cone), ``side`` (aliases ``z-min``/``z-max``);
* cavity box: ``cavity-wall`` (faces of the cavity), ``overlap-boundary`` (shell/continuum interface).

Volumes: ``solid`` (plain shapes), or ``continuum`` + ``overlap`` (+ ``cavity`` if meshed).
Only physical groups reach dolfinx, so every volume is in one.
"""
from __future__ import annotations

from meshes.session import add_physical

#: face-name aliases accepted by lookups (alias -> canonical name per family)
BOX_ALIASES = {"bottom": "z-min", "top": "z-max"}
AXIAL_ALIASES = {"z-min": "bottom", "z-max": "top"}

_FACE_TAG0 = 11  # physical surface tags start here, volumes use 1..10: one name -> one tag


def _check_positive(key: str, values) -> list[float]:
    from fem.errors import InputError  # plain exception module, no dolfinx import

    vals = [float(v) for v in values]
    if not all(v > 0.0 for v in vals):
        raise InputError(f"{key}: every entry must be positive, got {values!r}")
    return vals


def _tol(gmsh) -> float:
    """Geometric tolerance: OCC bounding boxes are padded by ~1e-7 relative (notes §1)."""
    x0, y0, z0, x1, y1, z1 = gmsh.model.getBoundingBox(-1, -1)
    return 1e-5 * max(x1 - x0, y1 - y0, z1 - z0)


def _set_size_field(gmsh, h: float, boxes=()) -> None:
    """Background size: uniform ``h``, refined to ``h_in`` inside each (box, h_in, grading).

    ``boxes``: iterable of ``((x0, y0, z0, x1, y1, z1), h_in, grading)``; the Box field grows
    linearly from ``h_in`` to ``h`` over ``grading`` outside the box.
    """
    field = gmsh.model.mesh.field
    uniform = field.add("MathEval")
    field.setString(uniform, "F", repr(float(h)))
    ids = [uniform]
    for (x0, y0, z0, x1, y1, z1), h_in, grading in boxes:
        f = field.add("Box")
        for key, val in dict(VIn=h_in, VOut=h, XMin=x0, XMax=x1, YMin=y0, YMax=y1,
                             ZMin=z0, ZMax=z1, Thickness=grading).items():
            field.setNumber(f, key, float(val))
        ids.append(f)
    fmin = field.add("Min")
    field.setNumbers(fmin, "FieldsList", ids)
    field.setAsBackgroundMesh(fmin)
    for opt in ("Mesh.MeshSizeExtendFromBoundary", "Mesh.MeshSizeFromPoints",
                "Mesh.MeshSizeFromCurvature"):
        gmsh.option.setNumber(opt, 0)


def _box_faces(gmsh, lo, hi, surfaces) -> dict[str, list[int]]:
    """Classify ``surfaces`` lying on the planes of the box [lo, hi] by name."""
    tol = _tol(gmsh)
    faces = {f"{ax}-{end}": [] for ax in "xyz" for end in ("min", "max")}
    for s in surfaces:
        bb = gmsh.model.getBoundingBox(2, s)
        for i, ax in enumerate("xyz"):
            if abs(bb[i + 3] - bb[i]) > tol:
                continue
            if abs(bb[i] - lo[i]) < tol:
                faces[f"{ax}-min"].append(s)
            elif abs(bb[i] - hi[i]) < tol:
                faces[f"{ax}-max"].append(s)
    return faces


def _add_groups(gmsh, volumes: dict[str, list[int]], faces: dict[str, list[int]]) -> dict:
    if set(volumes) & set(faces):  # one name -> one tag is what the dolfinx side relies on
        raise ValueError(f"group names used for volumes and faces: {set(volumes) & set(faces)}")
    groups, tag = {}, 1
    for name, vols in volumes.items():
        if vols:
            groups[name] = (3, add_physical(gmsh, 3, vols, name, tag))
            tag += 1
    tag = _FACE_TAG0
    for name, surfs in faces.items():
        if surfs:
            groups[name] = (2, add_physical(gmsh, 2, surfs, name, tag))
            tag += 1
    return groups


def _surfaces(gmsh) -> list[int]:
    return [s for _, s in gmsh.model.getEntities(2)]


def _generate(gmsh) -> None:
    gmsh.model.mesh.generate(3)


def box(gmsh, size, h: float, origin=(0.0, 0.0, 0.0)) -> dict:
    """Box ``[origin, origin + size]`` meshed with uniform size ``h``.

    Args:
        gmsh: the module from an open session.
        size: ``(LX, LY, LZ)`` edge lengths (m).
        h: target element size (m).
        origin: lower corner (m).

    Returns:
        ``{name: (dim, tag)}``: ``solid`` and the six faces.
    """
    return refined_box(gmsh, size, h, zones=(), origin=origin)


def refined_box(gmsh, size, h: float, zones=(), origin=(0.0, 0.0, 0.0)) -> dict:
    """Box with refined zones: size ``h_fine`` inside each zone, graded to ``h`` far away.

    Args:
        size: ``(LX, LY, LZ)`` (m); h: coarse size (m).
        zones: iterable of ``(lo, hi, h_fine, grading)``: zone corners (3-sequences, m),
            fine size (m) and the distance (m) over which the size grows back to ``h``.
        origin: lower corner of the box (m).
    """
    size = _check_positive("size", size)
    (h,) = _check_positive("mesh-size", [h])
    lo = [float(o) for o in origin]
    hi = [o + s for o, s in zip(lo, size)]
    vol = gmsh.model.occ.addBox(*lo, *size)
    gmsh.model.occ.synchronize()
    boxes = [((*zl, *zh), _check_positive("h_fine", [hf])[0], max(float(g), 0.0))
             for zl, zh, hf, g in zones]
    _set_size_field(gmsh, h, boxes)
    groups = _add_groups(gmsh, {"solid": [vol]}, _box_faces(gmsh, lo, hi, _surfaces(gmsh)))
    _generate(gmsh)
    return groups


def box_with_cavity(gmsh, size, h: float, cavity, shell: float, h_fine: float | None = None,
                    grading: float | None = None, keep_cavity: bool = False,
                    origin=(0.0, 0.0, 0.0), layers=()) -> dict:
    """Box with a box-shaped cavity (where a discrete region sits) and an overlap shell around it.

    The shell is the cavity grown by ``shell`` on every side, clipped to the outer box; it is
    meshed conformingly with the rest and carries the volume group ``overlap``; the rest is
    ``continuum``. The cavity is a hole unless ``keep_cavity`` (then volume group ``cavity``).
    A cavity may touch the outer boundary (e.g. open at the top face).

    Args:
        size: outer ``(LX, LY, LZ)`` (m); h: coarse size (m).
        cavity: ``(lo, hi)`` cavity corners (m), inside the outer box (touching allowed).
        shell: overlap shell thickness (m), > 0.
        h_fine: size inside the shell (default ``min(h, shell / 2)``).
        grading: distance over which the size grows from ``h_fine`` to ``h`` (default ``2 shell``).
        keep_cavity: mesh the cavity as its own volume group instead of leaving a hole.
        origin: lower corner of the outer box (m).
        layers: heights z (m) strictly inside the box where the mesh must not cross a
            plane (an interface of two materials): the box is cut there, so every cell lies
            on one side (the volume groups are unchanged).
    """
    from fem.errors import InputError

    size = _check_positive("size", size)
    (h, shell) = _check_positive("mesh-size/shell", [h, shell])
    layers = sorted(float(z) for z in layers)
    lo = [float(o) for o in origin]
    hi = [o + s for o, s in zip(lo, size)]
    c_lo, c_hi = [float(v) for v in cavity[0]], [float(v) for v in cavity[1]]
    eps = 1e-9 * max(size)
    if not all(lo[i] - eps <= c_lo[i] < c_hi[i] <= hi[i] + eps for i in range(3)):
        raise InputError(f"cavity: corners {cavity!r} must satisfy outer lo <= lo < hi <= outer hi")
    s_lo = [max(lo[i], c_lo[i] - shell) for i in range(3)]
    s_hi = [min(hi[i], c_hi[i] + shell) for i in range(3)]
    if all(abs(s_lo[i] - lo[i]) < eps and abs(s_hi[i] - hi[i]) < eps for i in range(3)):
        raise InputError("cavity: the overlap shell fills the whole box; no continuum left")
    h_fine = min(h, shell / 2.0) if h_fine is None else _check_positive("h_fine", [h_fine])[0]
    grading = 2.0 * shell if grading is None else float(grading)
    occ = gmsh.model.occ
    outer = occ.addBox(*lo, *size)
    shell_box = occ.addBox(*s_lo, *[b - a for a, b in zip(s_lo, s_hi)])
    cav = occ.addBox(*c_lo, *[b - a for a, b in zip(c_lo, c_hi)])
    z0, z1 = float(origin[2]), float(origin[2]) + size[2]
    if any(not z0 + eps < z < z1 - eps for z in layers):
        raise InputError(f"layers: heights {layers!r} must lie strictly inside the box "
                         f"(z from {z0:g} to {z1:g} m)")
    slabs = [occ.addBox(lo[0], lo[1], a, size[0], size[1], b - a)
             for a, b in zip([z0, *layers], [*layers, z1])] if layers else []
    occ.fragment([(3, outer)], [(3, shell_box), (3, cav), *((3, t) for t in slabs)])
    occ.synchronize()
    vols = _classify_volumes(gmsh, (c_lo, c_hi), (s_lo, s_hi))
    cavity_faces = _boundary(gmsh, vols["cavity"])
    shell_faces = _boundary(gmsh, vols["overlap"])
    if not keep_cavity:
        occ.remove([(3, v) for v in vols["cavity"]])  # not recursive: its faces stay on the shell
        vols["cavity"] = []
        kept = _boundary(gmsh, vols["overlap"] + vols["continuum"])
        # faces only the cavity had (e.g. its lid on an open top face) would be meshed as
        # orphan triangles without a tetrahedron: dolfinx cannot place them
        occ.remove([(2, s) for s in cavity_faces - kept], recursive=True)
        cavity_faces &= kept
        occ.synchronize()
    surfaces = _surfaces(gmsh)
    faces = _box_faces(gmsh, lo, hi, surfaces)
    on_outer = {s for ss in faces.values() for s in ss}
    faces["cavity-wall"] = sorted(cavity_faces - on_outer)
    faces["overlap-boundary"] = sorted(shell_faces - cavity_faces - on_outer)
    _set_size_field(gmsh, h, [((*s_lo, *s_hi), h_fine, grading)])
    groups = _add_groups(gmsh, {"continuum": vols["continuum"], "overlap": vols["overlap"],
                                "cavity": vols["cavity"]}, faces)
    _generate(gmsh)
    return groups


def _classify_volumes(gmsh, cavity_box, shell_box) -> dict[str, list[int]]:
    """Split fragment volumes: inside the cavity box, else inside the shell box, else continuum."""
    tol = _tol(gmsh)

    def inside(v, box):
        bb = gmsh.model.getBoundingBox(3, v)
        return all(bb[i] > box[0][i] - tol and bb[i + 3] < box[1][i] + tol for i in range(3))

    out = {"cavity": [], "overlap": [], "continuum": []}
    for _, v in gmsh.model.getEntities(3):
        key = "cavity" if inside(v, cavity_box) else "overlap" if inside(v, shell_box) else "continuum"
        out[key].append(v)
    return out


def _boundary(gmsh, vols) -> set[int]:
    dimtags = gmsh.model.getBoundary([(3, v) for v in vols], combined=False, oriented=False)
    return {abs(t) for _, t in dimtags}


def cylinder(gmsh, radius: float, height: float, h: float) -> dict:
    """Circular cylinder, axis +z from the origin (base centre), uniform size ``h`` (m)."""
    return cone(gmsh, radius, radius, height, h)


def cone(gmsh, r_bottom: float, r_top: float, height: float, h: float) -> dict:
    """Truncated (or sharp, ``r_top=0``) cone, axis +z from the origin, uniform size ``h`` (m)."""
    from fem.errors import InputError

    (r_bottom, height, h) = _check_positive("radius/height/mesh-size", [r_bottom, height, h])
    if float(r_top) < 0.0:
        raise InputError(f"r_top: must be >= 0, got {r_top!r}")
    occ = gmsh.model.occ
    if abs(float(r_top) - r_bottom) < 1e-12 * r_bottom:
        vol = occ.addCylinder(0, 0, 0, 0, 0, height, r_bottom)
    else:
        vol = occ.addCone(0, 0, 0, 0, 0, height, r_bottom, float(r_top))
    occ.synchronize()
    _set_size_field(gmsh, h)
    tol = _tol(gmsh)
    faces = {"bottom": [], "top": [], "side": []}
    for s in _surfaces(gmsh):
        bb = gmsh.model.getBoundingBox(2, s)
        if abs(bb[5] - bb[2]) < tol:
            faces["bottom" if abs(bb[2]) < tol else "top"].append(s)
        else:
            faces["side"].append(s)
    groups = _add_groups(gmsh, {"solid": [vol]}, faces)
    _generate(gmsh)
    return groups


#: shape name -> builder (for the CLI and scenes)
BUILDERS = {"box": box, "refined-box": refined_box, "box-with-cavity": box_with_cavity,
            "cylinder": cylinder, "cone": cone}
