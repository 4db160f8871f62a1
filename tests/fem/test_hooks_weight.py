"""Continuum energy weight w(x) (fem/weights.py) in the explicit solver: masses, forces,
stiffness, stable step, dashpots and energies, each against an independent computation.

* Lumped mass: sum M̃_I = ∫ w rho dΩ, and each M̃_I equals the exact P1 integral
  ``rho Σ_e V_e (2 w_I + Σ_{J≠I} w_J) / 20`` computed in numpy (linear w: exact).
* Internal force: the numba hypoelastic force of a small Hooke stress state equals
  ``K_w u`` assembled from an independent UFL form with w written in x (SpatialCoordinate),
  to O(|grad u|) (geometric nonlinearity of the updated configuration).
* A constant weight c scales mass, stiffness, damping and dashpots alike: the free motion
  (with absorbing face and Rayleigh damping) is that of the unweighted solver, energies x c.
* Energy of a weighted free vibration is conserved (linear path: to round-off).
"""
import numpy as np
import pytest
from mpi4py import MPI

from fem import bcs, kernels
from fem.errors import InputError
from fem.explicit import STEEL, ExplicitSolver

L, WY, WZ = 0.1, 0.06, 0.05


def ramp(x):
    """A linear weight 0.2 .. 0.8 along x (dimensionless)."""
    return 0.2 + 0.6 * x[0] / L


@pytest.fixture(scope="module")
def msh():
    from dolfinx import mesh

    return mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array([L, WY, WZ])], [4, 3, 3])


@pytest.fixture(scope="module")
def hypo(msh):
    return ExplicitSolver(msh, STEEL, kinematics="hypoelastic", weight=ramp)


def test_weighted_lumped_mass_is_the_exact_p1_integral(hypo):
    s = hypo
    total = STEEL.rho * L * WY * WZ * 0.5          # ∫ (0.2 + 0.6 x/L) rho dV = 0.5 rho V
    for i in range(3):
        assert s.m[i::3].sum() == pytest.approx(total, rel=1e-13)
    w = ramp(s.X.T)
    vol = np.abs(s.vol6) / 6.0
    expect = np.zeros(len(s.X))
    ws = w[s.cells]                                 # (nc, 4)
    for a in range(4):
        np.add.at(expect, s.cells[:, a], STEEL.rho * vol * (ws[:, a] + ws.sum(axis=1)) / 20.0)
    assert np.abs(s.m[0::3] - expect).max() < 1e-13 * expect.max()


def _weighted_K(V):
    """K_w assembled independently: w written in x, not interpolated (PETSc Mat)."""
    import ufl
    from dolfinx import fem
    from dolfinx.fem import petsc as fpetsc

    from fem.forms import linear_stress, strain

    x = ufl.SpatialCoordinate(V.mesh)
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    a = (0.2 + 0.6 * x[0] / L) * ufl.inner(linear_stress(u, STEEL.K, STEEL.G), strain(v)) * ufl.dx
    K = fpetsc.assemble_matrix(fem.form(a))
    K.assemble()
    return K


def test_weighted_internal_force_equals_the_weighted_stiffness(hypo):
    s = hypo
    K = _weighted_K(s.V)
    rng = np.random.default_rng(3)
    amp = 1e-9                                      # |grad u| ~ 1e-8: geometry effect ~1e-8
    u = amp * rng.standard_normal(s.u.x.array.shape)
    s.u.x.array[:] = u
    s._x[:] = s.X + u.reshape(-1, 3)
    kernels.small_strain_stress(s.cells, s.X, u.reshape(-1, 3), s.lmbda, s.mu, s.sigma)
    s._compute_internal_force(dt=0.0)
    ref = K.createVecLeft()
    K.mult(s.u.vector, ref)
    err = np.abs(s._f_int.x.array - ref.array).max() / np.abs(ref.array).max()
    assert err < 3e-7                               # measured 8.2e-8 (O(|grad u|))
    # (the unweighted force differs from K_w u by 0.83 of its maximum: the test sees w)
    assert s._stored == pytest.approx(0.5 * float(u @ ref.array), rel=5e-9)   # 1.7e-9
    # the linear path's weighted stiffness is the same operator (P1 w of a linear ramp)
    s_lin = ExplicitSolver(s.msh, STEEL, kinematics="linear", weight=ramp)
    diff = s_lin.stiffness().copy()
    diff.axpy(-1.0, K)
    assert diff.norm() < 1e-12 * K.norm()


