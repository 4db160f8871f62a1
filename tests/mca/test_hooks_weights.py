"""Overlap weights (System.set_weights): m̃ = w_a m, J̃ = w_a J, pair forces × w_ab, each
automaton's mean-strain (many-body) energy × its own weight.

Reproduced:
- the weighted force is minus the gradient of the weighted energy (finite differences of
  ``energies()``, numpy formulas independent of the kernels);
- a two-automaton oscillator with weights has ω² = w_ab k (1/(w_a m) + 1/(w_b m));
- under a uniform strain with a linear weight ramp an interior automaton feels exactly
  Ω0 σᵀ∇α, the body force of the α-weighted continuum (σ measured on the unweighted body):
  what the bridging-domain patch test relies on;
- at rest nothing moves, and the weighted energy is conserved in a free vibration
  (with explicit rotation, shear and bending);
- weights of 1 give the unweighted step.
"""
import numpy as np
import pytest
from conftest import D, project_history_on_previous_axes

from mca import reference
from mca.materials import STEEL
from mca.system import Body, System


def _block(n=4, packing="fcc"):
    return System([Body("b", ((0, 0, 0), (n * D, n * D, n * D)), STEEL, packing, D)],
                  rotation="explicit")


def _ramp(s, floor=0.05):
    """α(x) = x/L over the block: pair weights at the midpoints, mass weights floored."""
    x = s.reference_positions
    L = x[:, 0].max() - x[:, 0].min()
    alpha = lambda p: (p[:, 0] - x[:, 0].min()) / L
    mid = 0.5 * (x[s.pair_i] + x[s.pair_j])
    return np.maximum(alpha(x), floor), alpha(mid), 1.0 / L


def _set_ramp(s, floor=0.05):
    w, wp, grad = _ramp(s, floor)
    s.set_weights(w, wp)
    return grad


def test_weighted_force_is_minus_the_gradient_of_the_weighted_energy(rng):
    s = _block(3)
    w, wp, _ = _ramp(s)
    # many-body weights unlike the pairs' (the default would nearly match them)
    s.set_weights(w, wp, many_body_weight=rng.uniform(0.2, 1.0, s.n))
    s.positions[:] += 2e-3 * D * rng.standard_normal((s.n, 3))
    s.set_dt(0.3 * s.stable_dt())
    f = s.evaluate().force      # zero history and velocities: the central law alone
    x0 = s.positions.copy()
    h = 1e-7 * D       # the central difference's error falls as h² down to here
    for _ in range(4):
        direction = rng.standard_normal((s.n, 3))
        e = []
        for sign in (1.0, -1.0):
            s.positions[:] = x0 + sign * h * direction
            e.append(s.energies()["elastic"])
        s.positions[:] = x0
        slope = (e[0] - e[1]) / (2 * h)
        scale = np.linalg.norm(f) * np.linalg.norm(direction)
        # measured: |slope + F·δ| / (|F| |δ|) ≤ 2.3e-11 (finite-difference round-off;
        # forces with the default many-body weights (the pairs' mean) against this energy
        # : 1.4e-3 to 5.3e-3)
        assert abs(slope + (f * direction).sum()) < 7e-11 * scale


def test_weighted_pair_oscillates_at_the_weighted_frequency():
    s = System([Body("pair", ((0, 0, 0), (1.5 * D, 0.5 * D, 0.5 * D)), STEEL, "sc", D)],
               rotation="explicit")
    assert s.n == 2
    x0 = s.positions.copy()
    h = 1e-9 * D
    s.set_dt(1e-12)
    f = []
    for sign in (1.0, -1.0):
        s.positions[1, 0] = x0[1, 0] + sign * h
        f.append(s.evaluate().force[1, 0])
    s.positions[:] = x0
    k = -(f[0] - f[1]) / (2 * h)          # unweighted axial stiffness (N/m)
    m = s.mass[0]
    w_a, w_b, w_p = 0.3, 0.8, 0.55
    s.set_weights(np.array([w_a, w_b]), np.array([w_p]), many_body_weight=np.array([w_a, w_b]))
    omega = np.sqrt(w_p * k * (1.0 / (w_a * m) + 1.0 / (w_b * m)))
    period = 2 * np.pi / omega
    dt = period / 400
    s.set_dt(dt)
    s.half_step_velocities[1, 0] = 1e-4 * D * omega * np.cos(0.5 * omega * dt) * w_a / (w_a + w_b)
    s.half_step_velocities[0, 0] = -1e-4 * D * omega * np.cos(0.5 * omega * dt) * w_b / (w_a + w_b)
    u = []
    for _ in range(1000):
        s.advance(1)
        u.append(s.positions[1, 0] - s.positions[0, 0] - D)
    u = np.asarray(u)
    up = np.flatnonzero((u[:-1] < 0) & (u[1:] >= 0))          # upward zero crossings
    frac = -u[up] / (u[up + 1] - u[up])
    measured = np.diff(up + frac).mean() * dt
    # the leapfrog's own period 2π dt / (2 asin(ωdt/2)) (1.03e-5 below 2π/ω; the same
    # with any other mass or pair weight differs by ≥ 1e-2)
    discrete = 2 * np.pi * dt / (2 * np.arcsin(0.5 * omega * dt))
    assert measured == pytest.approx(discrete, rel=1e-8)     # measured 2.4e-9
    # weighted momentum (m̃ v) is conserved: zero here
    assert abs((s.mass * s.velocities()[:, 0]).sum()) < 1e-12 * s.mass[0] * 1e-4 * D * omega


