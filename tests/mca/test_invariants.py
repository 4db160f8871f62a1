"""Invariants of design/mca-model.md §7: rigid motions are force-free, momentum and angular
momentum are conserved, energy does not drift without damping."""
import numpy as np
import pytest
from conftest import D, SOFT, block, bond_force_scale, random_rotation

from mca.materials import STEEL
from mca.system import Body, System


@pytest.mark.parametrize("packing", ["sc", "fcc", "hcp"])
def test_rigid_translation_and_90deg_rotation_give_zero_force(packing, rng):
    s = block(packing, 5)
    f_scale = bond_force_scale(s)
    x0 = s.positions.copy()
    s.positions[:] = x0 + np.array([3.3 * D, -1.7 * D, 0.4 * D])
    snap = s.evaluate()
    assert np.abs(snap.force).max() < 1e-9 * f_scale
    for _ in range(3):  # random axes, exactly 90 degrees
        R = random_rotation(rng, np.pi / 2)
        s.positions[:] = (x0 - x0.mean(0)) @ R.T
        snap = s.evaluate()
        assert np.abs(snap.force).max() < 1e-9 * f_scale
        assert np.abs(snap.torque).max() < 1e-9 * f_scale * D


@pytest.mark.parametrize("rotation", ["explicit", "averaged"])
def test_prestressed_block_turned_rigidly_by_90deg_keeps_its_stress(rotation, rng):
    """Objectivity of the incremental (tangential/bending) laws: a block sheared by 1e-4 and
    then turned rigidly by 90° about a random axis keeps its stress tensor up to the rotation
    (σ' = R σ Rᵀ, to 5e-3 of |σ|) and its force field turns with it; a non-objective update would leave
    the stored tangential stresses behind by an O(1) fraction."""
    s = block("sc", 5, rotation=rotation)
    x0 = s.positions.copy()
    c = x0.mean(0)
    s.set_dt(0.5 * s.stable_dt())
    gamma, nsteps = 1e-4, 50
    # simple shear by kinematics (every automaton prescribed), spin = −γ̇/2 about z
    v = np.zeros_like(x0)
    v[:, 0] = gamma / (nsteps * s.dt) * (x0[:, 1] - c[1])
    s.prescribe_velocity(np.arange(s.n), v)
    if rotation == "explicit":
        s.angular_velocities[:] = [0, 0, -0.5 * gamma / (nsteps * s.dt)]
    s.advance(nsteps)
    s.stop()
    core = np.all(np.abs(x0 - c) < 1.5 * D, axis=1)  # automata with a full neighbourhood
    sigma0 = s.stress()[core].mean(axis=0)
    force0 = s.evaluate().force
    scale = np.abs(sigma0).max()
    assert scale > 0.5 * STEEL.G * gamma  # the shear is really stored
    R_total = random_rotation(rng, np.pi / 2)
    # kinematic rotation with ω set to the exact rate: its mismatch with the chord's apparent
    # rotation (θ²/12) is third order per step, Θ·θ² in total (0.25 % of γ here)
    n_turn = 1600
    # turn rigidly in n_turn exact increments (chord velocities land on the rotated positions)
    axis_angle = np.pi / 2 / n_turn
    w = np.array([R_total[2, 1] - R_total[1, 2], R_total[0, 2] - R_total[2, 0], R_total[1, 0] - R_total[0, 1]])
    axis = w / np.linalg.norm(w)
    R_step = random_rotation_about(axis, axis_angle)
    for _ in range(n_turn):
        x = s.positions
        cc = x.mean(0)
        s.prescribe_velocity(np.arange(s.n), ((x - cc) @ R_step.T + cc - x) / s.dt, set_current=False)
        s.advance(1)
        if rotation == "explicit":
            # the spin that went with this step's chord: the rates of the next step use it
            s.angular_velocities[:] = axis * axis_angle / s.dt
    s.release()
    sigma1 = s.stress()[core].mean(axis=0)
    R = random_rotation_about(axis, np.pi / 2)
    np.testing.assert_allclose(sigma1, R @ sigma0 @ R.T, atol=5e-3 * scale)
    # the whole force field (surfaces included) turns with the body
    force1 = s.evaluate().force
    np.testing.assert_allclose(force1, force0 @ R.T, atol=5e-3 * np.abs(force0).max())


