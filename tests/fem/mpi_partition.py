"""Partition-sensitive conditions under MPI (run as a script under mpirun).

``python mpi_partition.py out.json [roller_component]`` on a 1 x 0.1 x 0.1 m steel bar
partitioned along its length (so one rank holds no node of x-min):

* ``Roller("x-min")`` without a component: the normal axis must be decided collectively
  (a rank without nodes on the face used to raise alone while the other waited in a
  collective: a deadlock). ``roller_component`` 0 gives the component explicitly (to run
  the force check on code without the collective decision).
* nodal forces given by every rank on every node it holds of y-max (owned and ghost, as a
  coupling partner that sees all its nodes does): f_z = 1 N by ``set_nodal_forces`` plus
  0.5 N by ``add_nodal_forces`` per node (``ghosts="ignore"``: each node counted once);
  and 1 N per owned cell spread as 0.25 N over its four nodes (``ghosts="sum"``: ghost
  entries added to their owners). z-momentum is then exactly
  ``(1.5 N * n_nodes(y-max) + 1 N * n_cells) * t`` (internal forces sum to zero, the
  roller holds x only).

Writes per rank: nodes of x-min held, the roller component used, ghost nodes of y-max, the
global z-momentum and its expected value after ``STEPS`` steps, or the error.
"""
import json
import sys

import numpy as np
from mpi4py import MPI

STEPS = 10


def main(out_path, component=None):
    from fem import bcs
    from fem.explicit import STEEL, ExplicitSolver
    from fem.studies import bar_mesh

    comm = MPI.COMM_WORLD
    msh = bar_mesh(comm, 1.0, 0.1, 0.05)
    ft, ids = bcs.box_facet_tags(msh)
    row = {"rank": comm.rank}
    try:
        s = ExplicitSolver(msh, STEEL, [bcs.Roller("x-min", component),
                                        bcs.Traction("y-max", (0.0, 0.0, 0.0))],
                           ft, ids, kinematics="linear")
    except Exception as exc:          # reported, not raised: the test reads every rank's row
        row["outcome"] = f"{type(exc).__name__}: {exc}"
        _write(comm, out_path, row)
        return
    row["x_min_nodes"] = int(len(s.nodes_on("x-min")))
    row["roller_components"] = sorted({int(d) % 3 for d in s.boundary.zero_dofs})
    face = s.nodes_on("y-max")
    row["y_max_ghosts"] = int(np.count_nonzero(face >= s.n_owned_nodes))
    n_face = comm.allreduce(int(np.count_nonzero(face < s.n_owned_nodes)), op=MPI.SUM)
    s.set_nodal_forces(face, np.tile([0.0, 0.0, 1.0], (len(face), 1)))
    s.add_nodal_forces(face, np.tile([0.0, 0.0, 0.5], (len(face), 1)))
    s.add_nodal_forces(s.cells.ravel(), np.tile([0.0, 0.0, 0.25], (s.cells.size, 1)),
                       ghosts="sum")
    n_cells = comm.allreduce(s.n_cells, op=MPI.SUM)
    dt = 0.5 * s.stable_dt()
    s.advance(dt, STEPS)
    n = 3 * s.n_owned_nodes
    # v at t - dt/2 after STEPS steps has received STEPS kicks of dt: p = F STEPS dt
    p_z = comm.allreduce(float(np.dot(s.m[:n][2::3], s.v.x.array[:n][2::3])), op=MPI.SUM)
    row.update(outcome="ok", momentum_z=p_z, expected_z=(1.5 * n_face + n_cells) * STEPS * dt,
               face_nodes=n_face)
    _write(comm, out_path, row)


def _write(comm, out_path, row):
    rows = comm.gather(row, root=0)
    if comm.rank == 0:
        with open(out_path, "w") as fh:
            json.dump(rows, fh)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else None)
