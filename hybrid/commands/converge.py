"""``hybrid converge``: mesh-convergence sweep of a quantity (modal frequencies or P-wave arrival).

Example (P1 cantilever frequencies and their P2 fine reference, about 35 s)::

    hybrid converge --quantity modal --mesh-sizes 0.025,0.0167,0.0125 --degree 1 --modes 6 \\
        --json --output results/converge

Table per mesh size h: dofs, measured element size, value, reference, relative error, wall time.
Reference of the error column: analytic where it is the exact limit of the discretised problem
(arrival: L/v_P for the plane P wave in a bar with lateral rollers); otherwise (3-D modal
frequencies, for which beam formulas are only models) Richardson extrapolation
``f = f_inf + C h^p`` (exact through 3 sizes, least squares over 4 or more);
``--reference analytic`` forces the beam/rod formulas for a cantilever.

Orders reported per quantity:

* **observed order**: slope of ``log|f/f_fine - 1|`` against ``log h_measured`` (numpy.polyfit)
  over all sizes, with ``f_fine`` an independent reference that none of the fits uses (arrival:
  the analytic L/v_P; modal: one extra solve, by default P2 at the smallest size for a P1
  sweep, the sweep's degree at half the smallest size otherwise; ``--fine-size``,
  ``--fine-degree``) and ``h_measured = (V/N)^(1/3)`` of each mesh (fem.studies.representative_size);
  the fine reference's own error biases it (keep that error well below the finest run's);
* **Richardson fit order** p of ``f_inf + C h^p`` (nominal h);
* **order against the reference**, the slope of ``log|f/ref - 1|`` against the nominal h: with a
  Richardson reference this restates the Richardson fit (equal to its p through 3 sizes), so
  it is no evidence of convergence by itself.
CSV and a log-log PNG go into ``--output`` (existing files are never
overwritten: a ``-N`` suffix is added and the chosen names printed).
"""
from __future__ import annotations

import math
import time

import numpy as np

from hybrid.commands import _femcli as cli


def register(sub) -> None:
    import argparse

    p = sub.add_parser("converge", help=__doc__.splitlines()[0].split(": ", 1)[1], description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quantity", choices=["modal", "arrival"], required=True)
    p.add_argument("--mesh-sizes", required=True, metavar="H1,H2,...",
                   help="element sizes (m), at least 3 for Richardson extrapolation")
    p.add_argument("--reference", choices=["auto", "analytic", "richardson"], default="auto",
                   help="auto: analytic for arrival, Richardson for modal")
    p.add_argument("--fine-size", type=float, metavar="H",
                   help="modal: element size (m) of the independent fine reference solve "
                        "(default: the smallest size for a higher fine degree, else half of it)")
    p.add_argument("--fine-degree", type=int, choices=[1, 2],
                   help="modal: degree of the fine reference solve (default 2)")
    cli.add_body_arguments(p)
    p.set_defaults(func=run, degree=None)


def richardson(h, f) -> tuple[float, float]:
    """Extrapolated limit and order of ``f(h) = f_inf + C h^p``.

    Three sizes: the exact fit of the three points. Four or more: a least-squares fit over
    all of them (started from the three finest), because unstructured meshes of nominal size
    h scatter around the power law and the exact fit of the three finest amplifies that noise.

    Args:
        h: sizes, shape (n >= 3,); f: values, shape (n,).

    Returns:
        ``(f_inf, p)``; ``(nan, nan)`` if the three finest values are not monotone in h
        (no asymptotic regime to extrapolate from) or the fit fails.
    """
    h, f = np.asarray(h, float), np.asarray(f, float)
    order = np.argsort(h)[::-1]
    h, f = h[order], f[order]
    f_inf, p = _richardson3(h[-3:], f[-3:])
    if len(h) == 3 or not math.isfinite(p):
        return f_inf, p
    from scipy.optimize import curve_fit

    C = (f[-1] - f_inf) / h[-1] ** p
    try:
        (f_inf, C, p), _ = curve_fit(lambda x, a, c, q: a + c * x**q, h, f, p0=(f_inf, C, p),
                                     maxfev=10000)
    except (RuntimeError, ValueError):
        return math.nan, math.nan
    return float(f_inf), float(p)


def _richardson3(h, f) -> tuple[float, float]:
    """Exact fit of f_inf + C h^p through three points, h descending."""
    from scipy.optimize import brentq

    (h1, h2, h3), (f1, f2, f3) = h, f
    d12, d23 = f1 - f2, f2 - f3
    if d12 == 0.0 or d23 == 0.0 or np.sign(d12) != np.sign(d23):
        return math.nan, math.nan
    ratio = d12 / d23

    def g(p):
        return (h1**p - h2**p) / (h2**p - h3**p) - ratio

    try:
        p = brentq(g, 0.05, 20.0)
    except ValueError:
        return math.nan, math.nan
    C = d23 / (h2**p - h3**p)
    return float(f3 - C * h3**p), float(p)


def observed_order(h, err) -> float:
    """Slope of log|err| vs log h (numpy.polyfit, degree 1); nan with < 2 usable points."""
    h, err = np.asarray(h, float), np.abs(np.asarray(err, float))
    ok = np.isfinite(err) & (err > 0) & np.isfinite(h) & (h > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(h[ok]), np.log(err[ok]), 1)[0])


