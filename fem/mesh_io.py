"""gmsh model / .msh file -> dolfinx mesh with cell and facet tags and a name -> tag map.

Rank 0 builds (or reads) the gmsh model; every rank then calls dolfinx's
``gmshio.model_to_mesh`` (collective), which distributes the mesh. ``gmshio.read_from_msh``
is broken in dolfinx 0.5.2 (NameError), hence ``gmsh.merge`` + ``model_to_mesh`` here.
A failure on rank 0 is broadcast so that the other ranks raise the same error instead of
hanging in a collective.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field

import numpy as np

from fem.errors import InputError


@dataclass
class TaggedMesh:
    """A distributed dolfinx mesh with its physical groups.

    Attributes:
        mesh: dolfinx Mesh (tetrahedra).
        cell_tags, facet_tags: dolfinx MeshTags of dimension 3 and 2 (physical tags).
        names: physical group name -> tag (volumes and faces have distinct tags in builders).
        dims: physical group name -> dimension (3 volume, 2 face).
        aliases: accepted alternative names -> canonical name (e.g. ``top`` -> ``z-max``).
        quality: mesh-quality report (fem.quality.QualityReport) or None if not checked.
    """

    mesh: object
    cell_tags: object
    facet_tags: object
    names: dict[str, int]
    dims: dict[str, int]
    aliases: dict[str, str] = field(default_factory=dict)
    quality: object = None

    def __iter__(self):
        """Unpack as ``(mesh, cell_tags, facet_tags, names)``."""
        return iter((self.mesh, self.cell_tags, self.facet_tags, self.names))

    def face_names(self) -> list[str]:
        return [n for n, d in self.dims.items() if d == 2]

    def resolve(self, name: str, dim: int = 2) -> str:
        """Canonical group name for ``name`` (alias allowed); InputError with a suggestion."""
        canonical = self.aliases.get(name, name)
        if self.dims.get(canonical) == dim:
            return canonical
        known = [n for n, d in self.dims.items() if d == dim]
        known_all = sorted(known + [a for a, c in self.aliases.items() if c in known])
        close = difflib.get_close_matches(name, known_all, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        what = "face" if dim == 2 else "volume"
        raise InputError(f"unknown {what} name '{name}'{hint}; known: {', '.join(known_all) or 'none'}")

    def facet_tag(self, name: str) -> int:
        return self.names[self.resolve(name, 2)]

    def facets(self, name: str) -> np.ndarray:
        """Local facet indices (int32) of face group ``name`` on this rank."""
        return self.facet_tags.find(self.facet_tag(name))

    def volume_names(self) -> list[str]:
        """Names of the volume (cell) physical groups, e.g. ``overlap``, ``continuum``."""
        return [n for n, d in self.dims.items() if d == 3]

    def volume_ids(self) -> dict[str, int]:
        """Volume group name -> cell tag: the ``volume_ids`` of ``ExplicitSolver``."""
        return {n: self.names[n] for n in self.volume_names()}

    def cells(self, name: str) -> np.ndarray:
        """Local cell indices (int32) of volume group ``name`` on this rank."""
        return self.cell_tags.find(self.names[self.resolve(name, 3)])


def _world():
    from mpi4py import MPI

    return MPI.COMM_WORLD


def _convert(comm, gmsh_or_none, groups, aliases, check_quality: bool, source: str,
             scale: float = 1.0) -> TaggedMesh:
    """Collective: rank 0 holds the model (``gmsh_or_none``), all ranks get the TaggedMesh;
    its coordinates multiplied by ``scale`` (a model built in scaled units)."""
    from dolfinx.io import gmshio

    from fem.quality import check_mesh_quality, mesh_quality

    groups = comm.bcast(groups, root=0)
    model = gmsh_or_none.model if gmsh_or_none is not None else None
    msh, ct, ft = gmshio.model_to_mesh(model, comm, 0, gdim=3)
    if scale != 1.0:
        msh.geometry.x[:] *= scale
    names = {n: t for n, (d, t) in groups.items() if d in (2, 3)}
    dims = {n: d for n, (d, t) in groups.items() if d in (2, 3)}
    quality = check_mesh_quality(msh, source=source) if check_quality else mesh_quality(msh)
    return TaggedMesh(msh, ct, ft, names, dims, dict(aliases), quality)


def _on_root(comm, action):
    """Run ``action()`` on rank 0 and broadcast success; re-raise rank 0's input error everywhere."""
    err = None
    result = None
    if comm.rank == 0:
        try:
            result = action()
        except (InputError, FileNotFoundError, ValueError) as exc:
            err = (type(exc).__name__, str(exc))
        except Exception as exc:  # gmsh raises plain Exception on bad geometry/files
            err = ("Exception", f"gmsh: {exc}")
    err = comm.bcast(err, root=0)
    if err is not None:
        kind, msg = err
        if kind == "FileNotFoundError":
            raise InputError(f"mesh file not found: {msg}")
        raise InputError(msg) if kind in ("InputError", "ValueError", "Exception") else RuntimeError(msg)
    return result