def random_rotation_about(axis, angle):
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _two_material_body(rotation="explicit"):
    lo, hi = (0, 0, 0), (6 * D, 6 * D, 6 * D)
    return System([Body("steel", (lo, (6 * D, 6 * D, 2.5 * D)), STEEL, "sc", D, group="bar"),
                   Body("alu", ((0, 0, 3 * D), hi), SOFT, "sc", D, group="bar")], rotation=rotation)


def test_two_material_body_is_linked_across_the_interface():
    s = _two_material_body()
    ka, kb = s.kind[s.pair_i], s.kind[s.pair_j]
    top_of_steel = np.count_nonzero((s.kind == 0) & np.isclose(s.positions[:, 2], 2 * D))
    assert top_of_steel == 49  # 7 × 7 columns
    assert np.count_nonzero(ka != kb) == top_of_steel  # one bond per interface column


@pytest.mark.parametrize("rotation", ["explicit", "averaged", "none"])
def test_linear_momentum_conserved_to_round_off_in_a_two_material_body(rotation, rng):
    s = _two_material_body(rotation)
    s.set_dt(0.5 * s.stable_dt())
    s.half_step_velocities[:] = rng.standard_normal((s.n, 3))
    if rotation == "explicit":
        s.angular_velocities[:] = rng.standard_normal((s.n, 3)) / D
    p0 = s.momentum()
    scale = (s.mass[:, None] * np.abs(s.velocities())).sum()
    s.advance(500)
    assert np.abs(s.momentum() - p0).max() < 1e-13 * scale


def test_angular_momentum_conserved_with_explicit_rotation(rng):
    s = block("fcc", 5)
    s.set_dt(0.5 * s.stable_dt())
    s.half_step_velocities[:] = 0.5 * rng.standard_normal((s.n, 3))
    s.angular_velocities[:] = 0.5 * rng.standard_normal((s.n, 3)) / D
    # remove the net momentum so L about the origin is a pure internal quantity
    s.half_step_velocities[:] -= s.momentum() / s.mass.sum()
    L0 = s.angular_momentum()
    x = s.positions
    scale = np.abs(np.cross(x, s.mass[:, None] * s.velocities())).sum() + (s.inertia[:, None] * np.abs(s.angular_velocities)).sum()
    s.advance(1000)
    # leapfrog conserves L exactly for central + contact-point forces; round-off only
    assert np.abs(s.angular_momentum() - L0).max() < 1e-11 * scale


