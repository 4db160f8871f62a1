"""Boundary conditions of the explicit solver on named facet tags, turned into nodal data.

A condition names a face (a key of the ``{name: tag}`` map) and is resolved once, before
the time loop, into flat dof indices (constraints) or nodal weights (loads, dashpots).
All nodal sums run over the *owned* facets and are then summed onto the owning rank and
copied to the ghosts, so every rank sees the same value on a shared node (MPI safe).

Facet integrals of P1 functions are lumped exactly: a triangle of area A gives A/3 to
each of its vertices, which is ``assemble(inner(c, w) ds)`` for a constant ``c``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional, Sequence, Union

import numpy as np

from fem.errors import InputError

TimeFunction = Callable[[float], float]


@dataclass(frozen=True)
class HalfSine:
    """Half-sine pulse ``amplitude * sin(pi t / duration)`` for 0 <= t <= duration, else 0.

    Args: amplitude (unit of the quantity it scales, usually 1); duration (s).
    """

    amplitude: float = 1.0
    duration: float = 5e-6

    def __call__(self, t: float) -> float:
        if 0.0 <= t <= self.duration:
            return self.amplitude * math.sin(math.pi * t / self.duration)
        return 0.0


def sine_dome(amplitude: float = 1.0, duration: float = 5e-6) -> HalfSine:
    """The seed's Lamb-problem drive: a 5 us half-sine "dome" (design/mca-model.md §8)."""
    return HalfSine(amplitude, duration)


@dataclass(frozen=True)
class Fixed:
    """All three displacement components held at zero on ``face``."""

    face: str


@dataclass(frozen=True)
class Roller:
    """Roller / symmetry: one component held at zero on ``face``.

    ``component`` 0, 1, 2 (x, y, z); None = the face's normal axis (the face must be plane and
    axis-aligned).
    """

    face: str
    component: Optional[int] = None


@dataclass(frozen=True)
class Velocity:
    """Prescribed velocity on ``face`` (m/s): ``value * pulse(t)`` (pulse None = 1).

    ``component`` None: value is a 3-vector for all components; else a scalar for that one.
    ``value`` may also be a function of the reference node positions X (k, 3) (m) returning
    (k, 3), or (k,) for one component: a velocity varying over the face (e.g. the affine
    field of a simple shear, v_x = γ̇ (y − y_0)), evaluated once when the solver is built.
    """

    face: str
    value: Union[float, Sequence[float]]
    component: Optional[int] = None
    pulse: Optional[TimeFunction] = None


@dataclass(frozen=True)
class Traction:
    """Surface traction ``value * pulse(t)`` on ``face`` (Pa, global components, 3-vector)."""

    face: str
    value: Sequence[float]
    pulse: Optional[TimeFunction] = None


@dataclass(frozen=True)
class Pressure:
    """Pressure ``value * pulse(t)`` on ``face`` (Pa, positive pushes into the body)."""

    face: str
    value: float
    pulse: Optional[TimeFunction] = None


@dataclass(frozen=True)
class Absorbing:
    """Lysmer–Kuhlemeyer viscous boundary on ``face``: traction ``-rho (vP v_n n + vS v_t)``.

    Exact for plane P and S waves at normal incidence; it makes a truncated substrate behave
    like a half-space (Lysmer & Kuhlemeyer 1969, J. Eng. Mech. Div. 95:859).
    """

    face: str


Condition = Union[Fixed, Roller, Velocity, Traction, Pressure, Absorbing]


@dataclass
class FaceGeometry:
    """Lumped geometry of one face: per local node, shape (nn, ...)."""

    nodes: np.ndarray       # (k,) int32 local node indices touching the face (owned + ghost)
    area: np.ndarray        # (nn,) sum of A/3 of the face's triangles at each node (m^2)
    normal_area: np.ndarray  # (nn, 3) sum of n A/3 (outward unit normal n) (m^2)
    nnt_area: np.ndarray    # (nn, 6) sum of (n n^T) A/3, Voigt xx yy zz yz xz xy (m^2)
    #: with per-cell impedances (several materials): (nn,) sum of rho vS A/3 and (nn, 6)
    #: sum of rho (vP - vS) (n n^T) A/3 over the face's triangles, each with its cell's
    #: rho, vP, vS (kg/s); else None
    shear_impedance_area: np.ndarray | None = None
    normal_impedance_nnt: np.ndarray | None = None


