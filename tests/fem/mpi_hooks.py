"""Run under mpirun: the coupling hooks across ranks (weighted mass total, impulses and
corrections on nodes shared by both ranks, per-step forces); rank 0 writes a JSON file."""
import json
import sys

import numpy as np
from dolfinx import mesh
from mpi4py import MPI

from fem.explicit import STEEL, ExplicitSolver

comm = MPI.COMM_WORLD
L = 0.1
msh = mesh.create_box(comm, [np.zeros(3), np.array([L, 0.06, 0.05])], [6, 3, 3])
s = ExplicitSolver(msh, STEEL, kinematics="hypoelastic", weight=lambda x: 0.2 + 0.6 * x[0] / L)
no = s.n_owned_nodes


def total(a):
    return comm.allreduce(a, op=MPI.SUM)


def momentum():
    return total((s.m[: 3 * no] * s.v.x.array[: 3 * no]).reshape(-1, 3).sum(axis=0))


def ghosts_consistent():
    a = s.v.x.array.copy()
    s.v.x.scatter_forward()
    return bool(np.array_equal(a, s.v.x.array))


res = dict(ranks=comm.size, mass=float(total(s.m[: 3 * no: 3].sum())),
           mass_exact=STEEL.rho * L * 0.06 * 0.05 * 0.5)
sq = ExplicitSolver(msh, STEEL, kinematics="linear", weight_quadrature=3,
                    weight=lambda x: 0.1 + 0.8 * (x[0] / L) ** 2 * (0.5 + 0.5 * x[1] / 0.06))
res["mass_quadrature"] = float(total(sq.m[: 3 * sq.n_owned_nodes: 3].sum()))
res["mass_quadrature_exact"] = STEEL.rho * L * 0.06 * 0.05 * (0.1 + 0.8 / 3.0 * 0.75)
probe = sq.u.copy()                             # ghosts of the masses = owners' values
probe.x.array[:] = sq.m
probe.x.scatter_forward()
res["ghost_mass_consistent"] = bool(np.array_equal(probe.x.array, sq.m))
dt = 0.8 * s.stable_dt()
plane = np.flatnonzero(np.abs(s.X[:, 0] - 0.5 * L) < 1e-9).astype(np.int32)   # local, shared
res["plane_local_min"] = comm.allreduce(len(plane), op=MPI.MIN)
res["plane_ghosts"] = total(int((plane >= no).sum()))
J = np.tile([1e-3, -2e-3, 5e-4], (len(plane), 1))
s.kick(dt)
s.apply_impulses(plane, J)                      # every local copy contributes
s.drift()
res["impulse_momentum_error"] = float(np.abs(momentum() - total(J.sum(axis=0))).max()
                                      / np.abs(total(J.sum(axis=0))).max())
res["ghosts_after_impulse"] = ghosts_consistent()
p0 = momentum()
dv = np.tile([0.0, 0.0, 0.1], (len(plane), 1))
s.kick(dt)
s.correct_velocities(plane, dv)                 # owned entries only count
s.drift()
owned_plane = plane[plane < no]
expect = total((s.m[3 * owned_plane + 2]).sum()) * 0.1
res["correction_momentum_error"] = float(abs(momentum()[2] - p0[2] - expect) / expect)
res["ghosts_after_correction"] = ghosts_consistent()
p0 = momentum()
buf = s.step_forces()
buf[plane] += [0.0, 1e3, 0.0]                   # summed into owners
s.advance(dt, 1)
expect = total(len(plane)) * 1e3 * 0.5 * (dt + dt)
res["step_force_momentum_error"] = float(abs(momentum()[1] - p0[1] - expect) / expect)
s.advance(dt, 20)
res["ghosts_after_steps"] = ghosts_consistent()
e = s.energies()
res["balance"] = e["balance"] / e["external_work"]
if comm.rank == 0:
    with open(sys.argv[1], "w") as fh:
        json.dump(res, fh)
