"""An MCA system: bodies filled with automata, the linked-pair topology, state and the step.

The system is a participant an outer loop can drive (the FEM coupling later): it answers
its stable time step, advances by n steps, exposes positions/velocities/forces of any
subset of automata, accepts applied forces and prescribed velocities, and checkpoints to
/ restores from a dict of numpy arrays.

State at step n: positions x^n, half-step velocities v^{n−1/2} (and ω^{n−1/2}), pair
history (tangential stress τ, bending/torsion moment M). ``velocities()`` returns the
synchronised v^n = v^{n−1/2} + (dt_prev/2) F^n/m̃.

Hooks for an outer loop (an overlap coupling): per-automaton mass and per-pair force weights
(:meth:`System.set_weights`), a step split at the half-step velocity (``advance(1)`` then
:meth:`System.correct_half_step_velocities` on a subset, equivalent to a correction before
the drift; mca.participant wraps it), applied-force and prescription buffers declared before
the run (:meth:`System.declare_loads`, :attr:`System.external_force`), subset getters into
the caller's buffers, and a step size that may change between ``advance`` calls.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from . import diagnostics, limits
from .errors import InputError, NumericalError
from .kernels import kinds as KC
from .kernels import subset
from .kernels.contacts import member_accel_max, member_speed_max, member_strain_max
from .kernels.step import NO_WEIGHTS, make_kernels
from .contacts import ContactList
from .fracture import BondBreaking, strength_table
from .lattice import (INTERFACE_TOLERANCE, empty_directions, fill, find_bonds, group_connectivity,
                      interface_bonds, neighbour_table)
from .materials import Material
from .packings import get_packing
from .physics import derive_physics


@dataclass(frozen=True)
class Body:
    """One body of automata.

    Attributes:
        name: label.
        region: ``(lo, hi)`` box corners (m) or a shape with bounds()/contains().
        material: its material.
        packing: packing name (sc, fcc, hcp, chain, square, hexagonal).
        d: automaton size (m).
        velocity: (3,) initial velocity (m/s).
        group: bodies sharing a group name are one composite body: their automata are
            linked across the interface (e.g. a coating bonded to its substrate, see
            lattice.interface_bonds); None = linked only within this body. Every body of a
            group must share a bond with the rest of it (else InputError). Contacts are not
            searched between automata of one group: the interface is carried by its bonds.
        origin: (3,) a lattice point of this body (m); default: the region's lower corner.
            Places a coating's first layer relative to its substrate's top layer.
    """

    name: str
    region: object
    material: Material
    packing: str = "fcc"
    d: float = 1e-3
    velocity: tuple = (0.0, 0.0, 0.0)
    group: str | None = None
    origin: tuple | None = None


_NO_MASS_WEIGHT = np.zeros(0)


class System:
    """Automata of one or more bodies with linked pairs inside each body.

    Args:
        bodies: list of Body.
        rotation: 'explicit' | 'averaged' | 'none'.
        shear: tangential law of linked pairs on/off.
        bending: resistance to relative rotation (default: with explicit rotation).
        periodic: optional (3,) period lengths (m), 0 for non-periodic axes.
        parallel: use numba threads (prange).
        central_only: rotation, shear and bending off (benchmark configuration).
        contact: unlinked contacts between bodies (mca-model §5, frictional with the
            materials' μ): None = on when at least two bodies are not one linked group;
            True/False forces it.
        contact_skin: Verlet skin of the contact list as a fraction of the largest
            automaton size.
        interface_tolerance: relative distance tolerance of the bonds between bodies of one
            group (lattice.interface_bonds): |r − (a_i + a_j)| ≤ tol (a_i + a_j).
    """

    CONTACT_STRAIN_MARGIN = 0.1   # largest free-surface strain the contact list covers

    def __init__(self, bodies, *, rotation="explicit", shear=True, bending=None, periodic=None,
                 parallel=True, central_only=False, contact=None, contact_skin=0.1,
                 interface_tolerance=INTERFACE_TOLERANCE):
        t0 = time.perf_counter()
        if not bodies:
            raise InputError("bodies: at least one body is needed")
        self.bodies = list(bodies)
        # refused before anything is allocated: bodies too large for the memory, closing
        # speeds outside the elastic model's range (mca/limits.py)
        self.memory_estimate = limits.check_system_memory(self.bodies)
        self._check_speeds(contact)
        self._options = dict(rotation=rotation, shear=shear, bending=bending, parallel=parallel,
                             central_only=central_only, contact=contact)
        pos, body_id, packings = [], [], []
        for b, body in enumerate(self.bodies):
            pk = get_packing(body.packing)
            pts = fill(body.region, pk, body.d, origin=body.origin)
            pos.append(pts)
            body_id.append(np.full(len(pts), b, np.int32))
            packings.append(pk)
        self.packings = packings
        self.kind = np.ascontiguousarray(np.concatenate(body_id).astype(np.int32))
        self.body_of = self.kind  # one kind per body
        n = len(self.kind)
        self.ktab = self._kind_table()
        x = np.ascontiguousarray(np.concatenate(pos))
        half = self.ktab[self.kind, KC.A]
        self.periodic = None if periodic is None else np.asarray(periodic, float)
        groups = {}
        link_id = np.array([groups.setdefault(b.group if b.group is not None else ("body", k), len(groups))
                            for k, b in enumerate(self.bodies)], np.int32)[self.kind]
        self.n_link_groups = len(groups)
        self.contact_skin = float(contact_skin)
        self._contacts = None
        self.contact_skin_overruns = 0   # chunks after which the Verlet skin was exceeded
        self._force_step = -1            # step at which self.force was computed by a step
        self._monitors = {}              # name -> (indices, [(t, R_x, R_y, R_z)])
        self._width = max(get_packing(b.packing).coordination for b in self.bodies)
        mats = [b.material for b in self.bodies]
        # bond breaking (only when a material has a strength; nothing allocated otherwise)
        self._fracture = (BondBreaking(strength_table(mats))
                          if any(m.strength is not None for m in mats) else None)
        self._broken_pairs = []          # per check that broke bonds: (k, 3) [step, i, j]
        self.fracture_energy = 0.0       # elastic energy released by broken bonds (J)
        nk = len(self.bodies)
        self.mu_table = np.zeros((nk, nk))   # contact friction μ of a kind pair: mean of the given μ
        for ka, ba in enumerate(self.bodies):
            for kb, bb in enumerate(self.bodies):
                given = [m.friction for m in (ba.material, bb.material) if m.friction is not None]
                self.mu_table[ka, kb] = float(np.mean(given)) if given else 0.0
        pi, pj, shift = self._bonds(x, half, link_id, interface_tolerance)
        self.pair_i, self.pair_j = pi, pj
        self.shift = shift
        # an interface automaton may have more partners than its packing's N (small automata
        # sharing a large face): the table is as wide as the most linked automaton
        counts = np.bincount(np.concatenate([pi, pj]), minlength=n)
        self._width = max(self._width, int(counts.max()) if len(counts) else 0)
        self.nbr, self.nbr_pair, self.n_nbr = neighbour_table(n, pi, pj, self._width)
        npairs = len(pi)
        self._x = [x, np.empty_like(x)]
        v0 = np.array([b.velocity for b in self.bodies], float)[self.kind]
        self._v = [np.ascontiguousarray(v0), np.empty_like(x)]
        self._w = [np.zeros((n, 3)), np.zeros((n, 3))]
        self._h = [np.zeros((npairs, 6)), np.zeros((npairs, 6))]
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self.xi_bar = np.zeros(n)
        self.rot_inv = np.zeros((n, 6))
        self.diss = np.zeros(n)
        # prescribed velocities: columns 0..2 translation (m/s), 3..5 spin (rad/s)
        self.bc_mask = np.zeros((1, 6))
        self.bc_vel = np.zeros((1, 6))
        self.f_ext = np.zeros((1, 3))
        self.damping = 0.0
        self._damping_compiled = False
        self.reference_positions = x.copy()
        self._x_built = x.copy()
        self._pairs_built = (self.pair_i.copy(), self.pair_j.copy(), self.shift.copy())
        self.t = 0.0
        self.step_count = 0
        self._history_current = True  # the pair history is at t_n, not t_{n-1}
        self._dt = None
        self._dt_limit = None            # cached stable limit (s) and what it was derived for
        self._compiled_once = False      # the first advance announces a cold compile
        self._stable_changed = None      # ends of bonds broken since (None: derive in full)
        self._stable_at = None
        self._dt_requested = None        # set_dt's step; advance may run below it (kinematic)
        self.dt_log = []                 # [(step, dt_old, dt_new, v_max, reason)] changes
        self.contact_redos = 0           # chunks redone after outrunning the contact list
        self.kinematic_steps = 0         # steps run below set_dt's step (kinematic limit)
        self._redo_dt_cap = None
        self._dt_last = None          # the step of the last advance (s): the next kick's span
        self._weights = None          # overlap weights: (w_aut (n, 2), w_pair (npairs,), w (n,))
        self._loads_frozen = False    # set by the first advance: the load buffers are fixed
        self._state_stamp = 0         # bumped by every change of the state through the API
        self._state_stamp_weights = 0  # bumped by set_weights (cached effective masses)
        # wall times (s): construction, stepping, contact detection (list builds and the
        # skin/travel checks between chunks; part of compile+run)
        self.wall = {"build": time.perf_counter() - t0, "compile+run": 0.0,
                     "contact_detection": 0.0}

    # ------------------------------------------------------------------ construction
    SHIFT_COLUMNS = 7   # per-pair table: periodic image (3), rest offset δ, area S_p, m_i, m_j

    def _bonds(self, x, half, link_id, tol):
        """Linked pairs: the packing's bonds inside each body plus the interface bonds
        between bodies of one group (rest length = initial distance, contact area from the
        faces they join, lattice.interface_bonds). Returns pair_i, pair_j (sorted by i) and
        the per-pair table ``shift`` — (1, 7) zeros when not needed, else (npairs, 7):
        periodic image (3, m), rest offset δ = r0 − (a_i + a_j) (m), contact area S_p (m²)
        and the bond's weight at each end m_i = S_p/S_i, m_j = S_p/S_j (the number of that
        automaton's bond directions it stands for; 1 for a bond inside a body). Refuses an
        automaton with more bonds inside its body than its packing's N (overlapping
        automata) and a group whose bodies share no bond."""
        pi, pj, per_shift = find_bonds(x, self.kind, half, self.periodic)
        coordination = np.array([pk.coordination for pk in self.packings])[self.kind]
        inside = np.bincount(np.concatenate([pi, pj]), minlength=len(x))
        over = np.flatnonzero(inside > coordination)
        if len(over):
            worst = int(over[0])
            raise InputError(f"automaton {worst} has {inside[worst]} linked neighbours, more than the "
                             f"packing's coordination {coordination[worst]}: automata overlap (two bodies "
                             "filling the same space?)")
        area = self.ktab[self.kind, KC.AREA]
        bodies_in = np.bincount(np.unique(np.c_[link_id, self.kind], axis=0)[:, 0])
        candidates = np.flatnonzero((bodies_in[link_id] > 1) & (inside < coordination))
        anchors = [np.asarray(b.origin if b.origin is not None else
                              (b.region.bounds()[0] if hasattr(b.region, "bounds") else b.region[0]), float)
                   for b in self.bodies]
        dirs = empty_directions(x, self.kind, anchors, self.packings, [b.d for b in self.bodies],
                                pi, pj, per_shift, candidates)
        ii, ij, r0, s_p, i_shift = interface_bonds(x, self.kind, link_id, half, area,
                                                   (candidates,) + dirs, tol, self.periodic)
        body_group = np.array([link_id[np.flatnonzero(self.kind == b)[0]]
                               for b in range(len(self.bodies))])
        for g, apart in group_connectivity(len(self.bodies), body_group, self.kind[ii], self.kind[ij]):
            names = [self.bodies[b].name for b in apart]
            group = self.bodies[apart[0]].group
            raise InputError(f"group {group!r}: bodies {names} share no bond with the rest of the group "
                             f"(no automata within {tol:.0%} of a_i + a_j across the interface): "
                             "set Body.origin so the layers meet, or raise interface_tolerance")
        self.n_interface_bonds = len(ii)
        self._per_pair_shift = self.periodic is not None or len(ii) > 0
        if not self._per_pair_shift:
            return pi, pj, np.zeros((1, self.SHIFT_COLUMNS))
        shift = np.zeros((len(pi) + len(ii), self.SHIFT_COLUMNS))
        if self.periodic is not None:
            shift[:len(pi), :3] = per_shift
        shift[:len(pi), 4] = area[pi]                 # one kind: S_i = S_j, weights 1
        shift[:len(pi), 5:7] = 1.0
        shift[len(pi):, :3] = i_shift
        shift[len(pi):, 3] = r0 - half[ii] - half[ij]
        shift[len(pi):, 4] = s_p
        shift[len(pi):, 5] = s_p / area[ii]
        shift[len(pi):, 6] = s_p / area[ij]
        pi, pj = np.concatenate([pi, ii]), np.concatenate([pj, ij])
        order = np.argsort(pi, kind="stable")   # by owner; the packing's bonds keep their order
        return (np.ascontiguousarray(pi[order], np.int32), np.ascontiguousarray(pj[order], np.int32),
                np.ascontiguousarray(shift[order]))

    def pair_area_weights(self) -> tuple:
        """(S (npairs,) contact area of each linked pair (m²), m_i (npairs,), m_j (npairs,)
        its weight at pair_i and pair_j: the number of bond directions it stands for). The
        packing's S and weights 1 except for the interface bonds of a group."""
        if self._per_pair_shift and self.shift.shape[0] == self.n_pairs:
            return self.shift[:, 4], self.shift[:, 5], self.shift[:, 6]
        kt = self.ktab
        S = np.minimum(kt[self.kind[self.pair_i], KC.AREA], kt[self.kind[self.pair_j], KC.AREA])
        one = np.ones(self.n_pairs)
        return S, one, one

    def linked_weight(self) -> np.ndarray:
        """(n,) Σ of the weights of each automaton's linked pairs: the bond directions its
        links fill (its neighbour count, except at the interfaces of a group)."""
        _, m_i, m_j = self.pair_area_weights()
        return (np.bincount(self.pair_i, m_i, self.n) + np.bincount(self.pair_j, m_j, self.n))

    def _check_speeds(self, contact) -> None:
        """Refuse initial closing speeds of bodies that can touch outside the model's range
        (mca/limits.py); bodies of one linked group, or with contacts off, cannot touch."""
        if contact is False:
            return
        group = [b.group if b.group is not None else ("body", k) for k, b in enumerate(self.bodies)]
        limits.check_body_speeds(self.bodies, lambda a, b: group[a] != group[b])

    def _kind_table(self) -> np.ndarray:
        nk = len(self.bodies)
        ktab = np.zeros((nk, KC.NCOL + nk * KC.NP))
        for k, (body, pk) in enumerate(zip(self.bodies, self.packings)):
            m = body.material
            a = body.d / 2.0
            D = pk.dim
            mass = pk.mass(body.d, m.rho)
            J = pk.inertia(body.d, m.rho)
            ktab[k, KC.A] = a
            ktab[k, KC.C] = 2.0 * m.G / a
            ktab[k, KC.B] = 2.0 * m.G - m.K * D
            ktab[k, KC.TWO_G] = 2.0 * m.G
            ktab[k, KC.NDIR] = pk.coordination
            ktab[k, KC.AREA] = pk.area(body.d)
            ktab[k, KC.INV_MASS] = 1.0 / mass
            ktab[k, KC.INV_INERTIA] = 1.0 / J
            ktab[k, KC.G] = m.G
            ktab[k, KC.K] = m.K
            ktab[k, KC.ETA_N] = m.eta_n
            ktab[k, KC.ETA_T] = m.eta_t
            ktab[k, KC.OMEGA0] = pk.volume(body.d)
            ktab[k, KC.DIM] = D
            ktab[k, KC.MASS] = mass
            ktab[k, KC.INERTIA] = J
        for ka in range(nk):
            for kb in range(nk):
                a_a, c_a, a_b, c_b = ktab[ka, KC.A], ktab[ka, KC.C], ktab[kb, KC.A], ktab[kb, KC.C]
                alpha_q = (c_a * a_a - c_b * a_b) / (c_a + c_b)
                beta_q = c_b / (c_a + c_b)
                area = min(ktab[ka, KC.AREA], ktab[kb, KC.AREA])
                gsum = ktab[ka, KC.G] + ktab[kb, KC.G]
                row = {KC.P_XI_ALPHA: (alpha_q - a_a) / a_a, KC.P_XI_BETA: beta_q / a_a,
                       KC.P_Q_ALPHA: alpha_q, KC.P_Q_BETA: beta_q, KC.P_INV_CSUM: 1.0 / (c_a + c_b),
                       KC.P_AREA: area, KC.P_KR: gsum * area * area / (12.0 * (a_a + a_b)),
                       KC.P_GSUM: gsum}
                for c, value in row.items():
                    ktab[ka, KC.pair_col(kb, c)] = value
        return ktab

    # ------------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        """Number of automata."""
        return len(self.kind)

    @property
    def n_pairs(self) -> int:
        """Number of linked pairs."""
        return len(self.pair_i)

    @property
    def positions(self) -> np.ndarray:
        """(n, 3) current centres x^n (m), a live view: the same array before and after
        ``advance`` (which leaves the state in the buffers it started with)."""
        return self._x[0]

    @property
    def half_step_velocities(self) -> np.ndarray:
        """(n, 3) v^{n−1/2} (m/s), a live view (what the integrator stores)."""
        return self._v[0]

    @property
    def angular_velocities(self) -> np.ndarray:
        """(n, 3) ω^{n−1/2} (rad/s) with explicit rotation, a live view."""
        return self._w[0]

    @property
    def history(self) -> np.ndarray:
        """(npairs, 6) pair history [τ (Pa), M (N·m)] at the last completed step, live view
        (a new array after bonds break: re-read it then)."""
        return self._h[0]

    @property
    def mass(self) -> np.ndarray:
        """(n,) masses the step integrates (kg): m̃ = w m with overlap weights, else m."""
        m = self.ktab[self.kind, KC.MASS]
        return m if self._weights is None else m * self._weights[2]

    def _mass_weight(self) -> np.ndarray:
        """(n,) overlap mass weights, or an empty array without weights (for kernels)."""
        return self._weights[2] if self._weights is not None else _NO_MASS_WEIGHT

    @property
    def inertia(self) -> np.ndarray:
        """(n,) moments of inertia the step integrates (kg·m²): J̃ = w J with weights."""
        j = self.ktab[self.kind, KC.INERTIA]
        return j if self._weights is None else j * self._weights[2]

    # ------------------------------------------------------------------ overlap weights
    @property
    def weighted(self) -> bool:
        """True once :meth:`set_weights` was called (the step is the weighted one)."""
        return self._weights is not None

    def weight_arrays(self) -> tuple:
        """(w_aut (n, 2) [1/w_a, many-body weight], w_pair (npairs,)) for the kernels, or
        placeholders without weights."""
        return NO_WEIGHTS if self._weights is None else self._weights[:2]

    def set_weights(self, mass_weight, pair_weight, many_body_weight=None) -> None:
        """Energy weights of an overlap coupling (bridging domain): the system then
        integrates H = Σ_a w_a (½ m_a |v_a|² + ½ J_a |ω_a|²) + Σ_ab w_ab P_ab + Σ_a w̄_a Φ_a
        (+ w_ab on the tangential and bending springs), with P_ab the bond part and Φ_a the
        mean-strain (pressure) part of the central energy (mca.diagnostics.energies).

        Args:
            mass_weight: (n,) w_a > 0: m̃ = w_a m, J̃ = w_a J (a coupling floors it).
            pair_weight: (npairs,) w_ab ≥ 0 in the order of ``pair_i``/``pair_j``: scales
                the pair's force, torques and dissipation (e.g. α at the pair midpoint).
            many_body_weight: (n,) w̄_a ≥ 0 of each automaton's mean-strain energy; default
                the mean of w_ab over a's linked pairs (= α(X_a) for a linear α in the bulk,
                which with midpoint pair weights makes a uniform strain give each
                automaton the force Ω0 σ·∇α of the weighted continuum).

        The weights are read every step (values may be replaced with the same call; a
        weighted energy is conserved only while they are constant). Compiles the weighted
        step (effect 'weights') once; the step without weights is unchanged.
        """
        w = self._weight_vector("mass_weight", mass_weight, self.n, positive=True)
        wp = self._weight_vector("pair_weight", pair_weight, self.n_pairs, positive=False)
        if self._fracture is not None:
            raise InputError("set_weights: overlap weights with bond breaking are not supported "
                             "(broken bonds would change the pair weights' order)")
        if many_body_weight is None:
            links = np.bincount(self.pair_i, minlength=self.n) + np.bincount(self.pair_j, minlength=self.n)
            total = np.bincount(self.pair_i, wp, self.n) + np.bincount(self.pair_j, wp, self.n)
            wm = np.divide(total, links, out=w.copy(), where=links > 0)
        else:
            wm = self._weight_vector("many_body_weight", many_body_weight, self.n, positive=False)
        if self._weights is None:
            self._check_configuration_open("set_weights")
            self._weights = (np.zeros((self.n, 2)), np.zeros(self.n_pairs), np.zeros(self.n))
        w_aut, w_pair, w_mass = self._weights
        w_aut[:, 0] = 1.0 / w
        w_aut[:, 1] = wm
        w_pair[:] = wp
        w_mass[:] = w
        self._dt_limit = None
        self._state_stamp += 1
        self._state_stamp_weights += 1

    @staticmethod
    def _weight_vector(key, values, size, positive):
        a = np.asarray(values, float)
        if a.shape != (size,):
            raise InputError(f"{key}: expected shape ({size},), got {a.shape}")
        bad = ~np.isfinite(a) | ((a <= 0) if positive else (a < 0))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise InputError(f"{key}: weights must be finite and {'> 0' if positive else '>= 0'}; "
                             f"entry {k} is {a[k]}")
        return a

    @property
    def volume(self) -> np.ndarray:
        """(n,) effective volumes Ω0 (m³)."""
        return self.ktab[self.kind, KC.OMEGA0]

    def physics(self):
        """The Physics record for the current set-up (what the next step compiles).

        Remembered for the last set-up it was derived for (the inputs are compared on every
        call), so that a loop stepping one step at a time does not derive it per step."""
        mats = tuple(b.material for b in self.bodies)
        inputs = dict(damping=self.damping, damping_compiled=self._damping_compiled,
                      constraints=self.bc_mask.shape[0] == self.n,
                      external_force=self.f_ext.shape[0] == self.n,
                      periodic=self.periodic is not None,
                      contact_bodies=self.n_link_groups, weights=self._weights is not None,
                      rest_offset=bool(self.n_interface_bonds), **self._options)
        try:
            key = (mats, tuple(sorted(inputs.items())))
            hash(key)
        except TypeError:                      # an input that cannot be compared cheaply
            return derive_physics(list(mats), **inputs)
        memo = getattr(self, "_physics_memo", None)
        if memo is None or memo[0] != key:
            memo = self._physics_memo = (key, derive_physics(list(mats), **inputs))
        return memo[1]

    def kernels(self):
        """Compiled kernels for the current Physics (built once per configuration)."""
        return make_kernels(self.physics().kernel)

    # ------------------------------------------------------------------ loads and constraints
    def declare_loads(self, external_force: bool = False, constraints: bool = False) -> None:
        """Compile the applied-force and/or prescribed-velocity buffers into the step before
        the run, for loads that start later (zero until set): the compiled configuration is
        fixed by the first :meth:`advance` and a load that would switch an effect on after
        it is refused."""
        if external_force and self.f_ext.shape[0] != self.n:
            self._check_configuration_open("declare_loads(external_force=True)")
            self.f_ext = np.zeros((self.n, 3))
        if constraints and self.bc_mask.shape[0] != self.n:
            self._check_configuration_open("declare_loads(constraints=True)")
            self.bc_mask = np.zeros((self.n, 6))
            self.bc_vel = np.zeros((self.n, 6))

    @property
    def external_force(self) -> np.ndarray:
        """(n, 3) applied force on each automaton (N), a live buffer the step reads every
        step: a caller may update it in place between steps (declared on first access)."""
        self.declare_loads(external_force=True)
        return self.f_ext

    def _check_configuration_open(self, what: str) -> None:
        if self._loads_frozen:
            raise InputError(f"{what}: the run has started with a step compiled without this "
                             "effect; declare it before the first advance (System.declare_loads("
                             "external_force=True, constraints=True) or set_weights)")

    def _constraint_buffers(self) -> None:
        if self.bc_mask.shape[0] != self.n:
            self._check_configuration_open("prescribe_velocity/prescribe_spin")
            self.bc_mask = np.zeros((self.n, 6))
            self.bc_vel = np.zeros((self.n, 6))

    def prescribe_velocity(self, indices, velocity, components=(0, 1, 2), set_current=True) -> None:
        """Prescribe velocity components (m/s) of automata ``indices`` (fixed = zero velocity).

        The prescribed value is the velocity of the coming steps (x^{n+1} = x^n + dt v).
        ``set_current`` also sets the stored v^{n−1/2} (a start from rest or from that
        velocity); a driver that changes the prescription every step passes False, so that
        the rates of the last step keep the velocity that really moved the automata.
        """
        idx = np.asarray(indices, np.int64)
        self._constraint_buffers()
        vel = np.broadcast_to(np.asarray(velocity, float), (len(idx), 3))
        for c in components:
            self.bc_mask[idx, c] = 1.0
            self.bc_vel[idx, c] = vel[:, c]
            if set_current:
                self._v[0][idx, c] = vel[:, c]

    def prescribe_spin(self, indices, omega, set_current=True) -> None:
        """Prescribe the angular velocity (rad/s) of automata ``indices`` (explicit rotation)."""
        idx = np.asarray(indices, np.int64)
        self._constraint_buffers()
        om = np.broadcast_to(np.asarray(omega, float), (len(idx), 3))
        self.bc_mask[idx, 3:] = 1.0
        self.bc_vel[idx, 3:] = om
        if set_current:
            self._w[0][idx] = om

    def release(self, indices=None) -> None:
        """Remove prescribed velocities from ``indices`` (all when None). The buffers stay
        (the compiled step keeps its configuration)."""
        if self.bc_mask.shape[0] != self.n:
            return
        self.bc_mask[slice(None) if indices is None else np.asarray(indices, np.int64)] = 0.0

    def apply_force(self, indices, force) -> None:
        """Set the applied force (N) on automata ``indices`` (replaces the previous value)."""
        self.declare_loads(external_force=True)
        self.f_ext[np.asarray(indices, np.int64)] = np.asarray(force, float)

    _AXES = {"x": 0, "y": 1, "z": 2}

    def apply_pressure(self, indices, pressure: float, normal: str, area: float | None = None) -> float:
        """Apply a uniform pressure (Pa) on a face set: the total force P·A pushes along
        −``normal`` (the face's outward normal, "+x", "-z", ...), shared equally by the
        automata ``indices``. ``area`` (m²) defaults to the set's footprint on the face plane:
        the extent of its centres plus one automaton size along each in-plane axis.
        Returns the total force (N). Replaces the previous applied force of ``indices``."""
        idx = np.asarray(indices, np.int64)
        key = str(normal).strip().lower()
        sign = -1.0 if key.startswith("-") else 1.0
        axis = self._AXES.get(key.lstrip("+-"))
        if axis is None or len(idx) == 0:
            raise InputError(f"pressure: normal must be one of +x, -x, +y, -y, +z, -z and the "
                             f"set non-empty (got {normal!r}, {len(idx)} automata)")
        if area is None:
            plane = [a for a in range(3) if a != axis]
            pts = self.positions[idx][:, plane]
            size = 2.0 * self.ktab[self.kind[idx], KC.A].max()
            area = float(np.prod(pts.max(axis=0) - pts.min(axis=0) + size))
        force = np.zeros(3)
        force[axis] = -sign * pressure * area / len(idx)
        self.apply_force(idx, force)
        return float(pressure * area)

    def monitor_reaction(self, name: str, indices) -> None:
        """Record every step the reaction on a driven or fixed set: R = −Σ (internal force)
        over ``indices`` — the force the drive/support exerts on the set along its
        prescribed components (N). Read with :meth:`reaction_log`. The compiled loop records
        it after each step (a callback between steps: the chunks stay as long as without
        monitors)."""
        self._monitors[str(name)] = (np.asarray(indices, np.int64), [])

    def reaction_log(self, name: str, start: int = 0) -> np.ndarray:
        """(k, 4) [t_n (s), R_x, R_y, R_z (N)] recorded by the monitor ``name``: one row per
        step, the reaction in the force F(x^n) that step n→n+1 used; rows from ``start``
        on (a recorder that books the log as it grows reads only the new rows)."""
        if name not in self._monitors:
            raise InputError(f"reaction_log: no monitor named {name!r} "
                             f"(have: {', '.join(self._monitors) or 'none'})")
        rows = self._monitors[name][1]
        return np.array(rows[start:], float).reshape(-1, 4)

    def _record_monitors(self, t: float) -> None:
        for idx, rows in self._monitors.values():
            f = self.force[idx].sum(axis=0)
            if self.f_ext.shape[0] == self.n:
                f = f - self.f_ext[idx].sum(axis=0)
            rows.append((t, -f[0], -f[1], -f[2]))

    def stop(self, indices=None) -> None:
        """Bring automata to rest at the current time without losing the last interval.

        The stored pair history lags one interval behind the positions (it is completed by
        the next step from v^{n−1/2}); zeroing velocities directly would drop that
        increment. ``stop`` first commits the history to t_n, then zeroes v and ω of
        ``indices`` (all when None).
        """
        snap = diagnostics.evaluate(self)
        self._h[0][:] = snap.history
        if snap.contact_history is not None:
            self.contacts.history[:] = snap.contact_history
        idx = slice(None) if indices is None else np.asarray(indices, np.int64)
        self._v[0][idx] = 0.0
        self._w[0][idx] = 0.0
        self._history_current = True

    def set_damping(self, alpha: float, compiled: bool | None = None) -> None:
        """Local numerical damping α for quasi-static relaxation.

        ``compiled`` keeps the damping term in the step even at α = 0 (default: α > 0), so
        that a run alternating between damped and undamped phases compiles one step only.
        """
        self.damping = float(alpha)
        self._damping_compiled = (alpha > 0) if compiled is None else bool(compiled)

    # ------------------------------------------------------------------ time step
    def stable_dt(self) -> float:
        """Largest stable leapfrog step (s) for the current configuration: 2/√λ with λ a
        rigorous upper bound on λ_max(M⁻¹K) (mca/stable.py: Gershgorin on the mass-scaled
        stiffness of the linked pairs, the many-body central law, shear, bending and the
        listed contacts; translational and, with explicit rotation, rotational DOFs), so
        the step is never above the true limit. With viscosity it is reduced by
        √(1+ζ²) − ζ. Cached until the configuration changes (bonds break, the contact list
        is rebuilt, a checkpoint is restored)."""
        cl = self.contacts
        if cl is not None:
            cl.update(self.positions)        # the limit covers the list valid now
        if self._dt_limit is None or self._stable_at != self._stable_key():
            self._derive_stable()
        return self._dt_limit

    def _stable_key(self) -> tuple:
        """What the cached limit depends on besides the positions: the pair topology and the
        contact list build."""
        cl = self._contacts
        return (getattr(self, "_pairs_version", 0), None if cl is None else cl.n_builds)

    def _derive_stable(self) -> None:
        """Derive the limit: incrementally (only the rows that can differ, mca/stable.py)
        when the bound is stale because bonds broke or the contact list was rebuilt since
        the last one; in full after construction, set_weights and restore."""
        from . import stable
        changed = self._stable_changed
        if changed is not None:
            changed = (np.concatenate(changed) if changed else np.zeros(0, np.int64))
        if self._dt_limit is None:
            changed = None
        ws = getattr(self, "_stable_ws", None)
        if ws is None:                    # the first bound of this system: cold start notice
            from .kernels.warm import ColdStart
            cfg = self.physics().kernel
            with ColdStart("stable-step bound", (cfg.rotation, cfg.shear, cfg.bending,
                                                 cfg.contact, self.periodic is not None),
                           f"rotation {cfg.rotation}"):
                bound, self._stable_ws = stable.stiffness_bound(self, ws, changed=changed)
        else:
            bound, self._stable_ws = stable.stiffness_bound(self, ws, changed=changed)
        self._stable_changed = []
        self.stable_bound = bound
        omega_max = np.sqrt(bound.lam * (1.0 if bound.weighted else self._weight_stiffness_ratio()))
        dt = 2.0 / omega_max
        eta = max(max(b.material.eta_n, b.material.eta_t) for b in self.bodies)
        if eta > 0:
            modulus = min(b.material.G for b in self.bodies)
            zeta = eta * omega_max / (2.0 * modulus)
            dt *= np.sqrt(1.0 + zeta**2) - zeta
        self._dt_limit = float(dt)
        self._stable_at = self._stable_key()

    def _weight_stiffness_ratio(self) -> float:
        """With overlap weights and averaged rotation only (the closed-form row pass of the
        other rotation modes takes the weights term by term and bounds the weighted system
        itself, StableBound.weighted): ρ = the largest ratio of a term's weight (a pair's
        w_ab, an automaton's many-body w̄_i) to the smallest mass weight among the automata
        it acts on; ω²_max of the weighted step is taken as ρ times the unweighted bound.
        Exact for uniform weights (ρ = 1: K and M scale alike); for varying weights it is
        the local frequency argument ω_a² ∝ Σ w_ab k/(w_a m), not a proven bound (measured
        3-12x the weighted λ_max on ramps of 1-5 rows, tests/mca/test_stable_step.py).
        Contact forces are not weighted: they are assumed outside the overlap. 1 without
        weights."""
        if self._weights is None:
            return 1.0
        w_aut, w_pair, w = self._weights
        lightest = np.minimum(w[self.pair_i], w[self.pair_j])
        ratio = np.maximum(w_pair, np.maximum(w_aut[self.pair_i, 1], w_aut[self.pair_j, 1]))
        return float(max((ratio / lightest).max(initial=0.0), (w_aut[:, 1] / w).max()))

    def _recheck_dt(self, where: str) -> None:
        """After a configuration change inside ``advance`` (bonds broken, contact list
        rebuilt): re-derive the limit if it is stale and stop if dt is now above it."""
        if self._dt_limit is not None and self._stable_at == self._stable_key():
            return
        limit = self.stable_dt()
        if self._dt is not None and self._dt > limit:
            raise NumericalError(f"dt: after {where} at step {self.step_count} the stable limit "
                                 f"fell to {limit:.6g} s, below the time step {self._dt:.6g} s "
                                 f"(likely cause: stiffer contacts than the bonds); "
                                 f"call set_dt with a step ≤ {limit:.6g} s")

    @property
    def previous_dt(self) -> float:
        """The step (s) that led to the current state: the last advance's, or the current
        dt before any step (the stored velocities are then taken as v^{−1/2})."""
        return self._dt_last if self._dt_last is not None else (self._dt or 0.0)

    @property
    def dt(self) -> float:
        """The time step in use (s)."""
        if self._dt is None:
            raise InputError("dt: no time step set; call set_dt(safety * stable_dt())")
        return self._dt

    def set_dt(self, dt: float) -> None:
        """Use time step ``dt`` (s); refused above the stable limit, naming the limit."""
        limit = self.stable_dt()
        if not (dt > 0):
            raise InputError(f"dt: time step must be > 0, got {dt}")
        if dt > limit:
            raise InputError(f"dt: requested time step {dt:.6g} s exceeds the stable limit; "
                             f"the largest stable step is {limit:.6g} s")
        self._dt = float(dt)
        self._dt_requested = float(dt)

    # ------------------------------------------------------------------ stepping
    def _args(self, k=None):
        """(kernels, step arguments); ``k`` given: the kernels of a run in progress (the
        configuration cannot change inside ``advance``), only the buffers are re-read."""
        k = self.kernels() if k is None else k
        if getattr(self, "_pair_buf", None) is None or self._pair_buf.shape[1] != k.pair_width:
            self._pair_buf = np.zeros((self.n_pairs, k.pair_width))  # per-pair scratch of pass 2
        return k, (self._x[0], self._v[0], self._w[0], self._x[1], self._v[1], self._w[1],
                   self.force, self.torque, self.xi_bar, self.rot_inv, self.nbr, self.nbr_pair, self.n_nbr,
                   self.kind, self.ktab, self._h[0], self._h[1], self.shift, self.bc_mask,
                   self.bc_vel, self.f_ext, self.damping, self.diss, self._pair_buf, self.pair_i,
                   self.pair_j)

    # ------------------------------------------------------------------ contacts
    @property
    def contacts(self) -> ContactList | None:
        """The contact list (None when contacts are off); created on first use."""
        if not self.physics().kernel.contact:
            return None
        if self._contacts is None:
            size = 2.0 * self.ktab[self.kind, KC.A]
            members = self._free_surface()
            link_id = self._link_id()
            cracked = self._fracture is not None and self._fracture.total > 0
            self._contacts = ContactList(size, skin=self.contact_skin * size.max(),
                                         strain_margin=self.CONTACT_STRAIN_MARGIN, nbr=self.nbr,
                                         group=link_id, exclude_same_group=not cracked,
                                         members=members, history_width=5)
            self._contact_scratch = (np.zeros(self.n), np.zeros((self.n, 3)),
                                     np.zeros((self.n, 3)), np.zeros(self.n))
        return self._contacts

    def contact_dissipation_last_step(self, indices=None) -> float:
        """Energy (J) dissipated by the contacts (friction slip, released tangential springs)
        in the last step, over automata ``indices`` (all when None); 0 without contacts.
        Part of ``energies()['dissipated']``; kept apart so that a run with local damping
        can still compare friction dissipation with friction work."""
        if self.contacts is None:
            return 0.0
        d_c = self._contact_scratch[3]
        return float(d_c.sum() if indices is None else d_c[np.asarray(indices, np.int64)].sum())

    def _free_surface(self) -> np.ndarray:
        """Indices of the automata whose links fill fewer bond directions than their
        packing's N (empty directions: free faces)."""
        if self.n_interface_bonds:
            return np.flatnonzero(self.linked_weight() < self.ktab[self.kind, KC.NDIR] - 1e-9)
        return np.flatnonzero(self.n_nbr < self.ktab[self.kind, KC.NDIR])

    # ------------------------------------------------------------------ fracture
    FRACTURE_EVERY = 10   # steps between bond-breaking checks (advance stops its chunks there)

    @property
    def broken_bonds_log(self) -> np.ndarray:
        """(checks, 4) [step, time (s), broken at that check, total broken]; empty without
        fracture. One row per check, i.e. every FRACTURE_EVERY steps of ``advance``."""
        if self._fracture is None:
            return np.zeros((0, 4))
        return self._fracture.history()

    @property
    def broken_pairs(self) -> np.ndarray:
        """(broken, 3) int [step, i, j] of every broken linked pair, in breaking order."""
        return (np.concatenate(self._broken_pairs) if self._broken_pairs
                else np.zeros((0, 3), np.int64))

    @property
    def broken_bonds(self) -> int:
        """Total number of linked pairs broken so far (0 without fracture)."""
        return 0 if self._fracture is None else self._fracture.total

    def _break_bonds(self, step: int, time_s: float) -> int:
        """Check every linked pair against its strength at the current state; remove the
        broken ones (pair arrays and history compacted, no holes), rebuild the neighbour
        table and hand the contact list the new topology (crack faces become free surfaces
        of one body that may touch). Returns the number broken now."""
        snap = diagnostics.evaluate(self)
        rows = [self._h[0]]
        per_pair_shift = self._per_pair_shift
        if per_pair_shift:
            rows.append(self.shift)
        pi, pj, kept, lost = self._fracture.check(self._x[0], self.pair_i, self.pair_j,
                                                   snap.pair_force, self.kind, self.ktab,
                                                   rows=rows, step=step, time=time_s,
                                                   area=self.pair_area_weights()[0])
        if len(lost) == 0:
            return 0
        before = diagnostics.energies(self, snap)["total"]
        self._broken_pairs.append(np.c_[np.full(len(lost), step), lost].astype(np.int64))
        self._remove_pairs(pi, pj, kept, lost, per_pair_shift)
        self._kick_across_the_break(snap, diagnostics.evaluate(self))
        # the energy drops at fixed positions and velocities by what the removed bonds held
        # beyond what their faces keep as contact springs (a bond broken in compression stays
        # a compressed contact). Booked as fracture energy: kinetic + elastic + dissipated +
        # fracture stays the conserved sum
        self.fracture_energy += before - diagnostics.energies(self, diagnostics.evaluate(self))["total"]
        return len(lost)

    def _remove_pairs(self, pi, pj, kept, lost, per_pair_shift) -> None:
        """Keep the pairs (pi, pj) with their rows ``kept`` (history, and per-pair shifts when
        ``per_pair_shift``); ``lost`` (k, 2) are the removed ones, whose ends are all the stable
        bound needs to re-derive incrementally."""
        changed = self._stable_changed
        self._set_pairs(pi, pj, kept[0], kept[1] if per_pair_shift else None)
        if changed is not None:          # the stable bound: only the broken bonds' rows change
            self._stable_changed = changed + [np.asarray(lost, np.int64).ravel()]

    def _kick_across_the_break(self, old, new) -> None:
        """Bonds broken at t_n: the kick v^{n+1/2} = v^{n−1/2} + (dt_prev + dt)/2 · F^n/m̃ spans
        dt_prev/2 before t_n, when the bonds still held. That part is given the old forces:
        v^{n−1/2} += (dt_prev/2)(F_old − F_new)/m̃ (and ω with the torques), so the velocity
        v^n is continuous through the break (the synchronised kinetic energy does not jump)
        and the energy released is the bonds' stored energy at fixed positions. Without it
        the new forces acted over the whole kick: an O(dt F v) error in the fracture energy
        (10 % of it for a crack face at 15 m/s, tests/mca/test_fracture_balance.py). The
        change is internal, so momentum and angular momentum are unchanged. The pair (and
        contact) history is first committed to t_n with the velocities of [t_{n−1}, t_n]
        (as :meth:`stop` does): the stored v^{n−1/2} no longer is that interval's."""
        self._h[0][:] = new.history
        if new.contact_history is not None:
            self.contacts.history[:] = new.contact_history
        self._history_current = True
        h = 0.5 * self.previous_dt
        dv = h * (old.force - new.force) / self.mass[:, None]
        mask = self.bc_mask if self.bc_mask.shape[0] == self.n else None
        if mask is not None:
            dv *= 1.0 - mask[:, :3]
        self._v[0] += dv
        if self.kernels().explicit:
            dw = h * (old.torque - new.torque) / self.inertia[:, None]
            if mask is not None:
                dw *= 1.0 - mask[:, 3:]
            self._w[0] += dw

    def _set_pairs(self, pi, pj, hist, shift=None) -> None:
        self._pairs_version = getattr(self, "_pairs_version", 0) + 1   # stale stable limit
        self._stable_changed = None      # derived in full unless the caller says what changed
        self.pair_i = np.ascontiguousarray(pi, dtype=np.int32)
        self.pair_j = np.ascontiguousarray(pj, dtype=np.int32)
        self._h = [np.ascontiguousarray(hist, dtype=np.float64), np.zeros_like(hist)]
        if shift is not None:
            self.shift = np.ascontiguousarray(shift)
        self.nbr, self.nbr_pair, self.n_nbr = neighbour_table(self.n, self.pair_i, self.pair_j,
                                                              self._width)
        self._pair_buf = None
        if self._contacts is not None:
            self._contacts.set_topology(nbr=self.nbr, members=self._free_surface(),
                                        exclude_same_group=not (self._fracture is not None
                                                                and self._fracture.total > 0))
            self._contact_h1 = None

    def _link_id(self) -> np.ndarray:
        groups = {}
        return np.array([groups.setdefault(b.group if b.group is not None else ("body", k), len(groups))
                         for k, b in enumerate(self.bodies)], np.int32)[self.kind]

    def _contact_args(self, cl):
        """(contact tuple for the kernels, (h0, h1) history buffers) for the current list."""
        q_free, f_c, t_c, d_c = self._contact_scratch
        rows = max(cl.count, 1)
        if getattr(self, "_contact_h1", None) is None or self._contact_h1.shape[0] != rows:
            self._contact_h1 = np.zeros((rows, cl.history_width))
            self._contact_sigma = np.zeros(rows)
        contact = (q_free, self.mu_table, cl.ptr, cl.idx, cl.pair, f_c, t_c, d_c,
                   self._contact_sigma)
        return contact, (cl.history_all, self._contact_h1)

    def _contact_chunk(self, cl, remaining: int, now: int) -> int:
        """Steps the current list stays valid for (rebuilds first when none is left).

        Travel bound over T = k dt with the members' largest speed v and acceleration a
        (from the forces of the last step), both doubled: 2 (v T + a T²/2) ≤ the skin
        travel left. Without forces of the current state (first step after construction
        or restore) one step is taken. Outrunning the skin is counted afterwards
        (``contact_skin_overruns``).
        """
        if self._force_step != now:
            if cl.needs_rebuild(self._x[0]):
                cl.build(self._x[0])
                self._contact_h1 = None
            return 1
        members = cl.members
        if len(members) == 0:
            return max(1, min(remaining, self.MAX_CONTACT_CHUNK))
        v_max, _ = self._member_speed(cl)
        a_max = float(member_accel_max(self.force, self.ktab, self.kind, KC.MASS,
                                       self._mass_weight(), members))
        for _ in range(2):
            travel = cl.remaining_travel(self._x[0])
            if travel > 0:
                if a_max > 0:
                    T = (np.sqrt(v_max ** 2 + a_max * travel) - v_max) / a_max
                else:
                    T = travel / (2.0 * v_max) if v_max > 0 else np.inf
                steps = T / self.dt
                if steps >= 1:
                    return int(max(1, min(remaining, steps, self.MAX_CONTACT_CHUNK)))
            cl.build(self._x[0])
            self._contact_h1 = None
        return 1

    MAX_CONTACT_CHUNK = 200   # steps between skin checks even when nothing moves fast
    MAX_CONTACT_REDOS = 12    # consecutive redos of one chunk before the run is stopped

    def advance(self, n_steps: int, check: bool = True) -> None:
        """Advance ``n_steps`` steps inside compiled code; checks for NaN after.

        With contacts the steps run in chunks that the Verlet skin allows (the contact list
        is rebuilt between chunks, its history carried), each step no longer than the
        kinematic limit of the members' speed (:meth:`kinematic_dt`, min'ed with the step of
        :meth:`set_dt`; the step changes only between chunks). A chunk after which a member
        had outrun the list (moved more than skin/2, or a free-surface strain beyond the
        list's strain margin) is redone from the state saved before it, with a fresh list and
        a shorter chunk (or step); when that cannot hold, NumericalError. With fracture (a
        material has a strength) the chunks also end every FRACTURE_EVERY steps (counted from
        step 0), where the bonds over the criterion are broken (see :meth:`_break_bonds`).
        """
        if n_steps <= 0:
            return
        self.dt                               # refuses a run without a time step
        if not self._compiled_once:           # the cold start says what it compiles
            self._compiled_once = True
            from .kernels.warm import ColdStart
            phys = self.physics()
            on = [name for name, e in phys.as_dict()["effects"].items() if e["on"]]
            with ColdStart("MCA step", phys.kernel, "effects: " + ", ".join(on)):
                self._advance(n_steps, check)
            return
        self._advance(n_steps, check)

    def _advance(self, n_steps: int, check: bool) -> None:
        k, args = self._args()
        self._loads_frozen = True
        weights = self.weight_arrays()
        t0 = time.perf_counter()
        home = (self._x[0], self._v[0], self._w[0], self._h[0])
        done, elapsed, cap, redos = 0, 0.0, None, 0
        cl = self.contacts if k.contact else None
        self._redo_dt_cap = None
        while done < n_steps:
            chunk = n_steps - done
            extra = {}
            now = self.step_count + done
            if self._fracture is not None:
                chunk = min(chunk, self.FRACTURE_EVERY - now % self.FRACTURE_EVERY)
            if cl is not None:
                tc = time.perf_counter()
                self._kinematic_update(cl, now)
                chunk = self._contact_chunk(cl, chunk if cap is None else min(chunk, cap), now)
                saved = self._chunk_state(cl)
                self.wall["contact_detection"] += time.perf_counter() - tc
                self._recheck_dt("a contact-list rebuild")
                contact, hist = self._contact_args(cl)
                extra = dict(contact=contact, contact_hist=hist)
            k, args = self._args(k)            # buffers swapped, pairs may have changed
            # the step may change between chunks (kinematic limit, redo): the step before
            # the chunk's first kicks over (dt_prev + dt)/2, its history interval is dt_prev
            dt, dt_prev = self._dt, self.previous_dt
            # a history set at t_n (start, stop(), restore of such a state) is not advanced
            # over the interval before it
            first = 0.0 if self._history_current else dt_prev
            kept = clock = None
            if self._monitors:             # each step's force is F(x^n), recorded at t_n
                kept = [len(rows) for _, rows in self._monitors.values()]
                # t_n summed step by step, as one-step chunks did: the records' times do not
                # depend on where the contact list cut the chunks (a resumed run's do not)
                clock = [elapsed]

                def after_step(j, h=dt, clock=clock):
                    self._record_monitors(self.t + clock[0])
                    clock[0] += h
                extra["after_step"] = after_step
            odd = k.run_steps(int(chunk), dt, first, *args, weights=weights, dt_prev=dt_prev,
                              **extra)
            self._history_current = False
            self._dt_last = dt
            if odd:
                self._x.reverse()
                self._v.reverse()
                self._w.reverse()
                self._h.reverse()
            if cl is not None and chunk % 2:      # the contact history alternates every step
                cl.history_all[:] = self._contact_h1
            if cl is not None:
                tc = time.perf_counter()
                outran = self._outran(cl)
                if outran is not None:
                    redos += 1
                    if kept is not None:   # the retried chunk records its steps again
                        for (_, rows), n_kept in zip(self._monitors.values(), kept):
                            del rows[n_kept:]
                    cap = self._redo(cl, saved, chunk, now, redos, outran)
                    self.wall["contact_detection"] += time.perf_counter() - tc
                    continue
                cap, redos = None, 0
                self.wall["contact_detection"] += time.perf_counter() - tc
            done += chunk
            self._force_step = self.step_count + done
            if self._kinematic_governs():
                self.kinematic_steps += chunk
            elapsed = clock[0] if clock is not None else elapsed + chunk * dt
            now = self.step_count + done
            if self._fracture is not None and now % self.FRACTURE_EVERY == 0:
                if self._break_bonds(now, self.t + elapsed):
                    self._recheck_dt("bond breaking")
        self._back_home(home)
        self.wall["compile+run"] += time.perf_counter() - t0
        self._state_stamp += 1
        self.t += elapsed
        self.step_count += n_steps
        if check:
            self.check_finite()

    def _back_home(self, home) -> None:
        """After an odd number of steps the state sits in the second of the double buffers:
        copy it into the arrays the run started with (once per ``advance`` call, O(n)), so
        ``positions`` etc. stay live views whose identity never changes. A history replaced
        by bond breaking (new row count) is not a home any more and is left as it is."""
        for buffers, start in zip((self._x, self._v, self._w, self._h), home):
            if buffers[0] is not start and buffers[1] is start:
                start[:] = buffers[0]
                buffers.reverse()

    # ------------------------------------------------------------------ kinematic limit
    def kinematic_dt(self) -> float:
        """Kinematic step limit (s): the largest step with which no contact member (free-
        surface automaton) moves more than limits.KINEMATIC_FRACTION of the contact list's
        skin/2 per step at its current speed; inf without contacts or at rest. The laws of
        linked pairs see only relative motion, so a body in free flight without possible
        contacts has no kinematic limit. Composes with the elastic step: the step in use is
        min(set_dt's step, this)."""
        cl = self.contacts
        if cl is None:
            return float("inf")
        return limits.kinematic_dt(self._member_speed(cl)[0], cl.skin / 2.0)

    def _member_speed(self, cl):
        """(largest member speed |v^{n−1/2}| (m/s), its automaton index)."""
        members = cl.members
        if len(members) == 0:
            return 0.0, -1
        s2, i = member_speed_max(self._v[0], members)
        return float(np.sqrt(s2)), int(members[i])

    def _kinematic_governs(self) -> bool:
        return self._dt_requested is not None and self._dt < self._dt_requested

    KINEMATIC_HEADROOM = 0.8   # a new step is this fraction of the limit (no change per chunk)

    def _kinematic_update(self, cl, now: int) -> None:
        """Lower the step below the kinematic limit when the members outgrew it; raise it
        back (up to set_dt's step) when the limit is more than twice the step."""
        v_max, _ = self._member_speed(cl)
        limit = limits.kinematic_dt(v_max, cl.skin / 2.0)
        ceiling = self._dt_requested if self._dt_requested is not None else self._dt
        if self._dt_limit is not None:   # never raised above the elastic limit derived last
            ceiling = min(ceiling, self._dt_limit)
        if self._redo_dt_cap is not None:
            ceiling = min(ceiling, self._redo_dt_cap)
        target = min(ceiling, self.KINEMATIC_HEADROOM * limit)
        if self._dt > limit or (self._dt < ceiling and self._dt < 0.5 * limit):
            self._change_dt(target, now, v_max, "kinematic")

    def _change_dt(self, dt_new: float, now: int, v_max: float, reason: str) -> None:
        """Continue with step ``dt_new`` (s) from the next chunk on; the run loop passes the
        previous step to the kernels (variable-step leapfrog: the next kick spans
        (dt_old + dt_new)/2, the history interval before it is dt_old)."""
        dt_old = self._dt
        if dt_new == dt_old:
            return
        self._dt = float(dt_new)
        self.dt_log.append((int(now), float(dt_old), float(dt_new), float(v_max), reason))

    def time_step_summary(self) -> dict:
        """Which limit governs the step, for the run summary: the elastic stable step (s),
        the step set_dt asked for, the step in use and the smallest used (s), the kinematic
        limit now, the number of steps run below set_dt's step, changes and redos."""
        used = [self._dt] + [row[2] for row in self.dt_log]
        kin = self.kinematic_dt()
        governing = "kinematic" if (self.kinematic_steps > 0 or kin < (self._dt_requested or 0)) \
            else "elastic"
        return {"governing": governing, "elastic_stable_dt": self._dt_limit,
                "requested_dt": self._dt_requested, "dt": self._dt, "dt_min": min(used),
                "kinematic_dt_now": kin, "kinematic_fraction_of_half_skin": limits.KINEMATIC_FRACTION,
                "kinematic_steps": self.kinematic_steps, "dt_changes": len(self.dt_log),
                "contact_redos": self.contact_redos,
                "contact_strain_margin": None if self._contacts is None else self._contacts.strain_margin}

    # ------------------------------------------------------------------ skin overruns
    def _chunk_state(self, cl) -> tuple:
        """Copies of what a chunk changes (state, history, dissipation, contact history)."""
        return (self._x[0].copy(), self._v[0].copy(), self._w[0].copy(), self._h[0].copy(),
                self.diss.copy(), cl.history_all.copy(), self._history_current, self._dt,
                self._dt_last)

    def _outran(self, cl):
        """None when the list stayed sound over the last chunk, else (reason, automaton,
        its displacement since the build (m), free-surface strain)."""
        travel = cl.remaining_travel(self._x[0])
        members = cl.members
        strain = 0.0
        if len(members):
            strain, j = member_strain_max(self._contact_scratch[0], self.ktab[:, KC.A],
                                          self.kind, members)
            strain = float(strain)
            if strain > cl.strain_margin:
                return ("strain", int(members[j]), None, strain)
        if travel < 0:
            disp = self._x[0][members] - cl.pos_at_build[members]
            j = int(np.argmax((disp * disp).sum(axis=1)))
            return ("skin", int(members[j]), float(np.linalg.norm(disp[j])), strain)
        return None

    def _redo(self, cl, saved, chunk: int, now: int, redos: int, outran) -> int:
        """Restore the state saved before the chunk that outran the list, rebuild the list
        there and return the cap of the retried chunk (half the chunk; at one step the step
        is halved). A strain beyond the list's margin widens the margin instead. Raises
        NumericalError after MAX_CONTACT_REDOS consecutive redos."""
        reason, i, moved, strain = outran
        self.contact_skin_overruns += 1
        speed = float(np.linalg.norm(self._v[0][i]))
        if redos > self.MAX_CONTACT_REDOS:
            what = (f"moved {moved:.3g} m (> skin/2 = {cl.skin / 2:.3g} m)" if reason == "skin"
                    else f"reached a free-surface strain {strain:.3g} (> {cl.strain_margin:.3g})")
            raise NumericalError(
                f"contact list outrun at step {now} (t={self.t:.6g} s) after {redos - 1} redos: "
                f"automaton #{i} of body {self.bodies[self.kind[i]].name!r} at speed "
                f"{speed:.4g} m/s {what} within one step of {self._dt:.3g} s; likely cause: a "
                f"speed or load outside the model's range")
        x, v, w, h, diss, c_hist, current, dt, dt_last = saved
        self._x[0][:] = x
        self._v[0][:] = v
        self._w[0][:] = w
        self._h[0][:] = h
        self.diss[:] = diss
        cl.history_all = c_hist
        self._history_current = current
        self._dt, self._dt_last = dt, dt_last
        self._force_step = -1
        self._state_stamp += 1
        self.contact_redos += 1
        if reason == "strain":
            cl.set_strain_margin(1.5 * strain)
        cap = max(1, chunk // 2)
        if reason == "skin" and chunk == 1:
            self._redo_dt_cap = 0.5 * dt
            self._change_dt(0.5 * dt, now, speed, "redo")
        cl.build(self._x[0])
        self._contact_h1 = None
        return cap

    def check_finite(self) -> None:
        """Raise NumericalError naming the step, the automaton and the likely cause."""
        x, v = self._x[0], self._v[0]
        if np.isfinite(x).all() and np.isfinite(v).all():
            return
        bad = np.where(~(np.isfinite(x).all(axis=1) & np.isfinite(v).all(axis=1)))[0]
        i = int(bad[0])
        limit = self._dt_limit
        cause = ("the time step is above the stable limit" if limit and self._dt > limit else
                 "an unstable step (time step too close to the limit with stiff contrast) or an "
                 "unphysical load")
        raise NumericalError(f"non-finite state at step {self.step_count} (t={self.t:.6g} s): "
                             f"{len(bad)} automata, first #{i} of body {self.bodies[self.kind[i]].name!r} "
                             f"near x={self.reference_positions[i]}; likely cause: {cause}")

    # ------------------------------------------------------------------ observables
    def evaluate(self):
        """Forces, torques, pair forces and mean strains at the current state (no step).

        Returns a diagnostics.Snapshot; the state is not changed.
        """
        return diagnostics.evaluate(self)

    def velocities(self, indices=None, out=None) -> np.ndarray:
        """Synchronised velocities v^n = v^{n−1/2} + (dt_prev/2) F(x^n)/m̃ (m/s) at the
        current time, of all automata ((n, 3), a new array) or of ``indices`` into ``out``
        ((m, 3), returned). One force evaluation at the current state into buffers kept
        from call to call (with contacts: a full :meth:`evaluate`)."""
        if self.kernels().contact:
            v = diagnostics.evaluate(self).velocity
            if indices is None:
                return v
            out[:] = v[np.asarray(indices, np.int64)]
            return out
        force = self._evaluate_force_into_workspace()
        idx = self._all if indices is None else np.asarray(indices, np.int64)
        if out is None:
            out = np.empty((len(idx), 3))
        subset.synchronised_velocity(self._v[0], force, self._effective_mass()[2], self.bc_mask,
                                     self.bc_vel, idx, 0.5 * self.previous_dt, out)
        return out

    def _evaluate_force_into_workspace(self) -> np.ndarray:
        """F(x^n) (n, 3) at the current state (the state is not changed), in a buffer."""
        k = self.kernels()
        ws = getattr(self, "_ws", None)
        if ws is None or ws["hist"].shape != self._h[0].shape or ws["buf"].shape[1] != k.pair_width:
            n = self.n
            ws = self._ws = dict(force=np.zeros((n, 3)), torque=np.zeros((n, 3)), xi=np.zeros(n),
                                 omg=np.zeros((n, 3)), rot_inv=np.zeros((n, 6)),
                                 hist=np.zeros_like(self._h[0]), diss=np.zeros(n),
                                 buf=np.zeros((self.n_pairs, k.pair_width)),
                                 pos=np.zeros((n, 3)), vel=np.zeros((n, 3)))
            self._all = np.arange(n, dtype=np.int64)
        dt = self.previous_dt
        omg = ws["omg"]
        omg[:] = self._w[0]
        k.mean_strain_pass(self._x[0], self._v[0], ws["xi"], omg, ws["rot_inv"], self.nbr,
                           self.nbr_pair, self.n_nbr, self.kind, self.ktab, self.shift, dt)
        k.force_eval(self._x[0], self._v[0], omg, ws["pos"], ws["vel"], omg, ws["force"],
                     ws["torque"], ws["xi"], self.nbr, self.nbr_pair, self.n_nbr, self.kind,
                     self.ktab, self._h[0], ws["hist"], self.shift, self.bc_mask, self.bc_vel,
                     self.f_ext, self.damping, ws["diss"], dt,
                     0.0 if self._history_current else dt, ws["buf"], self.pair_i, self.pair_j,
                     weights=self.weight_arrays())
        if k.averaged:
            k.averaged_rotation_pass(self._x[0], self._v[0], ws["pos"], ws["vel"], ws["force"],
                                     ws["torque"], ws["rot_inv"], self.nbr, self.nbr_pair,
                                     self.n_nbr, self.kind, self.ktab, self.shift, self.bc_mask,
                                     self.bc_vel, self.weight_arrays()[0], 0.0, ws["diss"], 0.0,
                                     0.0)
        return ws["force"]

    def _effective_mass(self) -> tuple:
        """(m̃, J̃, 1/m̃) (n,) each: cached contiguous arrays for the subset kernels."""
        cached = getattr(self, "_m_eff", None)
        if cached is None or cached[0] != self._state_stamp_weights:
            m = np.ascontiguousarray(self.mass)
            self._m_eff = (self._state_stamp_weights, m, np.ascontiguousarray(self.inertia),
                           1.0 / m)
        return self._m_eff[1:]

    # ------------------------------------------------------------------ subset access
    # For an outer loop (the overlap coupling) that reads and corrects a fixed subset every
    # step: ``indices`` an int64 array (other integer types are converted, which allocates),
    # ``out``/values (m, 3) float64 buffers of the caller; nothing is allocated.
    def get_positions(self, indices, out) -> np.ndarray:
        """x^{n} of automata ``indices`` into ``out`` (m, 3) (m); returns ``out``."""
        subset.gather(self._x[0], np.asarray(indices, np.int64), out)
        return out

    def get_half_step_velocities(self, indices, out) -> np.ndarray:
        """v^{n−1/2} (after a step: the kicked v* of that step) of ``indices`` into ``out``
        (m/s); returns ``out``."""
        subset.gather(self._v[0], np.asarray(indices, np.int64), out)
        return out

    def set_half_step_velocities(self, indices, values) -> None:
        """Overwrite v^{n−1/2} of ``indices`` with ``values`` (m, 3) (m/s); positions stay."""
        subset.scatter(self._v[0], np.asarray(indices, np.int64), values)
        self._state_stamp += 1

    def get_half_step_spins(self, indices, out) -> np.ndarray:
        """ω^{n−1/2} of ``indices`` into ``out`` (rad/s); returns ``out``."""
        subset.gather(self._w[0], np.asarray(indices, np.int64), out)
        return out

    def correct_half_step_velocities(self, indices, dv) -> None:
        """Velocity correction of a constraint, after :meth:`advance` (1): v^{n+1/2} += Δv
        and x^{n+1} += dt Δv for automata ``indices`` (Δv (m, 3), m/s).

        Identical (to round-off) to correcting the kicked v* before the drift: the step's
        pair history was advanced over [t_{n−1}, t_n] from v^{n−1/2} and x^n, which the
        correction does not touch, and the next step reads the corrected x^{n+1} and
        v^{n+1/2}. The step's ``force`` gets the constraint force m̃ Δv/dt, so that
        :meth:`get_step_start_velocities` includes it. Prescribed components must not be
        corrected (the prescription would no longer hold).
        """
        subset.correct_half_step(self._x[0], self._v[0], self.force, self._effective_mass()[0],
                                 np.asarray(indices, np.int64), dv, self.dt)
        self._state_stamp += 1

    def correct_half_step_spins(self, indices, dw) -> None:
        """ω^{n+1/2} += Δω (m, 3) (rad/s) for ``indices`` after :meth:`advance` (1); the
        step's torque gets J̃ Δω/dt."""
        subset.correct_spin(self._w[0], self.torque, self._effective_mass()[1],
                            np.asarray(indices, np.int64), dw, self.dt)
        self._state_stamp += 1

    def get_step_start_velocities(self, indices, out) -> np.ndarray:
        """Synchronised velocities v^n at the start t_n = t − dt of the last step, for
        ``indices`` into ``out`` (m/s): v^{n+1/2} − (dt/2) F^n/m̃ from the step's own force
        (with the corrections made since), no force evaluation. Returns ``out``."""
        subset.synchronised_velocity(self._v[0], self.force, self._effective_mass()[2],
                                     self.bc_mask, self.bc_vel, np.asarray(indices, np.int64),
                                     -0.5 * self.previous_dt, out)
        return out

    def energies(self) -> dict:
        """Energy terms (J): kinetic (translational, rotational), elastic (central,
        tangential, bending, contact), dissipated (viscosity, damping, contact friction),
        fracture (released by broken bonds) and total = kinetic + elastic; the conserved sum
        of a run without external work is total + dissipated + fracture."""
        e = diagnostics.energies(self, diagnostics.evaluate(self))
        e["fracture"] = self.fracture_energy
        return e

    def stress(self) -> np.ndarray:
        """(n, 3, 3) automaton stress σ_i = (1/Ω0) Σ_j q_ij n_ij ⊗ F_{j→i} (Pa, tension +)."""
        return diagnostics.stress(self, diagnostics.evaluate(self))

    def momentum(self) -> np.ndarray:
        """(3,) total linear momentum (kg·m/s) with synchronised velocities."""
        return (self.mass[:, None] * self.velocities()).sum(axis=0)

    def angular_momentum(self) -> np.ndarray:
        """(3,) total angular momentum about the origin (kg·m²/s)."""
        snap = diagnostics.evaluate(self)
        L = np.cross(self.positions, self.mass[:, None] * snap.velocity).sum(axis=0)
        if snap.omega is not None:
            L += (self.inertia[:, None] * snap.omega).sum(axis=0)
        return L

    def reaction(self, indices) -> np.ndarray:
        """(3,) sum of the internal forces (N) on automata ``indices`` at the last step."""
        return self.force[np.asarray(indices, np.int64)].sum(axis=0)

    # ------------------------------------------------------------------ checkpoint
    CHECKPOINT_VERSION = 2   # bump when the checkpoint's keys or their meaning change (2: pair table of 7 columns)

    def fingerprint(self) -> str:
        """SHA-256 (hex) of the configuration a checkpoint belongs to: the automata as built
        (reference positions, kinds, the kind table of sizes/materials/packings, friction),
        the bodies' materials (with strength and friction), packings, sizes and groups, the
        initial linked pairs and rest offsets, the options and periodicity."""
        import hashlib
        if getattr(self, "_fingerprint", None) is None:
            h = hashlib.sha256()
            for a in (self._x_built, self.kind, self.ktab, self._pairs_built[0], self._pairs_built[1],
                      self._pairs_built[2]):
                h.update(np.ascontiguousarray(a).tobytes())
            h.update(np.ascontiguousarray(self.mu_table).tobytes())
            h.update(repr([(b.material, b.packing, b.d, b.group) for b in self.bodies]).encode())
            h.update(repr(sorted(self._options.items())).encode())
            h.update(repr(None if self.periodic is None else self.periodic.tolist()).encode())
            self._fingerprint = h.hexdigest()
        return self._fingerprint

    def save_checkpoint(self, path) -> None:
        """Write :meth:`checkpoint` to ``path`` (numpy .npz, uncompressed), with the format
        version and the configuration :meth:`fingerprint`. Restores bit-identically with
        :meth:`load_checkpoint` into a system built from the same bodies and options."""
        state = self.checkpoint()
        monitors = state.pop("monitors")
        arrays = {f"monitor_index:{k}": v[0] for k, v in monitors.items()}
        arrays.update({f"monitor_log:{k}": v[1] for k, v in monitors.items()})
        arrays.update({k: np.asarray(v) for k, v in state.items()})
        with open(path, "wb") as fh:
            np.savez(fh, checkpoint_version=np.int64(self.CHECKPOINT_VERSION),
                     fingerprint=np.str_(self.fingerprint()), **arrays)

    def load_checkpoint(self, path) -> None:
        """Restore the state written by :meth:`save_checkpoint`. InputError naming the file
        and the key when the file is not a checkpoint, of another format version, or of
        another configuration (fingerprint)."""
        try:
            data = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as err:
            raise InputError(f"checkpoint file {str(path)!r}: cannot be read as .npz ({err})") from None
        with data:
            state = {k: data[k] for k in data.files}
        for key in ("checkpoint_version", "fingerprint"):
            if key not in state:
                raise InputError(f"checkpoint file {str(path)!r}: key {key!r} missing (not a checkpoint)")
        version = int(state.pop("checkpoint_version"))
        if version != self.CHECKPOINT_VERSION:
            raise InputError(f"checkpoint file {str(path)!r}: key 'checkpoint_version' is {version}, "
                             f"this code reads version {self.CHECKPOINT_VERSION}")
        fp = str(state.pop("fingerprint"))
        if fp != self.fingerprint():
            raise InputError(f"checkpoint file {str(path)!r}: key 'fingerprint' {fp[:12]}… does not match "
                             f"this system's configuration {self.fingerprint()[:12]}… (other bodies, "
                             "materials, packings or options)")
        monitors = {}
        for key in list(state):
            if key.startswith("monitor_index:"):
                name = key.split(":", 1)[1]
                monitors[name] = (state.pop(key), state.pop(f"monitor_log:{name}"))
        state["monitors"] = monitors
        self.restore(state)

    def checkpoint(self) -> dict:
        """Everything needed to continue the run bit-identically, as numpy arrays and
        scalars (:meth:`save_checkpoint` writes it to a file)."""
        return {"positions": self._x[0].copy(), "velocities_half": self._v[0].copy(),
                "reference_positions": self.reference_positions.copy(),
                "force": self.force.copy(), "torque": self.torque.copy(),
                "force_step": self._force_step,
                "dt_limit": self._dt_limit if self._dt_limit is not None else np.nan,
                "contact_skin_overruns": self.contact_skin_overruns,
                "monitors": {name: (idx.copy(), np.array(rows, float).reshape(-1, 4))
                             for name, (idx, rows) in self._monitors.items()},
                "omega_half": self._w[0].copy(), "history": self._h[0].copy(),
                "dissipated": self.diss.copy(), "bc_mask": self.bc_mask.copy(),
                "bc_vel": self.bc_vel.copy(), "f_ext": self.f_ext.copy(),
                "damping": self.damping, "damping_compiled": self._damping_compiled, "t": self.t, "step": self.step_count,
                "dt": self._dt if self._dt is not None else np.nan,
                "dt_requested": self._dt_requested if self._dt_requested is not None else np.nan,
                "dt_last": self._dt_last if self._dt_last is not None else np.nan,
                "n": self.n, "n_pairs": self.n_pairs,
                "history_current": self._history_current, **self._contact_checkpoint(),
                **self._fracture_checkpoint()}

    def _fracture_checkpoint(self) -> dict:
        if self._fracture is None:
            return {}
        out = {"pair_i": self.pair_i.copy(), "pair_j": self.pair_j.copy(),
               "broken_log": self._fracture.history(), "broken_total": self._fracture.total,
               "fracture_energy": self.fracture_energy,
               "broken_pairs": self.broken_pairs}
        if self._per_pair_shift:
            out["pair_shift"] = self.shift.copy()
        return out

    def _contact_checkpoint(self) -> dict:
        cl = self._contacts
        if cl is None or cl.pos_at_build is None:
            return {}
        return {"contact_count": cl.count, "contact_pair_i": cl.pair_i.copy(),
                "contact_pair_j": cl.pair_j.copy(), "contact_ptr": cl.ptr.copy(),
                "contact_idx": cl.idx.copy(), "contact_pair": cl.pair.copy(),
                "contact_history": cl.history_all.copy(),
                "contact_pos_at_build": cl.pos_at_build.copy()}

    def restore(self, state: dict) -> None:
        """Restore a checkpoint of a system with the same bodies (same n and pairs; with
        fracture the checkpoint carries the surviving pairs and the broken-bond log).
        The stable limit is re-derived for the restored configuration; a checkpoint whose
        time step is above it is refused (InputError naming both)."""
        self._restore_state(state)
        self._dt_limit = None
        if self._dt is not None:
            limit = self.stable_dt()
            if self._dt > limit:
                dt, self._dt = self._dt, None
                raise InputError(f"checkpoint: its time step dt = {dt:.6g} s exceeds the stable "
                                 f"limit {limit:.6g} s of the restored configuration; "
                                 f"call set_dt with a step ≤ {limit:.6g} s")

    def _restore_state(self, state: dict) -> None:
        if self._fracture is not None and "pair_i" in state and int(state["n"]) == self.n:
            log = np.asarray(state["broken_log"], float).reshape(-1, 4)
            self._fracture.log = [(int(a), float(b), int(c), int(d)) for a, b, c, d in log]
            self._fracture.total = int(state["broken_total"])
            self.fracture_energy = float(state.get("fracture_energy", 0.0))
            self._broken_pairs = [np.array(state["broken_pairs"], np.int64).reshape(-1, 3)]
            self._set_pairs(np.array(state["pair_i"]), np.array(state["pair_j"]),
                            np.array(state["history"], float),
                            np.array(state["pair_shift"]) if "pair_shift" in state else None)
        if int(state["n"]) != self.n or int(state["n_pairs"]) != self.n_pairs:
            raise InputError(f"checkpoint: it holds {int(state['n'])} automata / {int(state['n_pairs'])} pairs, "
                             f"this system has {self.n} / {self.n_pairs}")
        self._x[0][:] = state["positions"]
        if "reference_positions" in state:
            self.reference_positions[:] = state["reference_positions"]
        if "force" in state:
            self.force[:] = state["force"]
            self.torque[:] = state["torque"]
        if "dt_limit" in state:
            limit = float(state["dt_limit"])
            self._dt_limit = None if np.isnan(limit) else limit
        if "monitors" in state:
            self._monitors = {str(name): (np.asarray(idx, np.int64), [tuple(row) for row in np.asarray(log, float)])
                              for name, (idx, log) in state["monitors"].items()}
        self.contact_skin_overruns = int(state.get("contact_skin_overruns", self.contact_skin_overruns))
        self._v[0][:] = state["velocities_half"]
        self._w[0][:] = state["omega_half"]
        self._h[0][:] = state["history"]
        self.diss[:] = state["dissipated"]
        self.bc_mask = np.array(state["bc_mask"])
        self.bc_vel = np.array(state["bc_vel"])
        f_ext = np.asarray(state["f_ext"], float)
        if f_ext.shape == self.f_ext.shape:
            self.f_ext[:] = f_ext          # a caller's live handle on the buffer stays valid
        else:
            self.f_ext = f_ext.copy()
        self.damping = float(state["damping"])
        self._damping_compiled = bool(state["damping_compiled"])
        self.t = float(state["t"])
        self.step_count = int(state["step"])
        self._history_current = bool(state["history_current"])
        dt = float(state["dt"])
        self._dt = None if np.isnan(dt) else dt
        cl = self.contacts
        if cl is not None:
            if "contact_count" not in state:
                cl.invalidate()
                cl.history_all = np.zeros((1, cl.history_width))
                cl.count = 0
                return
            count = int(state["contact_count"])
            if cl.capacity < count:
                cl._allocate(count)
            cl.count = count
            cl._pair_i[:count] = state["contact_pair_i"]
            cl._pair_j[:count] = state["contact_pair_j"]
            cl.ptr = np.array(state["contact_ptr"], np.int32)
            cl.idx = np.array(state["contact_idx"], np.int32)
            cl.pair = np.array(state["contact_pair"], np.int32)
            cl.history_all = np.array(state["contact_history"], float)
            cl.pos_at_build = np.array(state["contact_pos_at_build"], float)
            self._contact_h1 = None
