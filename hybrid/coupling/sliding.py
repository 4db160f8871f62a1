"""The sliding scene on a deep substrate, discrete throughout or only near the interface.

``hybrid.sliding.run_sliding(substrate="hybrid")`` slides the same block over a substrate of
``depth`` automaton rows whose top ``zone_depth`` rows are the discrete zone, the next
``overlap_rows`` the overlap and the rest continuum (P1 elements graded from d to
``h_far``·d), its bottom face fixed; ``substrate="mca", depth=N`` is the same substrate made
of automata throughout, with the automata of the hybrid's lattice at the same places (one
lattice origin), so the two runs differ only in the far field's model.

Choices:
- The zone spans the whole top of the substrate (its side faces on the body's free sides, its
  top face the sliding surface): the overlap is a slab beneath it. The slider lies beyond the
  zone's top face, outside the coupled body: unweighted and untied (``BoxRamp`` open faces).
- Damping, to match the full-MCA run: the preload relaxes the automata with local damping
  and the continuum with mass damping ``alpha = 2 omega_1`` (critical for the substrate's
  thickness mode, omega_1 = pi v_P / (2 H)); both are off for the measurement. The bodies'
  pair viscosity eta (``run_sliding``'s bulk damping of lattice vibration) has the continuum
  counterpart of a Kelvin-Voigt solid with the same modulus ratio, C = beta K with
  beta = eta / (K + 4G/3).
"""
from __future__ import annotations

import math

import numpy as np

from hybrid.sliding import MCARig
from mca.errors import InputError


def deep_substrate_rig(material, packing: str, d: float, slider_ratio: float, *,
                       rotation: str, parallel: bool, travel: float, hybrid: bool,
                       depth: int = 12, zone_depth: int = 3, overlap_rows: int = 4,
                       h_far: float = 2.0, length: int = 14, width: int = 10,
                       slider_layers: int = 3, viscosity_over_modulus: float = 0.0):
    """The sliding rig (``run_sliding``'s verbs) on a substrate of ``depth`` rows."""
    from mca.lattice import fill
    from mca.packings import get_packing
    from mca.system import Body, System

    if hybrid and depth < zone_depth + overlap_rows + 1:
        raise InputError(f"--depth: {depth} rows leave no continuum under a zone of "
                         f"{zone_depth} and an overlap of {overlap_rows} rows")
    if depth < 3 or zone_depth < 1:
        raise InputError(f"--depth/--zone-depth: need depth >= 3 and zone depth >= 1 rows, "
                         f"got {depth}, {zone_depth}")
    pk = get_packing(packing)
    ds = slider_ratio * d
    lx, ly = length * ds, width * ds
    margin = d
    L = np.array([lx + travel * d + 2 * margin + d, ly + 2 * margin + d, depth * d])
    origin = (0.5 * d,) * 3
    lattice = ((0.5 * d,) * 3, tuple(L - 0.5 * d))
    top_z = fill(lattice, pk, d, origin=origin)[:, 2].max()
    z0 = top_z + 0.5 * (d + ds) + 0.02 * d
    slider = Body("slider", ((margin + 0.5 * d, margin + 0.5 * d, z0),
                             (margin + 0.5 * d + lx, margin + 0.5 * d + ly,
                              z0 + (slider_layers - 1) * ds)), material, pk.name, ds)
    if not hybrid:
        system = System([Body("substrate", lattice, material, pk.name, d, origin=origin),
                         slider], rotation=rotation, parallel=parallel)
        return MCARig(system, *_selections(system, ds, d))
    from fem.bcs import Fixed
    from hybrid.coupling.build import build_hybrid
    from hybrid.coupling.partition import Layout

    layout = Layout(body=((0.0,) * 3, tuple(L)),
                    zone=((0.0, 0.0, L[2] - zone_depth * d), tuple(L)), d=d,
                    overlap_rows=overlap_rows, h=h_far * d, h_overlap=d)
    model = build_hybrid(layout, material, pk.name, rotation=rotation,
                         conditions=[Fixed("z-min")], extra_bodies=[slider], origin=origin,
                         system_options={"parallel": parallel},
                         solver_options={"rayleigh": (0.0, float(viscosity_over_modulus))})
    vp = math.sqrt((material.K + 4.0 * material.G / 3.0) / material.rho)
    return HybridRig(model, ds, d, 2.0 * 0.5 * math.pi * vp / L[2])



def _selections(system, ds, d):
    """(slider mask, slider top, slider bottom, substrate bottom, nominal area m²)."""
    from mca.selection import select_face

    pos = system.positions
    sl = system.body_of == 1
    foot = pos[sl][:, :2]
    return (sl, select_face(pos, "top", ds, among=sl), select_face(pos, "bottom", ds, among=sl),
            select_face(pos, "bottom", d, among=~sl),
            float(np.prod(foot.max(axis=0) - foot.min(axis=0) + ds)))


class HybridRig(MCARig):
    """Zone and slider of automata, the continuum beneath, bottom face fixed (FEM); the
    substrate's top layer gives the surface period (it has no bottom layer of automata)."""

    def __init__(self, model, ds, d, alpha_preload):
        from mca.selection import select_face

        sl, top, bottom, _, area = _selections(model.system, ds, d)
        super().__init__(model.system, sl, top, bottom, np.zeros(0, np.int64), area)
        self.surface = select_face(model.system.positions, "top", d, among=~sl)
        self.model = model
        self.alpha_preload = float(alpha_preload)

    def stable_dt(self) -> float:
        return self.model.stable_dt()

    def set_dt(self, dt: float) -> None:
        if not 0.0 < dt < self.model.stable_dt():
            raise InputError(f"dt_factor: the step {dt:.4g} s must lie below the coupled "
                             f"model's stable step {self.model.stable_dt():.4g} s")
        self.model.step.dt = float(dt)

    @property
    def dt(self) -> float:
        return self.model.step.dt

    @property
    def step_count(self) -> int:
        return self.model.step.step_count

    def advance(self, n: int) -> None:
        self.model.advance(n, sample=False)

    def set_preload_damping(self, on: bool) -> None:
        self.system.set_damping(0.7 if on else 0.0, compiled=True)
        self.model.solver.set_mass_damping(self.alpha_preload if on else 0.0)

    def stop(self) -> None:
        self.system.stop()
        st = self.model.solver.state()
        st["v"][:] = 0.0
        st["v_old"][:] = 0.0
        self.model.solver.set_state(st)

    def description(self) -> dict:
        m = self.model
        return {"model": "hybrid", "automata": int(m.system.n),
                "tied_automata": int(len(m.weights.tied)), "fem_cells": int(m.solver.n_cells),
                "overlap_nodes": int(len(m.overlap_nodes)), "preload_mass_damping": self.alpha_preload,
                "beta": float(m.solver.beta)}