def _sweep_modal(args, sizes, comm):
    from fem.studies import representative_size
    from hybrid.commands.modal import solve_modal

    runs = []
    for h in sizes:
        t0 = time.perf_counter()
        s = solve_modal(args, h, comm)
        values = dict(zip(s["keys"], s["frequencies_hz"]))
        analytic = {m["key"]: m["reference_hz"] for m in s.get("analytic", {}).get("modes", [])}
        wall = time.perf_counter() - t0
        # the same (deterministic) mesh again, measured: solve_modal does not return it
        h_meas = representative_size(cli.build_body(args, h, comm).mesh)
        runs.append({"h": h, "h_measured": h_meas, "dofs": s["dofs"], "cells": s["cells"],
                     "values": values, "analytic": analytic, "wall_s": wall})
    return runs


def fine_reference_modal(args, sizes, comm) -> dict:
    """The independent fine reference of a modal sweep: one more solve, finer than every run
    (see module). Returns ``{"values": {key: Hz}, "kind": str, "h": m, "degree": int,
    "dofs": int, "wall_s": s}``.

    Raises:
        InputError: a fine reference that is not finer than the sweep's finest run.
    """
    import copy

    from hybrid.commands.modal import solve_modal

    degree = getattr(args, "fine_degree", None) or 2
    h_min = min(sizes)
    h = getattr(args, "fine_size", None) or (h_min if degree > args.degree else 0.5 * h_min)
    if degree < args.degree or (degree == args.degree and not h < h_min):
        raise cli.InputError(f"fine-size/fine-degree: the fine reference (P{degree}, h = {h:g}) "
                             f"must be finer than the sweep's finest run (P{args.degree}, "
                             f"h = {h_min:g})")
    fine_args = copy.copy(args)
    fine_args.degree = degree
    t0 = time.perf_counter()
    s = solve_modal(fine_args, h, comm)
    return {"values": dict(zip(s["keys"], s["frequencies_hz"])), "h": h, "degree": degree,
            "kind": f"fine P{degree} h={h:g}", "dofs": s["dofs"],
            "wall_s": time.perf_counter() - t0}


def _sweep_arrival(args, sizes, comm):
    try:
        from fem.studies import p_wave_arrival_time
    except ImportError as exc:
        raise RuntimeError(f"converge: --quantity arrival needs fem.studies.p_wave_arrival_time ({exc})")
    from fem.explicit import Material

    mat = cli.parse_material(args.material)
    size = cli.parse_floats(args.size, "size", 3)
    if abs(size[1] - size[2]) > 1e-12 * size[1]:
        raise cli.InputError(f"size: the arrival study uses a square bar (LY = LZ), got {args.size}")
    runs = []
    for h in sizes:
        t0 = time.perf_counter()
        r = p_wave_arrival_time(h, degree=args.degree, length=size[0], width=size[1],
                                material=Material(mat["rho"], mat["K"], mat["G"]), comm=comm)
        runs.append({"h": h, "h_measured": r["measured_size"], "dofs": r["dofs"],
                     "cells": r["cells"], "values": {"arrival_time_s": r["arrival_time"]},
                     "analytic": {"arrival_time_s": r["reference"]},
                     "wall_s": time.perf_counter() - t0})
    return runs


