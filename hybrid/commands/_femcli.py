"""Shared argument handling of the FEM commands (``hybrid modal``, ``hybrid converge``).

Parsing raises ``fem.errors.InputError`` naming the option, which the CLI maps to exit 2.
"""
from __future__ import annotations

import json
import os
import sys

from fem.errors import InputError

#: default material: structural steel (the project's reference bar, design notes §4)
STEEL = {"E": 210e9, "nu": 0.3, "rho": 7800.0}

#: --size meaning per shape
SIZE_FIELDS = {"box": ("LX", "LY", "LZ"), "cylinder": ("R", "H"), "cone": ("R_BOTTOM", "R_TOP", "H")}


def add_body_arguments(p, models=("fem",)) -> None:
    """Options describing the body, its material, mesh and clamped faces; ``models``: the
    discretisations the command offers (``--model``)."""
    p.add_argument("--model", choices=list(models), default="fem",
                   help="discretisation" if len(models) > 1 else "discretisation (only fem here)")
    p.add_argument("--shape", choices=sorted(SIZE_FIELDS), default="box",
                   help="body shape (box: axis-aligned from the origin; cylinder/cone: axis +z)")
    p.add_argument("--size", default="1,0.1,0.1",
                   help="box LX,LY,LZ; cylinder R,H; cone R_BOTTOM,R_TOP,H (m); default 1,0.1,0.1")
    p.add_argument("--mesh-file", metavar="MSH", help="use this gmsh .msh instead of --shape/--size")
    p.add_argument("--material", default="E=210e9,nu=0.3,rho=7800",
                   help="rho plus two of E, nu, K, G (SI), e.g. E=210e9,nu=0.3,rho=7800 or K=..,G=..,rho=..")
    p.add_argument("--fixed", default="x-min",
                   help="comma-separated clamped face names (box: x-min..z-max, top, bottom); "
                        "'none' for a free body")
    p.add_argument("--degree", type=int, choices=[1, 2], default=2, help="Lagrange degree")
    p.add_argument("--modes", type=int, default=6, help="number of modes")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.add_argument("--output", metavar="DIR", help="write results into DIR (never overwrites)")


def parse_floats(text: str, key: str, n: int | None = None) -> list[float]:
    """``"1,0.1,0.1"`` -> floats; InputError naming ``key`` if malformed or of wrong length."""
    try:
        vals = [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{key}: expected comma-separated numbers, got {text!r}") from None
    if n is not None and len(vals) != n:
        raise InputError(f"{key}: expected {n} numbers, got {len(vals)} in {text!r}")
    if not vals:
        raise InputError(f"{key}: no value given")
    return vals


def parse_material(text: str) -> dict:
    """``"E=210e9,nu=0.3,rho=7800"`` -> ``{rho, K, G, E, nu}`` (SI), validated via fem.forms."""
    from fem.forms import moduli_from

    given = {}
    for item in str(text).split(","):
        if not item.strip():
            continue
        if "=" not in item:
            raise InputError(f"material: expected KEY=VALUE, got {item!r}")
        key, value = (s.strip() for s in item.split("=", 1))
        if key not in ("E", "nu", "K", "G", "rho"):
            raise InputError(f"material: unknown key {key!r} (use rho and two of E, nu, K, G)")
        try:
            given[key] = float(value)
        except ValueError:
            raise InputError(f"material: {key}: expected a number, got {value!r}") from None
    if "rho" not in given:
        raise InputError("material: rho (density, kg/m^3) is required")
    if not given["rho"] > 0.0:
        raise InputError(f"material: rho: density must be positive, got {given['rho']:g}")
    K, G = moduli_from(**{k: v for k, v in given.items() if k != "rho"})
    E = 9.0 * K * G / (3.0 * K + G)
    nu = (3.0 * K - 2.0 * G) / (2.0 * (3.0 * K + G))
    return {"rho": given["rho"], "K": K, "G": G, "E": E, "nu": nu}


def fixed_faces(text: str) -> list[str]:
    names = [s.strip() for s in str(text).split(",") if s.strip()]
    return [] if names in ([], ["none"]) else names


def build_body(args, mesh_size: float, comm=None):
    """TaggedMesh of the body described by ``args`` at element size ``mesh_size`` (m)."""
    from fem.mesh_io import build_mesh, read_msh

    if args.mesh_file:
        if not os.path.isfile(args.mesh_file):
            raise InputError(f"mesh-file: no such file: {args.mesh_file}")
        return read_msh(args.mesh_file, comm)
    fields = SIZE_FIELDS[args.shape]
    size = parse_floats(args.size, "size", len(fields))
    if not mesh_size > 0.0:
        raise InputError(f"mesh-size: must be positive, got {mesh_size:g}")
    from hybrid.commands import _fem_size   # refuses a mesh that cannot fit in memory
    _fem_size.check(args.shape, size, mesh_size, getattr(args, "degree", 2))
    if args.shape == "box":
        return build_mesh("box", comm, size=size, h=mesh_size)
    if args.shape == "cylinder":
        return build_mesh("cylinder", comm, radius=size[0], height=size[1], h=mesh_size)
    return build_mesh("cone", comm, r_bottom=size[0], r_top=size[1], height=size[2], h=mesh_size)


def cantilever_size(args, fixed: list[str]):
    """``(L, b, h)`` if the body is a box bar along x clamped at x-min only, else None."""
    if args.mesh_file or args.shape != "box" or fixed != ["x-min"]:
        return None
    size = parse_floats(args.size, "size", 3)
    return size if size[0] >= 2.0 * max(size[1], size[2]) else None


def fresh_names(directory: str, names: list[str]) -> tuple[list[str], str]:
    """Paths for ``names`` in ``directory`` that do not overwrite existing files.

    If any already exists, every name gets the smallest suffix ``-N`` (N >= 2) for which none
    exists, so that files of one result keep one suffix. Returns (paths, note) where note says
    which names were chosen ('' when no renaming was needed).
    """
    os.makedirs(directory, exist_ok=True)

    def paths(suffix):
        out = []
        for name in names:
            stem, ext = os.path.splitext(name)
            out.append(os.path.join(directory, f"{stem}{suffix}{ext}"))
        return out

    candidate, n = paths(""), 1
    while any(os.path.exists(p) or os.path.exists(os.path.splitext(p)[0] + ".h5") for p in candidate):
        n += 1
        candidate = paths(f"-{n}")
    note = "" if n == 1 else (f"existing results in {directory} kept; writing "
                              + ", ".join(os.path.basename(p) for p in candidate))
    return candidate, note


def emit_json(obj, comm=None) -> None:
    """Print ``obj`` as JSON on rank 0."""
    if comm is None or comm.rank == 0:
        json.dump(obj, sys.stdout, indent=2)
        sys.stdout.write("\n")
        sys.stdout.flush()


def note(text: str, comm=None) -> None:
    """A human note on stderr (rank 0)."""
    if text and (comm is None or comm.rank == 0):
        print(text, file=sys.stderr)
