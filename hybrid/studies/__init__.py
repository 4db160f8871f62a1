"""Studies users run (``hybrid study NAME``): MCA vs FEM eigenfrequencies (``modes``), the
Lamb problem (``lamb``), accuracy versus cost (``cost``). Each study is a module of this
package exposing ``register(subparsers)`` that adds its parser with ``func(args) -> int``.
"""
