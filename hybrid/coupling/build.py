"""Build a coupled model of a box body from a ``partition.Layout``.

layout → lattice over zone ∪ overlap (one body of automata, weights set; on the layout's
mirror planes the plane automata held and weighted, hybrid.coupling.mirror) → gmsh mesh of the
body with the zone as a hole and the overlap as a volume → continuum solver weighted by
1 − α → tied automata located in the mesh (P1 weights) → ties → ``HybridModel``.

Tied automata inside the zone (possible for packings whose rows do not fall on the zone's
faces: a pair reaching out of the zone has a midpoint weight below 1) lie outside the mesh;
they are given the P1 weights of the nearest overlap cell, extrapolated (rows still sum to 1
and reproduce linear fields), at most a fraction of an automaton beyond the cavity wall.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from hybrid.coupling.constraint import VelocityTie
from hybrid.coupling.model import CoupledStep
from hybrid.coupling.overlap import AutomataWeights, automata_weights
from hybrid.coupling.partition import Layout
from hybrid.coupling.sides import ContinuumSide, DiscreteSide
from mca.errors import InputError


@dataclass
class HybridModel:
    """A coupled model: ``system`` (mca.system.System), ``solver`` (fem ExplicitSolver),
    ``step`` (CoupledStep: advance, energies, checkpoint), ``layout``, ``weights``
    (AutomataWeights), ``mesh`` (fem.mesh_io.TaggedMesh), ``interpolation`` (N, sparse),
    ``mirror`` ([(axis, automata indices)] of the layout's mirror planes)."""

    layout: Layout
    system: object
    solver: object
    mesh: object
    weights: AutomataWeights
    overlap_nodes: np.ndarray
    interpolation: object
    step: CoupledStep
    mirror: list = field(default_factory=list)

    def stable_dt(self) -> float:
        return self.step.stable_dt()

    def advance(self, n_steps: int, **kwargs) -> None:
        """``n_steps`` coupled steps (``CoupledStep.advance``: ``check_every``, ``sample``).
        The energies' sample at the last step costs a force evaluation and an energy sum of
        the automata (about 2.5 step-times on the full-size auto scene); a loop of single
        steps that does not read ``energies()`` passes ``sample=False``."""
        self.step.advance(n_steps, **kwargs)

    def energies(self) -> dict:
        return self.step.energies()

    def checkpoint(self) -> dict:
        return self.step.checkpoint()

    def restore(self, state) -> None:
        self.step.restore(state)


def build_hybrid(layout: Layout, material, packing: str = "sc", *, rotation: str = "explicit",
                 conditions=(), dt_factor: float = 0.9, ramp: str = "linear",
                 extra_bodies=(), origin=None, system_options=None,
                 solver_options=None, group=None, holes=(), damping_rows: int = 0,
                 damping: float = 0.0, damping_reference: str = "lattice",
                 substeps: int = 1, layer_materials=()) -> HybridModel:
    """The coupled model of ``layout`` for one isotropic material.

    Args:
        layout: partition.Layout.
        material: mca.materials.Material (K, G, rho; the continuum gets the same constants).
        packing: packing of the automata.
        rotation: rotation mode of the automata.
        conditions: fem.bcs conditions on the body's faces (names x-min ... z-max); faces of
            the discrete zone that lie on the body's surface are the automata's to load.
        dt_factor: step as a fraction of the smaller stable step.
        extra_bodies: further ``mca.system.Body`` outside the coupled body (e.g. a slider on
            a zone face that lies on the body's surface); automata only, unweighted, untied
            (the system's bodies 1, 2, ... after the coupled body 0).
        origin: a lattice point of the coupled body's packing (m; default: the lattice box's
            lower corner), e.g. to put the automata where a full-MCA body's would be.
        system_options, solver_options: extra keyword arguments of System / ExplicitSolver.
        group: the coupled body's ``Body.group`` (extra bodies of the same group are bonded
            to its automata, e.g. a coating on the zone's top face).
        holes: ``mca.shapes`` removed from the lattice (pores); they must lie in the zone,
            where there is no continuum to hold their place.
        damping_rows, damping: a fine-scale damping layer (hybrid.coupling.damping) of the
            zone's last ``damping_rows`` rows before the overlap, strength η_max Δt =
            ``damping`` (quadratic ramp), the fine-scale velocity taken relative to
            ``damping_reference`` ("lattice": the automata's local quartic fit;
            "continuum": the extrapolated P1 field); 0 rows (default): none.
        substeps: k > 1 — multiple time steps (hybrid.coupling.model): the automata, the
            ties and the continuum's overlap nodes take the coupled step δ, the continuum's
            nodes whose cells allow it k δ (fem/subcycle.py), so the automata take k
            substeps inside each step of the far continuum; refused when no continuum
            node can take k δ.
        layer_materials: one mca Material per height of ``layout.layers`` (top down): the
            continuum's cells below layers[k] (and above layers[k + 1]) take
            layer_materials[k], those above every layer ``material`` (e.g. a coating's
            continuum part over its substrate); fem.explicit's several-material path.
    """
    from fem.explicit import ExplicitSolver, Material as FemMaterial
    from fem.mesh_io import build_mesh
    from mca.system import Body, System

    alpha = layout.ramp(ramp)
    region = layout.lattice_box
    if holes:
        from mca.shapes import Box, Difference

        z_lo, z_hi = (np.asarray(v, float) for v in layout.zone)
        tol = 1e-9 * float(np.max(z_hi - z_lo))
        for hole in holes:
            lo, hi = (np.asarray(v, float) for v in hole.bounds())
            if np.any(lo < z_lo - tol) or np.any(hi > z_hi + tol):
                raise InputError(f"coupling: a hole spanning {lo.tolist()} … {hi.tolist()} m "
                                 f"reaches out of the discrete zone {z_lo.tolist()} … "
                                 f"{z_hi.tolist()} m (the continuum has no hole there)")
        region = Difference(Box(*region), *holes)
    system = System([Body("discrete", region, material, packing, layout.d,
                          origin=origin if origin is not None or not holes
                          else tuple(layout.lattice_box[0]), group=group),
                     *extra_bodies], rotation=rotation, **(system_options or {}))
    coupled = system.body_of == 0
    X = system.reference_positions
    weights = automata_weights(alpha, X, system.pair_i, system.pair_j)
    if not coupled.all():
        extra = ~coupled
        outside = extra[system.pair_i] | extra[system.pair_j]
        if np.any(weights.alpha[extra] < 1.0) or np.any(weights.pair[outside] < 1.0):
            bad = np.flatnonzero(extra & (weights.alpha < 1.0))
            where = np.round(X[bad[0]], 9).tolist() if len(bad) else "a pair"
            raise InputError(f"coupling: an automaton of an extra body at {where} m lies in "
                             "the overlap (extra bodies must stay outside the coupled body, "
                             "beyond a zone face on its surface)")
    mirror = _mirror(layout, system, weights, rotation, coupled)
    mesh = build_mesh("box-with-cavity", **layout.mesh_parameters())
    fem_material, options = FemMaterial(material.rho, material.K, material.G), {}
    if layout.layers or layer_materials:
        fem_material, options["material_of"] = _layered(layout, material, layer_materials)
    solver = ExplicitSolver(mesh.mesh, fem_material, conditions, mesh.facet_tags, mesh.names,
                            weight=lambda x: 1.0 - alpha(np.asarray(x).T),
                            **options, **(solver_options or {}))
    N_full = tie_interpolation(solver, system.reference_positions[weights.tied], layout.d)
    nodes = np.unique(N_full.indices).astype(np.int32)
    N = N_full[:, nodes].tocsr()
    discrete, continuum = DiscreteSide(system, weights.tied), ContinuumSide(solver, nodes)
    tie = VelocityTie(N, discrete.overlap_inverse_mass(), continuum.overlap_inverse_mass())
    step = CoupledStep(discrete, continuum, tie, dt_factor)
    if substeps != 1:
        from fem.errors import InputError as FemInputError
        try:
            info = solver.set_subcycling(substeps, step.dt, fine=nodes)
        except FemInputError as exc:
            raise InputError(f"substeps: {exc}") from exc
        step.substeps = int(info["k"])
    if damping_rows:
        from hybrid.coupling.damping import build_damping

        free = coupled.copy()
        free[weights.tied] = False
        step.damping = build_damping(layout, system, solver, damping_rows, damping, step.dt,
                                     candidates=free, reference=damping_reference,
                                     pool=coupled)
    return HybridModel(layout, system, solver, mesh, weights, nodes, N, step, mirror)


def _layered(layout, material, layer_materials):
    """([fem Materials], material_of) of a continuum cut at ``layout.layers`` (top down)."""
    from fem.explicit import Material as FemMaterial

    heights = [float(z) for z in layout.layers]
    if len(layer_materials) != len(heights) or heights != sorted(heights, reverse=True):
        raise InputError(f"coupling: {len(layer_materials)} layer materials for the layers "
                         f"{heights} (one per height, heights top down)")
    mats = [FemMaterial(m.rho, m.K, m.G) for m in (material, *layer_materials)]

    def material_of(centroids):
        idx = np.zeros(len(centroids), np.int64)
        for k, z in enumerate(heights):
            idx[centroids[:, 2] < z] = k + 1
        return idx
    return mats, material_of


def _mirror(layout, system, weights, rotation, coupled) -> list:
    """Overlap weights into the system; on the layout's mirror planes (if any) the plane
    automata held (normal velocity, in-plane spins) and their weights times the symmetry
    weights (hybrid.coupling.mirror). Returns the [(axis, indices)] of the planes."""
    if not layout.mirror:
        system.set_weights(weights.mass, weights.pair)
        return []
    from hybrid.coupling import mirror

    b_lo = np.asarray(layout.body[0], float)
    sets = mirror.plane_sets(system.reference_positions, [(ax, b_lo[ax]) for ax in layout.mirror],
                             layout.d, among=coupled)
    mirror.hold_planes(system, sets, rotation)
    s_a, s_ab = mirror.plane_weights(system.n, sets, system.pair_i, system.pair_j)
    mass, pair, many_body = mirror.combined_weights(weights, s_a, s_ab, system.pair_i,
                                                    system.pair_j)
    system.set_weights(mass, pair, many_body_weight=many_body)
    return sets


def tie_interpolation(solver, points: np.ndarray, d: float):
    """(n_points, n_nodes) CSR P1 weights of the tied automata (reference positions, m).

    Points outside the mesh (inside the zone, within two automaton sizes of the cavity
    wall) get the extrapolated weights of the nearest cell by centroid; farther ones are
    refused (the ties would reach into the zone beyond what its edge rows need).
    """
    from scipy.spatial import cKDTree

    from fem.locate import barycentric

    loc = solver.locate_points(points, allow_outside=True)
    N = loc.operator().tolil()
    out = np.flatnonzero(loc.outside)
    if len(out):
        centroids = solver.X[solver.cells].mean(axis=1)
        dist, cell = cKDTree(centroids).query(points[out])
        w = barycentric(solver.X[solver.cells[cell]], points[out])
        if np.any(dist > 2.0 * d + _cell_size(solver, cell[np.argmax(dist)])):
            k = out[int(np.argmax(dist))]
            raise InputError(f"coupling: tied automaton at {np.round(points[k], 9).tolist()} m "
                             f"lies {dist.max():.3g} m from the overlap mesh (more than 2 d)")
        for row, c, wr in zip(out, cell, w):
            for node, val in zip(solver.cells[c], wr):
                N[row, node] = val
    return sp.csr_matrix(N)


def _cell_size(solver, cell: int) -> float:
    """Longest edge of one cell (m)."""
    P = solver.X[solver.cells[cell]]
    return float(max(np.linalg.norm(P[i] - P[j]) for i in range(4) for j in range(i)))
