"""``hybrid modal --model mca``: eigenfrequencies of a box of automata (mca.linear, mca.modal).

The box ``[0, LX] × [0, LY] × [0, LZ]`` is filled with whole layers of the packing: along
each axis the layers are ``h`` apart (``h = d`` for SC, ``d/√2`` for FCC along the cube
axes), their number ``round(L/h)`` (at least 1), and the block is centred in the box so that
every layer's slab ``[x − h/2, x + h/2]`` lies in it when L/h is an integer. When it is not,
the automata's body differs from the box by up to h/2 per side: the summary reports that
``effective_size`` (layers × h) and the mass ratio. A clamped face is the outer layer of
automata on it (mca.selection.select_face), held fixed: all its DOF are removed.
"""
from __future__ import annotations

import math
import time

import numpy as np

from mca.errors import InputError

#: layer spacing along a cube axis in units of d
LAYER_SPACING = {"sc": 1.0, "fcc": 1.0 / math.sqrt(2.0)}
#: largest number of DOF the command solves: the factor's fill grows fast (measured on the
#: 1 × 0.1 × 0.1 m bar: 174 k DOF took 2.8 GB with SLEPc + MUMPS, 103 k took 5.5 GB with scipy)
MAX_DOFS = 400_000


def bar_body(size, material, packing: str, d: float):
    """The Body filling the box ``size`` (m) with whole layers, and its effective size (m)."""
    from mca.system import Body

    key = packing.lower()
    if key not in LAYER_SPACING:
        raise InputError(f"packing: {packing!r} has no whole-layer box filling here; use "
                         f"{' or '.join(LAYER_SPACING)}")
    if not d > 0:
        raise InputError(f"d: automaton size must be positive, got {d:g}")
    h = LAYER_SPACING[key] * d
    layers = np.maximum(1, np.rint(np.asarray(size, float) / h)).astype(int)
    lo = 0.5 * (np.asarray(size, float) - (layers - 1) * h)
    hi = lo + (layers - 1) * h
    return Body("bar", (tuple(lo), tuple(hi)), material, key, d), layers * h


def fixed_automata(system, faces, d: float) -> np.ndarray:
    """Indices of the automata on the named faces (outer layer), sorted."""
    from mca.selection import select_face

    idx = [select_face(system.reference_positions, f, d) for f in faces]
    return np.unique(np.concatenate(idx)) if idx else np.zeros(0, np.int64)


def build(size, mat: dict, packing: str, d: float, rotation: str, faces, parallel=True):
    """(System, fixed indices, effective size) of the bar."""
    from mca.materials import Material
    from mca.system import System

    material = Material(K=mat["K"], G=mat["G"], rho=mat["rho"], name="bar")
    body, effective = bar_body(size, material, packing, d)
    system = System([body], rotation=rotation, parallel=parallel)
    return system, fixed_automata(system, faces, d), effective


def check_size(size, packing: str, d: float, rotation: str) -> int:
    """Refuse, before anything is built, a lattice whose DOF exceed MAX_DOFS (InputError)."""
    key = packing.lower()
    h = LAYER_SPACING.get(key, 1.0) * d
    layers = np.maximum(1, np.rint(np.asarray(size, float) / h))
    n = int(np.prod(layers)) // (2 if key == "fcc" else 1)
    dofs = n * (6 if rotation == "explicit" else 3)
    if dofs > MAX_DOFS:
        raise InputError(f"d: {n} automata ({dofs} DOF) exceed what the modal solve handles "
                         f"({MAX_DOFS} DOF); use a larger --d")
    return dofs


def eigen_solver(name: str):
    """(callable for mca.modal.eigenmodes or None, the name used): ``scipy`` (SuperLU +
    ARPACK), ``slepc`` (fem.eigen: MUMPS Cholesky + Krylov–Schur, about 2x faster and 2.5x
    leaner at 6·10⁴ DOF) or ``auto`` (slepc when slepc4py imports)."""
    from fem import eigen

    if name not in ("auto", "scipy", "slepc"):
        raise InputError(f"solver: unknown eigensolver {name!r}; valid: auto, scipy, slepc")
    if name == "auto":
        name = "slepc" if eigen.available() else "scipy"
    if name == "slepc":
        if not eigen.available():
            raise InputError("solver: slepc4py is not installed; use --solver scipy")
        return eigen.lowest_eigenpairs, name
    return None, name


