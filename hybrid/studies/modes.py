"""``hybrid study modes``: eigenfrequencies of bars by formula, by FEM (P1/P2) and by the
automata (SC/FCC), with the mode-shape correlation (MAC) of FEM and automata.

Cases (``--case``; lengths ``--d`` and ``--mesh-size`` are given as fractions of the case's
length ``l``):

- ``cantilever``: steel bar 1 × 0.1 × 0.1 m clamped at x-min (E = 210 GPa, ν = 0.3,
  ρ = 7800 kg/m³); l = 0.1 m, the section side. Modes: the first bending pair (Timoshenko
  with Cowper's shear coefficient), torsion (Saint-Venant, square section), longitudinal
  (rod, √(E/ρ)/(4L)); fem.analytic.
- ``coating``, ``width``, ``indenter``: the seed's ZrO2 estimates (K = 70 GPa, G = 30 GPa,
  ρ = 5600 kg/m³, so v_P = 4432 m/s, v_S = 2315 m/s) for rods of l = 60, 125 and 40 nm: the
  first longitudinal (v_P) and shear (v_S) frequencies v/(4l) fixed–free and v/(2l)
  free–free. Geometry that makes the 1D formula exact: a rod l × l/5 × l/5 along x whose
  lateral faces are on rollers that hold the components the 1D wave does not have —
  longitudinal: u_y = u_z = 0 on the four lateral faces (uniaxial strain, wave speed v_P, the
  seed's "longitudinal" speed; a rod with free sides would carry √(E/ρ) instead); shear:
  u_x = u_z = 0 there (a pure shear wave polarised along y, speed v_S). The 1D field
  u(x) = sin(πx/2l) (fixed–free) or cos(πx/l) (free–free) then satisfies the 3D equations
  and every boundary condition exactly, so the formula is the exact 3D eigenfrequency.
  Fixed–free: x-min clamped; free–free: nothing on the ends (the rigid translation along
  the free component comes out at 0 Hz and is skipped). Linear elasticity and the automata
  (mass ∝ ρd³, stiffness ∝ E·d) both scale exactly with length at fixed d/l and h/l, so the
  rod is solved once at l = 1 m and every frequency divided by l (m): the three cases share
  one solve (tests check the scaling against a direct solve at 60 nm). The section
  (``--rod-section``, default l/5) does not enter the formula; it does enter the automata's
  error: the automata of a roller face are surface automata, and the rod's error at a given
  d shrinks as the section widens (README, "Eigenfrequency study").

Per mode: analytic, FEM per (degree, h), automata per (packing, d) with their relative
differences to the FEM reference (highest degree, finest mesh) and to the formula, and the
MAC of the automata's translations against the FEM reference shape sampled at the automata
(fem.sample). Modes are paired by label (fem.modal rule; degenerate bending pairs by the best
MAC), and the observed order of the automata's convergence is the log-log slope of |relative
difference| over the d list.
"""
from __future__ import annotations

import itertools
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mca.errors import InputError

SCHEMA = "hybrid.study.modes/1"
STEEL = {"E": 210e9, "nu": 0.3, "rho": 7800.0}
ZRO2 = {"K": 70e9, "G": 30e9, "rho": 5600.0}
#: the seed's rods (m): coating thickness, sample width, indenter height
RODS = {"coating": 60e-9, "width": 125e-9, "indenter": 40e-9}
#: lateral faces of a bar along x
LATERAL = ("y-min", "y-max", "z-min", "z-max")
CASES = ("cantilever",) + tuple(RODS)
DEFAULT_D = {"cantilever": (0.25, 0.2, 0.1), "rod": (0.1, 0.05, 0.025)}
DEFAULT_H = {"cantilever": (0.5, 0.25), "rod": (0.1, 0.05)}
N_MODES = 10
#: side of the rods' square section over their length
ROD_SECTION = 0.2


