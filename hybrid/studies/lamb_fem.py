"""Lamb's problem on the continuum: the same quarter cube, meshed and run by the explicit P1
solver (fem.explicit), for the study's FEM variant (``--model fem``).

Mesh: the structured tetrahedral cube [0, size]³ of fem.studies.bar_mesh with cells of
edge ``h`` (the study's ``--d``); the study frame is the mesh's shifted by −size along z,
so that the source node sits at the origin and the body below z = 0 as in lamb_mca.
Symmetry planes X = 0 and Y = 0: rollers (the normal component held; a P1 mesh needs no
weights, its nodes on a plane carry the half mass the plane cuts). The faces x = size,
y = size and z = −size are absorbing (Lysmer–Kuhlemeyer dashpots) — the "absorbing where
truncated" of the problem; the clean record of the study stays the reflection-free one all
the same, since the dashpots absorb exactly only at normal incidence. Load: the quarter of
the sine-dome force on the source node; probes: the nodes nearest to the MCA probes'
targets (on the same rays: the structured mesh has nodes on both).
"""
from __future__ import annotations

import time

import numpy as np

from mca.errors import InputError


class FemQuarter:
    """The built continuum model: ``solver`` (fem.explicit.ExplicitSolver), ``source`` node,
    ``probes`` (lamb_mca.Probe, positions in the study frame), ``y_plane`` nodes."""

    def __init__(self, solver, source, probes, y_plane, size, h, build_s):
        self.solver, self.source, self.probes, self.y_plane = solver, source, probes, y_plane
        self.size, self.d, self.build_s = size, h, build_s
        self.packing, self.rotation, self.weighted = "p1-tetrahedra", "continuum", False
        self.extra = {}

    @property
    def n(self) -> int:
        return int(self.solver.n_owned_nodes)


def build_fem_quarter(material, size: float, h: float, surface_fractions, depth_fractions) -> FemQuarter:
    """Mesh and solver of the quarter cube (module docstring)."""
    from mpi4py import MPI

    from fem import bcs
    from fem.explicit import ExplicitSolver, Material
    from fem.studies import bar_mesh
    from hybrid.studies.lamb_mca import _probes
    t0 = time.perf_counter()
    if MPI.COMM_WORLD.size > 1:
        raise InputError("--model fem: the Lamb study runs serially (no MPI)")
    if not (h > 0 and size / h >= 8):
        raise InputError(f"--size/--d: the mesh needs at least 8 cells per edge (size/d = {size / h:.3g})")
    msh = bar_mesh(MPI.COMM_SELF, size, size, h)
    tags, ids = bcs.box_facet_tags(msh)
    conditions = [bcs.Roller("x-min", 0), bcs.Roller("y-min", 1),
                  bcs.Absorbing("x-max"), bcs.Absorbing("y-max"), bcs.Absorbing("z-min")]
    fem_material = Material(material.rho, material.K, material.G)
    solver = ExplicitSolver(msh, fem_material, conditions, tags, ids, kinematics="linear")
    frame = solver.X - np.array([0.0, 0.0, size])
    source = int(np.argmin(np.linalg.norm(frame, axis=1)))
    if np.linalg.norm(frame[source]) > 1e-9 * size:
        raise InputError("--d: no mesh node at the source point")
    probes = _probes(frame, size, h, surface_fractions, depth_fractions)
    y_plane = np.flatnonzero(np.abs(frame[:, 1]) <= 1e-9 * size)
    return FemQuarter(solver, source, probes, y_plane, size, h, time.perf_counter() - t0)


def run_fem_pulse(model: FemQuarter, amplitude: float, duration: float, t_end: float,
                  snapshot_time=None, dt_factor: float = 0.5):
    """The counterpart of lamb_mca.run_pulse on the continuum: the same Record."""
    from hybrid.studies.lamb_analytic import sine_dome
    from hybrid.studies.lamb_mca import Record
    if not (0 < dt_factor <= 1):
        raise InputError(f"--dt-factor: must be in (0, 1], got {dt_factor}")
    solver = model.solver
    dt = dt_factor * solver.stable_dt()
    steps = int(np.ceil(t_end / dt))
    idx = np.array([p.index for p in model.probes], np.int64)
    disp = solver.u.x.array.reshape(-1, 3)
    u = np.zeros((steps + 1, len(idx), 3))
    t = np.arange(steps + 1) * dt
    snap = (None, None, None)
    t0 = time.perf_counter()
    for n in range(steps):
        force = -0.25 * float(sine_dome(t[n], amplitude, duration))
        solver.set_nodal_forces([model.source], [[0.0, 0.0, force]])
        solver.advance(dt)
        u[n + 1] = disp[idx]
        if snapshot_time is not None and snap[0] is None and t[n + 1] >= snapshot_time:
            frame = solver.X[model.y_plane] - np.array([0.0, 0.0, model.size])
            snap = (float(t[n + 1]), frame, np.linalg.norm(solver.node_velocities(model.y_plane), axis=1))
    return Record(t=t, u=u, snapshot_time=snap[0], snapshot_xyz=snap[1], snapshot_speed=snap[2],
                  steps=steps, dt=dt, run_s=time.perf_counter() - t0)