def solve(size, mat: dict, packing: str, d: float, rotation: str, faces, n_modes: int,
          parallel=True, solver: str = "auto") -> dict:
    """Modal summary of the bar (JSON-ready): frequencies, labels, keys, sizes, wall times."""
    from fem.modal import mode_keys

    from hybrid.lattice_modes import label_lattice_modes
    from mca.linear import linearize
    from mca.modal import eigenmodes

    check_size(size, packing, d, rotation)
    solve_pencil, solver = eigen_solver(solver)
    wall = {}
    t0 = time.perf_counter()
    system, fixed, effective = build(size, mat, packing, d, rotation, faces, parallel)
    wall["build"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = linearize(system, fixed=fixed)
    wall["assemble"] = time.perf_counter() - t0
    modes = eigenmodes(model, n_modes, free_body=not len(fixed), solver=solve_pencil)
    wall["solve"] = modes.wall_s["factorise+solve"]
    t0 = time.perf_counter()
    freqs = [float(f) for f in modes.frequencies_hz]
    labels, shares, _ = label_lattice_modes(model, freqs, modes.vectors,
                                            system.reference_positions, rigid=not len(fixed))
    wall["label"] = time.perf_counter() - t0
    wall["total"] = sum(wall.values())
    mass_ratio = system.n * float(system.mass[0]) / (mat["rho"] * float(np.prod(size)))
    return {"frequencies_hz": freqs, "labels": labels, "keys": mode_keys(labels),
            "relative_errors": [float(r) for r in modes.residuals], "shares": shares,
            "automata": system.n, "fixed_automata": int(len(fixed)), "dofs": model.ndof,
            "nonzeros": int(model.K.nnz), "effective_size": [float(v) for v in effective],
            "mass_ratio": mass_ratio, "stiffness_asymmetry": model.asymmetry, "solver": solver,
            "physics": system.physics().as_dict(), "wall_s": wall}


#: automata above which the free vibration steps on numba's threads (below, a thread launch
#: per pass costs more than the pass)
PARALLEL_FROM = 20_000


def dynamic(size, mat: dict, packing: str, d: float, rotation: str, faces, duration: float,
            modal: dict) -> dict:
    """The dynamic route on a fresh bar (hybrid/free_vibration.py): the first bending, axial
    and torsion peaks of the free vibration over ``duration`` (s) next to the first modal
    frequency of each family in ``modal`` (a :func:`solve` summary)."""
    from fem.modal import family

    from hybrid.free_vibration import dynamic_frequencies

    system, fixed, _ = build(size, mat, packing, d, rotation, faces,
                             parallel=modal["automata"] > PARALLEL_FROM)
    peaks = dynamic_frequencies(system, fixed, duration)
    first = {}
    for f, lab in zip(modal["frequencies_hz"], modal["labels"]):
        first.setdefault(family(lab), f)
    run = peaks.pop("run")
    out = {"duration_s": duration, "steps": run["steps"], "dt_s": run["dt"],
           "sample_dt_s": run["sample_dt"], "wall_s": run["wall_s"], "families": {}}
    for fam, p in peaks.items():
        out["resolution_hz"] = p["resolution_hz"]
        f_modal = first.get(fam)
        out["families"][fam] = {
            "bin_hz": p["bin_hz"], "interpolated_hz": p["interpolated_hz"], "modal_hz": f_modal,
            "difference_bins": None if f_modal is None else (p["bin_hz"] - f_modal) / p["resolution_hz"],
            "interpolated_difference_bins": None if f_modal is None else
            (p["interpolated_hz"] - f_modal) / p["resolution_hz"]}
    return out
