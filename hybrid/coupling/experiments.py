"""Checks of the coupling a user runs: rest, uniform strain (patch test), energy.

Each builds a small hybrid block — a cube body, the discrete zone in its middle, the
overlap around it, the continuum outside with all outer faces held — and returns figures
as a dict (the ``hybrid lab patch`` JSON).
"""
from __future__ import annotations

import time

import numpy as np

from hybrid.coupling.build import build_hybrid
from hybrid.coupling.partition import Layout

FACES = ("x-min", "x-max", "y-min", "y-max", "z-min", "z-max")


def centred_block(d: float, zone_cells: int = 6, overlap_rows: int = 3, margin_cells: int = 4,
                  h_overlap: float | None = None, h: float | None = None) -> Layout:
    """A cube of (zone + 2 overlap + 2 margin) automaton sizes, the zone in its middle."""
    L = (zone_cells + 2 * overlap_rows + 2 * margin_cells) * d
    z0 = (overlap_rows + margin_cells) * d
    h_overlap = d if h_overlap is None else h_overlap
    h = 2.0 * h_overlap if h is None else h
    return Layout(body=((0.0,) * 3, (L,) * 3), zone=((z0,) * 3, (z0 + zone_cells * d,) * 3),
                  d=d, overlap_rows=overlap_rows, h=h, h_overlap=h_overlap)


def free_automata(model) -> np.ndarray:
    """(n,) bool: automata not tied to the continuum (the discrete region proper)."""
    free = np.ones(model.system.n, bool)
    free[model.weights.tied] = False
    return free


def impose_uniform_strain(model, strain: np.ndarray) -> None:
    """Both sides displaced by u = ε X (ε (3, 3) symmetric), at rest, about the origin.

    The continuum is on its linear path (small strain): its internal force follows from u.
    The automata's tangential springs start from zero history, so only strains without a
    tangential component along any bond (pure dilation, or axial strains of a simple-cubic
    lattice) are uniform states of the lattice.
    """
    eps = np.asarray(strain, float)
    s = model.system
    state = s.checkpoint()
    state["positions"] = s.reference_positions + s.reference_positions @ eps.T
    s.restore(state)
    f = model.solver
    fs = f.state()
    u = f.X @ eps.T
    fs["u"] = u.ravel()
    fs["x"] = f.X + u
    f.set_state(fs)


#: the block of the patch test: zone 6³ d, 4 overlap rows with elements of 2 d, a margin
#: of 4 rows with elements of 4 d (tests/hybrid/test_coupling_3d.py uses the same)
PATCH_BLOCK = dict(zone_cells=6, overlap_rows=4, margin_cells=4, h_overlap=2.0, h=4.0)


def patch_test(packing: str = "sc", rotation: str = "explicit", d: float = 1e-3, strain: float = 1e-4,
               steps: int = 300, material=None, **layout) -> dict:
    """Uniform dilation ε of the whole block held on its outer faces, then ``steps`` steps.

    ``layout``: arguments of ``centred_block`` (default ``PATCH_BLOCK``; element sizes in
    units of d).

    Returns ``stress_error`` (largest relative difference of the discrete region's mean
    stress, over the run, from the continuum's uniform 3Kε), ``max_spurious_force`` (the
    largest force the first step found on an automaton, relative to the typical pair force
    3Kε·S), ``max_speed_over_c_eps`` and ``at_rest_max_speed`` (m/s after ``steps`` steps of
    the same block at zero strain).
    """
    from fem.bcs import Fixed
    from mca.materials import Material

    mat = material or Material(K=210e9 / (3 * (1 - 0.6)), G=210e9 / 2.6, rho=7800.0, name="steel")
    t0 = time.perf_counter()
    geo = dict(PATCH_BLOCK, **layout)
    geo["h_overlap"], geo["h"] = geo["h_overlap"] * d, geo["h"] * d
    lay = centred_block(d, **geo)
    rest = build_hybrid(lay, mat, packing, rotation=rotation, conditions=[Fixed(f) for f in FACES])
    rest.advance(steps)
    at_rest = max(float(np.abs(rest.system.half_step_velocities).max()),
                  float(np.abs(rest.solver.v.x.array).max()))
    model = build_hybrid(lay, mat, packing, rotation=rotation, conditions=[Fixed(f) for f in FACES])
    impose_uniform_strain(model, strain * np.eye(3))
    free = free_automata(model)
    sigma = 3.0 * mat.K * strain
    pair_force = sigma * _pair_area(model)
    model.advance(1)
    s = model.system
    spurious = float(np.max(np.linalg.norm(s.half_step_velocities, axis=1) * s.mass) / model.step.dt)
    errors, speeds = [], []
    chunk = max(1, steps // 10)
    for _ in range(steps // chunk):
        model.advance(chunk)
        S = s.stress()[free].mean(axis=0)
        errors.append(float(np.max(np.abs(S - sigma * np.eye(3)))) / sigma)
        speeds.append(float(np.abs(s.half_step_velocities).max()))
    c = np.sqrt((mat.K + 4 * mat.G / 3) / mat.rho)
    return {"packing": packing, "rotation": rotation, "automata": int(s.n),
            "free_automata": int(free.sum()), "tied_automata": int(len(model.weights.tied)),
            "fem_cells": int(model.solver.n_cells), "steps": int(steps), "dt": model.step.dt,
            "strain": strain, "stress_error": max(errors), "stress_error_history": errors,
            "max_spurious_force": spurious / pair_force,
            "max_speed_over_c_eps": max(speeds) / (c * strain),
            "at_rest_max_speed": at_rest, "wall_s": time.perf_counter() - t0}


def _pair_area(model) -> float:
    from mca.kernels import kinds as KC

    return float(model.system.ktab[0, KC.AREA])