def _drift(packing, rotation, steps, samples=50):
    """Relative energy drift: mean total energy of the last 10 % of samples minus that of the
    first 10 %, over the initial energy (the leapfrog's bounded O(dt²) fluctuation averages
    out; a secular drift does not). Returns (drift, max fluctuation)."""
    s = block(packing, 6, rotation=rotation)
    s.set_dt(0.5 * s.stable_dt())
    x = s.positions
    L = 6 * D
    s.half_step_velocities[:, 0] = np.sin(np.pi * x[:, 1] / L)
    s.half_step_velocities[:, 2] = 0.5 * np.sin(np.pi * x[:, 0] / L)
    if rotation == "explicit":
        s.angular_velocities[:, 1] = 50 * np.cos(np.pi * x[:, 2] / L)
    e0 = s.energies()["total"]
    es = []
    for _ in range(samples):
        s.advance(steps // samples)
        es.append(s.energies()["total"] / e0 - 1.0)
    es = np.array(es)
    k = max(1, samples // 10)
    return abs(es[-k:].mean() - es[:k].mean()), np.abs(es).max()


@pytest.mark.parametrize("packing, rotation", [("sc", "explicit"), ("fcc", "explicit"), ("fcc", "averaged")])
def test_energy_drift_below_0p1_percent_over_1e5_steps(packing, rotation):
    drift, fluct = _drift(packing, rotation, 100_000)
    print(f"energy drift over 1e5 steps ({packing}, {rotation}): {drift:.2e}, max fluctuation {fluct:.2e}")
    assert drift < 1e-3


def test_two_material_body_conserves_energy_with_explicit_rotation(rng):
    """Steel bonded to aluminium, thermal noise in translation and rotation: the mixed
    pairs' tangential law (lever-weighted shear angles) does no net work, so the total
    energy stays within its leapfrog fluctuation (< 1 %) over 2000 steps instead of
    growing (the literal G-weighted split pumped it up ×10 every 50 steps). The reference
    is taken after 100 steps: the first steps of white noise shift the leapfrog's measured
    energy by a few % once (the O((ω dt)²) offset of the top modes), which is not a drift."""
    s = _two_material_body("explicit")
    s.set_dt(0.5 * s.stable_dt())
    s.half_step_velocities[:] = rng.standard_normal((s.n, 3))
    s.angular_velocities[:] = rng.standard_normal((s.n, 3)) / D
    s.advance(100)
    e0 = s.energies()["total"]
    for _ in range(4):
        s.advance(500)
        assert abs(s.energies()["total"] / e0 - 1.0) < 0.01


ALU = SOFT


def _so3(w):
    """exp([w]×): the rotation by |w| (rad) about w."""
    angle = np.linalg.norm(w)
    return random_rotation_about(w / angle, angle) if angle > 0 else np.eye(3)


def _free_rotation(inertia, L, times, substeps=1000):
    """Orientations R(t) of a torque-free rigid body with inertia tensor ``inertia`` (at
    R = 1) and angular momentum L: Ṙ = [ω]× R, ω = R I⁻¹ Rᵀ L (Euler's equations), midpoint
    Lie steps; ``times`` ascending (s). Exact to 1e-9 rad here."""
    inv = np.linalg.inv(inertia)
    R, t, out = np.eye(3), 0.0, []
    for t_end in times:
        h = (t_end - t) / substeps
        for _ in range(substeps):
            w1 = R @ inv @ R.T @ L
            mid = _so3(0.5 * h * w1) @ R
            R = _so3(h * (mid @ inv @ mid.T @ L)) @ R
        t = t_end
        out.append(R.copy())
    return out


def test_prestressed_free_body_moves_rigidly_with_its_stress():
    """A free two-material body (steel SC 4 × 4 × 3 layers under aluminium SC 4 × 4 × 3, one
    group) whose aluminium layers were moved 0.2 % closer together sideways after bonding,
    relaxed (local damping): a self-equilibrated prestress (|σ| up to 9.7e7 Pa, residual
    force 6e-5 of a bond force at strain 1e-4). Given the velocities and spins of a rigid
    motion — translation V and spin Ω about the oblique axis (1, 2, 2)/3 — it runs free for a
    quarter turn (32 000 steps, Ω dt = 4.9e-5). Reference: the torque-free rigid body with
    the automata's inertia tensor (Euler's equations: it precesses, Ω is not a principal
    axis), the centre of mass moving at V. Measured, worst of the four checks: positions
    within 2.0e-5 d of the rigid motion; each automaton's stress in the body frame RᵀσR
    within 2.8e-4 of max|σ| of its initial value (the centrifugal load, ρ(ΩR)² ≤ 1e-3 of
    it, and 1/16 of the change at 4 × Ω: it is that; a stress that did not turn with the body
    would be off by O(1)); elastic energy
    within 1.5e-7 of itself; kinetic energy within 4.2e-8 of the rigid body's."""
    s = System([Body("steel", ((0, 0, 0), (3 * D, 3 * D, 2 * D)), STEEL, "sc", D, group="g"),
                Body("alu", ((0, 0, 3 * D), (3 * D, 3 * D, 5 * D)), ALU, "sc", D, group="g")],
               parallel=False)
    top = s.kind == 1
    x = s.positions
    c = x[top].mean(axis=0)
    x[top] = c + (x[top] - c) * np.array([1 - 2e-3, 1 - 2e-3, 1.0])
    s.set_dt(0.5 * s.stable_dt())
    s.set_damping(0.05)
    s.advance(3000)
    s.set_damping(0.0, compiled=True)
    s.stop()
    assert np.abs(s.evaluate().force).max() < 1e-4 * bond_force_scale(s)
    sigma0 = s.stress()
    scale = np.abs(sigma0).max()
    e_el0 = s.energies()["elastic"]
    m = s.mass
    x0 = s.positions.copy()
    cm = (m[:, None] * x0).sum(axis=0) / m.sum()
    r0 = x0 - cm
    inertia = ((m[:, None, None] * ((r0 * r0).sum(axis=1)[:, None, None] * np.eye(3)
                                    - r0[:, :, None] * r0[:, None, :])).sum(axis=0)
               + s.inertia.sum() * np.eye(3))
    steps = 32000
    V = np.array([3.0, -2.0, 1.0])
    Omega = np.array([1.0, 2.0, 2.0]) / 3 * (np.pi / 2) / (steps * s.dt)
    # v^{−1/2}: the rigid velocity half a step before t = 0
    s.half_step_velocities[:] = V + np.cross(Omega, r0 @ _so3(-0.5 * s.dt * Omega).T)
    s.angular_velocities[:] = Omega
    L = inertia @ Omega
    kinetic = 0.5 * m.sum() * V @ V + 0.5 * Omega @ L
    times = [(k + 1) * steps // 4 * s.dt for k in range(4)]
    worst = np.zeros(4)
    for t, R in zip(times, _free_rotation(inertia, L, times)):
        s.advance(steps // 4)
        rigid = cm + V * t + r0 @ R.T
        body_frame = np.einsum("ji,njk,kl->nil", R, s.stress(), R)
        e = s.energies()
        worst = np.maximum(worst, [np.abs(s.positions - rigid).max() / D,
                                   np.abs(body_frame - sigma0).max() / scale,
                                   abs(e["elastic"] / e_el0 - 1), abs(e["kinetic"] / kinetic - 1)])
    print("free prestressed body, quarter turn: |x - rigid|/d %.2e, |R^T s R - s0|/|s0| %.2e, "
          "elastic %.2e, kinetic %.2e" % tuple(worst))
    assert scale > 5e7                                       # the prestress is really there
    assert worst[0] < 6e-5
    assert worst[1] < 8e-4
    assert worst[2] < 5e-7
    assert worst[3] < 1.5e-7


def test_stored_shear_of_a_turning_pair_turns_with_it():
    """The objective carry of a linked pair's tangential stress (mca/kernels/sweep.py): a
    lone pair holding τ0 (across and along the plane of the turn) turned rigidly about an
    oblique axis by 90° in 1000 exact increments (chord velocities; both spins the chord's
    rotation rate plus the turn's spin about the pair axis, so the contact points do not
    slip and only the carry acts): the stored τ must be R τ0. Measured |τ − R τ0| / |τ0| =
    5.65e-8. Before (the stored τ
    projected on the new tangent plane, τ − (τ·n) n, which shortens its part across the plane
    of the turn by 1 − cos α each step): 5.67e-4, an O(Ω dt) error that grows with the angle."""
    s = System([Body("pair", ((0, 0, 0), (D, 0, 0)), STEEL, "sc", D)], parallel=False)
    s.set_dt(0.2 * s.stable_dt())
    axis = np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0])
    tau0 = np.array([0.0, 1.0, 0.7]) * 1e6          # Pa, normal to the axis x
    s.history[0, :3] = tau0
    n_turn = 1000
    phi = np.pi / 2 / n_turn
    R_step = random_rotation_about(axis, phi)
    for _ in range(n_turn):
        x = s.positions.copy()
        c = x.mean(axis=0)
        v = ((x - c) @ R_step.T + c - x) / s.dt
        s.prescribe_velocity(np.arange(s.n), v, set_current=False)
        s.advance(1)
        # the spins the next step pairs with this chord: no slip of the contact points
        dv = v[1] - v[0]
        h = (s.positions[1] - s.positions[0]) - 0.5 * s.dt * dv
        m = h / np.linalg.norm(h)
        s.angular_velocities[:] = np.cross(m, dv) / np.linalg.norm(h) + (axis @ m) * phi / s.dt * m
    tau = s.evaluate().history[0, :3]
    err = np.linalg.norm(tau - random_rotation_about(axis, np.pi / 2) @ tau0) / np.linalg.norm(tau0)
    print(f"turned pair: |tau - R tau0| / |tau0| = {err:.2e}")
    assert err < 1.7e-7
