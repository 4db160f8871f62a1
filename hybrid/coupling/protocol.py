"""The verbs a participant (the discrete region, the continuum) offers the coupled loop.

A participant owns its state and its compiled step; the loop only splits each step at the
half-step velocity so the constraint can correct it between kick and drift. The overlap
subset (the automata, or the continuum nodes, that the constraints touch) is fixed when the
participant is made; every array the loop exchanges is over that subset, in its order.
A mock participant (e.g. a lumped-mass linear network) satisfies the same protocol, so the
constraint solve is tested without either real model.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np


class Participant(Protocol):
    """One side of the coupling.

    Shapes: ``n_o`` = size of the participant's overlap subset; vectors are ``(n_o, 3)``.
    """

    def stable_dt(self) -> float:
        """Largest stable step of this side alone, with its weighted masses and forces (s)."""

    def kick(self, dt: float) -> float | None:
        """Evaluate forces at the current positions (time t_n) and kick the velocities to the
        trial half step v*_{n+1/2} = v_{n-1/2} + (dt_old + dt)/2 · f/m̃ (no drift yet).
        May return the step it took instead of ``dt`` (a discrete side's contact limit):
        the coupled step then gives that step to the partner (None: ``dt``)."""

    def overlap_velocity(self, out: np.ndarray) -> np.ndarray:
        """Write the half-step velocities of the overlap subset into ``out`` (n_o, 3) (m/s)."""

    def correct_overlap_velocity(self, dv: np.ndarray) -> None:
        """Add ``dv`` (n_o, 3) (m/s) to the overlap subset's half-step velocities."""

    def drift(self, dt: float) -> None:
        """Move the positions with the (corrected) half-step velocities: x_{n+1} = x_n + dt v."""

    def overlap_inverse_mass(self) -> np.ndarray:
        """(n_o, 3) inverse weighted mass per overlap dof (1/kg); 0 where a dof is prescribed."""

    def request_energies(self) -> None:
        """Prepare to report the energies at the start t_n of the next step."""

    def energies(self) -> dict:
        """Weighted energies (J) at the start t_n of the last step (sampled after
        ``request_energies``); key ``total`` at least."""

    def checkpoint(self):
        """An object that ``restore`` accepts and that brings the state back bit-identically."""

    def restore(self, state) -> None:
        """Return to a checkpointed state."""