@pytest.mark.parametrize("packing", ["sc", "fcc"])
def test_uniform_strain_gives_the_weighted_continuum_body_force(packing):
    """f_a = Σ_b w_ab F_ab = Ω0 σᵀ∇α for a linear α (pair part at the midpoints, mean-strain
    part per automaton: both give the same for a linear α in the bulk)."""
    s = _block(6, packing)
    X = s.reference_positions.copy()
    eps = 1e-4 * np.array([[1.0, 0.3, 0.0], [0.3, -0.5, 0.2], [0.0, 0.2, 0.7]])
    s.positions[:] = X + X @ eps.T
    s.set_dt(0.3 * s.stable_dt())
    sigma = s.stress()                      # unweighted, (n, 3, 3) [bond direction, force]
    lo, hi = X.min(axis=0), X.max(axis=0)
    inner = np.all((X > lo + 1.6 * D) & (X < hi - 1.6 * D), axis=1)
    assert inner.sum() >= 8
    grad = _set_ramp(s, floor=0.0 + 1e-3)
    f = s.evaluate().force
    # α is a function of the reference positions: the bond vectors of σ (deformed) pulled
    # back, R = (1 + ε)⁻¹ r, i.e. the nominal stress (1 + ε)⁻¹ σ
    nominal = np.einsum("ml,nlk->nmk", np.linalg.inv(np.eye(3) + eps), sigma)
    expected = s.volume[:, None] * np.einsum("l,nlk->nk", np.array([grad, 0.0, 0.0]), nominal)
    scale = np.abs(expected[inner]).max()
    assert scale > 0
    err = np.abs(f[inner] - expected[inner]).max() / scale
    # measured: 2.2e-11 (sc), 1.5e-11 (fcc): exact for a linear α up to round-off
    assert err < 6e-11, err


def test_at_rest_nothing_moves_with_weights():
    s = _block(4)
    _set_ramp(s)
    s.set_dt(0.5 * s.stable_dt())
    s.advance(1000)
    v = np.abs(s.half_step_velocities).max()
    # measured: 4.2e-11 m/s (the same block without weights: 1.8e-11), i.e. an amplitude
    # v/ω_max ~ 1e-18 m ~ 1e-15 d: round-off of the rest lattice's positions
    assert v < 1e-10, v


def test_weighted_energy_is_conserved_in_a_free_vibration(rng):
    s = _block(4)
    _set_ramp(s)
    s.half_step_velocities[:] = 0.1 * rng.standard_normal((s.n, 3))
    s.angular_velocities[:] = 0.1 * rng.standard_normal((s.n, 3)) / D
    s.set_dt(0.1 * s.stable_dt())
    s.advance(5)
    e0 = s.energies()["total"]
    dev = []
    for _ in range(40):
        s.advance(25)
        dev.append(s.energies()["total"] / e0 - 1.0)
    dev = np.asarray(dev)
    # measured: max |E/E0 − 1| = 5.6e-4 (unweighted, same start: 6.0e-4; at 0.3 × the
    # limit 7.2e-3 and 8.3e-3: the leapfrog's bounded O(dt²) oscillation, no drift)
    assert np.abs(dev).max() < 1e-3, dev
    assert abs(dev[-10:].mean() - dev[:10].mean()) < 5e-5, dev     # measured 1.4e-5