def tabulate(runs, reference: str, quantity: str, fine: dict | None = None) -> tuple[list[dict], dict]:
    """Rows (one per size and key) and per-key fits.

    Args:
        runs: per size ``{"h", "h_measured", "dofs", "cells", "values": {key: f},
            "analytic": {key: f}, "wall_s"}``.
        reference: "auto" | "analytic" | "richardson" (the error column's reference).
        quantity: "modal" | "arrival".
        fine: the independent reference ``{"values": {key: f}, "kind": str}``; None: the
            analytic values where there are any (else no observed order).

    Returns:
        ``(rows, fits)``; ``fits[key]``: reference, reference_kind, richardson_limit,
        richardson_order (the fit's p), order_vs_reference (restates the fit when the
        reference is Richardson's), fine_reference, fine_reference_kind, observed_order
        (against the fine reference and the measured sizes), analytic.
    """
    keys = [k for k in runs[0]["values"] if all(k in r["values"] for r in runs)]
    hs = np.array([r["h"] for r in runs])
    h_meas = np.array([r.get("h_measured", math.nan) for r in runs])
    fits = {}
    for key in keys:
        f = np.array([r["values"][key] for r in runs])
        f_inf, p_rich = richardson(hs, f) if len(runs) >= 3 else (math.nan, math.nan)
        kind = reference if reference != "auto" else ("analytic" if quantity == "arrival" else "richardson")
        analytic = runs[-1]["analytic"].get(key, math.nan)
        ref = analytic if kind == "analytic" else f_inf
        if fine is not None:
            f_fine, fine_kind = fine["values"].get(key, math.nan), fine["kind"]
        else:
            f_fine, fine_kind = analytic, "analytic"
        fits[key] = {"reference": ref, "reference_kind": kind, "richardson_limit": f_inf,
                     "richardson_order": p_rich, "order_vs_reference": observed_order(hs, f / ref - 1.0),
                     "fine_reference": f_fine, "fine_reference_kind": fine_kind,
                     "observed_order": observed_order(h_meas, f / f_fine - 1.0),
                     "analytic": analytic}
    rows = []
    for r, hm in zip(runs, h_meas):
        for key in keys:
            fit, value = fits[key], r["values"][key]
            rows.append({"h": r["h"], "h_measured": float(hm), "dofs": r["dofs"],
                         "cells": r["cells"], "quantity": key, "value": value,
                         "reference": fit["reference"], "reference_kind": fit["reference_kind"],
                         "error": value / fit["reference"] - 1.0,
                         "fine_reference": fit["fine_reference"],
                         "error_vs_fine": value / fit["fine_reference"] - 1.0,
                         "observed_order": fit["observed_order"],
                         "richardson_order": fit["richardson_order"],
                         "order_vs_reference": fit["order_vs_reference"], "wall_s": r["wall_s"]})
    return rows, fits


def _write_csv(path, rows, unit):
    cols = ["h", "h_measured", "dofs", "cells", "quantity", "value", "reference",
            "reference_kind", "error", "fine_reference", "error_vs_fine", "observed_order",
            "richardson_order", "order_vs_reference", "wall_s"]
    heads = ["h_m", "h_measured_m", "dofs", "cells", "quantity", f"value_{unit}",
             f"reference_{unit}", "reference_kind", "relative_error", f"fine_reference_{unit}",
             "relative_error_vs_fine", "observed_order", "richardson_fit_order",
             "order_vs_reference_restated", "wall_s"]
    with open(path, "w") as fh:
        fh.write(",".join(heads) + "\n")
        for row in rows:
            fh.write(",".join(f"{row[c]:.10g}" if isinstance(row[c], float) else str(row[c])
                              for c in cols) + "\n")


