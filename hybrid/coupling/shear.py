"""Simple shear through the overlap: the discrete region of a hybrid block must show slope G.

The block is ``experiments.centred_block`` (the discrete zone in the middle, the overlap
around it, the continuum outside). Only the continuum's outer boundary is loaded: every
node of the six outer faces follows the affine motion u = γ (y − y_lo) e_x (u_y = u_z = 0),
ramped at a constant rate over ``ramp_steps`` steps, then held while the block relaxes.
The discrete region's response is read from its free automata (those not tied to the
continuum, ``experiments.free_automata``): the mean automaton stress σ_xy over the
least-squares displacement gradient du_x/dy of the same automata. An MCA lattice with
explicit rotation gives G (mca-model §3-4); without rotation the tangential springs also
resist the rigid rotation and the slope is 2G (``hybrid.lab``).

Procedure:

1. *Start on the affine path*: both sides are given the affine velocity v = γ̇ (y − y_lo) e_x
   (the tied automata then satisfy their ties exactly: P1 reproduces a linear field) and,
   with explicit rotation, the automata the continuum spin ½ curl v = (0, 0, −γ̇/2), so the
   ramp follows the homogeneous solution and launches no wave. The incremental tangential
   laws of the automata accumulate the loading path (a displacement imposed at once would
   leave their history at zero).
2. *Ramp*: ``ramp_steps`` coupled steps with the faces' x velocity prescribed to γ̇ (y − y_lo).
   Each outer face carries a ``fem.bcs.Velocity`` whose value is the field y − y_lo and whose
   time function is γ̇ during the ramp and 0 afterwards (the faces then held).
3. *Relax*: every velocity zeroed (automata through ``System.stop``, which first commits the
   pair history), the faces held, mass-proportional damping α M on the continuum
   (``ExplicitSolver.set_mass_damping``, 0 during the ramp) until the largest speed on either
   side is below ``tolerance`` times the ramp's largest speed, or ``relax_steps``.

Rotations. The coupled model leaves the tied automata's spins free (α-weighted inertia);
``overlap_spins`` measures the alternatives on the same block: "continuum" sets the tied
automata's half-step spins after every step to the host cell's ½ curl v (constant over a
P1 cell, from the corrected nodal velocities; ``System.correct_half_step_spins``), "held"
holds them at zero. Figures and the decision: hybrid/coupling/sides.py.

Damping. The coupled step has no damping of its own. The automata's local (Cundall)
damping, the lab's relaxation, is off by default here: with the ties it locks into a
period-2 oscillation (velocities flipping sign every step) that it sustains instead of
damping — measured 7.1e-3 m/s (2.6 % of the ramp's largest speed, 0.27 m/s) on the
automata, the same after 1000 and after 4000 relaxation steps, with α = 0.7 and the
continuum's default mass damping (SC, explicit, ``automata_damping=0.7``; 5.0e-3 m/s with
α = 3e5 1/s or none on the continuum); the slope hardly moves (+9.8e-4). The
continuum's mass damping alone relaxes the whole block: the tied automata follow the
damped nodes and the free zone loses its motion through them (SC: below the default
tolerance, 2e-4 of the ramp's peak, after 400 relaxation steps; it levels off at about
1.1e-4 of it after 10⁴ steps, the slope moving from +7.6e-4 to +8.1e-4). The default α is π v_S / L, about half of
critical for the block's lowest shear mode.
"""
from __future__ import annotations

import math
import time

import numpy as np

from hybrid.coupling.experiments import FACES, PATCH_BLOCK, centred_block, free_automata
from mca.errors import InputError

#: how the tied automata's spins follow the continuum (``overlap_spins``): "free" is the
#: coupled model's own choice (sides.py); the others are its alternatives, measured here
OVERLAP_SPINS = {
    "free": "free spins, alpha-weighted inertia (not tied to the continuum spin)",
    "continuum": "tied automata's spins set every step to the host cell's 1/2 curl v",
    "held": "tied automata's spins held at zero (a continuum without rotation)",
}


def host_spin_operator(solver, points: np.ndarray):
    """(nodes (n, 4), gradients (n, 4, 3)): the host cell's nodes of each point (reference
    positions, m) and their P1 shape-function gradients (1/m), so that the cell's spin is
    ω = ½ Σ_I ∇N_I × v_I (½ curl v, constant over a P1 cell).

    Points outside the mesh (tied automata a fraction of d inside the zone) take the cell
    nearest by centroid, as the ties' interpolation does (build.tie_interpolation).
    """
    from scipy.spatial import cKDTree

    loc = solver.locate_points(points, allow_outside=True)
    cells = np.asarray(loc.cells, np.int64).copy()
    out = np.flatnonzero(loc.outside | (cells < 0))
    if len(out):
        centroids = solver.X[solver.cells].mean(axis=1)
        cells[out] = cKDTree(centroids).query(points[out])[1]
    nodes = np.asarray(solver.cells[cells], np.int64)
    P = solver.X[nodes]                                       # (n, 4, 3)
    J = np.stack([P[:, 1] - P[:, 0], P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]], axis=2)
    g123 = np.linalg.inv(J)                                   # rows: ∇N_1, ∇N_2, ∇N_3
    grads = np.concatenate([-g123.sum(axis=1, keepdims=True), g123], axis=1)
    return nodes, grads


