"""The two real participants: an automata ``mca.system.System`` and an ``fem`` solver.

Each adapter turns its engine's generic hooks into the verbs of ``protocol.Participant``
over a fixed overlap subset (the tied automata; the nodes of their host cells).

The automata's step is compiled with kick and drift fused, so ``kick`` advances one whole
step and the correction moves the corrected automata by dt·Δv as well
(``System.correct_half_step_velocities``): the same state as correcting before the drift.

Energies are reported at the level t_n of the last completed step's start, as the
continuum solver does: the automata's elastic energy is evaluated before the kick (only on
steps where a sample was requested, ``request_energies``), their translational kinetic
energy afterwards from the mean of the two half-step velocities, ties included
(``System.get_step_start_velocities``).
"""
from __future__ import annotations

import numpy as np

from mca.errors import InputError


class DiscreteSide:
    """Automata participant. ``tied``: (n_t,) automaton indices tied to the continuum."""

    def __init__(self, system, tied):
        self.system = system
        self.tied = np.ascontiguousarray(tied, dtype=np.int64)
        self._all = np.arange(system.n, dtype=np.int64)
        self._v_all = np.zeros((system.n, 3))
        self._want_energy = False
        self._pre = None          # energies at x_n of the sampled step (before its kick)

    def stable_dt(self) -> float:
        return self.system.stable_dt()

    def request_energies(self) -> None:
        """Sample the energies at the level of the next step's start."""
        self._want_energy = True

    def kick(self, dt: float) -> None:
        s = self.system
        if s._dt is None or s.dt != dt:
            s.set_dt(dt)
        if self._want_energy:
            self._pre = s.energies()
            self._want_energy = False
        else:
            self._pre = None
        s.advance(1)

    def overlap_velocity(self, out: np.ndarray) -> np.ndarray:
        return self.system.get_half_step_velocities(self.tied, out)

    def correct_overlap_velocity(self, dv: np.ndarray) -> None:
        self.system.correct_half_step_velocities(self.tied, dv)

    def drift(self, dt: float) -> None:
        """Nothing left to do: the compiled step drifted, the correction moved the tied."""

    def overlap_inverse_mass(self) -> np.ndarray:
        inv = 1.0 / self.system.mass[self.tied]
        out = np.repeat(inv[:, None], 3, axis=1)
        mask = self.system.bc_mask
        if mask.shape[0] == self.system.n:
            held = mask[self.tied, :3] != 0
            if np.any(held.all(axis=1)):
                raise InputError("coupling: a tied automaton must keep at least one free "
                                 "velocity component (prescribed in all three)")
            out[held] = 0.0       # held on both sides: left out of the tie (constraint.py)
        return out

    def energies(self) -> dict:
        """Weighted energies (J) at t_n of the last step; needs ``request_energies`` before it."""
        if self._pre is None:
            raise InputError("energies: request_energies() before the step to be sampled")
        e = dict(self._pre)
        v = self.system.get_step_start_velocities(self._all, self._v_all)
        kin_t = 0.5 * float(np.sum(self.system.mass[:, None] * v * v))
        e["kinetic"] += kin_t - e["kinetic_translational"]
        e["kinetic_translational"] = kin_t
        e["total"] = e["kinetic"] + e["elastic"]
        return e

    def checkpoint(self):
        return self.system.checkpoint()

    def restore(self, state) -> None:
        self.system.restore(state)


class ContinuumSide:
    """Continuum participant (``fem.explicit.ExplicitSolver``). ``nodes``: (n_I,) local node
    indices of the overlap subset, in the tie's column order."""

    def __init__(self, solver, nodes):
        self.solver = solver
        self.nodes = np.ascontiguousarray(nodes, dtype=np.int32)
        self._dv = np.zeros((len(self.nodes), 3))

    def stable_dt(self) -> float:
        return self.solver.stable_dt()

    def request_energies(self) -> None:
        """The solver books its energies every step: nothing to prepare."""

    def kick(self, dt: float) -> None:
        self.solver.kick(dt)

    def overlap_velocity(self, out: np.ndarray) -> np.ndarray:
        return self.solver.get_velocities(self.nodes, out)

    def correct_overlap_velocity(self, dv: np.ndarray) -> None:
        self.solver.correct_velocities(self.nodes, dv)

    def drift(self, dt: float) -> None:
        self.solver.drift(dt)

    def overlap_inverse_mass(self) -> np.ndarray:
        out = np.zeros((len(self.nodes), 3))
        return self.solver.get_inverse_masses(self.nodes, out)

    def energies(self) -> dict:
        """Weighted kinetic + stored elastic energy (J) at t_n of the last step.

        The ties' corrections are booked by the solver as external work; the coupled
        balance needs the plain sum, so ``total`` leaves them out.
        """
        e = self.solver.energies()
        return dict(e, total=e["kinetic"] + e["stored_elastic"])

    def checkpoint(self):
        return self.solver.state()

    def restore(self, state) -> None:
        self.solver.set_state(state)
