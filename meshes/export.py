"""Writing a meshed gmsh model: native ``.msh`` or any meshio format (``.vtu``, ``.xdmf``, ...).

For ``.xdmf`` dolfinx wants one cell type per file: the tetrahedra go to ``<path>`` and the
tagged triangles to ``<stem>_facets.xdmf``, both with the cell data ``name_to_read``
(physical tags), as dolfinx's ``XDMFFile.read_meshtags(name="Grid")`` expects.
"""
from __future__ import annotations

import os

import numpy as np

_GMSH_TYPES = {4: ("tetra", 4), 2: ("triangle", 3)}  # gmsh element type -> (meshio name, nodes)


def to_meshio(gmsh):
    """The current meshed model as a ``meshio.Mesh`` (physical-group cells only).

    Returns:
        meshio.Mesh with points (n, 3), cell blocks ``tetra`` (m, 4) and ``triangle`` (k, 3)
        and cell data ``gmsh:physical`` (physical tag per cell).
    """
    import meshio

    tags, coords, _ = gmsh.model.mesh.getNodes()
    order = np.argsort(tags)
    index = np.empty(int(tags.max()) + 1, dtype=np.int64)
    index[tags[order]] = np.arange(len(tags))
    points = coords.reshape(-1, 3)
    cells, phys = [], []
    for dim, gtype in ((3, 4), (2, 2)):
        blocks, values = [], []
        for pdim, ptag in gmsh.model.getPhysicalGroups(dim):
            for ent in gmsh.model.getEntitiesForPhysicalGroup(pdim, ptag):
                _, nodes = gmsh.model.mesh.getElementsByType(gtype, ent)
                conn = index[np.asarray(nodes, dtype=np.int64)].reshape(-1, _GMSH_TYPES[gtype][1])
                blocks.append(conn)
                values.append(np.full(len(conn), ptag, dtype=np.int32))
        if blocks:
            cells.append((_GMSH_TYPES[gtype][0], np.vstack(blocks)))
            phys.append(np.concatenate(values))
    return meshio.Mesh(points, cells, cell_data={"gmsh:physical": phys})


def write(gmsh, path: str) -> list[str]:
    """Write the current meshed model to ``path``; the format follows the extension.

    Returns:
        the list of files written.
    """
    import meshio

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if path.endswith(".msh"):
        gmsh.write(path)
        return [path]
    m = to_meshio(gmsh)
    if not path.endswith(".xdmf"):
        meshio.write(path, m)
        return [path]
    written = []
    stem = path[: -len(".xdmf")]
    for block, data, target in ((0, "tetra", path), (1, "triangle", f"{stem}_facets.xdmf")):
        if block >= len(m.cells):
            continue
        cb = m.cells[block]
        meshio.write(target, meshio.Mesh(m.points, [(cb.type, cb.data)],
                                         cell_data={"name_to_read": [m.cell_data["gmsh:physical"][block]]}))
        written.append(target)
    return written


def build_file(shape: str, path: str, **params) -> dict:
    """Build ``shape`` (a key of ``meshes.builders.BUILDERS``) in its own gmsh session and
    write it to ``path`` (``.msh``, ``.vtu``, ``.xdmf``, ...); returns ``{name: (dim, tag)}``."""
    from meshes.builders import BUILDERS
    from meshes.session import gmsh_session

    with gmsh_session(shape) as g:
        groups = BUILDERS[shape](g, **params)
        write(g, path)
    return groups


def scale_nodes(gmsh, factor: float) -> None:
    """Multiply every mesh node's coordinates by ``factor`` (a model built in scaled units
    written in metres); the geometry itself is left as it is."""
    for dim, tag in gmsh.model.getEntities():
        nodes, coords, params = gmsh.model.mesh.getNodes(dim, tag, includeBoundary=False)
        coords = coords.reshape(-1, 3) * factor
        for n, c in zip(nodes, coords):
            gmsh.model.mesh.setNode(int(n), c.tolist(), [])
