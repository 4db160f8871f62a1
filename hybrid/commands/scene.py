"""``hybrid scene {list,check,show}``: the shipped scenes, and a scene validated without running.

    hybrid scene list
    hybrid scene check tribo-reduced          # physics record, sizes, dt, estimated wall time
    hybrid scene show my.toml --json          # the validated scene with defaults filled in
"""
from __future__ import annotations

import dataclasses
import json


def register(sub) -> None:
    import argparse
    p = sub.add_parser("scene", help="list, check or show scenes", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", choices=("list", "check", "show"))
    p.add_argument("scene", nargs="?", default=None, help="scene file or shipped name (default: the embedded default)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from hybrid.scenes import library
    if args.action == "list":
        scenes = library.shipped()
        if args.json:
            print(json.dumps(scenes))
        else:
            for name, text in scenes.items():
                print(f"{name:<24} {text}")
        return 0
    scene = library.load(args.scene, args.overrides)
    if args.action == "show":
        data = {"source": scene.source, "scene_hash": scene.hash(),
                **{k: _plain(getattr(scene, k)) for k in
                   ("info", "materials", "bodies", "boundaries", "effects", "records", "analyses")}}
        print(json.dumps(data, indent=None if args.json else 1))
        return 0
    report = check(scene)
    if args.json:
        print(json.dumps(report))
        return 0
    print(report["physics_text"])
    coupled = (f", coupled to {report['fem_cells']} elements through {report['overlap_automata']} "
               f"tied automata" if "fem_cells" in report else "")
    print(f"scene {scene.info.name}: {report['automata']} automata, {report['pairs']} pairs{coupled}; "
          f"dt {report['dt_s']:.4g} s ({report['dt_factor']:.3g} of the stable {report['stable_dt_s']:.4g} s); "
          f"{report['steps']} steps; estimated wall time {report['estimated_wall_s']:.0f} s")
    return 0


def check(scene) -> dict:
    """Build the scene (no step) and estimate its cost from a short timed advance."""
    import time

    from hybrid.scenes.build import build
    b = build(scene)
    s, model = b.system, b.model
    dt = s.dt if model is None else model.step.dt
    stable = s.stable_dt() if model is None else model.stable_dt()
    steps = int(round(scene.info.duration / dt)) + scene.info.preload_steps
    trial = 50
    for spec, idx in b.drives:         # as in the run: reaction monitors step one by one
        s.monitor_reaction(f"drive:{spec.name}", idx)
    advance = s.advance if model is None else (lambda k: model.advance(k, sample=False))
    advance(5)                         # compile / warm-up outside the timing
    t0 = time.perf_counter()
    advance(trial)
    per_step = (time.perf_counter() - t0) / trial
    out = {"scene": scene.info.name, "automata": int(s.n), "pairs": int(s.n_pairs),
           "bodies": {name: int((s.body_of == i).sum()) for i, name in enumerate(b.names)},
           "dt_s": dt, "stable_dt_s": stable, "dt_factor": dt / stable,
           "steps": steps, "seconds_per_step": per_step,
           "estimated_wall_s": per_step * steps,
           "physics": s.physics().as_dict(), "physics_text": s.physics().describe()}
    if model is not None:
        out.update(fem_cells=int(model.solver.n_cells), fem_nodes=int(model.solver.n_owned_nodes),
                   overlap_automata=int(len(model.weights.tied)))
    return out


def _plain(value):
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if f.name != "raw"}
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value
