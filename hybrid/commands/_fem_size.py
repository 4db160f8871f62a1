"""Size of a FEM body before it is meshed: cells, dofs and memory from the mesh size.

Used by the FEM commands (``hybrid modal``, ``hybrid converge``) to refuse, before gmsh or
dolfinx allocate anything, a mesh that cannot fit in memory (exit 2, naming the estimate,
the memory available and ``--mesh-size``).
"""
from __future__ import annotations

from math import pi

#: tetrahedra per h³ of body volume that the gmsh builders produce (measured, box
#: 1 × 0.1 × 0.1 m: 5.5 at h = 0.025 m (3523 cells), 5.0 at h = 0.0125 m (25695 cells))
CELLS_PER_H3 = 5.0

#: vector dofs per cell (measured on the same meshes: P2 5.57 and 4.77; P1 = 3 × vertices per
#: cell, ≈ 3/5.5 from the P2 counts' vertex share)
DOFS_PER_CELL = {1: 0.55, 2: 4.77}

#: peak bytes per dof of a modal solve (measured P2: maximum RSS 283 MB at 19611 dofs,
#: 1147 MB at 122580 dofs, i.e. 8.4 kB per added dof; the LU factor grows faster than
#: linearly, so this is a lower estimate for finer meshes; P1 uses the same figure)
BYTES_PER_DOF = 8.4e3


def body_volume(shape: str, size) -> float:
    """Volume (m³) of a ``shape`` with the ``--size`` numbers (box LX,LY,LZ; cylinder R,H;
    cone R_BOTTOM,R_TOP,H)."""
    if shape == "box":
        return float(size[0] * size[1] * size[2])
    if shape == "cylinder":
        return float(pi * size[0] ** 2 * size[1])
    r1, r2, h = size
    return float(pi * h * (r1 * r1 + r1 * r2 + r2 * r2) / 3.0)


def estimate(shape: str, size, mesh_size: float, degree: int) -> dict:
    """Estimated cells, dofs and bytes of a body meshed at ``mesh_size`` (m), P``degree``."""
    cells = CELLS_PER_H3 * body_volume(shape, size) / mesh_size ** 3
    dofs = DOFS_PER_CELL.get(degree, DOFS_PER_CELL[2]) * cells
    return {"cells": cells, "dofs": dofs, "bytes": dofs * BYTES_PER_DOF}


def check(shape: str, size, mesh_size: float, degree: int) -> dict:
    """Refuse (InputError naming --mesh-size) a mesh that cannot fit in memory; returns the
    estimate with the memory available."""
    from mca.limits import check_memory
    est = estimate(shape, size, mesh_size, degree)
    out = check_memory(est["bytes"], f"a mesh of {est['cells']:.3g} cells ({est['dofs']:.3g} "
                                     f"dofs, P{degree})", "--mesh-size")
    return {"cells": est["cells"], "dofs": est["dofs"], **out}


def check_args(args, mesh_size: float):
    """:func:`check` for the body options of a FEM command (None for a user mesh file, whose
    size shows only once it is read). Cheap: call it before MPI and dolfinx start."""
    from hybrid.commands._femcli import SIZE_FIELDS, InputError, parse_floats
    if getattr(args, "mesh_file", None):
        return None
    size = parse_floats(args.size, "size", len(SIZE_FIELDS[args.shape]))
    if not mesh_size > 0.0:
        raise InputError(f"mesh-size: must be positive, got {mesh_size:g}")
    return check(args.shape, size, mesh_size, getattr(args, "degree", 2))