def material(given: dict) -> dict:
    """{rho, K, G, E, nu} from rho and (E, nu) or (K, G)."""
    if "E" in given:
        E, nu = given["E"], given["nu"]
        K, G = E / (3.0 * (1.0 - 2.0 * nu)), E / (2.0 * (1.0 + nu))
    else:
        K, G = given["K"], given["G"]
        E, nu = 9.0 * K * G / (3.0 * K + G), (3.0 * K - 2.0 * G) / (2.0 * (3.0 * K + G))
    return {"rho": given["rho"], "K": K, "G": G, "E": E, "nu": nu}


@dataclass
class Row:
    """One mode of a setup: how to find it among a run's modes, and its formula."""

    mode: str
    select: str                  # a mode key (bending#1) or a label prefix (axial, bending-y)
    analytic_hz: float | None
    source: str
    group: tuple = ()            # keys of a degenerate group paired by MAC (cantilever bending)


@dataclass
class Setup:
    name: str
    fixed: tuple
    rollers: dict | None
    rows: list = field(default_factory=list)


def _pick(labels, keys, select: str):
    """Index of the mode a Row selects: by key, else the first label starting with it."""
    if "#" in select:
        return keys.index(select) if select in keys else None
    for i, lab in enumerate(labels):
        if lab.startswith(select):
            return i
    return None


def cantilever_setups(mat: dict, size) -> list[Setup]:
    from fem.analytic import cantilever_references
    from fem.modal import reference_by_key

    refs = reference_by_key(cantilever_references(mat["E"], mat["nu"], mat["rho"], size))
    pair = ("bending#1", "bending#2")
    rows = [Row("bending-1a", "bending#1", refs["bending#1"][0], "Timoshenko (Cowper)", pair),
            Row("bending-1b", "bending#2", refs["bending#2"][0], "Timoshenko (Cowper)", pair),
            Row("torsion-1", "torsion#1", refs["torsion#1"][0], "Saint-Venant"),
            Row("longitudinal-1", "axial#1", refs["axial#1"][0], "rod sqrt(E/rho)/(4L)")]
    return [Setup("clamped x-min", ("x-min",), None, rows)]


def rod_setups(mat: dict, length: float) -> list[Setup]:
    """The four rod setups (fixed-free / free-free x longitudinal / shear), formulas at
    ``length`` (m)."""
    v_p = math.sqrt((mat["K"] + 4.0 * mat["G"] / 3.0) / mat["rho"])
    v_s = math.sqrt(mat["G"] / mat["rho"])
    long_r = {f: (1, 2) for f in LATERAL}
    shear_r = {f: (0, 2) for f in LATERAL}
    out = []
    for ends, fixed, div in (("fixed-free", ("x-min",), 4.0), ("free-free", (), 2.0)):
        out.append(Setup(f"{ends} longitudinal", fixed, long_r,
                         [Row(f"longitudinal {ends}", "axial", v_p / (div * length),
                              f"v_P/({div:g}l)")]))
        out.append(Setup(f"{ends} shear", fixed, shear_r,
                         [Row(f"shear {ends}", "bending-y", v_s / (div * length),
                              f"v_S/({div:g}l)")]))
    return out


def _order(ds, rels):
    """Least-squares slope of log|rel| against log d (None with fewer than 2 usable points)."""
    pts = [(math.log(d), math.log(abs(r))) for d, r in zip(ds, rels) if r is not None and r != 0]
    if len(pts) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def _rel(f, ref):
    return None if f is None or ref is None else f / ref - 1.0