@dataclass
class BoundaryData:
    """Conditions resolved into flat dof indices (index = 3 node + component) and weights."""

    zero_dofs: np.ndarray                       # (k,) int64 held at zero velocity
    velocity: list                              # [(dofs (k,), values (k,), pulse or None)]
    loads: list                                 # [(weights (3 nn,) N/Pa, pulse or None)]
    dashpot_nodes: np.ndarray                   # (k,) int32
    dashpot_c: np.ndarray                       # (k, 3, 3) N s/m
    faces: dict                                 # name -> FaceGeometry

    @property
    def prescribed_dofs(self) -> np.ndarray:
        """All dofs whose velocity is imposed (zero or prescribed), sorted, unique."""
        parts = [self.zero_dofs] + [d for d, _, _ in self.velocity]
        return np.unique(np.concatenate(parts)) if parts else np.empty(0, np.int64)


def box_facet_tags(msh, tol: float = 1e-9):
    """Facet tags of the six faces of an axis-aligned box mesh (e.g. ``create_box``).

    Returns:
        ``(facet_tags, {"x-min": 1, "x-max": 2, "y-min": 3, "y-max": 4, "z-min": 5, "z-max": 6})``.
    """
    from dolfinx import mesh as dmesh

    x = msh.geometry.x
    lo, hi = np.empty(3), np.empty(3)
    msh.comm.Allreduce(np.ascontiguousarray(x.min(axis=0)), lo, op=_mpi_op("MIN"))
    msh.comm.Allreduce(np.ascontiguousarray(x.max(axis=0)), hi, op=_mpi_op("MAX"))
    tol = tol * float(np.max(hi - lo))
    names, idx, val = {}, [], []
    fdim = msh.topology.dim - 1
    for axis, ax in enumerate("xyz"):
        for side, bound in (("min", lo[axis]), ("max", hi[axis])):
            tag = len(names) + 1
            names[f"{ax}-{side}"] = tag
            facets = dmesh.locate_entities_boundary(
                msh, fdim, lambda p, a=axis, b=bound: np.abs(p[a] - b) <= tol)
            idx.append(facets)
            val.append(np.full(len(facets), tag, dtype=np.int32))
    idx, val = np.concatenate(idx), np.concatenate(val)
    # an edge facet cannot lie on two faces of a box, so indices are unique
    order = np.argsort(idx)
    return dmesh.meshtags(msh, fdim, idx[order].astype(np.int32), val[order]), names


def _mpi_op(name):
    from mpi4py import MPI

    return getattr(MPI, name)


