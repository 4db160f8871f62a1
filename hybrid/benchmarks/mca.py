"""``hybrid bench mca``: MCA step throughput in automaton-steps per second, and where the
time goes (pass 1: mean strains; pass 2: the sweep — pair forces + history, each pair once,
and the in-place integration of every automaton not on a block boundary; the halo pass: the
automata on block boundaries; see mca/kernels/sweep.py).

A cube of about N automata of steel, with every neighbour pair linked, random thermal
velocities (so no branch is predicted trivially), no boundary conditions.
"""
from __future__ import annotations

import json
import time

import numpy as np


def add_arguments(p) -> None:
    p.add_argument("--packing", default="fcc", choices=("sc", "fcc", "hcp"))
    p.add_argument("--automata", type=int, default=20000, help="approximate number of automata")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--threads", type=int, default=0, help="numba threads (0 = all cores)")
    p.add_argument("--rotation", default="explicit", choices=("explicit", "averaged", "none"))
    p.add_argument("--central-only", action="store_true",
                   help="no rotation, no tangential law: the pair-central many-body law only")
    p.add_argument("--repeat", type=int, default=3, help="timed repetitions (the median is reported)")
    p.add_argument("--json", action="store_true")


def _cube_region(packing: str, n: int, d: float = 1e-3):
    """The box (lo, hi) (m) of about ``n`` automata of size ``d``."""
    per_volume = {"sc": 1.0, "fcc": np.sqrt(2.0), "hcp": np.sqrt(2.0)}[packing]  # automata per d³
    edge = (n / per_volume) ** (1.0 / 3.0) * d
    return (0, 0, 0), (edge, edge, edge)


def check_size(packing: str, n: int) -> dict:
    """Refuse (InputError, exit 2) a cube of ``n`` automata that cannot fit in memory before
    anything is built; returns the estimate (automata, need/available bytes)."""
    from mca.errors import InputError
    from mca.limits import check_block_memory
    from mca.packings import get_packing
    if n < 1:
        raise InputError(f"--automata: must be >= 1, got {n}")
    return check_block_memory(_cube_region(packing, n), get_packing(packing), 1e-3, "--automata")


def _cube(packing: str, n: int, rotation: str, central_only: bool):
    from mca.materials import STEEL
    from mca.system import Body, System
    d = 1e-3
    (lo, hi) = _cube_region(packing, n, d)
    edge = hi[0]
    return System([Body("cube", ((0, 0, 0), (edge, edge, edge)), STEEL, packing, d)],
                  rotation=rotation, central_only=central_only)