def build_mesh(shape: str, comm=None, msh_path: str | None = None, check_quality: bool = True,
               **params) -> TaggedMesh:
    """Build a gmsh shape (see ``meshes.builders.BUILDERS``) and convert it to dolfinx.

    Args:
        shape: ``box``, ``refined-box``, ``box-with-cavity``, ``cylinder`` or ``cone``.
        comm: MPI communicator (default COMM_WORLD); rank 0 runs gmsh.
        msh_path: also write the gmsh mesh there (rank 0), optional.
        check_quality: raise InputError on degenerate/sliver cells.
        **params: builder arguments (sizes in m), e.g. ``size=(1, .1, .1), h=0.025``.

    Returns:
        TaggedMesh (collective).
    """
    from meshes import builders, export
    from meshes.session import gmsh_session

    comm = comm or _world()
    if shape not in builders.BUILDERS:
        close = difflib.get_close_matches(shape, list(builders.BUILDERS), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise InputError(f"shape: unknown shape '{shape}'{hint}; known: {', '.join(builders.BUILDERS)}")
    aliases = builders.AXIAL_ALIASES if shape in ("cylinder", "cone") else builders.BOX_ALIASES
    scale = length_scale(params)
    if scale != 1.0:
        params = _scaled(params, 1.0 / scale)
    with gmsh_session(shape) if comm.rank == 0 else _null() as g:
        def make():
            groups = builders.BUILDERS[shape](g, **params)
            if msh_path:
                if scale != 1.0:
                    export.scale_nodes(g, scale)
                export.write(g, msh_path)
                if scale != 1.0:
                    export.scale_nodes(g, 1.0 / scale)
            return groups

        groups = _on_root(comm, make)
        return _convert(comm, g, groups, aliases, check_quality, f"shape {shape}", scale)


#: below this largest length (m) a shape is built in scaled units: OpenCASCADE's fixed
#: confusion tolerance (1e-7 model units) makes boolean operations fail at the nanometre
#: scale (a 22 nm box with a cavity touching five faces: "OpenCASCADE exception")
SCALE_BELOW = 1e-3


def length_scale(params: dict) -> float:
    """1, or the power of ten that brings the largest length among the builder's
    ``params`` (every number but a flag is a length in m) into [1, 10)."""
    values = [abs(v) for v in _numbers(params.values())]
    top = max(values, default=0.0)
    if not (0.0 < top < SCALE_BELOW) or not math.isfinite(top):
        return 1.0
    return 10.0 ** math.floor(math.log10(top))


def _numbers(values):
    for v in values:
        if isinstance(v, bool) or v is None or isinstance(v, str):
            continue
        if isinstance(v, (int, float)):
            yield float(v)
        else:
            try:
                yield from _numbers(list(v))
            except TypeError:
                continue


def _scaled(value, factor):
    if isinstance(value, dict):
        return {k: _scaled(v, factor) for k, v in value.items()}
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value) * factor
    try:
        return type(value)(_scaled(v, factor) for v in value) if isinstance(value, (list, tuple)) \
            else [_scaled(v, factor) for v in value]
    except TypeError:
        return value


def read_msh(path: str, comm=None, check_quality: bool = True) -> TaggedMesh:
    """Read a user's gmsh ``.msh`` (physical names become the name map).

    Without any volume physical group, all volumes form the group ``solid`` (only physical
    groups are imported by dolfinx). Faces are addressed by their physical names, or
    ``2d-<tag>`` if unnamed.

    Raises:
        InputError: missing file, unreadable file, no 3D elements, or bad cells.
    """
    from meshes.session import gmsh_session, physical_groups, merge_file

    comm = comm or _world()
    with gmsh_session("user") if comm.rank == 0 else _null() as g:
        def load():
            merge_file(g, path)
            if not g.model.getEntities(3):
                raise InputError(f"{path}: no volume (3D) entities; a tetrahedral mesh is required")
            if not g.model.getPhysicalGroups(3):
                tag = max([t for _, t in g.model.getPhysicalGroups()] + [0]) + 1
                g.model.addPhysicalGroup(3, [t for _, t in g.model.getEntities(3)], tag)
                g.model.setPhysicalName(3, tag, "solid")
            groups = physical_groups(g)
            _check_unique_tags(groups, path)
            return groups

        groups = _on_root(comm, load)
        from meshes.builders import AXIAL_ALIASES, BOX_ALIASES

        # our own builders' files keep their aliases (top/bottom) if the file does not use them
        aliases = {a: c for a, c in {**BOX_ALIASES, **AXIAL_ALIASES}.items()
                   if c in groups and a not in groups}
        return _convert(comm, g, groups, aliases, check_quality, path)


def _check_unique_tags(groups, source):
    faces = [t for d, t in groups.values() if d == 2]
    if len(faces) != len(set(faces)):
        raise InputError(f"{source}: face physical groups share tags")


class _null:
    """Context manager standing in for the gmsh session on ranks other than 0."""

    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def group_cells(cell_tags, tag: int, n_owned: int) -> np.ndarray:
    """Owned local cell indices (int32, sorted) carrying physical tag ``tag``.

    Args:
        cell_tags: dolfinx MeshTags of dimension 3. n_owned: owned cells on this rank
            (ghost cells, numbered after them, are dropped).
    """
    found = np.asarray(cell_tags.find(int(tag)), dtype=np.int32)
    return found[found < n_owned]


def group_nodes(cell_tags, tag: int, cell_nodes: np.ndarray) -> np.ndarray:
    """Local node (dof-block) indices (int32, sorted, owned and ghost) of the cells carrying
    ``tag``, owned or ghost cells alike (a node of the group on this rank is found even if
    only a ghost cell of the group touches it).

    Args:
        cell_tags: dolfinx MeshTags of dimension 3. cell_nodes: (n_local_cells, 4) P1
            dofmap of the owned and ghost cells.
    """
    found = np.asarray(cell_tags.find(int(tag)), dtype=np.int64)
    found = found[found < len(cell_nodes)]
    return np.unique(cell_nodes[found]).astype(np.int32)