def run_setup(setup: Setup, size, mat, l_ref: float, d_list, h_list, degrees,
              packings, rotation: str) -> dict:
    """All runs of one setup on the body ``size`` (m); ``l_ref`` (m, of the solved body)
    turns the d and h fractions into lengths."""
    from hybrid.studies.modes_solvers import mac, solve_fem, solve_mca

    mca_runs = []
    for packing, frac in itertools.product(packings, d_list):
        r = solve_mca(size, mat, packing, frac * l_ref, rotation, setup.fixed, setup.rollers, N_MODES)
        r.update(packing=packing, d_over_l=frac)
        mca_runs.append(r)
    fem_runs = []
    ref_key = (max(degrees), min(h_list))
    for degree, frac in itertools.product(sorted(degrees), sorted(h_list, reverse=True)):
        is_ref = (degree, frac) == ref_key
        pts = np.vstack([r["positions"] for r in mca_runs]) if is_ref and mca_runs else None
        r = solve_fem(size, mat, degree, frac * l_ref, setup.fixed, setup.rollers, N_MODES, pts)
        r.update(degree=degree, h_over_l=frac, reference=is_ref)
        if is_ref and pts is not None:
            split = np.cumsum([len(m["positions"]) for m in mca_runs])[:-1]
            parts = np.split(r["shapes"], split, axis=1)
            for m, part in zip(mca_runs, parts):
                m["fem_shapes"] = part
        fem_runs.append(r)
    fem_ref = next(r for r in fem_runs if r["reference"])
    fem_idx = [_pick(fem_ref["labels"], fem_ref["keys"], row.select) for row in setup.rows]
    # MCA index per row: by key/label, degenerate groups permuted to the best MAC
    for m in mca_runs:
        idx = [_pick(m["labels"], m["keys"], row.select) for row in setup.rows]
        macs = [None] * len(idx)
        shapes = m.get("fem_shapes")
        done = set()
        for k, row in enumerate(setup.rows):
            if shapes is None or idx[k] is None or fem_idx[k] is None or k in done:
                continue
            members = [j for j, r in enumerate(setup.rows) if row.group and r.group == row.group] or [k]
            cands = [idx[j] for j in members]
            if None in cands or any(fem_idx[j] is None for j in members):
                continue
            best, best_perm = -1.0, cands
            for perm in itertools.permutations(cands):
                vals = [mac(shapes[fem_idx[j]], m["shapes"][p]) for j, p in zip(members, perm)]
                if sum(vals) > best:
                    best, best_perm, best_vals = sum(vals), perm, vals
            for j, p, v in zip(members, best_perm, best_vals):
                idx[j], macs[j] = p, v
                done.add(j)
        m["row_index"], m["row_mac"] = idx, macs
    rows = []
    for k, row in enumerate(setup.rows):
        f_fem_ref = None if fem_idx[k] is None else fem_ref["frequencies_hz"][fem_idx[k]]
        fem_entries = []
        for r in fem_runs:
            i = _pick(r["labels"], r["keys"], row.select)
            f = None if i is None else r["frequencies_hz"][i]
            fem_entries.append({"degree": r["degree"], "h_over_l": r["h_over_l"],
                                "mesh_size_m": r["h_over_l"] * l_ref,
                                "frequency_hz": f, "label": None if i is None else r["labels"][i],
                                "relative_to_analytic": _rel(f, row.analytic_hz),
                                "reference": r["reference"]})
        mca_entries = []
        for m in mca_runs:
            i = m["row_index"][k]
            f = None if i is None else m["frequencies_hz"][i]
            mca_entries.append({"packing": m["packing"], "rotation": rotation,
                                "d_over_l": m["d_over_l"],
                                "d_m": m["d_over_l"] * l_ref,
                                "frequency_hz": f, "label": None if i is None else m["labels"][i],
                                "relative_to_fem": _rel(f, f_fem_ref),
                                "relative_to_analytic": _rel(f, row.analytic_hz),
                                "mac": m["row_mac"][k]})
        orders = {}
        for packing in packings:
            es = [e for e in mca_entries if e["packing"] == packing]
            ds = [e["d_over_l"] for e in es]
            orders[packing] = {"vs_fem": _order(ds, [e["relative_to_fem"] for e in es]),
                               "vs_analytic": _order(ds, [e["relative_to_analytic"] for e in es])}
        rows.append({"mode": row.mode, "setup": setup.name, "analytic_hz": row.analytic_hz,
                     "analytic_source": row.source, "fem_reference_hz": f_fem_ref,
                     "fem": fem_entries, "mca": mca_entries, "order": orders})
    runs = {"fem": [{"degree": r["degree"], "h_over_l": r["h_over_l"], "dofs": r["dofs"],
                     "cells": r["cells"], "wall_s": r["wall_s"]} for r in fem_runs],
            "mca": [{"packing": m["packing"], "d_over_l": m["d_over_l"], "automata": m["automata"],
                     "dofs": m["dofs"], "effective_size_over_l": [v / l_ref for v in m["effective_size"]],
                     "mass_ratio": m["mass_ratio"], "wall_s": m["wall_s"]} for m in mca_runs]}
    return {"setup": setup.name, "rows": rows, "runs": runs}


