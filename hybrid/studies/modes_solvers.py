"""The two discretisations of ``hybrid study modes`` on one box bar, with the same supports.

Supports of a bar along x: ``fixed`` faces (all components held, a clamp) and ``rollers``
``{face: components}`` (those displacement components held at zero on the face, the others
free). The FEM holds them as Dirichlet conditions on the face's dofs (fem.modal); the
automata as prescribed zero velocity of those components on the face's outer layer
(System.prescribe_velocity), which mca.linear removes from the linearised lattice.

Each solve returns the frequencies, the labels (fem.modal rule), the mode keys, and the
translational shapes: the automata's own (MCA) or the FEM modes sampled at given points
(fem.sample), so that the study can correlate them (MAC).
"""
from __future__ import annotations

import time

import numpy as np


def solve_mca(size, mat: dict, packing: str, d: float, rotation: str, fixed=(), rollers=None,
              n_modes: int = 10) -> dict:
    """Modes of the bar of automata (hybrid.mca_modal's box filling and solver).

    Returns a dict with ``frequencies_hz``, ``labels``, ``keys``, ``shapes`` ((k, n, 3)
    translations of all automata, zero on removed DOF), ``positions`` ((n, 3) m),
    ``automata``, ``dofs``, ``effective_size``, ``mass_ratio``, ``wall_s``.
    """
    from fem.modal import mode_keys

    from hybrid import mca_modal
    from hybrid.lattice_modes import label_lattice_modes
    from mca.linear import linearize
    from mca.modal import eigenmodes
    from mca.selection import select_face

    mca_modal.check_size(size, packing, d, rotation)
    solver, _ = mca_modal.eigen_solver("auto")
    t0 = time.perf_counter()
    system, fixed_idx, effective = mca_modal.build(size, mat, packing, d, rotation, list(fixed))
    pos = system.reference_positions
    for face, comps in (rollers or {}).items():
        idx = select_face(pos, face, d)
        system.prescribe_velocity(idx, np.zeros(3), components=tuple(int(c) for c in comps))
    model = linearize(system, fixed=fixed_idx)
    free_body = not len(fixed_idx)
    modes = eigenmodes(model, n_modes, free_body=free_body, solver=solver)
    freqs = [float(f) for f in modes.frequencies_hz]
    labels, _, vectors = label_lattice_modes(model, freqs, modes.vectors, pos, rigid=free_body)
    shapes = model.displacements(vectors)
    mass_ratio = system.n * float(system.mass[0]) / (mat["rho"] * float(np.prod(size)))
    return {"frequencies_hz": freqs, "labels": labels, "keys": mode_keys(labels),
            "shapes": shapes, "positions": np.array(pos, float), "automata": int(system.n),
            "dofs": int(model.ndof), "effective_size": [float(v) for v in effective],
            "mass_ratio": float(mass_ratio), "wall_s": time.perf_counter() - t0}


def solve_fem(size, mat: dict, degree: int, h: float, fixed=(), rollers=None, n_modes: int = 10,
              sample_points=None) -> dict:
    """FEM modes of the box bar meshed at ``h`` (P``degree``), shapes sampled at
    ``sample_points`` ((n, 3) m, clipped into the box) when given (key ``shapes``)."""
    from mpi4py import MPI

    from fem.mesh_io import build_mesh
    from fem.modal import mode_keys, modal_analysis

    t0 = time.perf_counter()
    tmesh = build_mesh("box", MPI.COMM_WORLD, size=list(size), h=h)
    pts = None
    if sample_points is not None:
        eps = 1e-9 * max(size)
        pts = np.clip(np.asarray(sample_points, float), eps, np.asarray(size, float) - eps)
    res = modal_analysis(tmesh, mat["K"], mat["G"], mat["rho"], fixed=list(fixed), degree=degree,
                         nev=n_modes, rollers=rollers, sample_points=pts)
    return {"frequencies_hz": [float(f) for f in res.frequencies_hz], "labels": res.labels,
            "keys": mode_keys(res.labels), "shapes": res.sampled, "dofs": int(res.dofs),
            "cells": int(res.cells), "wall_s": time.perf_counter() - t0}


def mac(a: np.ndarray, b: np.ndarray, weights=None) -> float:
    """Modal assurance criterion |aᵀWb|² / ((aᵀWa)(bᵀWb)) of two (n, 3) translation fields
    (W: optional (n,) weights, e.g. the automata's masses; identity by default)."""
    a = np.asarray(a, float).reshape(len(a), -1)
    b = np.asarray(b, float).reshape(len(b), -1)
    w = np.ones(len(a)) if weights is None else np.asarray(weights, float)
    ab = float(np.einsum("i,ij,ij->", w, a, b))
    aa = float(np.einsum("i,ij,ij->", w, a, a))
    bb = float(np.einsum("i,ij,ij->", w, b, b))
    return ab * ab / (aa * bb) if aa > 0 and bb > 0 else 0.0