def test_constant_weight_leaves_the_free_motion_unchanged(msh):
    """w = c everywhere: M, K, beta K, alpha M and the dashpots all scale by c, so u(t) is
    the unweighted one to round-off and the energies are c times (an inconsistency in any
    one of them, e.g. an unweighted dashpot, is O(1) here)."""
    ft, ids = bcs.box_facet_tags(msh)
    c = 0.3
    runs = []
    for weight in (None, c):
        s = ExplicitSolver(msh, STEEL, [bcs.Absorbing("x-max"), bcs.Fixed("x-min")], ft, ids,
                           kinematics="hypoelastic", rayleigh=(1e3, 1e-8), weight=weight)
        X = s.X
        s.v.x.array[:] = (np.sin(np.pi * X[:, :1] / L) * [1.0, 0.4, -0.3]).ravel()
        runs.append((s, s.stable_dt()))
    (s0, dt0), (s1, dt1) = runs
    assert dt1 == pytest.approx(dt0, rel=1e-6)
    for s in (s0, s1):
        s.advance(0.9 * dt0, 200)
    assert np.abs(s1.u.x.array - s0.u.x.array).max() < 1e-12 * np.abs(s0.u.x.array).max()
    e0, e1 = s0.energies(), s1.energies()
    for key in ("kinetic", "stored_elastic", "dissipated"):
        assert e1[key] == pytest.approx(c * e0[key], rel=1e-10)
    assert e0["dissipated"] > 0.1 * e0["initial"]  # the dashpot and damping did act


@pytest.mark.parametrize("kinematics, limit", [("linear", 2e-13), ("hypoelastic", 1e-4)])
def test_weighted_free_vibration_conserves_energy(msh, kinematics, limit):
    """Free-free block, weight ramp, 1000 steps at 0.9 dt_crit: drift of kinetic + stored.
    Linear path: central differences conserve v^{n-1/2} M̃ v^{n+1/2}/2 + u K̃ u/2 exactly
    for any SPD pair (measured 5.7e-14), so only a mismatch of the weighted mass, force and
    energy shows; hypoelastic: O(strain) (measured 3.1e-5 at |grad u| ~ 5e-3)."""
    s = ExplicitSolver(msh, STEEL, kinematics=kinematics, weight=ramp)
    X = s.X
    s.v.x.array[:] = (np.cos(np.pi * X[:, :1] / L) * [1.0, 0.2, 0.1]).ravel()
    s.advance(0.9 * s.stable_dt(), 1000)
    e = s.energies()
    assert abs(e["drift"]) < limit
    assert abs(e["balance"]) < 1e-12 * e["initial"]


def test_zero_weight_is_floored_and_stays_stable(msh):
    """w = 0 on half the block: nodes of that half get the floor 1e-6, not zero mass; the
    stable step stays that of the unweighted mesh within a factor 2 and the run conserves
    energy."""
    s = ExplicitSolver(msh, STEEL, kinematics="linear",
                       weight=lambda x: (x[0] > 0.5 * L + 1e-9).astype(float))
    assert s.weight.n_floored > 0 and s.m.min() > 0.0
    dt = s.stable_dt()
    dt0 = ExplicitSolver(msh, STEEL, kinematics="linear").stable_dt()
    assert 0.5 * dt0 < dt < 2.0 * dt0
    s.v.x.array[:] = (np.sin(np.pi * s.X[:, :1] / L) * [1.0, 0.2, 0.1]).ravel()
    s.advance(0.9 * dt, 500)
    assert abs(s.energies()["drift"]) < 1e-11     # measured 3.7e-12 (masses 1e-6 .. 1)