class SpinFollowingSide:
    """Wraps the model's discrete participant: after the ties' corrections (in ``drift``,
    which the coupled step calls once both sides are corrected) the tied automata's
    half-step spins are set to the continuum spin of their host cells, from the corrected
    nodal v^{n+1/2} (``System.correct_half_step_spins``, which books the torque)."""

    def __init__(self, side, solver, nodes, grads):
        self._side, self._solver = side, solver
        self._nodes, self._grads = nodes, grads
        self._w = np.zeros((len(side.tied), 3))

    def __getattr__(self, name):
        return getattr(self._side, name)

    def drift(self, dt: float) -> None:
        self._side.drift(dt)
        v = self._solver.v.x.array.reshape(-1, 3)[self._nodes]          # (n, 4, 3)
        target = 0.5 * np.cross(self._grads, v).sum(axis=1)
        s = self._side.system
        s.get_half_step_spins(self._side.tied, self._w)
        s.correct_half_step_spins(self._side.tied, target - self._w)


def follow_continuum_spins(model) -> None:
    """Make the tied automata of ``model`` (build.HybridModel, explicit rotation) take the
    continuum spin ½ curl v of their host cells after every coupled step (the alternative
    to free spins measured in sides.py; not energy-conserving: nothing takes the
    reaction)."""
    s, f, step = model.system, model.solver, model.step
    if isinstance(step.discrete, SpinFollowingSide):
        return
    mode = s.physics().kernel.rotation
    if mode != "explicit":
        raise InputError(f"overlap_spins: following the continuum spin needs explicit "
                         f"rotation, got {mode!r}")
    step.discrete = SpinFollowingSide(step.discrete, f, *host_spin_operator(
        f, s.reference_positions[model.weights.tied]))


class _Ramp:
    """Time function of the faces' shear drive: γ̇ (1/s) until ``t_end`` (s), 0 after;
    evaluated at the half steps, where the solver imposes velocities."""

    rate = 0.0
    t_end = 0.0

    def __call__(self, t: float) -> float:
        return self.rate if t < self.t_end else 0.0