def run_study(cases, d_list=None, h_list=None, degrees=(1, 2), packings=("sc", "fcc"),
              rotation: str = "explicit", rod_section: float = ROD_SECTION) -> dict:
    """The JSON-ready study of ``cases`` (``rod_section``: side of the rods' square section
    over l).

    Schema ``hybrid.study.modes/1``: ``{schema, rotation, packings, degrees, rod_section,
    wall_s, cases: [{case, description, length_m, size_m, material, d_over_l, h_over_l,
    modes: [{mode, setup, analytic_hz, analytic_source, fem_reference_hz,
    fem: [{degree, h_over_l, mesh_size_m, frequency_hz, label, relative_to_analytic,
    reference}], mca: [{packing, rotation, d_over_l, d_m, frequency_hz, label,
    relative_to_fem, relative_to_analytic, mac}], order: {packing: {vs_fem, vs_analytic}}}],
    runs: {setup: {fem: [{degree, h_over_l, dofs, cells, wall_s}], mca: [{packing, d_over_l,
    automata, dofs, effective_size_over_l, mass_ratio, wall_s}]}}}]}`` (plus ``files`` with
    ``--output``); a frequency, difference or MAC is null when the mode was not found.
    """
    t0 = time.perf_counter()
    out = {"schema": SCHEMA, "rotation": rotation, "packings": list(packings), "rod_section": rod_section,
           "degrees": sorted(degrees), "cases": []}
    unit_rod = {}
    for case in cases:
        if case == "cantilever":
            mat, size, l_ref = material(STEEL), (1.0, 0.1, 0.1), 0.1
            ds, hs = d_list or DEFAULT_D["cantilever"], h_list or DEFAULT_H["cantilever"]
            setups = cantilever_setups(mat, size)
            results = [run_setup(s, size, mat, l_ref, ds, hs, degrees, packings, rotation)
                       for s in setups]
            length, desc = l_ref, "steel bar 1 x 0.1 x 0.1 m clamped at x-min; l = section side"
            solved_size = list(size)
        else:
            length = RODS[case]
            mat, size = material(ZRO2), (1.0, rod_section, rod_section)
            ds, hs = d_list or DEFAULT_D["rod"], h_list or DEFAULT_H["rod"]
            key = (tuple(ds), tuple(hs))
            if key not in unit_rod:      # one solve at l = 1 m serves every rod (scaled by 1/l)
                unit_rod[key] = [run_setup(s, size, mat, 1.0, ds, hs, degrees, packings, rotation)
                                 for s in rod_setups(mat, 1.0)]
            results = [_scaled(r, s, length) for r, s in zip(unit_rod[key], rod_setups(mat, length))]
            desc = (f"ZrO2 rod l = {length * 1e9:g} nm, section {rod_section:g} l square, lateral rollers "
                    "(1D wave exact); solved at l = 1 m, frequencies / l")
            solved_size = [length * v for v in size]
        out["cases"].append({
            "case": case, "description": desc, "length_m": length, "size_m": solved_size,
            "material": mat, "d_over_l": list(ds), "h_over_l": list(hs),
            "modes": [row for r in results for row in r["rows"]],
            "runs": {r["setup"]: r["runs"] for r in results}})
    out["wall_s"] = time.perf_counter() - t0
    return out


