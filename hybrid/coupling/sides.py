"""The two real participants: an automata ``mca.system.System`` and an ``fem`` solver.

Each adapter turns its engine's generic hooks into the verbs of ``protocol.Participant``
over a fixed overlap subset (the tied automata; the nodes of their host cells).

The automata's step is compiled with kick and drift fused, so ``kick`` advances one whole
step and the correction moves the corrected automata by dt·Δv as well
(``System.correct_half_step_velocities``, through ``mca.participant.SubsetParticipant``):
the same state as correcting before the drift.

Energies are reported at the level t_n of the last completed step's start, as the
continuum solver does, on steps where a sample was requested (``request_energies``): the
elastic energy at x_n and the kinetic energy in the form leapfrog conserves exactly for a
linear system, ½ v_{n−½}·M v_{n+½} (likewise for spins), on both sides. The plain form
½ M |v_n|² with v_n the mean of the half steps fluctuates by O((ω Δt)²) of the energy in
the fastest modes (measured up to 0.9 % on the test block, whose impulse excites modes
near the mesh cut-off); the product form is the quantity whose sum over both sides the
coupled scheme conserves (to round-off for the linear 1-D prototype).

Rotations in the overlap: the tied automata's spins are free, with the α-weighted inertia
of ``System.set_weights``; only their velocities are tied. The continuum has no rotational
degrees of freedom, and the simple-shear test (``hybrid lab simple-shear --model hybrid``,
hybrid/coupling/shear.py: the patch-test block sheared γ = 1e-4 on its outer continuum
faces, slope σ_xy/(du_x/dy) of the free automata) shows this is enough for slope G with
explicit rotation — the free spins settle to the material rotation under the tied
translations — measured against G:

    overlap spins                                  SC           FCC
    free (this choice)                         +7.6e-4      +5.0e-5
      (relaxed 10⁴ steps)                      +8.1e-4      +6.1e-5
      (zone 10³ d, margin 6 rows)              +5.7e-4      −3.0e-5
    set every step to the host cell's ½ curl v −1.6e-4      −6.4e-4
    held at zero (no rotation in the overlap)  +7.1e-2      +6.4e-2

(HCP free +9.7e-4; without rotation, free spins, against 2G: SC −7.2e-3, FCC −3.0e-3.) Tying the spins to ½ curl v passes as
well but is not kept: the continuum has no rotational degree of freedom to take the
reaction, so the spin corrections do work that nothing balances — the weighted total
energy of the test block under a velocity bump drifts by up to 1.1e-2 over 1000 steps
(8.4e-11 with free spins), beyond the coupling's 0.5 % energy goal, for no gain in the
slope. Holding the overlap's spins (as a rotation-free continuum would) is what the test
is there to catch: 7 % stiff.
"""
from __future__ import annotations

import numpy as np

from mca.errors import InputError
from mca.participant import SubsetParticipant


class DiscreteSide(SubsetParticipant):
    """Automata participant (``mca.participant.SubsetParticipant`` over the tied automata)
    whose energies are sampled at t_n in the product form (module docstring)."""

    def __init__(self, system, tied):
        super().__init__(system, tied)
        self.tied = self.indices
        self._want_energy = False
        self._pre = None          # energies at x_n of the sampled step (before its kick)
        self._v_prev = np.zeros((system.n, 3))   # v^{n−1/2}, ω^{n−1/2} of the sampled step
        self._w_prev = np.zeros((system.n, 3))
        self._v_next = np.zeros((system.n, 3))   # its v^{n+1/2}, ω^{n+1/2} once a later step
        self._w_next = np.zeros((system.n, 3))   # has started (_captured), else the current
        self._capture = self._captured = False

    def request_energies(self) -> None:
        """Sample the energies at the level of the next step's start."""
        self._want_energy = True

    def drop_energies(self) -> None:
        """Forget the last sample (a run without one follows)."""
        self._pre = None
        self._capture = self._captured = False

    def kick(self, dt: float) -> float:
        s = self.system
        if self._capture:             # the sampled step's end: its corrected half step
            self._v_next[:] = s.half_step_velocities
            self._w_next[:] = s.angular_velocities
            self._capture, self._captured = False, True
        if self._want_energy:
            self._pre = s.energies()
            self._v_prev[:] = s.half_step_velocities
            self._w_prev[:] = s.angular_velocities
            self._want_energy = False
            self._capture, self._captured = True, False
        return super().kick(dt)

    def overlap_inverse_mass(self) -> np.ndarray:
        inv = super().overlap_inverse_mass()
        if np.any(np.all(inv == 0.0, axis=1)):
            raise InputError("coupling: a tied automaton must keep at least one free velocity "
                             "component (prescribed in all three)")
        return inv              # 0 on a prescribed component: left out of the tie

    def energies(self) -> dict:
        """Weighted energies (J) at t_n of the last step; needs ``request_energies`` before it."""
        if self._pre is None:
            raise InputError("energies: request_energies() before the step to be sampled")
        s = self.system
        e = dict(self._pre)
        v_next = self._v_next if self._captured else s.half_step_velocities
        w_next = self._w_next if self._captured else s.angular_velocities
        e["kinetic_translational"] = 0.5 * float(np.sum(s.mass[:, None] * self._v_prev
                                                        * v_next))
        if e["kinetic_rotational"]:
            e["kinetic_rotational"] = 0.5 * float(np.sum(s.inertia[:, None] * self._w_prev
                                                         * w_next))
        e["kinetic"] = e["kinetic_translational"] + e["kinetic_rotational"]
        e["total"] = e["kinetic"] + e["elastic"]
        return e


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

    @property
    def phase(self) -> int:
        """Steps since the continuum's last coarse level (0 without subcycling)."""
        sub = self.solver._sub
        return 0 if sub is None else sub.phase

    @property
    def substeps(self) -> int:
        sub = self.solver._sub
        return 1 if sub is None else sub.k

    def energies(self) -> dict:
        """Weighted kinetic (product form, see the module) + stored elastic energy (J) at
        t_n of the last step; ``kinetic_mean_velocity`` is the solver's own kinetic energy.
        Subcycled (fem/subcycle.py): at the last coarse level, the kinetic energy the
        solver booked there (the same product form over each dof's own kick).

        The ties' corrections are booked by the solver as external work; the coupled
        balance needs the plain sum, so ``total`` leaves them out.
        """
        f = self.solver
        e = f.energies()
        if f._sub is not None:
            return dict(e, kinetic_mean_velocity=e["kinetic"],
                        total=e["kinetic"] + e["stored_elastic"])
        state = f.state()
        owned = 3 * f.n_owned_nodes
        kin = 0.5 * float(np.sum((f.m * state["v_old"] * state["v"])[:owned]))
        if f.comm.size > 1:
            kin = f.comm.allreduce(kin)
        return dict(e, kinetic_mean_velocity=e["kinetic"], kinetic=kin,
                    total=kin + e["stored_elastic"])

    def checkpoint(self):
        return self.solver.state()

    def restore(self, state) -> None:
        self.solver.set_state(state)