def simple_shear(packing: str = "sc", rotation: str = "explicit", d: float = 1e-3,
                 strain: float = 1e-4, ramp_steps: int = 200, relax_steps: int = 3000,
                 tolerance: float = 2e-4, fem_damping: float | None = None,
                 automata_damping: float = 0.0, check_every: int = 100,
                 dt_factor: float = 0.9, overlap_spins: str = "free", material=None,
                 **layout) -> dict:
    """Simple shear γ = ``strain`` of a hybrid block through its outer continuum faces.

    Args:
        packing: 3-D packing of the automata (sc, fcc, hcp).
        rotation: rotation mode of the automata (explicit, averaged, none).
        d: automaton size (m).
        strain: engineering shear γ applied on the outer faces (small, < 0.01).
        ramp_steps: steps of the constant-rate ramp.
        relax_steps: cap on the relaxation steps.
        tolerance: relaxation stop, largest speed (both sides) over the ramp's largest γ̇ L.
        fem_damping: mass-proportional damping α (1/s) of the continuum while relaxing
            (default π v_S / L, L the block's edge).
        automata_damping: local damping of the automata while relaxing (default 0: see
            the module docstring).
        check_every: steps between relaxation checks.
        dt_factor: coupled step as a fraction of the smaller stable step.
        overlap_spins: how the tied automata's spins follow the continuum (explicit
            rotation only): "free" (the coupled model's choice), "continuum" (set every
            step to the host cell's ½ curl v) or "held" (held at zero); ``OVERLAP_SPINS``.
        material: mca.materials.Material (default: the CLI's steel).
        layout: arguments of ``centred_block`` (default ``experiments.PATCH_BLOCK``; element
            sizes in units of d).

    Returns:
        The ``hybrid lab simple-shear --model hybrid`` JSON: ``shear_slope`` (Pa),
        ``expected`` (G, or 2G without rotation), ``relative_error``, ``measured_shear``
        (du_x/dy of the free automata), the block's counts, steps and wall time.
    """
    from fem.bcs import Fixed, Velocity
    from hybrid.coupling.build import build_hybrid
    from hybrid.lab import _fit_gradient, packing_3d
    from mca.materials import Material

    pk = packing_3d(packing, "the hybrid simple-shear test")
    if not 0.0 < strain < 0.01:
        raise InputError(f"strain: must be in (0, 0.01) for a linear response, got {strain}")
    for key, val in (("ramp_steps", ramp_steps), ("check_every", check_every)):
        if int(val) != val or val < 1:
            raise InputError(f"{key}: must be a positive whole number, got {val!r}")
    if relax_steps < 0 or not tolerance > 0:
        raise InputError(f"relaxation: relax_steps >= 0 and tolerance > 0 needed, got "
                         f"{relax_steps!r}, {tolerance!r}")
    if overlap_spins not in OVERLAP_SPINS:
        raise InputError(f"overlap_spins: expected one of {', '.join(OVERLAP_SPINS)}, got "
                         f"{overlap_spins!r}")
    if overlap_spins != "free" and rotation != "explicit":
        raise InputError(f"overlap_spins: {overlap_spins!r} needs explicit rotation, got "
                         f"{rotation!r}")
    if automata_damping < 0 or (fem_damping is not None and fem_damping < 0):
        raise InputError("damping: coefficients must be >= 0")
    mat = material or Material(K=170.3e9, G=79.37e9, rho=7800.0, name="steel")
    t0 = time.perf_counter()
    geo = dict(PATCH_BLOCK, **layout)
    geo["h_overlap"], geo["h"] = geo["h_overlap"] * d, geo["h"] * d
    lay = centred_block(d, **geo)
    y0 = float(lay.body[0][1])
    edge = float(lay.body[1][1]) - y0
    ramp = _Ramp()               # its rate and end are set once the coupled step is known
    conditions = [Fixed(f) for f in FACES] + [
        Velocity(f, lambda X: X[:, 1] - y0, component=0, pulse=ramp) for f in FACES]
    model = build_hybrid(lay, mat, pk.name, rotation=rotation, conditions=conditions,
                         dt_factor=dt_factor)
    s, f = model.system, model.solver
    dt = model.step.dt
    rate = strain / (ramp_steps * dt)
    ramp.rate, ramp.t_end = rate, f.t + ramp_steps * dt

    tied = model.weights.tied
    if overlap_spins == "continuum":
        follow_continuum_spins(model)
    elif overlap_spins == "held":
        s.prescribe_spin(tied, 0.0)
    # 1. the affine path on both sides (the faces' drive: v_x = γ̇ (y − y_0) while ramping)
    v = np.zeros((s.n, 3))
    v[:, 0] = rate * (s.reference_positions[:, 1] - y0)
    s.set_half_step_velocities(np.arange(s.n, dtype=np.int64), v)
    if rotation == "explicit":
        s.angular_velocities[:] = (0.0, 0.0, -0.5 * rate)
        if overlap_spins == "held":
            s.angular_velocities[tied] = 0.0
    fs = f.state()
    vn = np.zeros_like(f.X)
    vn[:, 0] = rate * (f.X[:, 1] - y0)
    fs["v"], fs["v_old"] = vn.ravel(), vn.ravel().copy()
    f.set_state(fs)
    compiled = automata_damping > 0
    s.set_damping(0.0, compiled=compiled)
    # 2. ramp
    model.advance(ramp_steps, sample=False)
    # 3. relax: faces held (the drive's pulse is 0 after the ramp), everything at rest, damped
    s.stop()
    fs = f.state()
    fs["v"][:] = 0.0
    fs["v_old"][:] = 0.0
    f.set_state(fs)
    s.set_damping(automata_damping, compiled=compiled)
    vs = math.sqrt(mat.G / mat.rho)
    alpha = math.pi * vs / edge if fem_damping is None else float(fem_damping)
    f.set_mass_damping(alpha)
    v_peak = rate * edge
    relaxed, speed = 0, np.inf
    while relaxed < relax_steps:
        n = min(int(check_every), int(relax_steps) - relaxed)
        model.advance(n, sample=False)
        relaxed += n
        speed = max(float(np.abs(s.half_step_velocities).max()),
                    float(np.abs(f.v.x.array).max()))
        if speed < tolerance * v_peak:
            break
    f.set_mass_damping(0.0)
    # measure on the free automata
    free = free_automata(model)
    X = s.reference_positions
    sigma = s.stress()[free].mean(axis=0)
    H = _fit_gradient(X[free], s.positions[free] - X[free])
    slope = float(sigma[1, 0] / H[0, 1])
    expected = mat.G * (2.0 if rotation == "none" else 1.0)
    return {"model": "hybrid", "test": "simple-shear", "packing": pk.name,
            "rotation": rotation, "overlap_spins": overlap_spins,
            "rotation_coupling": (OVERLAP_SPINS[overlap_spins] if rotation == "explicit" else
                                  f"no spin degrees of freedom (rotation {rotation})"),
            "shear_slope": slope, "expected": expected,
            "relative_error": (slope - expected) / expected,
            "applied_shear": strain, "measured_shear": float(H[0, 1]),
            "mean_shear_stress": float(sigma[1, 0]),
            "automata": int(s.n), "free_automata": int(free.sum()),
            "tied_automata": int(len(model.weights.tied)), "fem_cells": int(f.n_cells),
            "steps": int(ramp_steps + relaxed), "ramp_steps": int(ramp_steps),
            "relax_steps": int(relaxed), "dt": dt,
            "residual_speed_over_peak": speed / v_peak,
            "converged": bool(speed < tolerance * v_peak),
            "fem_damping": alpha, "automata_damping": float(automata_damping),
            "tie_residual": model.step.max_residual, "wall_s": time.perf_counter() - t0}