def _scaled(result: dict, setup: Setup, length: float) -> dict:
    """The unit-rod result of one setup at rod length ``length`` (m): frequencies / length,
    lengths * length, formulas at that length."""
    rows = []
    for row, spec in zip(result["rows"], setup.rows):
        r = json.loads(json.dumps(row))
        r["analytic_hz"] = spec.analytic_hz
        if r["fem_reference_hz"] is not None:
            r["fem_reference_hz"] /= length
        for e in r["fem"]:
            e["mesh_size_m"] = e["h_over_l"] * length
            if e["frequency_hz"] is not None:
                e["frequency_hz"] /= length
                e["relative_to_analytic"] = _rel(e["frequency_hz"], spec.analytic_hz)
        for e in r["mca"]:
            e["d_m"] = e["d_over_l"] * length
            if e["frequency_hz"] is not None:
                e["frequency_hz"] /= length
                e["relative_to_analytic"] = _rel(e["frequency_hz"], spec.analytic_hz)
        rows.append(r)
    return {"setup": result["setup"], "rows": rows, "runs": result["runs"]}


# ---------------------------------------------------------------------------------- CLI
def _floats(text, key):
    try:
        vals = [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{key}: expected comma-separated numbers, got {text!r}") from None
    if not vals or min(vals) <= 0:
        raise InputError(f"{key}: expected positive numbers, got {text!r}")
    return vals


def register(sub) -> None:
    import argparse

    p = sub.add_parser("modes", help="MCA vs FEM vs analytic eigenfrequencies and MAC, per case",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--case", action="append", choices=CASES, metavar="NAME",
                   help=f"case ({', '.join(CASES)}); repeatable; default all")
    p.add_argument("--d", metavar="D1,D2,..", help="automaton sizes as fractions of l "
                   "(default cantilever 0.25,0.2,0.1; rods 0.1,0.05,0.025)")
    p.add_argument("--packing", default="sc,fcc", help="packings, comma-separated (sc, fcc)")
    p.add_argument("--rotation", default="explicit", choices=("explicit", "averaged", "none"))
    p.add_argument("--degree", default="1,2", help="FEM degrees, comma-separated (1, 2)")
    p.add_argument("--mesh-size", metavar="H1,H2,..", help="FEM element sizes as fractions "
                   "of l (default cantilever 0.5,0.25; rods 0.1,0.05); the finest with the "
                   "highest degree is the FEM reference")
    p.add_argument("--rod-section", type=float, default=ROD_SECTION, metavar="S",
                   help="rods: side of the square section over l (default 0.2; the formula is "
                        "exact for any section, the automata's roller layer is not)")
    p.add_argument("--json", action="store_true", help="print the JSON result")
    p.add_argument("--output", metavar="DIR", help="write modes.json and the PNGs here "
                   "(a fresh numbered folder if DIR exists)")
    p.set_defaults(func=run)


def run(args) -> int:
    packings = [s.strip().lower() for s in args.packing.split(",") if s.strip()]
    if not packings or any(pk not in ("sc", "fcc") for pk in packings):
        raise InputError(f"--packing: sc and/or fcc, got {args.packing!r}")
    try:
        degrees = sorted({int(v) for v in args.degree.split(",") if v.strip()})
    except ValueError:
        raise InputError(f"--degree: 1 and/or 2, got {args.degree!r}") from None
    if not degrees or any(g not in (1, 2) for g in degrees):
        raise InputError(f"--degree: 1 and/or 2, got {args.degree!r}")
    d_list = _floats(args.d, "--d") if args.d else None
    h_list = _floats(args.mesh_size, "--mesh-size") if args.mesh_size else None
    cases = args.case or list(CASES)
    if not 0 < args.rod_section <= 1:
        raise InputError(f"--rod-section: a fraction of l in (0, 1], got {args.rod_section:g}")
    result = run_study(cases, d_list, h_list, degrees, packings, args.rotation, args.rod_section)
    if args.output:
        result["files"] = write_outputs(args.output, result)
    if args.json:
        json.dump(result, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(format_tables(result))
    return 0


def _pct(r):
    return "      -" if r is None else f"{100 * r:+7.2f}"


def _f(f):
    return "          -" if f is None else f"{f:11.5g}"


def format_tables(result: dict) -> str:
    """Plain-text tables: one per case, then the observed orders."""
    lines = []
    for case in result["cases"]:
        lines.append(f"== {case['case']}: {case['description']}")
        for row in case["modes"]:
            lines.append(f"  {row['mode']} [{row['setup']}]  analytic {_f(row['analytic_hz'])} Hz "
                         f"({row['analytic_source']})")
            for e in row["fem"]:
                ref = " (reference)" if e["reference"] else ""
                lines.append(f"    FEM P{e['degree']} h={e['h_over_l']:g} l  {_f(e['frequency_hz'])} Hz"
                             f"  vs analytic {_pct(e['relative_to_analytic'])} %{ref}")
            for e in row["mca"]:
                mac = "     -" if e["mac"] is None else f"{e['mac']:.4f}"
                lines.append(f"    MCA {e['packing']:3s} d={e['d_over_l']:g} l {e['rotation']:8s}"
                             f" {_f(e['frequency_hz'])} Hz  vs FEM {_pct(e['relative_to_fem'])} %"
                             f"  vs analytic {_pct(e['relative_to_analytic'])} %  MAC {mac}")
            for pk, o in row["order"].items():
                txt = ", ".join(f"{k.replace('_', ' ')} {v:.2f}" for k, v in o.items() if v is not None)
                lines.append(f"    observed order ({pk}, over d): {txt or '-'}")
    lines.append(f"wall {result['wall_s']:.1f} s")
    return "\n".join(lines)


def write_outputs(directory, result: dict) -> list[str]:
    """modes.json and one PNG per case (frequency / formula-or-FEM vs d and vs h)."""
    from hybrid.results.folder import atomic_write, results_folder

    folder = results_folder(directory)
    files = []
    for case in result["cases"]:
        files.append(str(plot_case(folder / f"modes_{case['case']}.png", case)))
    path = atomic_write(folder / "modes.json",
                        lambda tmp: tmp.write_text(json.dumps({**result, "files": files}, indent=1)))
    return [str(path)] + files


def plot_case(path, case: dict):
    """Two panels: f/f_ref of each mode vs d/l (automata) and vs h/l (FEM), log x."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from hybrid.results.folder import atomic_write

    fig = Figure(figsize=(10, 4.2), dpi=100)
    FigureCanvasAgg(fig)
    ax_d, ax_h = fig.add_subplot(121), fig.add_subplot(122)
    for row in case["modes"]:
        ref = row["analytic_hz"] or row["fem_reference_hz"]
        if not ref:
            continue
        for pk in sorted({e["packing"] for e in row["mca"]}):
            es = [e for e in row["mca"] if e["packing"] == pk and e["frequency_hz"]]
            ax_d.plot([e["d_over_l"] for e in es], [e["frequency_hz"] / ref for e in es], "o-",
                      label=f"{row['mode']} {pk}")
        for deg in sorted({e["degree"] for e in row["fem"]}):
            es = [e for e in row["fem"] if e["degree"] == deg and e["frequency_hz"]]
            ax_h.plot([e["h_over_l"] for e in es], [e["frequency_hz"] / ref for e in es], "s-",
                      label=f"{row['mode']} P{deg}")
    from matplotlib.ticker import NullFormatter

    for ax, name, ticks in ((ax_d, "automaton size d / l", case["d_over_l"]),
                            (ax_h, "element size h / l", case["h_over_l"])):
        ax.set_xscale("log")
        ax.set_xticks(sorted(ticks))
        ax.set_xticklabels([f"{v:g}" for v in sorted(ticks)])
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xlabel(name)
        ax.set_ylabel("f / f_analytic")
        ax.legend(fontsize=6)
    fig.subplots_adjust(wspace=0.3)
    fig.suptitle(f"{case['case']}: {case['description']}", fontsize=8)
    return atomic_write(Path(path), lambda tmp: fig.savefig(tmp, format="png"))
