"""``hybrid bench TARGET``: benchmarks that print figures (speed, cost split, error vs time).

Each target is a module ``hybrid.benchmarks.<target>`` with ``add_arguments(parser)`` and
``run(args) -> int``; targets whose module is absent are simply not offered.
"""
from __future__ import annotations

import importlib

TARGETS = {
    "mca": "MCA step throughput (automaton-steps per second) and where the time goes",
    "fem": "FEM explicit step cost per cell, hypoelastic vs linear path, with the split",
    "contact": "MCA contact detection share of a sliding step",
    "lab": "virtual material lab: error of every modulus versus wall time, by packing and size",
    "hybrid": "full MCA vs the hybrid (MCA zone + overlap + FEM): wall time, memory, probe error",
    "scenes": "per-step cost of scenes side by side (e.g. an auto scene and its twin), alternating",
}


def register(sub) -> None:
    parser = sub.add_parser("bench", help=__doc__.splitlines()[0])
    targets = parser.add_subparsers(dest="target", metavar="TARGET", required=True)
    for name, help_text in TARGETS.items():
        try:
            mod = importlib.import_module(f"hybrid.benchmarks.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"hybrid.benchmarks.{name}":
                continue
            raise
        p = targets.add_parser(name, help=help_text)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
