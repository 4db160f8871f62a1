"""Explicit traces for the serial-vs-MPI comparison (run as a script under mpirun).

``python mpi_trace.py out.json [h]`` writes (bar 0.4 x 0.1 x 0.1 m, cell size h, default 0.05), for the linear path and the hypoelastic path with
the numba kernels and with the dolfinx reference path, the far-end mean x-velocity after
every step, the final energies and the wall reaction: global quantities, independent of
the partition up to summation order.
"""
import json
import sys

import numpy as np
from mpi4py import MPI


def traces(comm, steps=60, h=0.05):
    from fem import bcs
    from fem.explicit import STEEL, ExplicitSolver, Material
    from fem.studies import bar_conditions, bar_mesh

    ZRO2 = Material.from_constants(5600.0, K=70e9, G=30e9)
    msh = bar_mesh(comm, 0.4, 0.1, h)
    ft, ids = bcs.box_facet_tags(msh)
    conds = bar_conditions("absorbing", 10e-6, traction=1e8) + [bcs.Fixed("y-min")]
    out = {}
    for name, kw in (("linear", dict(kinematics="linear")),
                     ("numba", dict(kinematics="hypoelastic", initial_stress=np.eye(3) * 1e7)),
                     ("dolfinx", dict(kinematics="hypoelastic", initial_stress=np.eye(3) * 1e7,
                                      backend="dolfinx")),
                     # steel | ZrO2 at x = 0.2 m: per-cell moduli, masses and (at the
                     # absorbing end, in the ZrO2) dashpots, ghost cells included
                     ("materials", dict(kinematics="linear",
                                        material_of=lambda c: (c[:, 0] > 0.2).astype(np.int64)))):
        mat = [STEEL, ZRO2] if name == "materials" else STEEL
        s = ExplicitSolver(msh, mat, conds, ft, ids, rayleigh=(1e3, 1e-8), **kw)
        # rounded so that the SLEPc tolerance (lambda_max to ~1e-7, partition dependent)
        # does not enter the comparison of the traces
        dt = float(f"{0.8 * s.stable_dt():.6g}")
        far = s.locate_nodes(lambda x: np.isclose(x[0], 0.4))
        far = far[far < s.n_owned_nodes]
        n_far = comm.allreduce(len(far), op=MPI.SUM)
        vel = []
        for _ in range(steps):
            s.advance(dt)
            vel.append(comm.allreduce(float(s.node_velocities(far)[:, 0].sum()), op=MPI.SUM) / n_far)
        e = s.energies()
        out[name] = dict(velocity=vel, energies={k: e[k] for k in (
            "kinetic", "stored_elastic", "internal_work", "external_work", "dissipated")},
            reaction=s.reaction("y-min").tolist(), dt=dt,
            cells=comm.allreduce(s.n_cells, op=MPI.SUM))
    return out


if __name__ == "__main__":
    result = traces(MPI.COMM_WORLD, h=float(sys.argv[2]) if len(sys.argv) > 2 else 0.05)
    if MPI.COMM_WORLD.rank == 0:
        with open(sys.argv[1], "w") as fh:
            json.dump(result, fh)
