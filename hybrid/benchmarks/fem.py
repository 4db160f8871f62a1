"""``hybrid bench fem``: explicit FEM step cost per cell, hypoelastic vs linear path, with the split.

Runs serially or under ``mpirun -n N`` (times are wall clock, max over ranks; ns per cell
uses the global cell count, so 2 ranks show the speed-up). The split times each part on
its own: for the hypoelastic path the fused SIMD-blocked kernel the solver runs
(fem/blocked.py), the same kernel restricted to the gradient + Jaumann stress update and
to the internal force (each still gathers and scatters its block: the two do not add up),
and to its gather + scatter alone (the memory part; subtract it from the others for their
arithmetic), the unfused scalar kernels for comparison, and the vector updates; for the
linear path the K u matvec (+ ghost scatter) and the same vector updates. ``step`` is the
solver's complete ``advance`` (all of it, BCs included). Each figure is the median of
``--repeat`` rounds of ``--steps`` calls (on a shared machine, compare variants
interleaved and say so). ``stable_dt (once)`` is the solver's first ``stable_dt`` (the
stiffness assembled if that path has none yet, then SLEPc's λ_max of M⁻¹K; computed once
per solver, not per step), timed once. ``--threads T`` (> 1) adds the solver's hypoelastic
``advance`` on T threads (fem/threaded.py) against one thread, rounds alternating
(``hypoelastic_threads``: both step times, the speed-up, the share of nodes on the parts'
cuts).
"""
from __future__ import annotations

import json
import time