def _write_png(path, rows, fits, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker  # noqa: F401  (NullFormatter)

    fig, ax = plt.subplots(figsize=(6, 4.5))
    for key, fit in fits.items():
        pts = [(r["h_measured"], abs(r["error_vs_fine"])) for r in rows
               if r["quantity"] == key and r["error_vs_fine"] != 0
               and math.isfinite(r["error_vs_fine"]) and math.isfinite(r["h_measured"])]
        if pts:
            h, e = zip(*pts)
            ax.loglog(h, e, "o-", label=f"{key} (observed p = {fit['observed_order']:.2f})")
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # labels overlap otherwise
    ax.set_xlabel("measured element size (V/N)^(1/3) (m)")
    ax.set_ylabel("|relative error| against the fine reference")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(args) -> int:
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    sizes = sorted(set(cli.parse_floats(args.mesh_sizes, "mesh-sizes")), reverse=True)
    if any(h <= 0 for h in sizes):
        raise cli.InputError(f"mesh-sizes: must be positive, got {args.mesh_sizes}")
    if len(sizes) < 2:
        raise cli.InputError("mesh-sizes: give at least 2 distinct sizes (3 for Richardson)")
    if args.degree is None:
        args.degree = 1 if args.quantity == "arrival" else 2
    if args.quantity == "modal" and args.reference == "analytic" and \
            cli.cantilever_size(args, cli.fixed_faces(args.fixed)) is None:
        raise cli.InputError("reference: analytic modal references exist only for a box bar "
                             "along x clamped at x-min")
    runs = (_sweep_modal if args.quantity == "modal" else _sweep_arrival)(args, sizes, comm)
    fine = fine_reference_modal(args, sizes, comm) if args.quantity == "modal" else None
    rows, fits = tabulate(runs, args.reference, args.quantity, fine)
    unit = "hz" if args.quantity == "modal" else "s"
    out = {"quantity": args.quantity, "degree": args.degree, "mesh_sizes": sizes,
           "mpi_ranks": comm.size, "rows": rows, "fits": fits, "files": [],
           "fine_reference": None if fine is None else {k: fine[k] for k in ("kind", "h", "degree", "dofs", "wall_s")}}
    if args.output and comm.rank == 0:
        stem = f"converge-{args.quantity}-p{args.degree}"
        (csv, png), msg = cli.fresh_names(args.output, [f"{stem}.csv", f"{stem}.png"])
        cli.note(msg)
        _write_csv(csv, rows, unit)
        _write_png(png, rows, fits, f"{args.quantity} convergence, P{args.degree}")
        out["files"] = [csv, png]
    if args.json:
        cli.emit_json(_finite(out), comm)
    elif comm.rank == 0:
        _print_table(rows, fits, out["files"])
    return 0


def _finite(obj):
    """JSON has no NaN: replace non-finite floats by None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj


def _print_table(rows, fits, files) -> None:
    print(f"{'h':>9s} {'h_meas':>9s} {'dofs':>8s} {'quantity':>16s} {'value':>14s} "
          f"{'reference':>14s} {'error':>10s} {'vs fine':>10s} {'wall_s':>7s}")
    for r in rows:
        print(f"{r['h']:9.4g} {r['h_measured']:9.4g} {r['dofs']:8d} {r['quantity']:>16s} "
              f"{r['value']:14.6g} {r['reference']:14.6g} {r['error']:+10.2e} "
              f"{r['error_vs_fine']:+10.2e} {r['wall_s']:7.2f}")
    for key, fit in fits.items():
        print(f"  {key}: observed order {fit['observed_order']:.2f} (against "
              f"{fit['fine_reference_kind']} {fit['fine_reference']:.6g}, measured h); "
              f"Richardson fit order {fit['richardson_order']:.2f} (limit "
              f"{fit['richardson_limit']:.6g}); order against the {fit['reference_kind']} "
              f"reference {fit['order_vs_reference']:.2f}"
              + (" (restates the fit)" if fit["reference_kind"] == "richardson" else ""))
    for path in files:
        print(f"  wrote {path}")
