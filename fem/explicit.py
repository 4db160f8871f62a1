"""Explicit central-difference elastodynamics on dolfinx: P1 vector, lumped mass.

Two internal-force paths:

* ``hypoelastic`` — Cauchy stress per cell (one quadrature point, exact for P1), updated each
  step with the Jaumann rate in an updated-Lagrangian geometry (gradients on the mid-step
  configuration, their stress increment turned with the stress to the current one, where
  the forces are; see fem/kernels.py). Finite rigid rotations are exact and a spinning
  body keeps its energy, so it is the path for pre-stress, large rotation or large strain.
* ``linear`` — small strain and small displacement: ``f_int = K u`` with the assembled
  stiffness (PETSc matvec). Cheaper to reason about, and wrong under finite rotation.

Choice (``kinematics="auto"``): hypoelastic if an initial stress is given or
``large_rotations=True``; otherwise linear, monitored: the largest displacement gradient
|grad u| (strain and rotation) is checked every ``check_every`` steps. Under "auto", once
it exceeds ``AUTO_SWITCH_GRADIENT`` (1e-3) the run switches to the hypoelastic path, its
cell stress initialised with the Hooke stress of the current small strain (error of the
order of the gradient, 0.1 %); under a forced "linear" it raises NumericalError beyond
``LINEAR_GRADIENT_LIMIT`` (1e-2, where small-strain stresses are off by ~1 %), so a scene
that needed the hypoelastic path is never silently wrong. ``kinematics="linear"`` /
``"hypoelastic"`` forces either path.

Step order (time level n -> n+1; forces at integer levels, velocities at half levels):

1. ``f_ext^n`` = loads(t^n) + external nodal forces;
2. ``v^{n+1/2}`` from ``M (v^{n+1/2} - v^{n-1/2}) / dt = f_ext - f_int - f_visc - C vbar``
   (mass damping ``alpha M`` and dashpots ``C`` implicit at ``vbar``, ``beta K`` lagged);
3. velocity conditions at t^{n+1/2}; 4. ``u^{n+1} = u^n + dt v^{n+1/2}``;
5. ``f_int^{n+1}`` (and ``f_visc^{n+1} = beta K v^{n+1/2}``); 6. energies, failure checks.

Energies (``energies()``) are those of the last integer level with both half-step
velocities: kinetic ``v^{n-1/2} M v^{n+1/2} / 2`` (with ``u K u / 2`` the quantity the
scheme conserves exactly), the works of internal, external (incl. reactions of imposed
velocities) and damping forces by the trapezoidal rule, and the stored elastic energy
(``u K u / 2`` or ``sum V sigma:C^-1:sigma / 2``).

Coupling hooks (the solver knows nothing of what it is coupled to): an energy weight
w(x) in [0, 1] (fem/weights.py) scales masses, internal forces, stiffness, stable step,
dashpots and energies; ``kick(dt)`` (steps 1-3) and ``drift()`` (steps 4-6) split a step so
that velocities of a node subset can be read and corrected in between (impulses or
velocity changes, booked as external forces of that step); ``step_forces()`` holds nodal
forces for the next step only; ``locate_points`` maps reference points to host cells and
P1 weights (fem/locate.py); ``cells_in`` / ``nodes_in`` select volume physical groups.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fem import kernels, subset
from fem.errors import InputError, NumericalError

LINEAR_GRADIENT_LIMIT = 1e-2
AUTO_SWITCH_GRADIENT = 1e-3
BLOWUP_FACTOR = 100.0


@dataclass(frozen=True)
class Material:
    """Isotropic elastic material: density rho (kg/m^3), bulk K and shear G moduli (Pa)."""

    rho: float
    K: float
    G: float

    @classmethod
    def from_constants(cls, rho: float, **moduli) -> "Material":
        """E.g. ``Material.from_constants(7800, E=210e9, nu=0.3)`` (any pair, fem.forms)."""
        from fem.forms import moduli_from

        if not float(rho) > 0.0:
            raise InputError(f"rho: density must be positive, got {rho!r}")
        return cls(float(rho), *moduli_from(**moduli))

    @property
    def lame(self) -> tuple[float, float]:
        """(lambda, mu) (Pa)."""
        return self.K - 2.0 * self.G / 3.0, self.G

    @property
    def vP(self) -> float:
        """P-wave speed sqrt((K + 4G/3)/rho) (m/s)."""
        return math.sqrt((self.K + 4.0 * self.G / 3.0) / self.rho)

    @property
    def vS(self) -> float:
        """S-wave speed sqrt(G/rho) (m/s)."""
        return math.sqrt(self.G / self.rho)


STEEL = Material(7800.0, 210e9 / (3 * (1 - 0.6)), 210e9 / 2.6)


def _material_list(material, material_of) -> tuple:
    """The solver's materials: (material,) or, with ``material_of``, the given sequence."""
    if material_of is None:
        if isinstance(material, (list, tuple)):
            raise InputError("material: several materials need material_of (each cell's index)")
        return (material,)
    if not callable(material_of):
        raise InputError(f"material_of: expected a callable of the cells' centroids, got {material_of!r}")
    mats = tuple(material) if not isinstance(material, Material) else (material,)
    if not mats or not all(hasattr(m, "rho") and hasattr(m, "lame") for m in mats):
        raise InputError(f"material: with material_of, a sequence of fem.explicit.Material, got {material!r}")
    return mats


def choose_kinematics(requested: str, initial_stress, large_rotations: bool) -> tuple[str, str]:
    """Resolve ``"auto" | "linear" | "hypoelastic"`` to a path, with the reason (see module)."""
    if requested not in ("auto", "linear", "hypoelastic"):
        raise InputError(f"kinematics: expected auto, linear or hypoelastic, got {requested!r}")
    if requested != "auto":
        return requested, "forced by the caller"
    if initial_stress is not None:
        return "hypoelastic", "an initial stress is given (it must rotate with the body)"
    if large_rotations:
        return "hypoelastic", "large rotations declared"
    return "linear", "no pre-stress, no large rotation: small strain suffices (monitored)"