def add_arguments(parser) -> None:
    """Options of ``hybrid bench fem``."""
    parser.add_argument("--cells", type=int, default=10_000,
                        help="target number of tetrahedra (default 10000)")
    parser.add_argument("--steps", type=int, default=200, help="timed steps (default 200)")
    parser.add_argument("--mesh", choices=("gmsh", "structured"), default="gmsh",
                        help="gmsh Delaunay box 250x125x100 (default) or dolfinx create_box")
    parser.add_argument("--repeat", type=int, default=5,
                        help="timing rounds per figure, the median is reported (default 5)")
    parser.add_argument("--threads", type=int, default=1,
                        help="also time the hypoelastic step on this many numba threads "
                             "(fem/threaded.py), alternating with one thread (default 1: not)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _mesh(kind: str, cells: int, comm):
    size = (250.0, 125.0, 100.0)
    volume = size[0] * size[1] * size[2]
    if kind == "structured":
        import numpy as np
        from dolfinx import mesh

        n = max(1, round((cells / 6.0 / (2.5 * 1.25)) ** (1 / 3)))
        return mesh.create_box(comm, [np.zeros(3), np.array(size)],
                               [round(2.5 * n), round(1.25 * n), n])
    from fem.mesh_io import build_mesh

    h = (volume / (0.2 * cells)) ** (1.0 / 3.0)   # gmsh Delaunay box: ~0.2 h^3 per tet
    return build_mesh("box", comm=comm, size=size, h=h).mesh


def _timed(comm, fn, reps: int, rounds: int) -> float:
    """Wall seconds per call: median over ``rounds`` rounds of ``reps`` calls (each round's
    time the max over ranks), after one warm-up call."""
    return _timed_alternating(comm, {"only": fn}, reps, rounds)["only"]


def _timed_alternating(comm, fns: dict, reps: int, rounds: int) -> dict:
    """``_timed`` for several variants, their rounds interleaved (a, b, a, b, ...), so that
    a shared machine's load falls on all of them alike. Returns {name: s per call}."""
    import statistics

    from mpi4py import MPI

    for fn in fns.values():
        fn()
    per_round = {name: [] for name in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            comm.Barrier()
            start = time.perf_counter()
            for _ in range(reps):
                fn()
            per_round[name].append(comm.allreduce((time.perf_counter() - start) / reps,
                                                  op=MPI.MAX))
    return {name: statistics.median(t) for name, t in per_round.items()}


def _measure_threads(msh, steps: int, rounds: int, threads: int) -> dict:
    """The solver's hypoelastic ``advance`` on one thread and on ``threads``, alternating."""
    import numpy as np

    from fem.explicit import STEEL, ExplicitSolver

    solvers = {}
    for t in (1, threads):
        s = ExplicitSolver(msh, STEEL, kinematics="hypoelastic", check_every=10**9, threads=t)
        rng = np.random.default_rng(msh.comm.rank)
        s.v.x.array[:] = 1e-3 * rng.standard_normal(s.v.x.array.shape)
        s.v.x.scatter_forward()
        solvers[t] = s
    dt = 0.9 * solvers[1].stable_dt()
    times = _timed_alternating(msh.comm, {t: (lambda s=s: s.advance(dt, steps))
                                          for t, s in solvers.items()}, 1, rounds)
    return {"threads": threads, "step_1_thread_us": 1e6 * times[1] / steps,
            "step_threads_us": 1e6 * times[threads] / steps,
            "speedup": times[1] / times[threads],
            "shared_node_fraction": solvers[threads]._parted.shared_fraction}


def _measure(msh, kinematics: str, steps: int, rounds: int) -> dict:
    import numpy as np
    from mpi4py import MPI

    from fem import kernels
    from fem.explicit import STEEL, ExplicitSolver, _sum_ghosts

    comm = msh.comm
    s = ExplicitSolver(msh, STEEL, kinematics=kinematics, check_every=10**9)
    rng = np.random.default_rng(comm.rank)
    s.v.x.array[:] = 1e-3 * rng.standard_normal(s.v.x.array.shape)
    s.v.x.scatter_forward()
    comm.Barrier()
    t0 = time.perf_counter()
    dt = 0.9 * s.stable_dt()       # once per solver: K assembled if needed, SLEPc λ_max
    stable_s = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    # the solver's own loop (health checks included), per step
    out = {"step": _timed(comm, lambda: s.advance(dt, steps), 1, rounds) / steps}
    out["stable_dt (once)"] = stable_s
    v2, f = s.v.x.array.reshape(-1, 3), s._f_int
    u2 = s.u.x.array.reshape(-1, 3)
    if kinematics == "hypoelastic":
        sig = s.sigma.copy()
        f2 = f.x.array.reshape(-1, 3)

        def blocked(parts):
            return lambda: kernels.hypoelastic_step_force_blocked(
                s._cells_u, s._x, v2, dt, s.lmbda, s.mu, s.sign6, sig, f2, True, parts)

        out["fused kernel"] = _timed(comm, blocked(3), steps, rounds)
        out["gradient+stress"] = _timed(comm, blocked(1), steps, rounds)
        out["internal force"] = _timed(comm, blocked(2), steps, rounds)
        out["gather+scatter"] = _timed(comm, blocked(0), steps, rounds)
        out["scalar grad+stress"] = _timed(comm, lambda: kernels.stress_update_jaumann(
            s.cells, s.X, u2, v2, dt, s.lmbda, s.mu, s.sign6, sig, True, True), steps, rounds)
        out["scalar force"] = _timed(comm, lambda: kernels.internal_force(
            s.cells, s.X, u2, sig, f2, True, s.lmbda, s.mu), steps, rounds)
    else:
        from petsc4py import PETSc

        K = s.stiffness()

        def matvec():
            K.mult(s.u.vector, f.vector)
            f.vector.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

        out["K u"] = _timed(comm, matvec, steps, rounds)
    out["ghost sum"] = _timed(comm, lambda: _sum_ghosts(f), steps, rounds)
    fl = [a.x.array for a in (s._f_int, s._f_ext, s._f_visc)]

    def vectors():
        kernels.velocity_update(s.v.x.array, s._v_old, *fl, s.inv_m, 0.0, 1.0, 1.0)
        kernels.displacement_update_and_power(s.u.x.array, s._x.reshape(-1), s.v.x.array,
                                              s._v_old, *fl, s.m, 0.0, 0.0, 0.0, 3 * s.n_owned_nodes)

    out["vector updates"] = _timed(comm, vectors, steps, rounds)
    _memory_figures(s, kinematics, out)
    return out


def _memory_figures(s, kinematics: str, out: dict) -> None:
    """The step's minimal traffic per dof (hybrid/benchmarks/memory.py): u, v and the forces
    read and written; the hypoelastic path also its stresses (read and written), the cell
    table and the node coordinates (read); the linear path the matrix K (read)."""
    from hybrid.benchmarks import memory as mm
    dofs = s.u.x.array.size
    rw = [s.u.x.array, s.v.x.array, s._f_int.x.array]
    if kinematics == "hypoelastic":
        ro = [s._cells_u, s._x]
        rw.append(s.sigma)
        extra = 0
    else:
        ro = []
        info = s.stiffness().getInfo()
        extra = int(info["nz_used"]) * 12          # AIJ: a double and an int per entry
    out["_streamed_bytes_per_dof"] = (mm.streamed_bytes(rw, ro) + extra) / dofs


def run(args) -> int:
    """Build the mesh, time both paths, print a table (or JSON). Returns 0."""
    from mpi4py import MPI

    from fem.errors import InputError

    if args.cells < 100 or args.steps < 1 or args.repeat < 1 or args.threads < 1:
        raise InputError("--cells must be >= 100, --steps >= 1, --repeat >= 1 and "
                         "--threads >= 1")
    from hybrid.benchmarks import memory as mm
    comm = MPI.COMM_WORLD
    baseline = mm.rss_bytes()              # interpreter and libraries, before the mesh
    t0 = time.perf_counter()
    msh = _mesh(args.mesh, args.cells, comm)
    cells = comm.allreduce(msh.topology.index_map(3).size_local, op=MPI.SUM)
    result = {"cells": cells, "ranks": comm.size, "mesh": args.mesh, "steps": args.steps,
              "repeat": args.repeat, "mesh_seconds": time.perf_counter() - t0, "paths": {}}
    bandwidth = mm.copy_bandwidth()
    result["copy_bandwidth_gb_s"] = bandwidth / 1e9
    for path in ("linear", "hypoelastic"):
        times = _measure(msh, path, args.steps, args.repeat)
        streamed = times.pop("_streamed_bytes_per_dof")
        result["paths"][path] = {k: {"us_per_step": 1e6 * v, "ns_per_cell": 1e9 * v / cells}
                                 for k, v in times.items()}
        dofs = comm.allreduce(3 * msh.geometry.x.shape[0], op=MPI.SUM)
        result[f"streamed_bytes_per_dof_{path}"] = streamed
        result[f"bandwidth_fraction_{path}"] = (dofs * streamed / times["step"]) / (bandwidth * comm.size)
    if args.threads > 1:
        result["hypoelastic_threads"] = _measure_threads(msh, args.steps, args.repeat,
                                                         args.threads)
    result["peak_rss_bytes"] = comm.allreduce(mm.peak_rss_bytes(), op=MPI.SUM)
    result["baseline_rss_bytes"] = comm.allreduce(baseline, op=MPI.SUM)
    # what the mesh, both solvers and their operators held at the peak, per dof (the gmsh
    # build's own peak included when it was the largest)
    result["peak_rss_bytes_per_dof"] = (result["peak_rss_bytes"] - result["baseline_rss_bytes"]) / comm.allreduce(
        3 * msh.topology.index_map(0).size_local, op=MPI.SUM)
    lin = result["paths"]["linear"]["step"]["ns_per_cell"]
    hyp = result["paths"]["hypoelastic"]["step"]["ns_per_cell"]
    result["hypoelastic_over_linear"] = hyp / lin
    for path, parts in result["paths"].items():      # the stable step in steps of that path
        result[f"stable_dt_over_step_{path}"] = (parts["stable_dt (once)"]["us_per_step"]
                                                 / parts["step"]["us_per_step"])
    if comm.rank == 0:
        if args.json:
            print(json.dumps(result))
        else:
            print(f"hybrid bench fem: {cells} cells ({args.mesh}), {comm.size} rank(s), "
                  f"{args.steps} steps, median of {args.repeat} rounds")
            print(f"{'path':12s} {'part':18s} {'us/step':>10s} {'ns/cell':>9s}")
            for path, parts in result["paths"].items():
                for part, t in parts.items():
                    print(f"{path:12s} {part:18s} {t['us_per_step']:10.1f} {t['ns_per_cell']:9.1f}")
            print(f"hypoelastic / linear step cost: {hyp / lin:.2f}")
            print(f"memory: peak RSS {result['peak_rss_bytes'] / 2**20:.0f} MiB, "
                  f"{result['peak_rss_bytes_per_dof']:.0f} B per dof above the "
                  f"{result['baseline_rss_bytes'] / 2**20:.0f} MiB baseline; copy bandwidth "
                  f"{result['copy_bandwidth_gb_s']:.1f} GB/s per rank; the step streams at "
                  f"least " + ", ".join(
                      f"{p} {result[f'streamed_bytes_per_dof_{p}']:.0f} B/dof "
                      f"({100 * result[f'bandwidth_fraction_{p}']:.0f} % of the limit)"
                      for p in result["paths"]))
            if "hypoelastic_threads" in result:
                t = result["hypoelastic_threads"]
                print(f"hypoelastic step on {t['threads']} threads: {t['step_threads_us']:.1f} "
                      f"us against {t['step_1_thread_us']:.1f} us on one ({t['speedup']:.2f}x; "
                      f"{100 * t['shared_node_fraction']:.1f} % of the nodes on the parts' "
                      "cuts; rounds alternating)")
            print("stable_dt (computed once per solver, SLEPc): "
                  + ", ".join(f"{p} {result[f'stable_dt_over_step_{p}']:.0f} steps"
                              for p in result["paths"]))
    return 0
