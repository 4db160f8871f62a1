"""XDMF time series of the explicit solver: u, v (P1 vector) and stress (DG0 tensor).

Central differences hold u and the stress at integer levels t^n and the velocity at half
levels: each field is stamped with its own time, u and stress with ``t``, the velocity with
``t - dt/2`` (the time it belongs to; 0 for the initial state). Each field is its own
temporal collection in the file, so the stamps need not coincide.
"""
from __future__ import annotations


class XDMFSeries:
    """One XDMF/HDF5 file, mesh written once, fields every ``every`` steps (ParaView).

    Args:
        solver: ExplicitSolver. path: ``.xdmf`` file name. every: steps between writes.
        stress: also write the cell stress (Pa) as a DG0 3x3 tensor field.
    """

    def __init__(self, solver, path, every: int = 10, stress: bool = True):
        from dolfinx import fem, io

        self.every = max(1, int(every))
        self.file = io.XDMFFile(solver.comm, str(path), "w")
        self.file.write_mesh(solver.msh)
        self.sigma = None
        if stress:
            T = fem.TensorFunctionSpace(solver.msh, ("DG", 0))
            self.sigma = fem.Function(T, name="stress")
            self._dg_dofs = T.dofmap.list.array[: solver.n_cells]  # owned cell -> DG0 block
        self.n_written = 0

    def write(self, solver) -> None:
        """Write u and stress at the solver's time t and v at t - dt/2 (see module)."""
        t = solver.t
        self.file.write_function(solver.u, t)
        self.file.write_function(solver.v, velocity_time(solver))
        if self.sigma is not None:
            s = self.sigma.x.array.reshape(-1, 9)
            s[self._dg_dofs] = solver.stress().reshape(-1, 9)
            self.sigma.x.scatter_forward()
            self.file.write_function(self.sigma, t)
        self.n_written += 1

    def close(self) -> None:
        """Close the file."""
        self.file.close()


def velocity_time(solver) -> float:
    """The time (s) the solver's velocity belongs to: ``t - dt/2`` with the last step dt
    (``t`` before the first step)."""
    return solver.t - 0.5 * solver._dt_last