class ExplicitSolver:
    """Explicit P1 elastodynamics participant (stable_dt / advance / state / coupling verbs).

    Args:
        msh: dolfinx tetrahedral mesh.
        material: Material.
        conditions: iterable of fem.bcs conditions (Fixed, Roller, Velocity, Traction,
            Pressure, Absorbing) on faces named in ``face_ids``.
        facet_tags: dolfinx MeshTags of dimension 2; face_ids: ``{name: tag}``.
        kinematics: "auto" (see module docstring), "linear" or "hypoelastic".
        rayleigh: (alpha (1/s), beta (s)) damping ``C = alpha M + beta K``.
        initial_stress: (3, 3) or (nc, 3, 3) Cauchy stress at t = 0 (Pa), hypoelastic only.
        large_rotations: hint for "auto".
        objective: False drops the Jaumann rotation (a non-objective update, for tests only).
        updated_geometry: False evaluates gradients on the reference mesh (tests only).
        backend: "numba" (per-step kernels) or "dolfinx" (Expression + assembled forms, the
            reference; slow).
        check_every: steps between the energy blow-up and linear-path gradient checks (the
            NaN check runs every step in serial, at least once per ``advance`` under MPI).
        weight: continuum energy weight w(x) in [0, 1] of an overlap (fem/weights.py):
            a callable of x (3, k) (m) returning (k,), or (nn,) local nodal values; masses,
            internal forces, stiffness, stable step, dashpots and energies are weighted.
            None (default): unweighted, at no cost.
        weight_floor: smallest nodal weight (default fem.weights.WEIGHT_FLOOR = 1e-6).
        weight_quadrature: None (w is the P1 interpolant of its nodal values) or a degree
            q >= 1 (a callable w sampled at the degree-q points of each cell).
        cell_tags, volume_ids: dolfinx MeshTags of dimension 3 and ``{name: tag}`` of the
            volume physical groups (e.g. ``TaggedMesh.cell_tags``, ``.volume_ids()``), for
            ``cells_in`` / ``nodes_in``.
        material_of: several materials (e.g. a coating on a substrate): ``material`` is then a
            sequence of Materials and ``material_of`` a callable of the cells' centroids
            (k, 3) (m) returning each cell's index into it (k,); density, moduli, stable
            step, dashpots and stresses are per cell (DG0), on both paths (the hypoelastic
            step gathers each cell's Lamé constants: fem.blocked.cell_lame). The hypoelastic
            path with several materials runs on the numba backend with updated geometry.
            None (default): one material.
        threads: numba threads of the hypoelastic step (fem/threaded.py: the rank's cells
            cut into that many contiguous parts, on top of MPI's ranks) and of the vector
            updates. 1 (default): the one-thread kernels, nothing parallel compiled. Results
            differ from one thread's by round-off at the nodes on the parts' cuts and in the
            energy sums; for a given count they are deterministic. The linear path's K u
            (PETSc) is not threaded.

    Attributes (public): ``u``, ``v`` dolfinx Functions (m, m/s; v at t - dt/2), ``sigma``
    (nc, 6) cell Cauchy stress (Pa, Voigt xx yy zz yz xz xy), ``t`` (s), ``step``, ``X``
    (nn, 3) node coordinates (m), ``m`` (3 nn,) lumped mass (kg, weighted if a weight is
    given), ``weight`` (fem.weights.ContinuumWeight or None), ``quality`` (mesh check),
    ``kinematics`` and ``kinematics_reason``.

    Coupling hooks (one step driven from outside, see ``kick``): ``kick(dt)`` ->
    ``get_velocities`` / ``get_synchronised_velocities`` / ``get_masses`` ->
    ``apply_impulses`` or ``set_velocities`` -> ``drift()``; ``step_forces()`` for
    per-step external nodal forces; ``locate_points`` for the point -> cell map.

    Raises:
        InputError: bad arguments, unknown face, degenerate (zero-volume) cell.
    """

    def __init__(self, msh, material: Material, conditions=(), facet_tags=None, face_ids=None,
                 *, kinematics="auto", rayleigh=(0.0, 0.0), initial_stress=None,
                 large_rotations=False, objective=True, updated_geometry=True,
                 backend="numba", check_every=20, weight=None, weight_floor=None,
                 weight_quadrature=None, cell_tags=None, volume_ids=None, threads=1,
                 material_of=None):
        from dolfinx import fem

        from fem import bcs, stable

        self.msh, self.comm = msh, msh.comm
        self.materials = _material_list(material, material_of)
        self.material = self.materials[0]      # the one material (the first of several)
        self.kinematics, self.kinematics_reason = choose_kinematics(
            kinematics, initial_stress, large_rotations)
        self._auto = kinematics == "auto"
        if self.kinematics == "linear" and initial_stress is not None:
            raise InputError("initial_stress: needs kinematics 'hypoelastic' (or 'auto')")
        if backend not in ("numba", "dolfinx"):
            raise InputError(f"backend: expected numba or dolfinx, got {backend!r}")
        self.alpha, self.beta = (float(r) for r in rayleigh)
        if self.alpha < 0 or self.beta < 0:
            raise InputError(f"rayleigh: coefficients must be >= 0, got {rayleigh!r}")
        self.objective, self.updated = bool(objective), bool(updated_geometry)
        self.backend, self.check_every = backend, max(1, int(check_every))
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
            raise InputError(f"threads: a whole number >= 1, got {threads!r}")
        self.threads = int(threads)
        if len(self.materials) > 1 and kinematics != "linear" and (
                backend != "numba" or not self.updated):
            raise InputError("material: several materials on the hypoelastic path need "
                             "backend='numba' and updated_geometry=True (the per-cell "
                             "constants are in the fused step only); or kinematics='linear'")

        self.V = fem.VectorFunctionSpace(msh, ("Lagrange", 1))
        self._setup_topology()
        self._setup_materials(material_of)
        self.cell_tags, self.volume_ids = cell_tags, dict(volume_ids or {})
        self._setup_weight(weight, weight_floor, weight_quadrature)
        self.quality = stable.check_cells(self.cells, self.X, self.vol6, self.comm)
        if self.quality["n_slivers"]:
            import warnings

            warnings.warn(f"mesh: {self.quality['n_slivers']} sliver cell(s), worst mean-ratio "
                          f"quality {self.quality['min_quality']:.3g} near "
                          f"{np.round(self.quality['worst_centroid'], 6).tolist()}; they lower "
                          "the stable time step", stacklevel=2)
        self.u, self.v = fem.Function(self.V, name="displacement"), fem.Function(self.V, name="velocity")
        self._f_int, self._f_ext, self._f_visc = (fem.Function(self.V) for _ in range(3))
        # numpy views of the Functions' storage, fixed for the solver's life: the step uses
        # these (each ``Function.x`` access builds a wrapper, ~0.7 us, ten per step)
        self._ua, self._va = self.u.x.array, self.v.x.array
        self._fia, self._fea, self._fva = (g.x.array for g in (self._f_int, self._f_ext,
                                                               self._f_visc))
        self._v_old = np.zeros_like(self.v.x.array)
        self._x = self.X.copy()            # current node positions X + u, (nn, 3) (m)
        self._user_force = np.zeros_like(self.v.x.array)
        self._setup_mass()
        lm, mu = self.material.lame
        self.lmbda, self.mu = lm, mu
        m0 = self.material
        self.boundary = bcs.build_boundary(self.V, facet_tags, face_ids or {}, conditions,
                                           m0.rho, m0.vP, m0.vS, self.vertex_to_node, self.X,
                                           self._cell_impedance)
        self._dashpot_c = self.boundary.dashpot_c
        if self.weight is not None and len(self.boundary.dashpot_nodes):
            # impedance of the weighted continuum: w rho c (nodal w)
            self._dashpot_c = (self.boundary.dashpot_c
                               * self.weight.nodal[self.boundary.dashpot_nodes][:, None, None])
        self.sigma = np.zeros((self.n_cells, 6))
        if initial_stress is not None:
            self.sigma[:] = _voigt(np.broadcast_to(np.asarray(initial_stress, float),
                                                   (self.n_cells, 3, 3)))
        self._K = None
        self._lam_max = None
        self._reference = None
        if backend == "dolfinx" and self.kinematics == "hypoelastic":
            from fem.reference import FormPath
            self._reference = FormPath(self)
        self.t, self.step, self._dt_last = 0.0, 0, 0.0
        self._dash_cache = None
        self._split = None             # open split step (kick done, drift pending)
        self._sync = None              # (theta, t) of the integer-level velocity
        self._step_force = None        # per-step external nodal forces (step_forces())
        self._impulse = None           # MPI: impulse buffer Function (apply_impulses)
        self._acc = np.zeros(3)        # accumulated works (int, ext, damp) up to level n-1/2
        self._first_half = None        # their first half-step at level 0 (subtracted)
        self._stored = 0.0             # stored elastic energy at the level of f_int
        self._e_ref = 0.0
        self.max_gradient = 0.0
        self._finite = True
        self._pending_failure = None
        self._output = None
        self._sub = None               # nodal subcycling (fem/subcycle.py), set_subcycling
        self._compute_internal_force(dt=0.0)

    # ---------------------------------------------------------------- set-up
    def _setup_topology(self):
        msh, V = self.msh, self.V
        top = msh.topology
        self.n_cells = top.index_map(3).size_local
        n_all = self.n_cells + top.index_map(3).num_ghosts
        dm = V.dofmap.list.array.reshape(-1, 4)
        self.cells = np.ascontiguousarray(dm[: self.n_cells], dtype=np.int32)
        # unsigned copy for the step kernel: numba then skips the negative-index wrap
        self._cells_u = self.cells.astype(np.uint32)
        imap = V.dofmap.index_map
        self.n_owned_nodes = imap.size_local
        self.n_nodes = imap.size_local + imap.num_ghosts
        self.X = np.ascontiguousarray(V.tabulate_dof_coordinates()[: self.n_nodes, :3])
        top.create_connectivity(3, 0)
        c2v = top.connectivity(3, 0).array.reshape(-1, 4)[:n_all]
        self.vertex_to_node = np.empty(top.index_map(0).size_local + top.index_map(0).num_ghosts,
                                       dtype=np.int32)
        self.vertex_to_node[c2v.ravel()] = dm[:n_all].ravel()
        gdm = msh.geometry.dofmap.array.reshape(-1, 4)[:n_all]
        self.geom_to_node = np.empty(msh.geometry.x.shape[0], dtype=np.int32)
        self.geom_to_node[gdm.ravel()] = dm[:n_all].ravel()
        self.vol6 = kernels.signed_volumes6(self.cells, self.X)   # signed 6 V (m^3)
        self.sign6 = np.sign(self.vol6)
        self._parted = None            # the threaded hypoelastic step (threads > 1)
        self._vectors = kernels            # velocity_update, displacement_update_and_power
        if self.threads > 1:
            from fem.threaded import PartedStep
            self._parted = self._vectors = PartedStep(self._cells_u, self.n_nodes,
                                                      self.threads)

    def _setup_materials(self, material_of):
        """One material: plain constants. Several: each local cell's index (owned and
        ghost cells, by centroid), DG0 Functions of rho, K, G for the forms and the
        cells' impedances for the dashpots."""
        self.cell_material = None           # (n_all,) index into self.materials, or None
        self._lame_cells = None             # several materials: fem.blocked.cell_lame's (table, index)
        self._material_cells = None         # several materials: each one's owned cells (index arrays)
        self._rho, self._Kc, self._Gc = self.material.rho, self.material.K, self.material.G
        self._cell_impedance = None
        if material_of is None:
            return
        from dolfinx import fem

        top = self.msh.topology
        n_all = self.n_cells + top.index_map(3).num_ghosts
        gdm = self.msh.geometry.dofmap.array.reshape(-1, 4)[:n_all]
        centroids = self.msh.geometry.x[gdm].mean(axis=1)
        try:
            idx = np.asarray(material_of(centroids))
        except Exception as exc:      # a user callable: say which argument failed
            raise InputError(f"material_of: the callable failed on the cells' centroids: {exc}") from exc
        if idx.shape != (n_all,) or not np.issubdtype(idx.dtype, np.integer):
            raise InputError(f"material_of: expected ({n_all},) integer indices, got shape "
                             f"{idx.shape} of {idx.dtype}")
        if idx.size and (idx.min() < 0 or idx.max() >= len(self.materials)):
            raise InputError(f"material_of: indices must lie in 0..{len(self.materials) - 1}, "
                             f"got {int(idx.min())}..{int(idx.max())}")
        self.cell_material = idx.astype(np.int64)
        Q = fem.FunctionSpace(self.msh, ("DG", 0))
        cell_dof = Q.dofmap.list.array[:n_all]
        funcs = []
        for attr in ("rho", "K", "G"):
            f = fem.Function(Q, name=attr)
            f.x.array[cell_dof] = np.array([getattr(m, attr) for m in self.materials])[idx]
            funcs.append(f)
        self._rho, self._Kc, self._Gc = funcs
        tab = np.array([[m.rho * m.vS, m.rho * (m.vP - m.vS)] for m in self.materials])
        self._cell_impedance = tab[idx]
        from fem.blocked import cell_lame
        self._lame_cells = cell_lame([m.lame for m in self.materials], idx[: self.n_cells])
        self._material_cells = [np.flatnonzero(idx[: self.n_cells] == k)
                                for k in range(len(self.materials))]

    def _setup_weight(self, weight, floor, quadrature):
        """The continuum weight (fem/weights.py) and the per-cell force weights: the kernels'
        orientation signs scaled by the cell weight (forces and stored energy are linear in
        it); without a weight the unscaled signs, so the unweighted step is unchanged."""
        from fem.weights import WEIGHT_FLOOR, continuum_weight

        self.weight = None
        self._sign6_force = self.sign6
        if weight is None:
            return
        if not self.updated:
            raise InputError("weight: needs updated_geometry=True (the reference-geometry test "
                             "path has no weighted force)")
        self.weight = continuum_weight(self.V, self.cells, self.X, weight,
                                       WEIGHT_FLOOR if floor is None else floor, quadrature)
        self._sign6_force = self.sign6 * self.weight.cell

    def _setup_mass(self):
        from fem.forms import lumped_mass

        rho = self._rho
        w = self.weight
        if w is not None and w.p1_function is None:      # quadrature-sampled weight
            if self.cell_material is not None:
                raise InputError("weight_quadrature: not with several materials (use the "
                                 "P1 weight, weight_quadrature=None)")
            from dolfinx import fem

            self._m_vec = fem.Function(self.V).vector.copy()
            with self._m_vec.localForm() as ml:
                ml.array[:] = np.repeat(rho * w.node_volume, 3)
        else:
            self._m_vec = lumped_mass(self.V, rho if w is None else rho * w.p1_function[0])
        with self._m_vec.localForm() as ml:      # owned + ghost entries (ghosts up to date)
            self.m = ml.array.copy()
        self.inv_m = 1.0 / self.m

    def set_subcycling(self, k: int, dt: float, fine=(), coarse=None,
                       safety: float | None = None) -> dict:
        """Step the nodes that can take it with ``k dt`` and the rest with ``dt``
        (fem/subcycle.py: nodal partition, leapfrog; every later step must be ``dt``).

        Args:
            k: coarse steps are k fine steps (k = 1: the plain step, through the same path).
            dt: the fine step (s), ≤ ``stable_dt()``.
            fine: node indices kept on the fine step whatever their cells (e.g. a coupling's
                overlap nodes).
            coarse: optional (n_nodes,) boolean mask of coarse nodes, instead of the
                default: the nodes whose Gershgorin rows allow ``k dt`` with the margin
                ``safety`` (default subcycle.default_safety(k); subcycle.coarse_nodes_for).
        Returns ``summary()["subcycling"]``: k, the node counts, the coarse dofs' limit.

        Raises:
            InputError: MPI, threads, Rayleigh damping, the hypoelastic path, dashpots on
                fine nodes, imposed non-zero velocities, an open split step, a step above
                either limit.
        """
        from fem.subcycle import Subcycle, coarse_nodes_for

        if self.comm.size > 1 or self.threads > 1:
            raise InputError("subcycling: serial, one thread (MPI and threads not supported)")
        if self.alpha or self.beta:
            raise InputError("subcycling: not with Rayleigh damping")
        if self.kinematics != "linear":
            raise InputError("subcycling: the linear path only (kinematics 'linear' or 'auto' "
                             f"before a switch), the solver is on {self.kinematics!r}")
        if self._split is not None:
            raise InputError("subcycling: a split step is open; call drift() first")
        self._check_dt(dt)
        if coarse is None:
            from fem.subcycle import default_safety
            coarse = coarse_nodes_for(self, k * dt, fine,
                                      default_safety(k) if safety is None else safety)
        else:
            coarse = np.asarray(coarse, dtype=bool).copy()
            coarse[np.asarray(fine, dtype=np.int64)] = False
        if k > 1 and not np.any(coarse):
            raise InputError(f"subcycling: no node can take {k} x {dt:.4g} s (its cells are too "
                             "small for it); use fewer substeps or coarser far-field elements")
        sub = Subcycle(self, coarse, k)
        sub.set_dt(dt)
        self._sub = sub
        return self.summary()["subcycling"]

    def stiffness(self):
        """Assembled free-free small-strain stiffness K (PETSc Mat, N/m), built on demand."""
        if self._K is None:
            from dolfinx import fem
            from dolfinx.fem import petsc as fpetsc

            from fem.forms import stiffness_form

            self._K = fpetsc.assemble_matrix(fem.form(stiffness_form(
                self.V, self._Kc, self._Gc, self._weight_ufl())))
            self._K.assemble()
        return self._K

    def _weight_ufl(self):
        """The weight as a UFL scalar for the weighted forms, or None."""
        return None if self.weight is None else self.weight.cell_function

    def set_mass_damping(self, alpha: float) -> None:
        """Change the mass-proportional damping ``alpha`` (1/s) of ``C = alpha M + beta K``
        for the following steps (e.g. on while a preload settles, off for the measurement).
        The stable step does not depend on it."""
        alpha = float(alpha)
        if not (alpha >= 0.0 and math.isfinite(alpha)):
            raise InputError(f"rayleigh: alpha must be a finite value >= 0, got {alpha!r}")
        self.alpha = alpha
        self._dash_cache = None

    # ---------------------------------------------------------------- stable step
    def stable_dt(self, current_geometry: bool = False) -> float:
        """Critical step 2/omega_max of the assembled operators (s), reduced for beta damping.

        Args:
            current_geometry: re-evaluate on the deformed mesh X + u (hypoelastic runs with
                large strain: compressed cells lower the limit); the new limit then applies
                to later ``advance`` calls. Default: the reference mesh (computed once).
        """
        from fem import stable

        if current_geometry:
            self._lam_max = self._lam_max_current()
        if self._lam_max is None:
            self._lam_max = stable.max_eigenvalue(self.stiffness(), self._m_vec, self.comm)
        return stable.critical_dt(self._lam_max, self.beta)

    def _lam_max_current(self) -> float:
        """lambda_max(M^-1 K) with K assembled on the current configuration (1/s^2)."""
        from dolfinx import fem
        from dolfinx.fem import petsc as fpetsc

        from fem import stable
        from fem.forms import stiffness_form

        geom = self.msh.geometry.x
        saved = geom.copy()
        geom[:] = saved + self.u.x.array.reshape(-1, 3)[self.geom_to_node]
        try:
            K = fpetsc.assemble_matrix(fem.form(stiffness_form(
                self.V, self._Kc, self._Gc, self._weight_ufl())))
            K.assemble()
        finally:
            geom[:] = saved
        lam = stable.max_eigenvalue(K, self._m_vec, self.comm)
        K.destroy()
        return lam

    def _check_dt(self, dt):
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise InputError(f"dt: must be a positive number of seconds, got {dt!r}")
        limit = self.stable_dt()
        if dt > limit:
            raise InputError(f"dt: requested {dt:.6g} s exceeds the stable limit {limit:.6g} s "
                             "(2/omega_max of M^-1 K); use dt <= stable_dt()")

    # ---------------------------------------------------------------- forces
    def _compute_internal_force(self, dt):
        """f_int (and f_visc) at the new level; an inverted cell is raised only after the
        collective ghost sums, so that every rank takes part in them."""
        f = self._f_int
        bad = -1
        if self.kinematics == "linear" and self._sub is not None and self._sub.phase:
            sub = self._sub                # between coarse levels: the fine dofs' rows only
            self._fia[sub.fine_dofs] = sub.K_fine @ self._ua
        elif self.kinematics == "linear":
            self.stiffness().mult(self.u.vector, f.vector)
            if self.comm.size > 1:
                from petsc4py import PETSc

                f.vector.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            n = 3 * self.n_owned_nodes
            self._stored = 0.5 * float(np.dot(self._ua[:n], self._fia[:n]))
        elif self._reference is None and self.updated:
            fa = self._fia
            fa.fill(0.0)
            # dt = 0 (start, restore): forces only; they depend on x and sigma, not on v
            v2 = self._va.reshape(-1, 3) if dt > 0.0 else np.zeros_like(self._x)
            step = (kernels.hypoelastic_step_force_blocked if self._parted is None
                    else self._parted)
            # lame None (one material) compiles the one-material step alone
            bad, self._stored = step(self._cells_u, self._x, v2, dt, self.lmbda, self.mu,
                                     self._sign6_force, self.sigma, fa.reshape(-1, 3),
                                     self.objective, lame=self._lame_cells)
            if self.comm.size > 1:
                _sum_ghosts(f)
        else:
            u2 = self._ua.reshape(-1, 3)
            if dt > 0.0:
                bad = self._update_stress(dt)
            f.x.array[:] = 0.0
            if self._reference is not None:
                self._stored = self._reference.internal_force(self.sigma, f)
            else:
                self._stored = kernels.internal_force(self.cells, self.X, u2, self.sigma,
                                                      f.x.array.reshape(-1, 3), self.updated,
                                                      self.lmbda, self.mu)
            _sum_ghosts(f)
        if self.beta > 0.0:
            self._viscous_force()
        if bad >= 0:
            self._inverted(bad)

    def _update_stress(self, dt):
        """sigma^n -> sigma^{n+1}; returns the first inverted cell or -1."""
        u2, v2 = self.u.x.array.reshape(-1, 3), self.v.x.array.reshape(-1, 3)
        if self._reference is not None:
            bad = self._reference.stress_update(dt, self.sigma)
        else:
            bad = kernels.stress_update_jaumann(self.cells, self.X, u2, v2, dt, self.lmbda,
                                                self.mu, self.sign6, self.sigma,
                                                self.objective, self.updated)
        return bad

    def _inverted(self, bad):
        u2 = self.u.x.array.reshape(-1, 3)
        c = self.X[self.cells[bad]].mean(axis=0) + u2[self.cells[bad]].mean(axis=0)
        raise NumericalError(
                f"step {self.step}: cell {bad} (rank {self.comm.rank}) at "
                f"{np.round(c, 6).tolist()} inverted, degenerate or non-finite; likely cause: "
                "excessive distortion (load too large for the mesh), an unstable time step or "
                "a non-finite position/velocity")

    def _viscous_force(self):
        """Stiffness-proportional damping force beta K v^{n+1/2} (lagged by half a step)."""
        from petsc4py import PETSc

        fv = self._f_visc
        if self.kinematics == "linear":
            self.stiffness().mult(self.v.vector, fv.vector)
            fv.vector.scale(self.beta)
            fv.vector.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        else:
            # beta C:D as a viscous stress on the current configuration (rotation-free)
            sv = np.empty_like(self.sigma)
            self._per_material(sv, kernels.viscous_stress, lambda cells, lm, mu, out:
                               (cells, self.X, self.u.x.array.reshape(-1, 3),
                                self.v.x.array.reshape(-1, 3), self.beta, lm, mu, out,
                                self.updated))
            if self.weight is not None:
                sv *= self.weight.cell[:, None]
            fv.x.array[:] = 0.0
            kernels.internal_force(self.cells, self.X, self.u.x.array.reshape(-1, 3), sv,
                                   fv.x.array.reshape(-1, 3), self.updated, self.lmbda, self.mu)
            _sum_ghosts(fv)

    def _external_force(self, t):
        f = self._fea
        f[:] = self._user_force
        for weights, pulse in self.boundary.loads:
            f += weights * (1.0 if pulse is None else pulse(t))

    def _dashpot_operators(self, dt):
        """Per dashpot node (k,3,3): A = (m(1+a dt/2) I + dt/2 C)^-1, B = m(1-a dt/2) I - dt/2 C."""
        if self._dash_cache is None or self._dash_cache[0] != dt:
            b = self.boundary
            mk = self.m[3 * b.dashpot_nodes][:, None, None] * np.eye(3)
            A = np.linalg.inv(mk * (1 + 0.5 * self.alpha * dt) + 0.5 * dt * self._dashpot_c)
            B = mk * (1 - 0.5 * self.alpha * dt) - 0.5 * dt * self._dashpot_c
            self._dash_cache = (dt, A, B)
        return self._dash_cache[1:]

    # ---------------------------------------------------------------- time stepping
    def advance(self, dt: float, n_steps: int = 1) -> None:
        """Advance ``n_steps`` central-difference steps of ``dt`` seconds.

        dt may change between calls (v then advances by the mean of the old and new step);
        keep changes rare: frequent step changes near the limit are parametrically unstable
        for any central-difference variant, and the energy balance is exact only at
        constant dt.

        Raises:
            InputError: dt not positive or above ``stable_dt()`` (the message names the limit).
            NumericalError: NaN/overflow, energy blow-up, an inverted cell, or (linear path)
                a displacement gradient beyond the small-strain limit; names step and place.
        """
        self._check_dt(dt)
        if int(n_steps) < 0:
            raise InputError(f"n_steps: must be >= 0, got {n_steps!r}")
        if self._split is not None:
            raise InputError("advance: a split step is open (kick without drift); call drift()")
        serial = self.comm.size == 1
        for _ in range(int(n_steps)):
            self._after_step(self._step(dt))
        if not serial and n_steps:
            self._check_health(self._pending_failure, False)   # collective, once per call

    def _after_step(self, failure):
        """Failure record, health checks and output after a step (fused or split)."""
        if failure and self._pending_failure is None:
            self._pending_failure = failure     # the first report names its step
        full = self.step % self.check_every == 0
        # serial: stop at once; MPI: only at collective check points (a rank that
        # failed alone must not enter a collective the others skip)
        if full or (self.comm.size == 1 and (failure or not self._finite)):
            self._check_health(self._pending_failure, full)
        if self._output is not None and self.step % self._output.every == 0:
            self._output.write(self)

    # ---------------------------------------------------------------- split step (coupling)
    def kick(self, dt: float) -> None:
        """First half of one step, for a coupling loop: f_ext^n (loads, held nodal forces and
        ``step_forces()``), the trial half-step velocity v*^{n+1/2} from the forces of level
        n, dashpots and imposed velocities. Then the caller may read velocities
        (``get_velocities``), correct them (``apply_impulses``, ``correct_velocities``,
        ``set_velocities``) and must call ``drift()``. ``kick`` + ``drift`` without a
        correction is bit-identical to ``advance(dt, 1)``.

        Raises:
            InputError: dt invalid or above ``stable_dt()``; a split step already open.
        """
        if self._split is not None:
            raise InputError("kick: the previous split step is still open; call drift() first")
        self._check_dt(dt)
        self._kick(dt)

    def drift(self, dt: float | None = None) -> None:
        """Second half of the step opened by ``kick``: imposed velocities re-applied if the
        velocities were corrected, u^{n+1} = u^n + dt v^{n+1/2}, energies, f_int^{n+1}, the
        health checks and output of ``advance``. ``dt``, if given, must be the kick's.

        Collective under MPI (one NaN check per call, as ``advance`` makes once per call).

        Raises:
            InputError: no open split step, or a different dt.
            NumericalError: as ``advance``.
        """
        if self._split is None:
            raise InputError("drift: no open split step; call kick(dt) first")
        if dt is not None and dt != self._split[0]:
            raise InputError(f"drift: dt {dt!r} differs from the kick's {self._split[0]!r}")
        self._after_step(self._drift())
        if self.comm.size > 1:
            self._check_health(self._pending_failure, False)

    def get_velocities(self, nodes, out: np.ndarray) -> np.ndarray:
        """Half-step velocities of ``nodes`` (k,) into ``out`` (k, 3) (m/s), no allocation:
        after ``kick`` the trial (or corrected) v^{n+1/2}, otherwise v at t - dt/2."""
        subset.gather(self._va, nodes, out)
        return out

    def get_synchronised_velocities(self, nodes, out: np.ndarray) -> float:
        """Velocities of ``nodes`` at the integer level into ``out`` (k, 3) (m/s); returns
        that level's time (s): t^n = ``self.t`` after ``kick``, ``self.t - dt`` after a
        whole step. ``v^n = v^{n-1/2} + theta (v^{n+1/2} - v^{n-1/2})`` with
        ``theta = dt_old / (dt_old + dt)``: the central-difference value (the mean of the
        two half steps at constant dt; after a kick it uses the trial v*).

        Raises:
            InputError: before the first kick.
        """
        if self._sync is None:
            raise InputError("get_synchronised_velocities: no step taken yet")
        theta, t = self._sync
        subset.gather_synchronised(self._va, self._v_old, theta, nodes, out)
        return t

    def get_masses(self, nodes, out: np.ndarray) -> np.ndarray:
        """Lumped (weighted) nodal masses M̃_I of ``nodes`` into ``out`` (k,) (kg)."""
        np.take(self.m[0::3], nodes, out=out)
        return out

    def get_inverse_masses(self, nodes, out: np.ndarray) -> np.ndarray:
        """Inverse masses per dof of ``nodes`` into ``out`` (k, 3) (1/kg), 0 on dofs with
        an imposed velocity (fixed, rollers, velocity conditions): a correction there is
        undone by the constraint, so the coupling must see them as infinitely heavy."""
        if not hasattr(self, "_inv_m_free"):
            self._inv_m_free = self.inv_m.copy()
            self._inv_m_free[self.boundary.prescribed_dofs] = 0.0
        subset.gather(self._inv_m_free, nodes, out)
        return out

    def apply_impulses(self, nodes, impulses: np.ndarray) -> None:
        """Between ``kick`` and ``drift``: add impulses J (k, 3) (N s) to ``nodes`` (k,),
        ``v += J / M̃``. Booked as the external force ``J / dt_v`` of this step (so
        ``energies()`` counts their work as external work). Contributions to a node from
        several entries, or under MPI from several ranks (ghost copies), add up; under MPI
        the call is collective (ghost sums), without MPI allocation-free.

        Raises:
            InputError: outside an open split step.
        """
        force_per_impulse = self._open_split("apply_impulses")
        if self.comm.size == 1:
            subset.apply_impulses(self._va, self._fea, self.inv_m, nodes, impulses,
                                  force_per_impulse)
            return
        from petsc4py import PETSc

        if self._impulse is None:
            from dolfinx import fem

            self._impulse = fem.Function(self.V)
        J = self._impulse
        subset.scatter_add(J.x.array, nodes, impulses)
        J.vector.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        J.vector.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        subset.apply_impulse_field(self._va, self._fea, self.inv_m, J.x.array,
                                   force_per_impulse)

    def correct_velocities(self, nodes, dv: np.ndarray) -> None:
        """Between ``kick`` and ``drift``: ``v += dv`` (k, 3) (m/s) on ``nodes``, booked like
        ``apply_impulses`` with J = M̃ dv. Under MPI only owned nodes' entries count (a
        ghost's entry is ignored; its owner's correction is copied to it): collective."""
        self._set_or_correct("correct_velocities", nodes, dv, add=True)

    def set_velocities(self, nodes, values: np.ndarray) -> None:
        """Between ``kick`` and ``drift``: ``v = values`` (k, 3) (m/s) on ``nodes``, booked
        like ``correct_velocities``; the same ownership rule under MPI (collective)."""
        self._set_or_correct("set_velocities", nodes, values, add=False)

    def _set_or_correct(self, who, nodes, values, add):
        force_per_impulse = self._open_split(who)
        if add:
            subset.correct_velocities(self._va, self._fea, self.m, nodes, values,
                                      force_per_impulse, self.n_owned_nodes)
        else:
            subset.set_velocities(self._va, self._fea, self.m, nodes, values,
                                  force_per_impulse, self.n_owned_nodes)
        if self.comm.size > 1:
            from petsc4py import PETSc

            for f in (self.v, self._f_ext):
                f.vector.ghostUpdate(addv=PETSc.InsertMode.INSERT,
                                     mode=PETSc.ScatterMode.FORWARD)

    def _open_split(self, who):
        if self._split is None:
            raise InputError(f"{who}: only between kick(dt) and drift()")
        self._split[3] = True
        return self._split[2]

    def step_forces(self) -> np.ndarray:
        """Buffer (nn, 3) of external nodal forces (N) for the next step only: write (or add)
        into it before ``kick``/``advance``; the step adds it to f_ext (under MPI, entries
        on ghost nodes are summed into their owners) and zeroes it. Held loads and
        ``set_nodal_forces`` are unaffected. The first call creates it (collective under
        MPI: call it on every rank); until then the step has no such term."""
        if self._step_force is None:
            from dolfinx import fem

            self._step_force = fem.Function(self.V, name="step_force")
            self._step_force_a = self._step_force.x.array
        return self._step_force_a.reshape(-1, 3)

    def _add_step_forces(self):
        if self.comm.size > 1:
            from petsc4py import PETSc

            vec = self._step_force.vector
            vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            vec.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        subset.add_and_clear(self._fea, self._step_force_a)

    def locate_points(self, points, **kwargs):
        """Host cells, node ids and P1 weights of reference points (n, 3) (m); see
        ``fem.locate.locate_points`` (collective under MPI)."""
        from fem.locate import locate_points

        return locate_points(self.msh, self.cells, self.X, points, **kwargs)

    def cells_in(self, volume: str) -> np.ndarray:
        """Owned cell indices (int32) of the volume physical group ``volume``."""
        from fem.mesh_io import group_cells

        return group_cells(self.cell_tags, self._volume_tag(volume), self.n_cells)

    def nodes_in(self, volume: str) -> np.ndarray:
        """Local node indices (int32, owned + ghost) of the cells of group ``volume``."""
        from fem.mesh_io import group_nodes

        dm = self.V.dofmap.list.array.reshape(-1, 4)
        return group_nodes(self.cell_tags, self._volume_tag(volume), dm)

    def _volume_tag(self, volume):
        if self.cell_tags is None:
            raise InputError("volume: the solver was made without cell_tags / volume_ids")
        if volume not in self.volume_ids:
            import difflib

            close = difflib.get_close_matches(volume, list(self.volume_ids), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise InputError(f"volume: unknown volume group '{volume}'{hint}; known: "
                             f"{', '.join(sorted(self.volume_ids)) or 'none'}")
        return self.volume_ids[volume]

    def kinematic_step(self, u_next, dt: float) -> None:
        """Impose the motion of every node for one step: ``u^{n+1} = u_next`` (flat, m) with
        ``v^{n+1/2} = (u_next - u^n) / dt``; stress and internal force follow.

        For regions whose kinematics another participant prescribes, and for the objectivity
        tests (a rigid rotation of a pre-stressed block). No energy bookkeeping is done.
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise InputError(f"dt: must be a positive number of seconds, got {dt!r}")
        u_next = np.asarray(u_next, dtype=float).reshape(self.u.x.array.shape)
        self._v_old[:] = self.v.x.array
        self.v.x.array[:] = (u_next - self.u.x.array) / dt
        self.u.x.array[:] = u_next
        self._x[:] = self.X + u_next.reshape(-1, 3)
        self.t, self.step, self._dt_last = self.t + dt, self.step + 1, dt
        self._compute_internal_force(dt)

    def _step(self, dt):
        self._kick(dt)
        return self._drift()

    def _kick(self, dt):
        """Steps 1-3 of the module docstring: f_ext^n, v^{n+1/2}, velocity conditions."""
        if self._sub is not None:
            return self._kick_subcycled(dt)
        t = self.t
        v, vo = self._va, self._v_old
        fi, fe, fv = self._fia, self._fea, self._fva
        self._kick_loads(t)
        # variable steps: v lives at half levels, so its increment spans the mean of the
        # previous and the new step (Belytschko, Liu & Moran, box 6.1); equal steps: dt
        dt_v = 0.5 * (self._dt_last + dt) if self._dt_last > 0.0 else dt
        ha = 0.5 * self.alpha * dt_v
        c_new = 1.0 / (1.0 + ha)
        self._vectors.velocity_update(
            v, vo, fi, fe, fv, self.inv_m, dt_v, 1.0 - ha, c_new)
        self._dashpots(dt_v, v, vo, fi, fe, fv)
        self._impose_velocities(t + 0.5 * dt, v)
        # (dt, dt_v, force booked per unit impulse (1/s), corrected?)
        self._split = [dt, dt_v, 1.0 / (dt_v * c_new), False]
        # integer level t^n: v^n = v^{n-1/2} + theta (v^{n+1/2} - v^{n-1/2}), theta =
        # dt_old / (dt_old + dt) = (2 dt_v - dt) / (2 dt_v) (1/2 at constant dt)
        self._sync = ((2.0 * dt_v - dt) / (2.0 * dt_v), t)

    def _kick_loads(self, t):
        """f_ext at level t: loads, held nodal forces and ``step_forces()``."""
        self._external_force(t)
        if self._step_force is not None:
            self._add_step_forces()

    def _kick_subcycled(self, dt):
        """The kick of a subcycled step (fem/subcycle.py): fine dofs with dt, coarse dofs
        with k dt on a coarse level (and their dashpots), nothing else for them between."""
        from fem.subcycle import velocity_update_subset

        sub = self._sub
        sub.set_dt(dt)
        t = self.t
        v, vo = self._va, self._v_old
        fi, fe, fv = self._fia, self._fea, self._fva
        self._kick_loads(t)
        if sub.phase == 0:
            velocity_update_subset(v, vo, fi, fe, self.inv_m, sub.k * dt, sub.coarse_dofs)
            self._dashpots(sub.k * dt, v, vo, fi, fe, fv)
        velocity_update_subset(v, vo, fi, fe, self.inv_m, dt, sub.fine_dofs)
        self._impose_velocities(t + 0.5 * dt, v)
        self._split = [dt, dt, 1.0 / dt, False]
        self._sync = (0.5, t)

    def _drift_subcycled(self):
        """The drift of a subcycled step: every node moves with dt; the works over each
        dof's own kick span; the energies' level only on a coarse level; the next forces."""
        from fem.subcycle import update_and_power_spans

        sub = self._sub
        dt, _, _, corrected = self._split
        self._split = None
        t = self.t
        v, vo = self._va, self._v_old
        if corrected:
            self._impose_velocities(t + 0.5 * dt, v)
        level = sub.phase == 0
        extra = None
        if level:
            kd = sub.k * dt
            extra = self._constraint_works(kd, kd, kd, v, vo, self._fia, self._fea, self._fva)
        span = sub.span_coarse_level if level else sub.span_fine_level
        stored_n = self._stored
        ke, w, vv = update_and_power_spans(self._ua, self._x.reshape(-1), v, vo, self._fia,
                                           self._fea, self.m, span, 3 * self.n_owned_nodes)
        if extra is not None:
            w[2:6] += extra
        self._finite = np.isfinite(vv)
        halves = w[0::2], w[1::2]
        if self._first_half is None:
            self._first_half = halves[0]
            self._initial_local = (ke, stored_n)
        if level:
            self._energy_level = dict(kinetic=ke, works=self._acc + halves[0] - self._first_half,
                                      stored=stored_n, t=t)
        self._acc = self._acc + halves[0] + halves[1]
        self.t, self.step, self._dt_last = t + dt, self.step + 1, dt
        sub.phase = (sub.phase + 1) % sub.k
        return self._forces_of_next_level(dt)

    def _drift(self):
        """Steps 4-6: u^{n+1}, energies, f_int^{n+1}; returns a failure message or None."""
        if self._sub is not None:
            return self._drift_subcycled()
        dt, dt_v, _, corrected = self._split
        self._split = None
        t = self.t
        v, vo = self._va, self._v_old
        fi, fe, fv = self._fia, self._fea, self._fva
        stored_n = self._stored
        if corrected:                    # imposed velocities win over coupling corrections
            self._impose_velocities(t + 0.5 * dt, v)
        dt_old = self._dt_last if self._dt_last > 0.0 else dt
        extra = self._constraint_works(dt_v, dt_old, dt, v, vo, fi, fe, fv)
        ke, w, vv = self._vectors.displacement_update_and_power(
            self._ua, self._x.reshape(-1), v, vo, fi, fe, fv, self.m, dt_old, dt,
            self.alpha, 3 * self.n_owned_nodes)
        if extra is not None:
            w[2:6] += extra
        self._finite = math.isfinite(vv)
        halves = w[0::2], w[1::2]        # (int, ext, damp) a- and b-halves; w is fresh
        if self._first_half is None:
            self._first_half = halves[0]
            self._initial_local = (ke, stored_n)
        self._energy_level = dict(kinetic=ke, works=self._acc + halves[0] - self._first_half,
                                  stored=stored_n, t=t)
        self._acc = self._acc + halves[0] + halves[1]
        self.t, self.step, self._dt_last = t + dt, self.step + 1, dt
        return self._forces_of_next_level(dt)

    def _forces_of_next_level(self, dt):
        """f_int of the level just reached; a failure message (or None) instead of raising,
        so that the caller's health checks report it with the step."""
        try:
            self._compute_internal_force(dt)
        except NumericalError as exc:
            return str(exc)
        return None

    def _dashpots(self, dt, v, vo, fi, fe, fv):
        """Implicit dashpot velocities on absorbing nodes (numba; none: nothing to do)."""
        b = self.boundary
        if len(b.dashpot_nodes):
            A, B = self._dashpot_operators(dt)
            kernels.dashpot_velocities(b.dashpot_nodes, A, B, v, vo, fi, fe, fv, dt)

    def _impose_velocities(self, t_half, v):
        b = self.boundary
        v[b.zero_dofs] = 0.0
        for dofs, vals, pulse in b.velocity:
            v[dofs] = vals * (1.0 if pulse is None else pulse(t_half))

    def _constraint_works(self, dt_v, dt_old, dt, v, vo, fi, fe, fv):
        """Half-step works (ext a, ext b, damp a, damp b) of reactions and dashpots (J, owned);
        None when there are neither."""
        b, p = self.boundary, self._prescribed
        if not len(b.dashpot_nodes) and not len(p):
            return None
        return kernels.constraint_works(b.dashpot_nodes, self._dashpot_c, p, v, vo, fi, fe, fv,
                                        self.m, self.alpha, dt_v, dt_old, dt,
                                        3 * self.n_owned_nodes, self._f_dash, self._reaction)

    @property
    def _prescribed(self):
        if not hasattr(self, "_prescribed_cache"):
            self._prescribed_cache = self.boundary.prescribed_dofs.astype(np.int64)
            self._reaction = np.zeros_like(self.v.x.array)
            self._f_dash = np.zeros_like(self.v.x.array)   # non-zero on dashpot dofs only
        return self._prescribed_cache

    # ---------------------------------------------------------------- failure detection
    def _check_health(self, failure, full=True):
        """Collective check: NaN (always), energy blow-up and linear-path validity (``full``);
        raises NumericalError naming step, place and likely cause."""
        from mpi4py import MPI

        msg = failure if self._finite else self._nan_message()
        flags = self.comm.allreduce(1 if msg else 0, op=MPI.SUM)
        if flags:
            raise NumericalError(msg or f"step {self.step}: failure on another rank")
        if not full or not self.step:
            return
        e = self.energies()
        if e is not None:
            total = abs(e["kinetic"]) + abs(e["stored_elastic"])
            self._e_ref = max(self._e_ref, e["initial"] + max(e["external_work"], 0.0))
            if total > BLOWUP_FACTOR * self._e_ref + 1e-20:
                i = int(np.argmax(np.abs(self.v.x.array[: 3 * self.n_owned_nodes]))) // 3
                raise NumericalError(
                    f"step {self.step} (t={self.t:.6g} s): energy blow-up, {total:.3e} J against "
                    f"{self._e_ref:.3e} J supplied; fastest node {i} at "
                    f"{np.round(self.X[i], 6).tolist()}; likely cause: {self._likely_cause()}")
        if self.kinematics == "linear":
            g = self.comm.allreduce(kernels.max_displacement_gradient(
                self.cells, self.X, self.u.x.array.reshape(-1, 3)), op=MPI.MAX)
            self.max_gradient = max(self.max_gradient, g)
            if self._auto and g > AUTO_SWITCH_GRADIENT and self._sub is not None:
                raise NumericalError(
                    f"step {self.step}: displacement gradient {g:.3g} beyond the linear path's "
                    f"{AUTO_SWITCH_GRADIENT:g}; a subcycled solver stays on the linear path "
                    "(fem/subcycle.py): run without subcycling")
            if self._auto and g > AUTO_SWITCH_GRADIENT:
                self._switch_to_hypoelastic(g)
            elif g > LINEAR_GRADIENT_LIMIT:
                fix = "kinematics='hypoelastic' (or 'auto')"
                raise NumericalError(
                    f"step {self.step}: displacement gradient {g:.3g} exceeds the small-strain "
                    f"limit {LINEAR_GRADIENT_LIMIT:g} of the linear path; run with {fix}")

    def _switch_to_hypoelastic(self, gradient):
        """Auto mode: leave the linear path for the hypoelastic one at the current state."""
        u3 = self.u.x.array.reshape(-1, 3)
        self._per_material(self.sigma, kernels.small_strain_stress,
                           lambda cells, lm, mu, out: (cells, self.X, u3, lm, mu, out))
        self.kinematics = "hypoelastic"
        self.kinematics_reason = (f"switched from linear at step {self.step}: displacement "
                                  f"gradient {gradient:.2g} > {AUTO_SWITCH_GRADIENT:g}")
        if self.backend == "dolfinx" and self._reference is None:
            from fem.reference import FormPath
            self._reference = FormPath(self)
        self._compute_internal_force(dt=0.0)

    def _likely_cause(self):
        limit = self.stable_dt()
        if self._dt_last > 0.98 * limit:
            return f"time step {self._dt_last:.4g} s at the stability limit {limit:.4g} s"
        if not np.all(np.isfinite(self._f_ext.x.array)):
            return "non-finite external or coupling force"
        return "non-finite state (e.g. injected by a coupling partner) or a stiffening mesh"

    def _nan_message(self):
        bad = np.flatnonzero(~np.isfinite(self.v.x.array))
        node = int(bad[0]) // 3 if len(bad) else -1
        cell = int(np.flatnonzero((self.cells == node).any(axis=1))[0]) if node >= 0 else -1
        where = np.round(self.X[node], 6).tolist() if node >= 0 else "?"
        return (f"step {self.step} (t={self.t:.6g} s): non-finite velocity at node {node} "
                f"(rank {self.comm.rank}, cell {cell}, x={where}); {len(bad) // 3 or 1} node(s) "
                f"affected; likely cause: {self._likely_cause()}")

    # ---------------------------------------------------------------- energies
    def energies(self) -> dict:
        """Energies (J) at the last integer level ``t`` (one step behind ``self.t``), global
        (collective under MPI).

        Keys: t, kinetic, stored_elastic, internal_work (stress work since t=0),
        external_work (loads, coupling forces, reactions of imposed velocities),
        dissipated (damping and dashpots), initial (kinetic + stored at t=0), and
        balance = kinetic + internal_work + dissipated - external_work - initial_kinetic
        (zero to round-off by construction of the trapezoidal works: a bookkeeping check)
        and drift = (kinetic + stored_elastic + dissipated - external_work) / initial - 1
        when initial > 0 (the physical conservation check).
        """
        from mpi4py import MPI

        if not self.step:
            raise InputError("energies: advance at least one step first")
        lv = self._energy_level
        local = np.array([lv["kinetic"], lv["stored"], *lv["works"], *self._initial_local])
        tot = self.comm.allreduce(local, op=MPI.SUM)
        ke, st, w_int, w_ext, w_damp, k0, s0 = (float(x) for x in tot)
        out = dict(t=lv["t"], kinetic=ke, stored_elastic=st, internal_work=w_int,
                   external_work=w_ext, dissipated=w_damp, initial=k0 + s0,
                   balance=ke + w_int + w_damp - w_ext - k0)
        if k0 + s0 > 0:
            out["drift"] = (ke + st + w_damp - w_ext) / (k0 + s0) - 1.0
        return out

    # ---------------------------------------------------------------- checkpoint / coupling
    def state(self) -> dict:
        """Checkpoint (numpy copies, local to this rank): u, v (3 nn,) flat (m, m/s), with v at
        t - dt/2; sigma (nc, 6) Voigt (Pa); x (nn, 3) current positions (m); t (s), step;
        the path (``kinematics``, its reason, the auto-switch monitor ``max_gradient``), the
        stable-step eigenvalue in use, the energy bookkeeping, the previous half-step
        velocity (for ``get_synchronised_velocities``) and pending ``step_forces``:
        everything the continued run reads, so that a restore reproduces it bit for bit.
        Not saved: an open split step (``kick`` without ``drift``; a restore drops it)."""
        return dict(u=self.u.x.array.copy(), v=self.v.x.array.copy(), sigma=self.sigma.copy(),
                    x=self._x.copy(),
                    t=self.t, step=self.step, dt_last=self._dt_last,
                    kinematics=self.kinematics, kinematics_reason=self.kinematics_reason,
                    max_gradient=self.max_gradient, lam_max=self._lam_max,
                    user_force=self._user_force.copy(), acc=self._acc.copy(),
                    first_half=None if self._first_half is None else self._first_half.copy(),
                    initial_local=getattr(self, "_initial_local", None),
                    energy_level=dict(getattr(self, "_energy_level", {})), e_ref=self._e_ref,
                    v_old=self._v_old.copy(), sync=self._sync,
                    subcycle_phase=None if self._sub is None else self._sub.phase,
                    step_force=None if self._step_force is None else self._step_force_a.copy())

    def set_state(self, state: dict) -> None:
        """Restore a checkpoint from ``state()``; the continued run is bit-identical.

        The path is restored too: a state saved on the linear path before an automatic
        switch to the hypoelastic one is continued on the linear path (and switches again
        at the same step), one saved after the switch on the hypoelastic path with its
        stress, also into a freshly built solver.
        """
        for key in ("u", "v", "sigma"):
            arr = np.asarray(state[key], dtype=float)
            dest = getattr(self, key).x.array if key != "sigma" else self.sigma
            if arr.shape != dest.shape:
                raise InputError(f"set_state: {key} has shape {arr.shape}, expected {dest.shape}")
            dest[...] = arr
        self._split = None                  # an open split step is dropped
        phase = state.get("subcycle_phase")
        if (phase is None) != (self._sub is None):
            raise InputError("set_state: a subcycled state needs a subcycled solver and an "
                             "unsubcycled one an unsubcycled solver (set_subcycling first)")
        # the previous half-step velocity and its level: get_synchronised_velocities
        self._sync = state.get("sync")
        if "v_old" in state:
            self._v_old[:] = state["v_old"]
        if state.get("step_force") is not None:
            self.step_forces()[:] = np.asarray(state["step_force"]).reshape(-1, 3)
        elif self._step_force is not None:
            self._step_force_a[:] = 0.0
        self.t, self.step, self._dt_last = float(state["t"]), int(state["step"]), state["dt_last"]
        kin = state.get("kinematics", self.kinematics)
        if kin not in ("linear", "hypoelastic"):
            raise InputError(f"set_state: kinematics must be linear or hypoelastic, got {kin!r}")
        if kin == "linear" and not self._auto and self.kinematics != "linear":
            raise InputError("set_state: a linear-path state cannot be continued by a solver "
                             f"forced to kinematics {self.kinematics!r}")
        if kin == "hypoelastic" and self.kinematics == "linear" and not self._auto:
            raise InputError("set_state: a hypoelastic-path state cannot be continued by a "
                             "solver forced to kinematics 'linear'")
        self.kinematics = kin
        self.kinematics_reason = state.get("kinematics_reason", self.kinematics_reason)
        self.max_gradient = float(state.get("max_gradient", self.max_gradient))
        if "lam_max" in state:
            self._lam_max = state["lam_max"]
        if (kin == "hypoelastic" and self.backend == "dolfinx" and self._reference is None):
            from fem.reference import FormPath
            self._reference = FormPath(self)
        self._user_force[:] = state["user_force"]
        self._acc = np.array(state["acc"])
        fh = state["first_half"]
        self._first_half = None if fh is None else np.array(fh)
        if state["initial_local"] is not None:
            self._initial_local = state["initial_local"]
        self._energy_level = dict(state["energy_level"])
        self._e_ref = state["e_ref"]
        self._finite = bool(np.all(np.isfinite(self.v.x.array)))
        self._pending_failure = None        # a restore is how a caller retries after a failure
        # positions are kept incrementally (x += dt v); restoring them keeps runs bit-identical
        self._x[:] = state["x"] if "x" in state else self.X + self.u.x.array.reshape(-1, 3)
        if self._sub is not None:
            self._sub.phase = 0             # the full force at the state's level, then its phase
            self._compute_internal_force(dt=0.0)
            self._sub.phase = int(phase)
            if phase:
                self._compute_internal_force(dt=0.0)
        else:
            self._compute_internal_force(dt=0.0)

    def nodes_on(self, face: str) -> np.ndarray:
        """Local node indices (owned + ghost) on a face named in a boundary condition."""
        if face not in self.boundary.faces:
            raise InputError(f"nodes_on: face {face!r} carries no condition "
                             f"(faces: {sorted(self.boundary.faces)})")
        return self.boundary.faces[face].nodes

    def locate_nodes(self, marker) -> np.ndarray:
        """Local node indices whose reference coordinates satisfy ``marker(X (3, k)) -> bool``."""
        return np.flatnonzero(marker(self.X.T)).astype(np.int32)

    def node_positions(self, nodes) -> np.ndarray:
        """Current positions X + u of ``nodes`` at time t, shape (k, 3) (m)."""
        nodes = np.asarray(nodes)
        return self.X[nodes] + self.u.x.array.reshape(-1, 3)[nodes]

    def node_velocities(self, nodes) -> np.ndarray:
        """Velocities of ``nodes`` at t - dt/2 (the latest central-difference level), (k, 3) m/s."""
        return self.v.x.array.reshape(-1, 3)[np.asarray(nodes)].copy()

    def set_nodal_forces(self, nodes, forces, ghosts: str = "ignore") -> None:
        """Hold external nodal forces (N) on ``nodes`` (k,) until changed; others keep theirs.

        Under MPI (collective) a node may be held by several ranks; ``ghosts`` says how
        entries given on ghost nodes (index >= ``n_owned_nodes``) count:

        * ``"ignore"`` (default): each node's force is the one its owning rank gives, ghost
          entries are dropped, so a partner that applies a force on every node a rank holds
          counts each shared node once;
        * ``"sum"``: ghost entries are added to the owner's (each contribution counted once
          wherever it is given), for forces that each rank spreads over the nodes of its own
          cells.

        Every rank's ghost copies then receive their owner's value. Serial: both are the same.
        """
        self._nodal_forces(nodes, forces, add=False, ghosts=ghosts)

    def add_nodal_forces(self, nodes, forces, ghosts: str = "ignore") -> None:
        """Add (k, 3) nodal forces (N) to the held external forces (e.g. overlap coupling);
        ``ghosts`` as in ``set_nodal_forces``."""
        self._nodal_forces(nodes, forces, add=True, ghosts=ghosts)

    def clear_nodal_forces(self) -> None:
        """Drop all held external nodal forces."""
        self._user_force[:] = 0.0

    def _nodal_forces(self, nodes, forces, add, ghosts):
        if ghosts not in ("ignore", "sum"):
            raise InputError(f"ghosts: expected 'ignore' or 'sum', got {ghosts!r}")
        nodes = np.asarray(nodes, dtype=np.int64).reshape(-1)
        forces = np.asarray(forces, dtype=float).reshape(len(nodes), 3)
        if not np.all(np.isfinite(forces)):
            raise NumericalError(f"step {self.step}: non-finite coupling force on nodes "
                                 f"{nodes[~np.isfinite(forces).all(axis=1)][:5].tolist()}")
        if len(nodes) and (nodes.min() < 0 or nodes.max() >= self.n_nodes):
            raise InputError(f"nodes: indices must lie in [0, {self.n_nodes}) (local nodes), "
                             f"got {nodes.min()}..{nodes.max()}")
        contrib = np.zeros((self.n_nodes, 3))     # per-node sums of the given forces
        if ghosts == "sum" and self.comm.size > 1:
            from fem.bcs import sum_to_owners

            np.add.at(contrib, nodes, forces)
            touched = np.zeros((self.n_nodes, 3))
            touched[nodes] = 1.0
            contrib = sum_to_owners(self.V, contrib)
            touched = sum_to_owners(self.V, touched)[: self.n_owned_nodes, 0] > 0.0
            nodes = np.flatnonzero(touched)
        else:
            owned = nodes < self.n_owned_nodes
            np.add.at(contrib, nodes[owned], forces[owned])
            nodes = np.unique(nodes[owned])
        f = self._user_force.reshape(-1, 3)
        if add:
            f[nodes] += contrib[nodes]
        else:
            f[nodes] = contrib[nodes]
        if self.comm.size > 1:
            self._owned_to_ghosts(self._user_force)

    def _owned_to_ghosts(self, flat: np.ndarray) -> None:
        """Overwrite the ghost entries of a flat nodal array (3 nn,) with their owners' values
        (collective; one scratch Function kept for the solver's life)."""
        if not hasattr(self, "_ghost_scratch"):
            from dolfinx import fem

            self._ghost_scratch = fem.Function(self.V)
        tmp = self._ghost_scratch
        tmp.x.array[:] = flat
        tmp.x.scatter_forward()
        flat[:] = tmp.x.array

    def reaction(self, face: str) -> np.ndarray:
        """Force (N, (3,)) that the constraints / imposed velocities exert on the body through
        ``face`` at the last integer level (``m a + f_int - f_ext`` on its constrained dofs);
        global, collective under MPI."""
        from mpi4py import MPI

        nodes = self.nodes_on(face)
        nodes = nodes[nodes < self.n_owned_nodes]
        _ = self._prescribed
        local = self._reaction.reshape(-1, 3)[nodes].sum(axis=0)
        return self.comm.allreduce(local, op=MPI.SUM)

    def stress(self) -> np.ndarray:
        """Cauchy stress per owned cell, (nc, 3, 3) (Pa); linear path: Hooke of sym grad u."""
        if self.kinematics == "linear":
            s6 = np.empty((self.n_cells, 6))
            u3 = self.u.x.array.reshape(-1, 3)
            self._per_material(s6, kernels.small_strain_stress,
                               lambda cells, lm, mu, out: (cells, self.X, u3, lm, mu, out))
            return _tensor(s6)
        return _tensor(self.sigma)

    def _per_material(self, out, kernel, args) -> None:
        """``kernel(*args(cells, lmbda, mu, out))`` over the owned cells into ``out``
        (nc, 6): at once with one material, else per material on its cells' rows."""
        if self.cell_material is None:
            kernel(*args(self.cells, self.lmbda, self.mu, out))
            return
        for mat, sel in zip(self.materials, self._material_cells):
            part = np.empty((len(sel), 6))
            kernel(*args(np.ascontiguousarray(self.cells[sel]), *mat.lame, part))
            out[sel] = part

    def open_output(self, path, every: int = 10, stress: bool = True):
        """Write u, v (P1) and stress (DG0 tensor) to an XDMF time series every ``every`` steps."""
        from fem.output import XDMFSeries

        self._output = XDMFSeries(self, path, every, stress)
        self._output.write(self)
        return self._output

    def close_output(self):
        """Close the XDMF series (if any)."""
        if self._output is not None:
            self._output.close()
            self._output = None

    def summary(self) -> dict:
        """Sizes, path choice and reason, stable step, mesh quality: for run summaries."""
        from mpi4py import MPI

        return dict(kinematics=self.kinematics, reason=self.kinematics_reason,
                    backend=self.backend,
                    cells=self.comm.allreduce(self.n_cells, op=MPI.SUM),
                    dofs=3 * self.V.dofmap.index_map.size_global,
                    stable_dt=self.stable_dt(), quality=self.quality,
                    rayleigh=(self.alpha, self.beta),
                    subcycling=None if self._sub is None else dict(
                        k=self._sub.k, coarse_nodes=int(len(self._sub.coarse_nodes)),
                        fine_nodes=int(len(self._sub.fine_nodes)),
                        coarse_dt_limit=self._sub.coarse_dt_limit()))


_VOIGT = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))


def _voigt(s33: np.ndarray) -> np.ndarray:
    """(n, 3, 3) symmetric -> (n, 6) xx yy zz yz xz xy."""
    return np.stack([0.5 * (s33[:, i, j] + s33[:, j, i]) for i, j in _VOIGT], axis=1)


def _tensor(s6: np.ndarray) -> np.ndarray:
    """(n, 6) Voigt -> (n, 3, 3)."""
    out = np.empty((len(s6), 3, 3))
    for k, (i, j) in enumerate(_VOIGT):
        out[:, i, j] = out[:, j, i] = s6[:, k]
    return out


def _sum_ghosts(f) -> None:
    """Nodal force Function assembled per rank: sum onto owners, then copy to ghosts
    (nothing to do on one process)."""
    from petsc4py import PETSc

    if f.function_space.mesh.comm.size == 1:
        return
    f.vector.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    f.vector.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