def test_bad_weights_are_refused(msh):
    with pytest.raises(InputError, match="weight: values must lie in"):
        ExplicitSolver(msh, STEEL, weight=lambda x: 1.5 + 0 * x[0])
    with pytest.raises(InputError, match="weight: expected"):
        ExplicitSolver(msh, STEEL, weight=np.ones(3))
    with pytest.raises(InputError, match="weight_floor"):
        ExplicitSolver(msh, STEEL, weight=0.5, weight_floor=0.0)
    with pytest.raises(InputError, match="updated_geometry"):
        ExplicitSolver(msh, STEEL, weight=0.5, updated_geometry=False)
    with pytest.raises(InputError, match="integer >= 1"):
        ExplicitSolver(msh, STEEL, weight=ramp, weight_quadrature=0)


def quadratic(x):
    """A quadratic weight 0.1 .. 0.9 along x and y (dimensionless)."""
    return 0.1 + 0.8 * (x[0] / L) ** 2 * (0.5 + 0.5 * x[1] / WY)


def test_quadrature_sampled_weight(msh, hypo):
    """weight_quadrature=q samples a callable w at the degree-q points (numpy, no form):
    linear w gives the nodal mode's masses; quadratic w at q = 3 (w N_I of degree 3 is
    integrated exactly) gives sum M̃ = rho ∫ w dΩ (analytic: rho V (0.1 + 0.8 * 1/3 * 3/4))
    and exact cell means, whose stiffness equals that of a UFL form with w written in x.
    (The nodal mode, a P1 interpolant of this w, misses both at O(h^2).)"""
    s_lin = ExplicitSolver(msh, STEEL, kinematics="hypoelastic", weight=ramp,
                           weight_quadrature=2)
    assert np.abs(s_lin.m - hypo.m).max() < 1e-13 * hypo.m.max()
    assert np.abs(s_lin.weight.cell - hypo.weight.cell).max() < 1e-14
    s = ExplicitSolver(msh, STEEL, kinematics="linear", weight=quadratic, weight_quadrature=3)
    total = STEEL.rho * L * WY * WZ * (0.1 + 0.8 / 3.0 * 0.75)
    assert s.m[0::3].sum() == pytest.approx(total, rel=1e-13)
    import ufl
    from dolfinx import fem
    from dolfinx.fem import petsc as fpetsc

    from fem.forms import linear_stress, strain

    x = ufl.SpatialCoordinate(msh)
    u, v = ufl.TrialFunction(s.V), ufl.TestFunction(s.V)
    wq = 0.1 + 0.8 * (x[0] / L) ** 2 * (0.5 + 0.5 * x[1] / WY)
    K = fpetsc.assemble_matrix(fem.form(
        wq * ufl.inner(linear_stress(u, STEEL.K, STEEL.G), strain(v)) * ufl.dx))
    K.assemble()
    diff = s.stiffness().copy()
    diff.axpy(-1.0, K)
    assert diff.norm() < 1e-12 * K.norm()
    with pytest.raises(InputError, match="quadrature mode needs a callable"):
        ExplicitSolver(msh, STEEL, weight=np.ones(len(s.X)), weight_quadrature=2)


def test_reference_backend_applies_the_same_weight(msh):
    """The dolfinx form path (assembled inner(w_c sigma, grad v)) and the numba kernel, both
    weighted, give the same motion: measured 6e-16 relative (an unweighted dolfinx run
    differs by 0.12)."""
    runs = []
    for backend in ("numba", "dolfinx"):
        s = ExplicitSolver(msh, STEEL, kinematics="hypoelastic", backend=backend, weight=ramp)
        s.v.x.array[:] = (np.sin(np.pi * s.X[:, :1] / L) * [1.0, 0.4, -0.3]).ravel()
        s.advance(0.8 * s.stable_dt(), 30)
        runs.append(s)
    a, b = runs
    assert np.abs(a.u.x.array - b.u.x.array).max() < 1e-14 * np.abs(a.u.x.array).max()
    assert a.energies()["stored_elastic"] == pytest.approx(b.energies()["stored_elastic"],
                                                           rel=1e-13)
