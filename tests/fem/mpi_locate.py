"""Run under mpirun: locate random points and all mesh vertices (many on partition faces);
rank 0 writes how many ranks own each point and the interpolation error of a linear field."""
import json
import sys

import numpy as np
from mpi4py import MPI

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from test_locate import A, _mesh, b  # noqa: E402

from fem.locate import locate_points  # noqa: E402

comm = MPI.COMM_WORLD
msh, cells, X = _mesh(comm, (6, 4, 4))
rng = np.random.default_rng(2)
grid = np.stack(np.meshgrid(*[np.linspace(0, L, k + 1) for L, k in
                              zip((0.5, 0.3, 0.2), (6, 4, 4))], indexing="ij"), -1).reshape(-1, 3)
pts = np.concatenate([rng.random((300, 3)) * [0.5, 0.3, 0.2], grid])
loc = locate_points(msh, cells, X, pts)
local = loc.operator() @ (X @ A.T + b)               # zero rows where not owned
total = comm.allreduce(local, op=MPI.SUM)
owners = comm.allreduce(loc.owned.astype(int), op=MPI.SUM)
exact = pts @ A.T + b
res = dict(ranks=comm.size, owners_per_point_min=int(owners.min()),
           owners_per_point_max=int(owners.max()),
           points_on_each_rank_min=comm.allreduce(int(loc.owned.sum()), op=MPI.MIN),
           max_error=float(np.abs(total - exact).max() / np.abs(exact).max()))
if comm.rank == 0:
    with open(sys.argv[1], "w") as fh:
        json.dump(res, fh)
