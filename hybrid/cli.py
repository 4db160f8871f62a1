"""The ``hybrid`` command line.

Exit codes: 0 ok, 2 bad input, 1 failure (numerical or internal).

Each subcommand lives in its own module ``hybrid.commands.<name>`` exposing
``register(subparsers)``; it adds a parser whose ``func(args) -> int`` runs the command.
Modules are imported lazily by name so that ``hybrid lab`` never imports dolfinx.
"""
from __future__ import annotations

import argparse
import importlib
import sys

#: subcommand name -> (module, one-line help)
COMMANDS = {
    "run": ("hybrid.commands.run", "run the main job (default: the embedded default scene)"),
    "lab": ("hybrid.commands.lab", "virtual material lab: measure effective moduli of an MCA packing"),
    "bench": ("hybrid.commands.bench", "benchmarks that print figures (speed, cost)"),
    "modal": ("hybrid.commands.modal", "modal analysis (eigenfrequencies and mode shapes)"),
    "converge": ("hybrid.commands.converge", "mesh-convergence sweep of a quantity of interest"),
    "scene": ("hybrid.commands.scene", "list, check or show scenes"),
    "study": ("hybrid.commands.study", "studies: MCA vs FEM modes, the Lamb problem, accuracy vs cost"),
}


def _input_error_types():
    types = []
    for mod, name in (("mca.errors", "InputError"), ("fem.errors", "InputError")):
        try:
            types.append(getattr(importlib.import_module(mod), name))
        except (ImportError, AttributeError):
            pass
    return tuple(types)


def build_parser(argv=None) -> argparse.ArgumentParser:
    """Build the top-level parser; only the chosen subcommand's module is imported."""
    parser = argparse.ArgumentParser(prog="hybrid", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    wanted = None
    if argv:
        wanted = next((a for a in argv if not a.startswith("-")), None)
    for name, (module, help_text) in COMMANDS.items():
        if wanted is not None and wanted in COMMANDS and name != wanted:
            sub.add_parser(name, help=help_text)
            continue
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("hybrid.commands"):
                continue  # subcommand not built yet
            raise
        mod.register(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the console script ``hybrid``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if not argv else 2
    input_errors = _input_error_types()
    from mca.kernels.warm import CompileTally
    try:
        with CompileTally(what=f"hybrid {args.command}"):
            return int(args.func(args) or 0)
    except input_errors as exc:
        print(f"hybrid {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader (e.g. `| head`) went away: not an error of the run
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print(f"hybrid {args.command}: interrupted", file=sys.stderr)
        return 1
    except (RuntimeError, ArithmeticError) as exc:
        print(f"hybrid {args.command}: failed: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
