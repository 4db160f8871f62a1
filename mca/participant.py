"""An MCA system as one side of a coupled loop that corrects a fixed subset every step.

The loop's verbs (kick → read the trial half-step velocities of the subset → correct them →
drift) map onto the system's fused step: ``kick`` runs one full step (force, kick, drift),
and a correction Δv after the drift also moves the corrected automata by dt·Δv
(System.correct_half_step_velocities) — the state is the one of a correction before the
drift, so ``drift`` has nothing left to do. Nothing here knows what the partner is.
"""
from __future__ import annotations

import numpy as np

from .errors import InputError, NumericalError


class SubsetParticipant:
    """Drive ``system`` step by step with velocity corrections on ``indices``.

    Args:
        system: an mca.system.System (weights, loads and prescriptions set before the run).
        indices: (n_o,) automata of the subset (the coupling's overlap), in the order of
            every (n_o, 3) array exchanged.
    """

    def __init__(self, system, indices):
        self.system = system
        self.indices = np.ascontiguousarray(indices, dtype=np.int64)
        if self.indices.ndim != 1 or (self.indices.size and (self.indices.min() < 0
                                                             or self.indices.max() >= system.n)):
            raise InputError(f"indices: expected automata numbers in [0, {system.n}), "
                             f"got shape {self.indices.shape}")

    def stable_dt(self) -> float:
        """The system's stable step with its weighted masses and forces (s)."""
        return self.system.stable_dt()

    def kick(self, dt: float) -> float:
        """One step of ``dt`` (s): forces at x_n, kick over (dt_old + dt)/2, drift. Returns
        the step the automata took: ``dt``, or the step their contact limit chose inside the
        call (the kinematic step of a fast body, or a skin-overrun redo: the system's own
        rule, mca.system.System._kinematic_update), which the partner then takes too
        (CoupledStep.step). The step is raised back, never above the one first asked for,
        when the limit allows it."""
        s = self.system
        if s._dt != dt:
            s.set_dt(dt)
        s.advance(1)
        return s._dt

    def step_change_error(self, dt: float) -> NumericalError:
        """The error for a partner that cannot follow the step change the last ``kick`` made
        (from ``dt``): the step, the speed and the cause, from the system's step log."""
        s = self.system
        step, old, new, speed, reason = s.dt_log[-1] if s.dt_log else (s.step_count, dt, s._dt, 0.0, "?")
        return NumericalError(
            f"coupled step at step {step} (t = {s.t:.6g} s): the automata's contact limit "
            f"({reason}, an automaton at {speed:.4g} m/s) changed their step from {dt:.4g} "
            f"to {new:.4g} s, which a coupled step with multiple time steps cannot follow; "
            "likely cause: a body faster than the coupled step allows — lower the step "
            "(scene.dt_factor) below the kinematic limit, or slow the body")

    def overlap_velocity(self, out: np.ndarray) -> np.ndarray:
        """The subset's trial half-step velocities v* (m/s) into ``out`` (n_o, 3)."""
        return self.system.get_half_step_velocities(self.indices, out)

    def correct_overlap_velocity(self, dv: np.ndarray) -> None:
        """Add ``dv`` (n_o, 3) (m/s) to the subset's half-step velocities (before the drift,
        in effect: the positions follow)."""
        self.system.correct_half_step_velocities(self.indices, dv)

    def drift(self, dt: float) -> None:
        """Nothing left: the drift ran in :meth:`kick` and the corrections moved with it."""

    def overlap_inverse_mass(self) -> np.ndarray:
        """(n_o, 3) inverse weighted masses 1/m̃ (1/kg); 0 on prescribed components."""
        inv = np.repeat((1.0 / self.system.mass[self.indices])[:, None], 3, axis=1)
        if self.system.bc_mask.shape[0] == self.system.n:
            inv *= 1.0 - self.system.bc_mask[self.indices, :3]
        return inv

    def energies(self) -> dict:
        """The system's (weighted) energies at the current state (J)."""
        return self.system.energies()

    def checkpoint(self) -> dict:
        return self.system.checkpoint()

    def restore(self, state) -> None:
        self.system.restore(state)
