"""``hybrid modal --model fem``: eigenfrequencies (Hz), mode labels and shapes of an elastic body.

Example (steel cantilever, P2, about 3 s)::

    hybrid modal --model fem --shape box --size 1,0.1,0.1 --material E=210e9,nu=0.3,rho=7800 \\
        --fixed x-min --mesh-size 0.025 --degree 2 --modes 6 --json

For a box bar clamped at x-min only, the JSON carries analytic references (Timoshenko bending
with Cowper's shear coefficient, Saint-Venant torsion for a square section, axial rod) and each
labelled mode's relative difference to them.
"""
from __future__ import annotations

import json
import time

from hybrid.commands import _femcli as cli


def register(sub) -> None:
    import argparse

    p = sub.add_parser("modal", help=__doc__.splitlines()[0].split(": ", 1)[1], description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_body_arguments(p)
    p.add_argument("--mesh-size", type=float, default=0.025, metavar="H", help="element size (m)")
    p.set_defaults(func=run)


def solve_modal(args, mesh_size: float, comm=None, output_stem: str | None = None) -> dict:
    """Build the body, solve, and return the JSON-ready summary (collective)."""
    from mpi4py import MPI

    from fem.analytic import cantilever_references
    from fem.modal import mode_keys, modal_analysis, reference_by_key

    comm = comm or MPI.COMM_WORLD
    if args.modes < 1:
        raise cli.InputError(f"modes: must be >= 1, got {args.modes}")
    mat = cli.parse_material(args.material)
    fixed = cli.fixed_faces(args.fixed)
    t0 = time.perf_counter()
    tmesh = cli.build_body(args, mesh_size, comm)
    for name in fixed:
        tmesh.resolve(name)          # unknown face -> InputError before any assembly
    t_mesh = time.perf_counter() - t0
    res = modal_analysis(tmesh, mat["K"], mat["G"], mat["rho"], fixed=fixed, degree=args.degree,
                         nev=args.modes, output_dir=output_stem)
    wall = {"mesh": t_mesh, **res.wall_s}
    wall["total"] = sum(wall.values())
    keys = mode_keys(res.labels)
    summary = {
        "model": "fem", "shape": "mesh-file" if args.mesh_file else args.shape,
        "size": args.size if not args.mesh_file else args.mesh_file, "material": mat,
        "fixed": fixed, "mesh_size": None if args.mesh_file else mesh_size, "degree": args.degree,
        "frequencies_hz": res.frequencies_hz, "labels": res.labels, "keys": keys,
        "relative_errors": res.relative_errors, "dofs": res.dofs, "cells": res.cells,
        "min_radius_ratio": tmesh.quality.min_radius_ratio, "wall_s": wall,
        "mpi_ranks": comm.size, "files": res.files,
    }
    bar = cli.cantilever_size(args, fixed)
    if bar is not None:
        refs = cantilever_references(mat["E"], mat["nu"], mat["rho"], bar)
        by_key = reference_by_key(refs)
        summary["analytic"] = {
            "shear_coefficient": refs["kappa"], "shear_coefficient_source": refs["shear_coefficient"],
            "modes": [
                {"label": lab, "key": key, "frequency_hz": f, "reference_hz": by_key[key][0],
                 "source": by_key[key][1], "relative_difference": f / by_key[key][0] - 1.0}
                for f, lab, key in zip(res.frequencies_hz, res.labels, keys) if key in by_key],
        }
    return summary


def run(args) -> int:
    from hybrid.commands._fem_size import check_args
    check_args(args, args.mesh_size)     # an oversized mesh is refused before MPI starts
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    stem = None
    if args.output:
        paths, msg = cli.fresh_names(args.output, ["modal.json", "modes.xdmf"]) if comm.rank == 0 else (None, "")
        paths = comm.bcast(paths, root=0)
        cli.note(msg, comm)
        stem = paths[1]
    summary = solve_modal(args, args.mesh_size, comm, output_stem=stem)
    if args.output and comm.rank == 0:
        with open(paths[0], "w") as fh:
            json.dump(summary, fh, indent=2)
        summary["files"] = [paths[0]] + summary["files"]
    if args.json:
        cli.emit_json(summary, comm)
    elif comm.rank == 0:
        _print_table(summary)
    return 0


def _print_table(s: dict) -> None:
    refs = {m["key"]: m for m in s.get("analytic", {}).get("modes", [])}
    h = f"h={s['mesh_size']:g} m" if s["mesh_size"] is not None else "user mesh"
    print(f"modal: {s['shape']} {s['size']}, P{s['degree']}, {h}, "
          f"{s['cells']} cells, {s['dofs']} dofs, {s['wall_s']['total']:.2f} s "
          f"(solve {s['wall_s']['solve']:.2f} s)")
    for i, (f, lab, key) in enumerate(zip(s["frequencies_hz"], s["labels"], s["keys"])):
        line = f"  {i + 1:3d}  {f:12.3f} Hz  {lab or '-':14s}"
        if key in refs:
            r = refs[key]
            line += f" ref {r['reference_hz']:10.3f} ({r['source']}) {100 * r['relative_difference']:+.2f} %"
        print(line)
    for path in s["files"]:
        print(f"  wrote {path}")
