"""``hybrid bench hybrid``: what the hybrid saves — full MCA vs MCA zone + overlap + FEM.

A steel cube of edge ``size`` automaton sizes (simple cubic, explicit rotation) with a
fixed discrete zone (a cube of ``zone`` sizes in the middle) and an overlap of ``rows``
rows; the rest is continuum with elements of ``h_far`` (graded from ``h_overlap`` at the
overlap). The same impulse — a Gaussian velocity bump in x of width ``width`` at the zone
centre — is given to a full-MCA block of the same
size; both run the same step for the same simulated time (waves reach the overlap and come
back, the far boundary's echo does not; the step is the hybrid's, 0.9 of its stable one),
and the x velocity of a probe automaton in the
zone is compared: ``probe_error`` = RMS of the difference over RMS of the full run's.
Each variant runs in its own process, so its peak memory is its own.

Rows (JSON ``rows``): block_volume_over_zone (the body over zone ∪ overlap),
automata_full, automata_hybrid, fem_cells, wall_full_s, wall_hybrid_s (stepping only),
speedup, probe_error, peak_rss_full_mb, peak_rss_hybrid_mb, coupling_share (ties' solve
and corrections over the hybrid step), and the split of the hybrid step.
"""
from __future__ import annotations

import json
import resource
import subprocess
import sys
import time

import numpy as np

D = 1e-3


def add_arguments(p) -> None:
    p.add_argument("--sizes", default="24,32,48,64",
                   help="block edges in automaton sizes (comma-separated)")
    p.add_argument("--zone", type=int, default=12, help="zone edge in automaton sizes")
    p.add_argument("--rows", type=int, default=4, help="overlap rows")
    p.add_argument("--h-overlap", type=float, default=1.0, help="element size in the overlap (d)")
    p.add_argument("--h-far", type=float, default=4.0, help="element size far away (d)")
    p.add_argument("--grading", type=float, default=None,
                   help="distance over which the elements grow from --h-overlap to --h-far "
                        "(d; default 2 x --rows, the layout's)")
    p.add_argument("--width", type=float, default=3.0, help="impulse width (d)")
    p.add_argument("--duration", type=float, default=0.0,
                   help="simulated time (s; 0: the far-boundary echo time of the smallest block)")
    p.add_argument("--repeat", type=int, default=5,
                   help="timed runs of each variant (restored to the same start; the median)")
    p.add_argument("--rounds", type=int, default=2,
                   help="child processes per variant, alternating which runs first (the "
                        "machine's speed drifts between processes; wall = median of all runs)")
    p.add_argument("--threads", type=int, default=0,
                   help="numba threads of the automata in both variants (0 = all cores)")
    p.add_argument("--json", action="store_true")


def _material():
    from mca.materials import Material

    return Material(K=210e9 / (3 * (1 - 0.6)), G=210e9 / 2.6, rho=7800.0, name="steel")


def _layout(size, zone, rows, h_overlap, h_far, grading=None):
    from hybrid.coupling.partition import Layout

    L = size * D
    z0 = 0.5 * (size - zone) * D
    return Layout(body=((0.0,) * 3, (L,) * 3), zone=((z0,) * 3, (z0 + zone * D,) * 3), d=D,
                  overlap_rows=rows, h=h_far * D, h_overlap=h_overlap * D,
                  grading=None if grading is None else grading * D)


def _bump(X, centre, width):
    """x velocity 0.05 m/s · exp(−r²/(2 w²)): its waves are resolved by the far mesh when
    w is a few far-field elements (the graded mesh would otherwise echo them, Bažant)."""
    v = np.zeros_like(X)
    v[:, 0] = 0.05 * np.exp(-0.5 * np.sum((X - centre) ** 2, axis=1) / width ** 2)
    return v


def _set_velocities(system, centre, width):
    st = system.checkpoint()
    st["velocities_half"] = _bump(system.reference_positions, centre, width)
    system.restore(st)


