"""``hybrid modal``: eigenfrequencies (Hz), mode labels and shapes of an elastic body (FEM or automata).

Example (steel cantilever, P2, about 3 s)::

    hybrid modal --model fem --shape box --size 1,0.1,0.1 --material E=210e9,nu=0.3,rho=7800 \\
        --fixed x-min --mesh-size 0.025 --degree 2 --modes 6 --json

The same bar as a lattice of movable cellular automata (the lattice linearised about its
reference state, mca.linear; scipy shift-and-invert, mca.modal; about 2 s)::

    hybrid modal --model mca --packing fcc --d 0.02 --rotation explicit --shape box \\
        --size 1,0.1,0.1 --material E=210e9,nu=0.3,rho=7800 --fixed x-min --modes 6 --json

(``--mesh-size`` and ``--degree`` are the FEM's; the box is filled with whole layers of
automata, a clamped face is its outer layer held fixed: hybrid/mca_modal.py.)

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
    cli.add_body_arguments(p, models=("fem", "mca"))
    p.add_argument("--mesh-size", type=float, default=0.025, metavar="H", help="element size (m)")
    p.add_argument("--packing", choices=["sc", "fcc"], default="fcc", help="mca: packing")
    p.add_argument("--d", type=float, metavar="D", help="mca: automaton size (m), required")
    p.add_argument("--rotation", choices=["explicit", "averaged", "none"], default="explicit",
                   help="mca: rotation mode (explicit: 6 DOF per automaton; none, averaged: 3)")
    p.add_argument("--solver", choices=["auto", "scipy", "slepc"], default="auto",
                   help="mca: eigensolver (auto: SLEPc + MUMPS when installed, else scipy)")
    p.add_argument("--dynamic", type=float, metavar="SECONDS",
                   help="mca: also the dynamic route: free vibration after an impulse for this "
                        "simulated time, first bending/axial/torsion frequencies from its FFT "
                        "(resolution 1/SECONDS; hybrid/free_vibration.py)")
    p.set_defaults(func=run)


def solve_modal(args, mesh_size: float, comm=None, output_stem: str | None = None) -> dict:
    """Build the body, solve, and return the JSON-ready summary (collective)."""
    from mpi4py import MPI

    from fem.modal import mode_keys, modal_analysis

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
    add_analytic(summary, args, mat, fixed)
    return summary


def add_analytic(summary: dict, args, mat: dict, fixed) -> None:
    """For a box bar clamped at x-min only: the analytic references of the labelled modes."""
    from fem.analytic import cantilever_references
    from fem.modal import reference_by_key

    bar = cli.cantilever_size(args, fixed)
    if bar is None:
        return
    refs = cantilever_references(mat["E"], mat["nu"], mat["rho"], bar)
    by_key = reference_by_key(refs)
    summary["analytic"] = {
        "shear_coefficient": refs["kappa"], "shear_coefficient_source": refs["shear_coefficient"],
        "modes": [
            {"label": lab, "key": key, "frequency_hz": f, "reference_hz": by_key[key][0],
             "source": by_key[key][1], "relative_difference": f / by_key[key][0] - 1.0}
            for f, lab, key in zip(summary["frequencies_hz"], summary["labels"], summary["keys"])
            if key in by_key],
    }


def solve_mca(args) -> dict:
    """``--model mca``: the box bar of automata, its modes and the same references."""
    from hybrid import mca_modal

    if args.d is None:
        raise cli.InputError("d: the automaton size (m) is required with --model mca")
    if args.mesh_file or args.shape != "box":
        raise cli.InputError(f"shape: --model mca fills a box (--shape box, no --mesh-file), "
                             f"got {'mesh-file' if args.mesh_file else args.shape}")
    if args.modes < 1:
        raise cli.InputError(f"modes: must be >= 1, got {args.modes}")
    mat = cli.parse_material(args.material)
    fixed = cli.fixed_faces(args.fixed)
    size = cli.parse_floats(args.size, "size", 3)
    if min(size) <= 0:
        raise cli.InputError(f"size: box sides must be positive, got {args.size}")
    if args.dynamic is not None and not args.dynamic > 0:
        raise cli.InputError(f"dynamic: the simulated time must be positive, got {args.dynamic:g}")
    res = mca_modal.solve(size, mat, args.packing, args.d, args.rotation, fixed, args.modes,
                          solver=args.solver)
    summary = {"model": "mca", "shape": "box", "size": args.size, "material": mat, "fixed": fixed,
               "packing": args.packing, "d": args.d, "rotation": args.rotation, **res}
    add_analytic(summary, args, mat, fixed)
    if args.dynamic is not None:
        summary["dynamic"] = mca_modal.dynamic(size, mat, args.packing, args.d, args.rotation,
                                               fixed, args.dynamic, summary)
    return summary


def run(args) -> int:
    if args.model == "mca":
        return _run_mca(args)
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


def _run_mca(args) -> int:
    summary = solve_mca(args)
    summary["files"] = []
    if args.output:
        paths, msg = cli.fresh_names(args.output, ["modal.json"])
        cli.note(msg)
        summary["files"] = paths
        with open(paths[0], "w") as fh:
            json.dump(summary, fh, indent=2)
    if args.json:
        cli.emit_json(summary)
    else:
        _print_table(summary)
    return 0


def _print_table(s: dict) -> None:
    refs = {m["key"]: m for m in s.get("analytic", {}).get("modes", [])}
    if s["model"] == "mca":
        print(f"modal: {s['shape']} {s['size']}, MCA {s['packing']} d={s['d']:g} m, rotation "
              f"{s['rotation']}, {s['automata']} automata, {s['dofs']} dofs, "
              f"{s['wall_s']['total']:.2f} s (solve {s['wall_s']['solve']:.2f} s, {s['solver']})")
    else:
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
    dyn = s.get("dynamic")
    if dyn:
        print(f"  dynamic route: {dyn['steps']} steps of {dyn['dt_s']:.4g} s, FFT resolution "
              f"{dyn['resolution_hz']:.4g} Hz, {dyn['wall_s']:.2f} s")
        for fam, r in dyn["families"].items():
            modal = "" if r["modal_hz"] is None else (
                f"  modal {r['modal_hz']:12.3f} Hz ({r['difference_bins']:+.3f} bins)")
            print(f"    {fam:8s} peak {r['bin_hz']:12.3f} Hz (interpolated {r['interpolated_hz']:.3f}){modal}")
    for path in s["files"]:
        print(f"  wrote {path}")
