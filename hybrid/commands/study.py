"""``hybrid study NAME``: the studies of ``hybrid.studies`` (modes, lamb, cost).

Every study module is imported to build the parser: a study imports its heavy dependencies
(dolfinx, gmsh) inside the functions that need them, never at module level.
"""
from __future__ import annotations

import importlib

#: study name -> (module, one-line help)
STUDIES = {
    "modes": ("hybrid.studies.modes", "MCA vs FEM vs analytic eigenfrequencies and MAC, per case"),
    "lamb": ("hybrid.studies.lamb", "Lamb's problem: a point pulse on a quarter space, arrivals and surface motion"),
    "cost": ("hybrid.studies.cost", "accuracy versus wall time and memory for the knobs of a case"),
}


def register(sub) -> None:
    p = sub.add_parser("study", help="studies: MCA vs FEM modes, the Lamb problem, accuracy vs cost")
    studies = p.add_subparsers(dest="study", metavar="STUDY")
    for name, (module, help_text) in STUDIES.items():
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name == module:
                continue            # study not built yet
            raise
        mod.register(studies)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