def one(kind, size, zone, rows, h_overlap, h_far, width, duration, dt, repeat=5,
        threads=0, grading=None) -> dict:
    """One variant in this process: build, impulse, ``duration`` seconds of steps of ``dt``
    (0: the hybrid's own, 0.9 of its stable step); the probe's x velocity.

    The stepping is timed ``repeat`` times from the same restored state (median wall; the
    split of the hybrid step over all runs); every run must give the same probe series."""
    import numba

    from mca.system import Body, System

    if threads:
        numba.set_num_threads(int(threads))
    lay = _layout(size, zone, rows, h_overlap, h_far, grading)
    centre = np.asarray(lay.zone, float).mean(axis=0)
    t0 = time.perf_counter()
    out = {"kind": kind, "threads": numba.get_num_threads()}
    if kind == "full":
        lo, hi = np.zeros(3) + 0.5 * D, np.full(3, size * D) - 0.5 * D
        s = System([Body("block", (lo, hi), _material(), "sc", D)], rotation="explicit")
        s.set_dt(dt)
        out["dt"] = dt
        _set_velocities(s, centre, width * D)
        step = s.advance
        out["automata"] = s.n
    else:
        from hybrid.coupling.build import build_hybrid

        model = build_hybrid(lay, _material(), "sc", rotation="explicit")
        if dt:
            model.step.dt = dt
        out["dt"] = dt = model.step.dt
        s = model.system
        _set_velocities(s, centre, width * D)
        fs = model.solver.state()
        fs["v"] = _bump(model.solver.X, centre, width * D).ravel()
        model.solver.set_state(fs)
        step = model.step.step
        out.update(automata=s.n, fem_cells=int(model.solver.n_cells),
                   tied=int(len(model.weights.tied)))
    # a generic point (no ties between lattice sites): the same site in both lattices
    target = centre + np.array([2.1, 0.2, 0.3]) * D
    probe = int(np.argmin(np.sum((s.reference_positions - target) ** 2, axis=1)))
    out["build_s"] = time.perf_counter() - t0
    args = (1,) if kind == "full" else ()
    step(*args)                                            # compile or load from the cache
    owner = s if kind == "full" else model
    start = owner.checkpoint()
    steps = int(np.ceil(duration / dt))
    walls, first = [], None
    if kind == "hybrid":
        for k in model.step.wall:
            model.step.wall[k] = 0.0
    for _ in range(max(1, int(repeat))):
        owner.restore(start)
        series = np.zeros(steps)
        t1 = time.perf_counter()
        for k in range(steps):
            step(*args)
            series[k] = s.half_step_velocities[probe, 0]
        walls.append(time.perf_counter() - t1)
        if first is None:
            first = series
        elif not np.array_equal(first, series):
            raise RuntimeError(f"bench hybrid: the {kind} run of size {size} is not "
                               "reproducible from its checkpoint")
    out["wall_s"] = float(np.median(walls))
    out["wall_runs_s"] = walls
    if kind == "hybrid":
        w = model.step.wall
        total = sum(w.values())
        out["split"] = {k: v / total for k, v in w.items()}
        out["split_s_per_step"] = {k: v / (len(walls) * steps) for k, v in w.items()}
    out["series"] = series.tolist()
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def _child(kind, size, args, duration, dt) -> dict:
    cmd = [sys.executable, "-m", "hybrid.benchmarks.hybrid", kind, str(size), str(args.zone),
           str(args.rows), str(args.h_overlap), str(args.h_far), str(args.width),
           repr(duration), repr(dt), str(args.repeat), str(args.threads),
           repr(args.grading or 0.0)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode:
        raise RuntimeError(f"bench hybrid: the {kind} run of size {size} failed:\n{res.stderr[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def run(args) -> int:
    from mca.errors import InputError

    sizes = [int(s) for s in str(args.sizes).split(",")]
    if min(sizes) < args.zone + 2 * args.rows + 2 * args.h_far:
        raise InputError(f"--sizes: {min(sizes)} leaves no continuum of elements of "
                         f"{args.h_far} d around a zone of {args.zone} and {args.rows} rows")
    vP = np.sqrt((_material().K + 4 * _material().G / 3) / _material().rho)
    # the smallest block's half size out and back to the probe: no far-boundary echo
    duration = args.duration or 0.9 * min(sizes) * D / vP
    # compile both variants' kernels first: numba optimises freshly compiled and cached code
    # differently, and under fastmath reassociation a cold process's steps differ from a warm
    # one's at round-off (measured 1.7e-17 m/s on the probe), which the rounds would refuse
    for kind in ("hybrid", "full"):
        _child(kind, min(sizes), args, 1e-15, 0.0 if kind == "hybrid" else 1e-9)
    rows = []
    for size in sizes:
        hyb = _child("hybrid", size, args, duration, 0.0)     # its own step, then the same
        full = _child("full", size, args, duration, hyb["dt"])
        for r in range(1, max(1, args.rounds)):   # alternate the order: F H, H F, ...
            order = ("full", "hybrid") if r % 2 else ("hybrid", "full")
            for kind in order:
                more = _child(kind, size, args, duration, hyb["dt"] if kind == "full" else 0.0)
                into = full if kind == "full" else hyb
                into["wall_runs_s"] = into["wall_runs_s"] + more["wall_runs_s"]
                into["peak_rss_mb"] = max(into["peak_rss_mb"], more["peak_rss_mb"])
                if not np.array_equal(into["series"], more["series"]):
                    raise RuntimeError(f"bench hybrid: the {kind} run of size {size} differs "
                                       "between processes")
        for v in (full, hyb):
            v["wall_s"] = float(np.median(v["wall_runs_s"]))
        a, b = np.array(full["series"]), np.array(hyb["series"])
        lay = _layout(size, args.zone, args.rows, args.h_overlap, args.h_far, args.grading)
        rows.append({"size": size, "block_volume_over_zone": lay.volume_ratio(),
                     "automata_full": full["automata"], "automata_hybrid": hyb["automata"],
                     "fem_cells": hyb["fem_cells"], "tied": hyb["tied"], "steps": len(a),
                     "dt": hyb["dt"],
                     "wall_full_s": full["wall_s"], "wall_hybrid_s": hyb["wall_s"],
                     "speedup": full["wall_s"] / hyb["wall_s"],
                     "probe_error": float(np.sqrt(np.mean((a - b) ** 2) / np.mean(a ** 2))),
                     "peak_rss_full_mb": full["peak_rss_mb"], "peak_rss_hybrid_mb": hyb["peak_rss_mb"],
                     "coupling_share": hyb["split"]["coupling"], "hybrid_split": hyb["split"],
                     "hybrid_split_s_per_step": hyb["split_s_per_step"],
                     "wall_full_runs_s": full["wall_runs_s"], "wall_hybrid_runs_s": hyb["wall_runs_s"],
                     "build_full_s": full["build_s"], "build_hybrid_s": hyb["build_s"]})
        if not args.json:
            r = rows[-1]
            print(f"size {size:3d}: V/V_zone {r['block_volume_over_zone']:6.1f}  automata "
                  f"{r['automata_full']:7d} vs {r['automata_hybrid']:6d} + {r['fem_cells']:6d} cells  "
                  f"wall {r['wall_full_s']:7.2f} s vs {r['wall_hybrid_s']:6.2f} s "
                  f"(x{r['speedup']:.1f})  probe error {r['probe_error']:.3%}  RSS "
                  f"{r['peak_rss_full_mb']:.0f} vs {r['peak_rss_hybrid_mb']:.0f} MB  "
                  f"coupling {r['coupling_share']:.1%} (ms per step: " + ", ".join(
                      f"{k} {1e3 * v:.2f}" for k, v in r["hybrid_split_s_per_step"].items())
                  + ")", flush=True)
    out = {"zone": args.zone, "overlap_rows": args.rows, "repeat": args.repeat,
           "threads": full["threads"],
           "h_overlap_d": args.h_overlap,
           "h_far_d": args.h_far, "grading_d": args.grading or 2.0 * args.rows,
           "rounds": args.rounds, "impulse_width_d": args.width, "duration_s": duration,
           "rows": rows}
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    kind, size, zone, rows_, h_o, h_f, width, duration, dt, repeat, threads, grading = sys.argv[1:13]
    print(json.dumps(one(kind, int(size), int(zone), int(rows_), float(h_o), float(h_f),
                         float(width), float(duration), float(dt), int(repeat), int(threads),
                         float(grading) or None)))