def sum_to_owners(V, arr: np.ndarray) -> np.ndarray:
    """Sum per-rank nodal contributions onto owners and copy to ghosts.

    Args:
        V: the P1 vector space (block size 3).
        arr: (nn, 3k) local contributions (owned + ghost nodes).

    Returns:
        (nn, 3k) summed values, identical on every rank that holds a node.
    """
    from dolfinx import fem
    from petsc4py import PETSc

    out = np.empty_like(arr)
    tmp = fem.Function(V)
    for k in range(arr.shape[1] // 3):
        tmp.x.array[:] = arr[:, 3 * k:3 * k + 3].ravel()
        tmp.vector.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        tmp.vector.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        out[:, 3 * k:3 * k + 3] = tmp.x.array.reshape(-1, 3)
    return out


def face_geometry(V, facet_tags, tag: int, vertex_to_node: np.ndarray, X: np.ndarray,
                  impedance=None) -> FaceGeometry:
    """Lumped areas, area-weighted normals and n n^T of the facets tagged ``tag``.

    Args:
        V: P1 vector space. facet_tags: dolfinx MeshTags of dimension 2.
        tag: the face's tag value. vertex_to_node: (nv,) vertex -> node map.
        X: (nn, 3) node coordinates (m).
        impedance: optional (n_local_cells, 2) rho vS and rho (vP - vS) per cell (kg/(m^2 s)):
            also lump them over the triangles, each with its own cell's values.
    """
    msh = V.mesh
    top = msh.topology
    top.create_connectivity(2, 0)
    top.create_connectivity(2, 3)
    top.create_connectivity(3, 0)
    f2v, f2c, c2v = top.connectivity(2, 0), top.connectivity(2, 3), top.connectivity(3, 0)
    facets = facet_tags.indices[facet_tags.values == tag]
    nn = X.shape[0]
    touched = np.zeros((nn, 3))
    tri_v = f2v.array.reshape(-1, 3)[facets]
    touched[vertex_to_node[tri_v].ravel(), 0] = 1.0
    own = facets[facets < top.index_map(2).size_local]  # ghost facets are summed by owners
    tri_v = f2v.array.reshape(-1, 3)[own]
    tri = vertex_to_node[tri_v]                                 # (k, 3) nodes
    p0, p1, p2 = X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    area = 0.5 * np.linalg.norm(n, axis=1)
    n = n / (2.0 * area[:, None])
    cell = f2c.array[f2c.offsets[own]]                          # the one cell of an exterior facet
    opposite = c2v.array.reshape(-1, 4)[cell].sum(axis=1) - tri_v.sum(axis=1)
    inward = np.einsum("ij,ij->i", n, X[vertex_to_node[opposite]] - p0) > 0.0
    n[inward] *= -1.0
    a3 = (area / 3.0)[:, None]
    nnt = np.stack([n[:, 0] * n[:, 0], n[:, 1] * n[:, 1], n[:, 2] * n[:, 2],
                    n[:, 1] * n[:, 2], n[:, 0] * n[:, 2], n[:, 0] * n[:, 1]], axis=1)
    parts = [a3, a3 * n, a3 * nnt, np.zeros((len(own), 2))]
    if impedance is not None:        # + rho vS A/3 (1), rho (vP - vS) nn^T A/3 (6), pad (2)
        z = np.asarray(impedance, float)[cell]
        parts += [a3 * z[:, :1], a3 * z[:, 1:2] * nnt, np.zeros((len(own), 2))]
    row = np.concatenate(parts, axis=1)
    acc = np.zeros((nn, row.shape[1]))  # area, area*n (3), area*nn^T (6), pad to a multiple of 3
    for k in range(3):
        np.add.at(acc, tri[:, k], row)
    acc = sum_to_owners(V, acc)
    touched = sum_to_owners(V, touched)
    extra = {}
    if impedance is not None:
        extra = dict(shear_impedance_area=acc[:, 12].copy(),
                     normal_impedance_nnt=acc[:, 13:19].copy())
    return FaceGeometry(nodes=np.flatnonzero(touched[:, 0] > 0).astype(np.int32),
                        area=acc[:, 0].copy(), normal_area=acc[:, 1:4].copy(),
                        nnt_area=acc[:, 4:10].copy(), **extra)


def _normal_axis(name: str, geo: FaceGeometry, comm, n_owned: int) -> int:
    """The axis of a plane, axis-aligned face, decided collectively (the same on every rank).

    The face's area and area-weighted normal are summed over the owned nodes and then over
    the ranks: a rank holding no node of the face must reach the same verdict (and raise, or
    not, together with the others) rather than decide from its own empty sums.
    """
    local = np.concatenate([[geo.area[:n_owned].sum()], geo.normal_area[:n_owned].sum(axis=0)])
    total_na = comm.allreduce(local, op=_mpi_op("SUM"))
    total, na = float(total_na[0]), total_na[1:]
    axis = int(np.argmax(np.abs(na)))
    if total <= 0.0 or abs(na[axis]) < (1.0 - 1e-6) * total:
        raise InputError(f"boundary {name!r}: Roller without component needs a plane, "
                         "axis-aligned face; give component=0/1/2")
    return axis


def _vector3(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(f"boundary {name!r}: expected a finite 3-vector, got {value!r}")
    return arr


def _velocity_field(name, cond, X):
    """A Velocity condition's values at the face's nodes X (k, 3), checked."""
    shape = (len(X), 3) if cond.component is None else (len(X),)
    vals = np.asarray(cond.value(np.array(X, dtype=float)), dtype=float)
    if vals.shape != shape:
        raise InputError(f"boundary {name!r}: the velocity function returned shape "
                         f"{vals.shape}, expected {shape}")
    if not np.all(np.isfinite(vals)):
        raise InputError(f"boundary {name!r}: the velocity function returned non-finite values")
    return np.ascontiguousarray(vals)


def build_boundary(V, facet_tags, face_ids: dict, conditions, rho: float, vP: float,
                   vS: float, vertex_to_node: np.ndarray, X: np.ndarray,
                   impedance=None) -> BoundaryData:
    """Resolve conditions on named faces into nodal data (see BoundaryData).

    Args:
        V: P1 vector space. facet_tags: MeshTags (dim 2) or None if no conditions.
        face_ids: ``{name: tag}``. conditions: iterable of Fixed/Roller/Velocity/Traction/
            Pressure/Absorbing. rho (kg/m^3), vP, vS (m/s): for the dashpots.
        vertex_to_node: (nv,) map; X: (nn, 3) node coordinates (m).
        impedance: optional (n_local_cells, 2) per-cell rho vS, rho (vP - vS) (several
            materials): the dashpots then take each triangle's own cell's values, not
            rho, vP, vS.

    Raises:
        InputError: unknown face name (listing the known ones), empty face, bad component.
    """
    conditions = list(conditions or [])
    faces, zero, velocity, loads = {}, [], [], []
    nn = X.shape[0]
    dash = np.zeros((nn, 6))
    for cond in conditions:
        name = cond.face
        if name not in faces:
            if facet_tags is None or name not in face_ids:
                known = ", ".join(sorted(face_ids or {})) or "none"
                raise InputError(f"boundary: unknown face {name!r} (known faces: {known})")
            geo = face_geometry(V, facet_tags, face_ids[name], vertex_to_node, X, impedance)
            total = V.mesh.comm.allreduce(geo.area.sum(), op=_mpi_op("SUM"))
            if total <= 0.0:
                raise InputError(f"boundary {name!r}: face tag {face_ids[name]} has no facets")
            faces[name] = geo
        geo = faces[name]
        nodes = geo.nodes.astype(np.int64)
        if isinstance(cond, Fixed):
            zero.append((3 * nodes[:, None] + np.arange(3)).ravel())
        elif isinstance(cond, Roller):
            comp = (_normal_axis(name, geo, V.mesh.comm, V.dofmap.index_map.size_local)
                    if cond.component is None else int(cond.component))
            if comp not in (0, 1, 2):
                raise InputError(f"boundary {name!r}: component must be 0, 1 or 2, got {comp}")
            zero.append(3 * nodes + comp)
        elif isinstance(cond, Velocity):
            if cond.component is not None and int(cond.component) not in (0, 1, 2):
                raise InputError(f"boundary {name!r}: component must be 0, 1 or 2, got "
                                 f"{cond.component!r}")
            field = _velocity_field(name, cond, X[nodes]) if callable(cond.value) else None
            if cond.component is None:
                dofs = (3 * nodes[:, None] + np.arange(3)).ravel()
                vals = (field.ravel() if field is not None
                        else np.tile(_vector3(name, cond.value), len(nodes)))
            else:
                dofs = 3 * nodes + int(cond.component)
                vals = field if field is not None else np.full(len(nodes), float(cond.value))
            velocity.append((dofs, vals, cond.pulse))
        elif isinstance(cond, Traction):
            vec = _vector3(name, cond.value)
            loads.append(((geo.area[:, None] * vec).ravel(), cond.pulse))
        elif isinstance(cond, Pressure):
            loads.append(((-float(cond.value) * geo.normal_area).ravel(), cond.pulse))
        elif isinstance(cond, Absorbing):
            # C = rho A/3 [vS I + (vP - vS) n n^T], summed over the face's triangles
            if impedance is None:
                dash[:, :3] += rho * vS * geo.area[:, None]
                dash += rho * (vP - vS) * geo.nnt_area
            else:
                dash[:, :3] += geo.shear_impedance_area[:, None]
                dash += geo.normal_impedance_nnt
        else:
            raise InputError(f"boundary: unknown condition {cond!r}")
    dash_nodes = np.flatnonzero(np.any(dash != 0.0, axis=1)).astype(np.int32)
    c = np.zeros((len(dash_nodes), 3, 3))
    d = dash[dash_nodes]
    for (i, j), k in {(0, 0): 0, (1, 1): 1, (2, 2): 2, (1, 2): 3, (0, 2): 4, (0, 1): 5}.items():
        c[:, i, j] = c[:, j, i] = d[:, k]
    zero_dofs = np.unique(np.concatenate(zero)) if zero else np.empty(0, np.int64)
    return BoundaryData(zero_dofs=zero_dofs, velocity=velocity, loads=loads,
                        dashpot_nodes=dash_nodes, dashpot_c=c, faces=faces)
