"""The coupling core (ties, coupled step) against mock participants: the 1-D prototype.

Reproduces design/coupling.md's 1-D prototype of the bridging-domain scheme: a weighted
chain (spacing d) coupled to a weighted P1 bar (h = 2d) through an overlap of 8 d with a
linear ramp and exact multipliers. Automata sit at the centres of the d-cells nested in
the h-cells, so the chain's sampling of P1 shape functions is exact (midpoint rule) and the
patch test must hold to round-off. Energies are each side's weighted energies at t_n in
the form leapfrog conserves exactly for linear systems, so the balance holds to round-off.
"""
import numpy as np
import pytest

from coupling_mocks import LinearNetwork, p1_interpolation, weighted_bar, weighted_chain
from hybrid.coupling.constraint import VelocityTie
from hybrid.coupling.model import CoupledStep
from mca.errors import InputError

E, RHO, AREA = 200e9, 7800.0, 1.0
D, H, Z, DELTA, L = 1.0, 2.0, 560.0, 8.0, 1000.0
C = np.sqrt(E / RHO)


def alpha(x):
    """1 up to the zone edge Z, linear to 0 at Z + DELTA (the lattice's outer surface)."""
    return np.clip(1.0 - (np.asarray(x, float) - Z) / DELTA, 0.0, 1.0)


def build(dt_factor=0.9):
    n_a = int(round((Z + DELTA) / D))
    # automata at the d-cell centres 0.5 d ... Z + DELTA − d/2
    Xa, ma, Ka = weighted_chain(n_a, D, E, RHO, AREA, alpha, x0=0.5 * D)
    n_el = int(round((L - Z) / H))
    XI, mI, KI = weighted_bar(Z, n_el, H, E, RHO, AREA, alpha)
    tied = np.where(Xa > Z)[0]
    nodes = np.where(XI <= Z + DELTA)[0]
    chain = LinearNetwork(Xa, ma, Ka, tied)
    bar = LinearNetwork(XI, mI, KI, nodes, fixed=[len(XI) - 1])
    N = p1_interpolation(Xa[tied], XI[nodes])
    tie = VelocityTie(N, chain.overlap_inverse_mass(), bar.overlap_inverse_mass())
    return chain, bar, CoupledStep(chain, bar, tie, dt_factor)


def packet(chain, model, wavelength):
    """Right-going Gaussian-modulated cosine (amplitude 1 µm, width 1.5 λ) in the chain,
    4.5 widths left of the overlap; the bar at rest. u at t = 0, v at t = −Δt/2, both from
    the leapfrog chain's own dispersion (phase speed of the carrier), so no left-going part
    is launched."""
    k, sig, dt = 2 * np.pi / wavelength, 1.5 * wavelength, model.dt
    omega = 2.0 / dt * np.arcsin(C * dt / D * np.sin(k * D / 2))   # leapfrog chain dispersion
    cp = omega / k
    x0 = Z - 4.5 * sig

    def u(x, t):
        xi = x - x0 - cp * t
        return 1e-6 * np.exp(-0.5 * np.minimum((xi / sig) ** 2, 600.0)) * np.cos(k * xi)
    chain.u[:] = u(chain.X, 0.0)
    chain.v[:] = (u(chain.X, 0.0) - u(chain.X, -dt)) / dt
    return sig


def chain_energy_left_of(chain, x_max):
    """Unweighted energy of the chain's automata and springs left of ``x_max`` at t_n (J)."""
    vn = 0.5 * (chain._v_old + chain.v)
    mask = chain.X < x_max
    kin = 0.5 * np.sum((chain.m * vn * vn)[mask])
    du = np.diff(chain._u_n)[mask[1:]]
    return kin + 0.5 * E * AREA / D * np.sum(du * du)


def test_patch_uniform_strain_stays_uniform_to_round_off():
    """Ghost forces: a uniform strain of chain and bar is an equilibrium of the coupled pair."""
    chain, bar, model = build()
    eps = 1e-4
    chain.u[:] = eps * chain.X
    bar.u[:] = eps * bar.X
    chain.free[0] = False                  # hold the chain's far end (the bar's is fixed)
    model.advance(1000)
    v_scale = C * eps                      # 0.5 m/s: the speed a released strain would give
    # round-off: the forces cancel spring terms ~ X/d = 560 times T; measured 5.5e-12
    # (chain) and 2.3e-12 (bar) of c·ε after 1000 steps
    assert np.max(np.abs(chain.v)) < 1.6e-11 * v_scale
    assert np.max(np.abs(bar.v)) < 1.6e-11 * v_scale


def test_ties_hold_after_every_step():
    chain, bar, model = build()
    packet(chain, model, 20 * H)
    model.advance(400, check_every=1)
    # relative residual |v_a − N v_I| / max|v_a|: measured 1.1e-15
    assert model.max_residual < 1e-12


def test_energy_conserved_over_1e4_steps_while_a_packet_crosses():
    """Weighted energy of both sides: bounded leapfrog fluctuation, no drift (k = 1)."""
    chain, bar, model = build()
    packet(chain, model, 10 * H)
    model.step()
    e0 = model.energies()["total"]
    dev = []
    for _ in range(100):
        model.advance(100, check_every=100)
        dev.append(model.energies()["total"] / e0 - 1.0)
    # measured max |ΔE/E0| = 2.3e-15: round-off (the t_n form is leapfrog's invariant)
    assert np.max(np.abs(dev)) < 1e-14


