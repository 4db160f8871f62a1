"""``hybrid run [SCENE]``: run a scene into a results folder.

With no scene it runs the embedded default, ``tribo-reduced``: a ZrO2 cone sliding at 5 m/s
over a ZrO2-coated steel sample with a row of subsurface pores (a few minutes on 2 cores);
its friction spectrum shows the lattice line V/d and the pore line V/P.

    hybrid run                                   # the embedded default
    hybrid run tribo-pores-30 --out runs/p30     # a shipped scene by name
    hybrid run my.toml --set scene.duration=2e-8 --set bodies.tip.d=2e-9
    hybrid run my.toml --out runs/a --resume     # continue an interrupted run

An existing results folder is never overwritten: the run goes to the first free numbered
folder (``DIR-1``, ``DIR-2``, ...) and says so. Ctrl-C stops at the next chunk boundary and
leaves a checkpoint; ``--resume`` continues it to the same result as an uninterrupted run.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path


def register(sub) -> None:
    import argparse
    p = sub.add_parser("run", help="run a scene (default: the embedded tribospectroscopy scene)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene", nargs="?", default=None,
                   help="scene file (.toml) or shipped scene name (`hybrid scene list`)")
    p.add_argument("--out", default=None, help="results folder (default: results/<scene name>)")
    p.add_argument("--resume", action="store_true",
                   help="continue the interrupted run whose checkpoint is in --out")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene value, e.g. scene.duration=2e-8 or bodies.tip.d=2e-9 "
                        "(repeatable; validated like the file; recorded in the summary)")
    p.add_argument("--json", action="store_true", help="no progress bar; print the summary as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from hybrid.results.folder import results_folder
    from hybrid.scenes import library
    from hybrid.scenes.reader import SceneError
    from hybrid.scenes.report import write_results
    from hybrid.scenes.runner import Interrupted, SceneRun

    t0 = time.perf_counter()
    scene = library.load(args.scene, args.overrides)
    target = Path(args.out or scene.info.output or f"results/{scene.info.name}")
    if args.resume:
        if not target.is_dir():
            raise SceneError(str(target), "--resume", "no such results folder")
        folder = target
    else:
        folder = results_folder(target)
        if folder != target:
            print(f"hybrid run: {target} exists; writing to {folder} instead", file=sys.stderr)
    progress = not args.json
    runner = SceneRun(scene, folder, progress=progress, overrides=args.overrides)
    if args.resume:
        runner.load_checkpoint()
    if not args.json:
        print(runner.system.physics().describe())
        th = runner.built.threads
        print(f"  {'threads':<20} {'on ' if th['on'] else 'off'}  {th['why']}")
        print(f"scene {scene.info.name}: {runner.system.n} automata, {runner.system.n_pairs} pairs, "
              f"dt {runner.dt:.4g} s, about {int(round(scene.info.duration / runner.dt))} steps "
              f"-> {folder}")
    try:
        records = runner.execute()
    except Interrupted as stop:
        print(f"hybrid run: {stop}", file=sys.stderr)
        return 130
    runner.save_checkpoint()
    summary = write_results(runner, records, time.perf_counter() - t0)
    if args.json:
        print(json.dumps(summary))
        return 0
    _describe(summary, folder)
    return 0


def _describe(summary: dict, folder: Path) -> None:
    e = summary["energy"]
    print(f"done in {summary['timing_s']['total']:.1f} s: {summary['time_step']['run_steps']} steps, "
          f"energy balance error {e['largest_balance_error_relative']:.2e} of {e['scale_J']:.3g} J")
    for name, sp in summary["spectra"].items():
        print(f"spectrum {name}: bin {sp['bin_hz'] / 1e6:.1f} MHz, noise floor {sp['noise_floor']:.3g}")
        for line in sp["expected_lines"]:
            found = (f"{line['frequency_hz'] / 1e9:.4f} GHz, amplitude {line['amplitude']:.3g}"
                     if line.get("frequency_hz") is not None else "not found")
            print(f"  {line['name']} x{line['harmonic']}: expected {line['expected_hz'] / 1e9:.4f} GHz, {found}")
        if "pore_period_estimate_m" in sp:
            print(f"  period estimate {sp['pore_period_estimate_m'] * 1e9:.2f} ± "
                  f"{sp['pore_period_uncertainty_m'] * 1e9:.2f} nm")
    print(f"results in {folder}/ ({', '.join(summary['files'])})")
