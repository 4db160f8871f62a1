"""``hybrid bench scenes A B ...``: the per-step cost of scenes side by side, e.g. an auto
scene against its all-automata twin, without running either to the end.

Every scene is built in one process and taken through its preload as ``hybrid run`` does
(then drives at their velocity, the drives' reaction monitors on: the run's step), warmed
up, then timed in alternating rounds of ``--steps`` steps, so that the machine's noise hits
them alike. Reported per
scene: automata, elements, the step (s), the run's step count (duration / dt + preload),
the median and every round (ms per step), the run's wall time that the median projects,
and for a coupled scene the split of its timed steps between automata, continuum and
coupling. The projection leaves out what differs between the start and the end of a run
(contact-list growth, output): a cost ratio, not a run's wall time.
"""
from __future__ import annotations

import json
import statistics
import time


def add_arguments(p) -> None:
    p.add_argument("scenes", nargs="+", help="shipped scene names or scene files")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE", help="an override applied to every scene")
    p.add_argument("--steps", type=int, default=100, help="steps per round (default 100)")
    p.add_argument("--rounds", type=int, default=5, help="alternating rounds (median reported)")
    p.add_argument("--warmup", type=int, default=20, help="untimed steps first (compiles)")
    p.add_argument("--json", action="store_true")


def _prepared(name, overrides, folder):
    """The scene past its preload, at the start of its run phase (SceneRun's own phases:
    damped relaxation, stop, drives on, monitors on)."""
    from hybrid.scenes.library import load
    from hybrid.scenes.runner import SceneRun

    scene = load(name, overrides)
    run = SceneRun(scene, folder)
    if scene.info.preload_steps:
        run._preload()
    else:
        run._start_run()
    s, model = run.system, run.model
    if model is None:
        return scene, run.built, s.advance, s.dt
    return scene, run.built, (lambda k: model.advance(k, sample=False)), model.step.dt


def measure(names, overrides=(), steps=100, rounds=5, warmup=20) -> dict:
    """{scene name: figures} (see the module docstring)."""
    import tempfile
    from pathlib import Path

    prepared = {}
    for name in names:
        with tempfile.TemporaryDirectory() as folder:       # nothing is written
            scene, built, advance, dt = _prepared(name, list(overrides), Path(folder))
        advance(warmup)
        if built.model is not None:
            built.model.step.wall = {k: 0.0 for k in built.model.step.wall}
        prepared[name] = (scene, built, advance, dt, [])
    for _ in range(rounds):
        for scene, built, advance, dt, times in prepared.values():
            t0 = time.perf_counter()
            advance(steps)
            times.append((time.perf_counter() - t0) / steps)
    out = {}
    for name, (scene, built, advance, dt, times) in prepared.items():
        med = statistics.median(times)
        run_steps = int(round(scene.info.duration / dt)) + scene.info.preload_steps
        row = {"automata": int(built.system.n), "dt_s": float(dt), "run_steps": run_steps,
               "ms_per_step_median": 1e3 * med, "ms_per_step_rounds": [1e3 * t for t in times],
               "projected_run_s": med * run_steps, "fem_cells": 0}
        if built.model is not None:
            wall = built.model.step.wall
            total = sum(wall.values())
            row["fem_cells"] = int(built.model.solver.n_cells)
            row["coupled_step_split"] = {k: v / total for k, v in wall.items()}
        out[name] = row
    return out


def run(args) -> int:
    from mca.errors import InputError

    if args.steps < 1 or args.rounds < 1 or args.warmup < 0:
        raise InputError(f"--steps and --rounds must be >= 1 and --warmup >= 0, got "
                         f"{args.steps}, {args.rounds}, {args.warmup}")
    out = measure(args.scenes, args.overrides, args.steps, args.rounds, args.warmup)  # SceneError: exit 2
    if args.json:
        print(json.dumps({"rounds": args.rounds, "steps": args.steps, "scenes": out}, indent=1))
        return 0
    ref = next(iter(out.values()))["ms_per_step_median"]
    for name, r in out.items():
        split = r.get("coupled_step_split")
        extra = (" (automata / continuum / coupling " +
                 " / ".join(f"{100 * v:.0f} %" for v in split.values()) + ")") if split else ""
        print(f"{name}: {r['automata']} automata, {r['fem_cells']} elements, dt {r['dt_s']:.4g} s, "
              f"{r['ms_per_step_median']:.2f} ms/step median of {args.rounds} "
              f"({r['ms_per_step_median'] / ref:.2f}x the first), projected run "
              f"{r['projected_run_s']:.0f} s over {r['run_steps']} steps{extra}")
    return 0
