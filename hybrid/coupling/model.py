"""Coupled leapfrog steps of a discrete participant and a continuum participant.

Both sides take the same step Δt (the smaller of the two stable steps, times a factor):
per step, kick both sides (forces at x_n → trial half-step velocities), solve the ties,
correct both overlap subsets, drift both sides. With exact multipliers the ties hold to
round-off after every step, so nothing moves at rest and a uniform strain of the whole
stays uniform when each side's weighted forces are patch-exact.

With a damping layer (``self.damping``, hybrid.coupling.damping) the step is kick, tie,
damping, tie, drift: the damping's reaction reaches tied automata (its filter spans them),
and it sees them at their tied velocities; the second solve ties them again. (Damping
before a single tie solve instead gave the same wave figures to ~5 % of each, but its
booked dissipation went negative, −6e-6 of the energy, in the patch test's transient: the
tie then moved the velocities the damping force had been computed from.)

Multiple time steps (``build_hybrid(substeps=k)``, ``self.substeps``). The coupled step δ
is set by the automata and by the continuum's overlap, whose elements are about the
automaton size; what a graded continuum can step longer is its far part. So the k substeps
are taken by the automata, the ties and the continuum's fine nodes (the overlap nodes and
every node of a cell too small for k δ), while the far continuum's nodes step k δ: the
continuum solver's nodal subcycling (fem/subcycle.py: the Belytschko-Yen-Mullen partition
on leapfrog, coarse nodes kicked every k-th step with their forces at that level, drifting
every step with their half-step velocity, so that the fine nodes see them at the coarse
trajectory's linear interpolation). The ties stay exact at every step on fine nodes only,
so the coupling itself is unchanged; the scheme's one approximation sits in the continuum,
away from the interface, where both sides of the split are the same P1 model (no ghost
forces: at rest and under uniform strain the subcycled run is the single-step one).
Energies are sampled at the continuum's coarse levels (``advance`` requests them at the
last step starting on one). Measured (tests/hybrid/test_coupling_mts.py; block of 38 d,
elements 2 d → 6 d, bump of 10 d): largest deviation of the weighted total 2.2e-3 (k = 2,
1000 coarse steps), 2.1e-3 (k = 4, 1000) and 2.2e-3 (k = 4, 10⁴ coarse steps = 4·10⁴
automata steps, no drift: 6.2e-4 at the end); k = 10 on a block graded to 30 d grows (+6 %
over 10⁴ coarse steps) and is not offered as safe. The nodes are made coarse only where
their Gershgorin rows allow k δ with a margin of √2 (subcycle.SAFETY): near their own
limit (ω Δt → 2) they lose 3.6x more energy.

Two splits at the interface itself were measured on the 1-D prototype
(tests/hybrid/coupling_mocks.py, h = 4d, k = 4) and are not used: the impulse split
(r-RESPA; continuum force slow, automata and ties fast) leaves a patch-test velocity jitter
of 0.44 c·ε and energy errors of 3-21 % (λ = 10h-4h), because the ghost forces of the two
weighted sides cancel only on average over a coarse step; slaving the tied automata to the
continuum at the coarse step (free automata substepped) is unstable (the tied automata's
reactions, sampled only at coarse times, alias the free automata's fast motion). Lagging a
coarse node's force to the mean of the fine samples (momentum-exact) is unstable too.
"""
from __future__ import annotations

import time

import numpy as np

from hybrid.coupling.constraint import VelocityTie
from mca.errors import InputError, NumericalError