def run(args) -> int:
    memory = check_size(args.packing, args.automata)   # refused before numba loads
    import numba
    if args.threads:
        numba.set_num_threads(args.threads)
    threads = numba.get_num_threads()
    from hybrid.benchmarks import memory as mm
    baseline = mm.rss_bytes()
    t0 = time.perf_counter()
    s = _cube(args.packing, args.automata, args.rotation, args.central_only)
    build = time.perf_counter() - t0
    t_stable = time.perf_counter()
    s.set_dt(0.5 * s.stable_dt())
    stable_s = time.perf_counter() - t_stable
    s.half_step_velocities[:] = 1e-2 * np.random.default_rng(0).standard_normal((s.n, 3))
    t1 = time.perf_counter()
    s.advance(2)  # compile or load from the cache
    warm = time.perf_counter() - t1
    times = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        s.advance(args.steps)
        times.append(time.perf_counter() - t)
    wall = float(np.median(times))
    stable_figures = _stable_costs(s, wall / args.steps, args.repeat)
    split, split_ns, sweep = _split(s, max(10, args.steps // 4))
    mem = _memory(s, s.n * args.steps / wall, baseline)
    out = {"packing": args.packing, "rotation": s.physics().kernel.rotation,
           "central_only": args.central_only, "automata": s.n, "pairs": s.n_pairs,
           "threads": threads, "steps": args.steps,
           "automaton_steps_per_s": s.n * args.steps / wall,
           "ns_per_automaton_step": wall / (s.n * args.steps) * 1e9,
           "split_fraction": split, "split_ns_per_automaton": split_ns, "sweep": sweep,
           "build_s": build, "stable_dt_s": stable_s, "compile_or_load_s": warm,
           "stable_first_over_step": stable_s / (wall / args.steps), **stable_figures,
           "memory_estimate": memory, **mem,
           "effects": {k: v["on"] for k, v in s.physics().as_dict()["effects"].items()}}
    if args.json:
        print(json.dumps(out))
    else:
        print(s.physics().describe())
        print(f"{out['automata']} automata ({args.packing}), {threads} thread(s): "
              f"{out['automaton_steps_per_s'] / 1e6:.2f} M automaton-steps/s "
              f"({out['ns_per_automaton_step']:.1f} ns per automaton-step); split {split}")
        print(f"memory: {mem['bytes_per_automaton']:.0f} B per automaton held in arrays, "
              f"{mem['peak_rss_bytes_per_automaton']:.0f} B at the peak RSS "
              f"({mem['peak_rss_bytes'] / 2**20:.0f} MiB); copy bandwidth "
              f"{mem['copy_bandwidth_gb_s']:.1f} GB/s, the step streams at least "
              f"{mem['streamed_bytes_per_automaton_step']:.0f} B per automaton-step: "
              f"{100 * mem['bandwidth_fraction']:.0f} % of the bandwidth limit")
        print(f"stable step: first call {stable_s:.3f} s ({out['stable_first_over_step']:.2f} "
              f"step-times), re-derivation {out['stable_over_step']:.2f} step-times, "
              f"incremental {out['stable_incremental_over_step']:.2f}")
    return 0


def _memory(s, rate: float, baseline: int) -> dict:
    """Bytes held per automaton (the system's arrays, contact list included), peak RSS (and
    per automaton above the ``baseline`` RSS before the build), the
    measured copy bandwidth and the step's bandwidth fraction (hybrid/benchmarks/memory.py;
    the step reads and writes positions, velocities, spins, pair history and mean strains,
    and reads the neighbour tables and kinds)."""
    from hybrid.benchmarks import memory as mm
    held = mm.held_bytes(s)
    bw = mm.copy_bandwidth()
    streamed = mm.streamed_bytes((s.positions, s.half_step_velocities, s.angular_velocities,
                                  s.history, s.xi_bar),
                                 (s.nbr, s.nbr_pair, s.n_nbr, s.kind)) / s.n
    peak = mm.peak_rss_bytes()
    return {"bytes_per_automaton": held / s.n, "peak_rss_bytes": peak,
            "peak_rss_bytes_per_automaton": (peak - baseline) / s.n,
            "copy_bandwidth_gb_s": bw / 1e9, "streamed_bytes_per_automaton_step": streamed,
            "bandwidth_fraction": rate * streamed / bw}


def _stable_costs(s, step_s: float, repeat: int) -> dict:
    """The stable bound's cost against the step (mca/stable.py): a full re-derivation and an
    incremental one (one bond's ends changed, as after a break), each timed alternately with
    a few steps, medians of max(repeat, 5) rounds; ``stable_dt_s`` (the first call, kernels
    loaded from the cache or compiled) is timed apart. The bound's tightness needs a dense
    eigenvalue: tests/mca/test_stable_step.py."""
    from mca import stable
    ws = s._stable_ws
    full, inc, steps = [], [], []
    ends = np.array([s.pair_i[0], s.pair_j[0]], np.int64)
    for _ in range(max(repeat, 5)):
        t = time.perf_counter()
        s.advance(3)
        steps.append((time.perf_counter() - t) / 3)
        t = time.perf_counter()
        _, ws = stable.stiffness_bound(s, ws)
        full.append(time.perf_counter() - t)
        t = time.perf_counter()
        b, ws = stable.stiffness_bound(s, ws, changed=ends)
        inc.append(time.perf_counter() - t)
    step = float(np.median(steps))
    return {"stable_rederive_s": float(np.median(full)),
            "stable_over_step": float(np.median(full)) / step,
            "stable_incremental_s": float(np.median(inc)),
            "stable_incremental_over_step": float(np.median(inc)) / step,
            "stable_incremental_rows": b.rows_recomputed}


def _split(s, steps: int) -> tuple:
    """Time the passes one by one on the arrays the step uses (the fused pass 2 advances the
    state in place, so these steps are real steps)."""
    k, args = s._args()
    (p0, v0, w0, p1, v1, w1, force, torque, xi, rot_inv, nbr, nbr_pair, n_nbr, kind, ktab, h0,
     h1, shift, bcm, bcv, fext, damp, diss, buf, pi, pj) = args
    lay = k.layout_for(s.n, pi, pj)
    out_state = (p0, v0, w0, h0) if k.in_place else (p1, v1, w1, h1)
    po, vo, wo, ho = out_state
    dt = s.dt
    nc = np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1)
    wts = s.weight_arrays()
    t = dict(mean_strain_pass=0.0, pair_integrate_pass=0.0, halo_pass=0.0)
    if k.averaged:
        t["averaged_rotation_pass"] = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        k.mean_strain_pass(p0, v0, xi, w0, rot_inv, nbr, nbr_pair, n_nbr, kind, ktab, shift, dt)
        t1 = time.perf_counter()
        k.sweep_pass(p0, v0, w0, po, vo, wo, force, torque, xi, kind, ktab, h0, ho, shift, bcm,
                     bcv, fext, *wts, damp, diss, dt, dt, dt, pj, lay.own_ptr, lay.own_pair,
                     lay.block_lo, lay.cross_ptr, lay.is_halo, lay.acc, lay.cross_buf,
                     lay.chunk_buf, buf, *nc)
        t2 = time.perf_counter()
        if lay.halo.shape[0]:
            k.halo_pass(p0, v0, w0, po, vo, wo, force, torque, kind, ktab, bcm, bcv, fext,
                        wts[0], damp, diss, dt, dt, lay.halo, lay.halo_ptr, lay.halo_slot, lay.acc, lay.cross_buf,
                        *nc)
        t3 = time.perf_counter()
        t["mean_strain_pass"] += t1 - t0
        t["pair_integrate_pass"] += t2 - t1
        t["halo_pass"] += t3 - t2
        if k.averaged:
            k.averaged_rotation_pass(p0, v0, p1, v1, force, torque, rot_inv, nbr, nbr_pair,
                                     n_nbr, kind, ktab, shift, bcm, bcv, wts[0], damp, diss,
                                     dt, dt)
            t["averaged_rotation_pass"] += time.perf_counter() - t3
    total = sum(t.values())
    fraction = {name: round(v / total, 3) for name, v in t.items()}
    ns = {name: round(v / steps / s.n * 1e9, 1) for name, v in t.items()}
    return fraction, ns, {"blocks": lay.n_blocks, "cross_pairs": lay.n_cross,
                          "halo_automata": int(lay.halo.shape[0])}

