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

    def write(self, solver, time: float | None = None) -> None:
        """Write u and stress at the solver's time t and v at t - dt/2 (see module); with
        ``time`` (s), every field stamped with it instead (a caller's clock)."""
        t = solver.t if time is None else float(time)
        self.file.write_function(solver.u, t)
        self.file.write_function(solver.v, velocity_time(solver) if time is None else t)
        if self.sigma is not None:
            s = self.sigma.x.array.reshape(-1, 9)
            s[self._dg_dofs] = solver.stress().reshape(-1, 9)
            self.sigma.x.scatter_forward()
            self.file.write_function(self.sigma, t)
        self.n_written += 1

    def close(self) -> None:
        """Close the file."""
        self.file.close()


def write_fields(solver, path, time: float, stress: bool = True) -> None:
    """One XDMF file ``path`` (+ its ``.h5``) holding the mesh and the solver's u, v (and
    the cell stress) now, every field stamped ``time`` (s): a snapshot of its own, for a
    caller that keeps one file per snapshot (one time stamp per file: ParaView's file
    series). The velocity is the solver's current (half-step) one. Collective under MPI."""
    series = XDMFSeries(solver, path, stress=stress)
    try:
        series.write(solver, time=time)
    finally:
        series.close()


def velocity_time(solver) -> float:
    """The time (s) the solver's velocity belongs to: ``t - dt/2`` with the last step dt
    (``t`` before the first step)."""
    return solver.t - 0.5 * solver._dt_last