class CoupledStep:
    """Drives ``discrete`` and ``continuum`` (``protocol.Participant``) through ``tie``.

    Args:
        discrete, continuum: participants whose overlap subsets are the tie's rows and
            columns, in order.
        tie: ``VelocityTie`` over those subsets.
        dt_factor: step as a fraction of the smaller stable step (< 1).

    Attributes: ``t`` (s), ``step_count``, ``dt`` (s), ``max_residual`` (largest relative tie residual seen by the checks),
    ``wall`` (s per phase: discrete, continuum, coupling).
    """

    def __init__(self, discrete, continuum, tie: VelocityTie, dt_factor: float = 0.9):
        if not 0.0 < dt_factor < 1.0:
            raise InputError(f"dt_factor: must be in (0, 1), got {dt_factor!r}")
        self.discrete, self.continuum, self.tie = discrete, continuum, tie
        n_a, n_I = tie.N.shape
        self._va = np.zeros((n_a, 3))
        self._vI = np.zeros((n_I, 3))
        self.dt_factor = float(dt_factor)
        self.dt = dt_factor * self.stable_dt()
        self.t, self.step_count = 0.0, 0
        self.max_residual = 0.0
        self.wall = {"discrete": 0.0, "continuum": 0.0, "coupling": 0.0}
        self.damping = None      # a hybrid.coupling.damping layer (build_hybrid's damping_rows)
        self.substeps = 1        # the continuum's coarse step over dt (build_hybrid's substeps)
        self.dt_log = []         # (step, old dt, new dt): the steps followed from the automata

    def stable_dt(self) -> float:
        """The smaller of the two sides' stable steps (s)."""
        return min(self.discrete.stable_dt(), self.continuum.stable_dt())

    def step(self) -> None:
        """One coupled step of ``self.dt``."""
        dt, clock, w = self.dt, time.perf_counter, self.wall
        damping = self.damping
        if damping is not None:
            damping.before_kick()
        t0 = clock()
        taken = self.discrete.kick(dt)
        t1 = clock()
        if taken is not None and taken != dt:
            dt = self._follow(dt, taken)
        self.continuum.kick(dt)
        t2 = clock()
        if damping is not None:       # tie, damp (the tied automata at their tied velocity), tie
            self._tie()
            damping.apply(dt)
        self._tie()
        if damping is not None:
            damping.after_tie()
        t3 = clock()
        self.discrete.drift(dt)
        t4 = clock()
        self.continuum.drift(dt)
        t5 = clock()
        w["discrete"] += (t1 - t0) + (t4 - t3)
        w["continuum"] += (t2 - t1) + (t5 - t4)
        w["coupling"] += t3 - t2
        self.t += dt
        self.step_count += 1

    def _follow(self, dt: float, taken: float) -> float:
        """The discrete side took ``taken`` instead of ``dt`` (its contact limit: a fast
        body's kinematic step, lowered and later raised back): the continuum takes the same
        step (a shorter explicit step is stable; its kick spans (dt_old + dt)/2 as the
        automata's does), so both stay at one time. Logged in ``dt_log`` as (step, old,
        new). With multiple time steps the continuum's coarse cycle is built on one fine
        step: refused there."""
        if self.substeps > 1:
            raise self.discrete.step_change_error(dt)
        self.dt_log.append((self.step_count, float(dt), float(taken)))
        self.dt = float(taken)
        return self.dt

    def _tie(self) -> None:
        va = self.discrete.overlap_velocity(self._va)
        vI = self.continuum.overlap_velocity(self._vI)
        dva, dvI = self.tie.solve(va, vI)
        self.discrete.correct_overlap_velocity(dva)
        self.continuum.correct_overlap_velocity(dvI)

    def advance(self, n_steps: int, check_every: int = 100, sample: bool = True) -> None:
        """``n_steps`` coupled steps; the ties' residual is checked every ``check_every``;
        ``sample``: the last step samples the energies (``energies()`` then reports them)."""
        n_steps = int(n_steps)
        self._check_tie_masses()
        at = n_steps - 1           # the step whose start the energies are sampled at
        if self.substeps > 1:      # ... the last one starting on a coarse level
            phase = self.continuum.phase
            at = max((k for k in range(n_steps) if (phase + k) % self.substeps == 0),
                     default=-1)
        drop = getattr(self.discrete, "drop_energies", None)
        if not sample and n_steps and drop is not None:
            drop()
        for k in range(n_steps):
            if sample and k == at:
                self.request_energies()
            self.step()
            if (k + 1) % check_every == 0 or k + 1 == n_steps:
                self._check()

    def _check_tie_masses(self) -> None:
        """The ties were factorised with the sides' inverse masses at build: a velocity
        prescribed (or released) on a tied automaton or node since then would leave the
        constraint solve on stale masses (the prescription overwrites the correction, the
        continuum keeps its share: a silent clamp). Refused, naming the first such row."""
        for name, side, built in (("automaton", self.discrete, self.tie.inv_a),
                                  ("continuum node", self.continuum, self.tie.inv_I)):
            now = side.overlap_inverse_mass()
            if not np.array_equal(now == 0.0, built == 0.0):
                k = int(np.flatnonzero(np.any((now == 0.0) != (built == 0.0), axis=1))[0])
                raise InputError(f"coupling: tied {name} #{k} of the overlap was prescribed or "
                                 "released after the ties were built; prescribe velocities in "
                                 "the overlap before building the coupled model, or hold the "
                                 "continuum through its own face conditions")

    def request_energies(self) -> None:
        """Make the next step sample both sides' energies at its start t_n."""
        self.discrete.request_energies()
        self.continuum.request_energies()

    def _check(self) -> None:
        va = self.discrete.overlap_velocity(self._va)
        vI = self.continuum.overlap_velocity(self._vI)
        g = self.tie.residual(va, vI)
        if not np.all(np.isfinite(g)):
            bad = int(np.argmax(~np.isfinite(g).all(axis=1)))
            raise NumericalError(f"coupling: non-finite velocity at tied automaton #{bad} at "
                                 f"step {self.step_count} (t = {self.t:.6g} s); likely cause: "
                                 "a step above the stable limit of one side")
        scale = max(float(np.max(np.abs(va))) if va.size else 0.0, 1e-300)
        self.max_residual = max(self.max_residual, float(np.max(np.abs(g))) / scale if g.size else 0.0)

    def energies(self) -> dict:
        """Weighted energies of both sides (J) at t_n of the last (sampled) step and their
        sum ``total``.

        The ties' forces do no net work (g = 0 after every substep), so without damping
        ``total`` is the conserved quantity. With a damping layer (``self.damping``)
        ``damping_dissipated`` is the energy it took up to the same level t_n and
        ``balance`` = total + damping_dissipated the conserved one.
        """
        d, c = self.discrete.energies(), self.continuum.energies()
        total = d["total"] + c["total"]
        out = {"discrete": d["total"], "continuum": c["total"], "total": total}
        if self.damping is not None:
            out["damping_dissipated"] = self.damping.dissipated_at_level
            out["balance"] = total + self.damping.dissipated_at_level
        return out

    def checkpoint(self) -> dict:
        out = {"discrete": self.discrete.checkpoint(), "continuum": self.continuum.checkpoint(),
               "t": self.t, "step_count": self.step_count}
        if self.damping is not None:
            out["damping"] = (self.damping.dissipated, self.damping.dissipated_at_level)
        return out

    def restore(self, state: dict) -> None:
        self.discrete.restore(state["discrete"])
        self.continuum.restore(state["continuum"])
        self.t, self.step_count = state["t"], state["step_count"]
        if self.damping is not None and "damping" in state:
            self.damping.dissipated, self.damping.dissipated_at_level = state["damping"]