# measured reflected fractions: 20h 1.9e-5, 10h 2.8e-5, 6h 1.7e-4, 4h 8.4e-5, 3h 0.51
@pytest.mark.parametrize("over_h, low, high", [(20, 0, 6e-5), (10, 0, 9e-5), (6, 0, 5e-4),
                                               (4, 0, 3e-4), (3, 0.35, 0.7)])
def test_reflection_of_a_packet_from_the_discrete_side(over_h, low, high):
    """Reflected energy fraction of a P packet of wavelength over_h·h entering the bar.

    Resolved waves (≥ 4h) pass; at 3h, past what the P1 bar carries at this step, half
    comes back (design/coupling.md: 55-99 % for 2h < λ ≤ 3h in its prototype)."""
    chain, bar, model = build()
    sig = packet(chain, model, over_h * H)
    model.step()
    e0 = model.energies()["total"]
    t_end = (9 * sig + 2 * DELTA) / C             # packet through the overlap, echo back out
    model.advance(int(t_end / model.dt))
    reflected = chain_energy_left_of(chain, Z - 2 * D) / e0
    assert low <= reflected < high


def test_tie_refuses_inconsistent_input():
    N = p1_interpolation(np.array([0.5]), np.array([0.0, 1.0]))
    with pytest.raises(InputError, match="positive weighted mass"):
        VelocityTie(N, np.zeros((1, 3)), np.ones((2, 3)))
    with pytest.raises(InputError, match="do not match"):
        VelocityTie(N, np.ones((2, 3)), np.ones((2, 3)))


def _random_interpolation(rng, n_a, n_I):
    """(n_a, n_I) dense rows of 4 positive weights summing to 1 (P1-like, random nodes)."""
    N = np.zeros((n_a, n_I))
    for a in range(n_a):
        cols = rng.choice(n_I, 4, replace=False)
        w = rng.random(4)
        N[a, cols] = w / w.sum()
    return N


def test_nodal_solve_equals_the_multiplier_solve():
    """The Woodbury form (nodal system) gives the corrections of the multiplier system
    A λ' = g*, A = diag(1/m̃) + N diag(1/M̃) Nᵀ, solved densely here, prescribed dofs too."""
    rng = np.random.default_rng(3)
    n_a, n_I = 40, 12
    N = _random_interpolation(rng, n_a, n_I)
    inv_a = 1.0 / rng.uniform(0.1, 2.0, (n_a, 3))
    inv_I = 1.0 / rng.uniform(1.0, 5.0, (n_I, 3))
    inv_I[2, 1] = 0.0                                  # one prescribed component
    va, vI = rng.standard_normal((n_a, 3)), rng.standard_normal((n_I, 3))
    dva, dvI = VelocityTie(N, inv_a, inv_I).solve(va, vI)
    for c in range(3):
        A = np.diag(inv_a[:, c]) + N @ np.diag(inv_I[:, c]) @ N.T
        lam = np.linalg.solve(A, va[:, c] - N @ vI[:, c])
        assert np.allclose(dva[:, c], -lam * inv_a[:, c], rtol=0, atol=1e-12)
        assert np.allclose(dvI[:, c], inv_I[:, c] * (N.T @ lam), rtol=0, atol=1e-12)
    assert dvI[2, 1] == 0.0
    assert np.max(np.abs(va + dva - N @ (vI + dvI))) < 1e-13


@pytest.mark.parametrize("case", ["all free", "prescribed node", "held automaton"])
def test_compiled_tie_solve_equals_the_scipy_reference(case):
    """The compiled per-step loops (hybrid/coupling/tie_kernels.py) against the same solve
    done with scipy's sparse products and SuperLU's triangular solves: one factorisation for
    all components, one per distinct set of prescribed dofs, and held automaton rows."""
    rng = np.random.default_rng(7)
    n_a, n_I = 40, 25
    N = _random_interpolation(rng, n_a, n_I)
    inv_a = np.repeat(1.0 / rng.uniform(0.1, 2.0, (n_a, 1)), 3, axis=1)
    inv_I = np.repeat(1.0 / rng.uniform(1.0, 5.0, (n_I, 1)), 3, axis=1)
    if case == "prescribed node":
        inv_I[3, 0] = inv_I[7, 2] = 0.0        # two components, two factorisations
    if case == "held automaton":
        inv_a[5, 1] = 0.0
    tie = VelocityTie(N, inv_a, inv_I)
    assert len(tie._factors) == {"all free": 1, "prescribed node": 3, "held automaton": 2}[case]
    for _ in range(3):                         # the buffers are reused between calls
        va, vI = rng.standard_normal((n_a, 3)), rng.standard_normal((n_I, 3))
        ref_a, ref_I = tie.solve_reference(va, vI)
        dva, dvI = tie.solve(va, vI)
        # both are the same direct solve in another summation order: a few ulp (measured
        # max 4.4e-16 of O(1) velocities)
        assert np.max(np.abs(dva - ref_a)) < 1e-14
        assert np.max(np.abs(dvI - ref_I)) < 1e-14
        assert np.max(np.abs(tie.residual(va + dva, vI + dvI))) < 1e-13