def test_unit_weights_give_the_unweighted_step(rng):
    runs = []
    for weighted in (False, True):
        s = _block(3)
        if weighted:
            s.set_weights(np.ones(s.n), np.ones(s.n_pairs))
        r = np.random.default_rng(3)
        s.positions[:] += 1e-3 * D * r.standard_normal((s.n, 3))
        s.half_step_velocities[:] = r.standard_normal((s.n, 3))
        s.angular_velocities[:] = r.standard_normal((s.n, 3)) / D
        s.set_dt(0.3 * s.stable_dt())
        s.advance(7)
        runs.append((s.positions.copy(), s.half_step_velocities.copy(), s.energies()["total"]))
    (x0, v0, e0), (x1, v1, e1) = runs
    np.testing.assert_allclose(v1, v0, rtol=0, atol=1e-9 * np.abs(v0).max())
    assert e1 == pytest.approx(e0, rel=1e-12)


def test_weights_are_validated_and_recorded():
    s = _block(3)
    assert not s.physics().kernel.weights
    with pytest.raises(ValueError, match="mass_weight"):
        s.set_weights(np.zeros(s.n), np.ones(s.n_pairs))
    with pytest.raises(ValueError, match="pair_weight"):
        s.set_weights(np.ones(s.n), np.ones(s.n_pairs + 1))
    s.set_weights(np.ones(s.n), np.ones(s.n_pairs))
    phys = s.physics()
    assert phys.kernel.weights and phys.reasons["weights"][0]
    assert "weights" in phys.describe()


def test_weighted_kernels_match_the_numpy_reference(rng):
    """Forces, torques and history of the weighted pass 2 against mca/reference.py (random
    mid-run state: velocities, spins, tangential and bending history)."""
    s = _block(3)
    w, wp, _ = _ramp(s)
    s.set_weights(w, wp, many_body_weight=rng.uniform(0.2, 1.0, s.n))
    s.positions[:] += 1e-3 * D * rng.standard_normal((s.n, 3))
    s.half_step_velocities[:] = rng.standard_normal((s.n, 3))
    s.angular_velocities[:] = rng.standard_normal((s.n, 3)) / D
    s.history[:, :3] = 1e6 * rng.standard_normal((s.n_pairs, 3))
    s.history[:, 3:] = 1e-3 * rng.standard_normal((s.n_pairs, 3))
    s._history_current = False
    s.set_dt(0.3 * s.stable_dt())
    project_history_on_previous_axes(s)
    f, t, h = reference.forces(s, s.positions, s.half_step_velocities,
                               s.angular_velocities.copy(), s.history, s.dt)
    snap = s.evaluate()
    # round-off bound of test_kernels_vs_reference (12-term sums, history ~100x the sum)
    np.testing.assert_allclose(snap.force, f, rtol=0, atol=1e-8 * np.abs(f).max())
    np.testing.assert_allclose(snap.torque, t, rtol=0, atol=1e-8 * np.abs(t).max())
    np.testing.assert_allclose(snap.history, h, rtol=0, atol=1e-10 * np.abs(h).max())
    # and the weights matter at this level: unweighted forces differ by O(1)
    s_plain = _block(3)
    assert np.abs(f - reference.forces(s_plain, s.positions, s.half_step_velocities,
                                       s.angular_velocities.copy(), s.history, s.dt)[0]).max() \
        > 0.1 * np.abs(f).max()


def test_weighted_stable_step_holds():
    """stable_dt with a weight ramp (mass weights floored at 0.05): a run at 0.95 of it
    stays bounded, and it lies below the limit from the weighted operator's largest
    eigenvalue (converged by Lanczos, diagnostics.largest_eigenvalue)."""
    from mca import diagnostics

    s = _block(4)
    _set_ramp(s)
    dt = s.stable_dt()
    lam = diagnostics.largest_eigenvalue(s)
    estimate = 2.0 / np.sqrt(lam)
    print(f"weighted: dt / limit of the converged eigenvalue = {dt / estimate:.4f}")
    # measured: dt / limit = 0.380 (ρ = the floor's pair-to-mass weight ratio; 0.385 against
    # the 200-iteration power estimate it replaced)
    assert dt <= estimate
    s.half_step_velocities[:] = 1e-3 * np.random.default_rng(5).standard_normal((s.n, 3))
    s.set_dt(0.95 * dt)
    s.advance(5)
    e0 = s.energies()["total"]
    s.advance(2000)
    # measured: E/E0 = 1.0023 after 2000 steps (an instability would grow exponentially)
    assert s.energies()["total"] < 1.01 * e0
