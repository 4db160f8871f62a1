"""The numba per-step kernels against the dolfinx form/Expression reference and numpy.

Round-off agreement (relative 1e-12) is the criterion: both compute the same discrete
operator, so any larger difference is a bug, not a discretisation effect.
"""
import numpy as np
import pytest
from mpi4py import MPI

from fem import bcs, kernels
from fem.explicit import STEEL, ExplicitSolver
from fem.reference import jaumann_update_numpy

SIGMA0 = np.diag([1e8, -2e8, 3e7]) + 1e7


def _bar(comm=MPI.COMM_SELF, n=(6, 3, 3)):
    from dolfinx import mesh

    msh = mesh.create_box(comm, [np.zeros(3), np.array([0.2, 0.1, 0.1])], list(n))
    ft, ids = bcs.box_facet_tags(msh)
    return msh, ft, ids


def _run(backend, steps=40, **kw):
    msh, ft, ids = _bar()
    # large prescribed velocity: finite strain and rotation, so the geometry update matters
    conds = [bcs.Fixed("x-min"), bcs.Velocity("x-max", (2.0, 1.0, -0.5)), bcs.Absorbing("y-max")]
    s = ExplicitSolver(msh, STEEL, conds, ft, ids, kinematics="hypoelastic",
                       initial_stress=SIGMA0, backend=backend, rayleigh=(1e3, 1e-8), **kw)
    s.advance(0.5 * s.stable_dt(), steps)
    return s


def test_numba_matches_dolfinx_reference_path():
    a, b = _run("numba"), _run("dolfinx")
    for x, y in ((a.u.x.array, b.u.x.array), (a.v.x.array, b.v.x.array), (a.sigma, b.sigma),
                 (a._f_int.x.array, b._f_int.x.array)):
        assert np.abs(x - y).max() <= 1e-12 * np.abs(y).max()
    ea, eb = a.energies(), b.energies()
    for key in ("kinetic", "stored_elastic", "internal_work", "external_work", "dissipated"):
        assert ea[key] == pytest.approx(eb[key], rel=1e-11)


def test_fused_kernel_matches_separate_kernels():
    """hypoelastic_step_force == stress_update_jaumann + internal_force (same state), and
    the blocked SIMD variant == hypoelastic_step_force."""
    s = _run("numba", steps=5)
    rng = np.random.default_rng(0)
    u = s.u.x.array.reshape(-1, 3) + 1e-4 * rng.standard_normal((s.n_nodes, 3))
    v = rng.standard_normal((s.n_nodes, 3))
    dt = 1e-6
    sig_a, sig_b = s.sigma.copy(), s.sigma.copy()
    f_a, f_b = np.zeros((s.n_nodes, 3)), np.zeros((s.n_nodes, 3))
    bad, e_a = kernels.hypoelastic_step_force(s.cells, s.X + u, v, dt, s.lmbda, s.mu, s.sign6,
                                              sig_a, f_a, True)
    assert bad == -1
    assert kernels.stress_update_jaumann(s.cells, s.X, u, v, dt, s.lmbda, s.mu, s.sign6,
                                         sig_b, True, True) == -1
    e_b = kernels.internal_force(s.cells, s.X, u, sig_b, f_b, True, s.lmbda, s.mu)
    assert np.abs(sig_a - sig_b).max() <= 1e-12 * np.abs(sig_b).max()
    assert np.abs(f_a - f_b).max() <= 1e-12 * np.abs(f_b).max()
    assert e_a == pytest.approx(e_b, rel=1e-12)
    # the SIMD-blocked variant the solver runs (several blocks and a partial one)
    sig_c, f_c = s.sigma.copy(), np.zeros((s.n_nodes, 3))
    assert s.n_cells > kernels.B and s.n_cells % kernels.B
    bad, e_c = kernels.hypoelastic_step_force_blocked(s.cells, s.X + u, v, dt, s.lmbda, s.mu,
                                                      s.sign6, sig_c, f_c, True)
    assert bad == -1
    assert np.abs(sig_c - sig_a).max() <= 1e-12 * np.abs(sig_a).max()
    assert np.abs(f_c - f_a).max() <= 1e-12 * np.abs(f_a).max()
    assert e_c == pytest.approx(e_a, rel=1e-12)


def test_stress_kernel_matches_numpy_jaumann():
    """Numba Hughes–Winget update against numpy (np.linalg.solve for Q_h), on the reference mesh
    with gradients from numpy shape functions."""
    s = _run("numba", steps=1)
    rng = np.random.default_rng(1)
    v = rng.standard_normal((s.n_nodes, 3)) * 50.0
    u = np.zeros_like(v)
    dt = 2e-6
    sig = s.sigma.copy()
    kernels.stress_update_jaumann(s.cells, s.X, u, v, dt, s.lmbda, s.mu, s.sign6, sig, True, False)
    p = s.X[s.cells]                                   # (nc, 4, 3)
    J = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]], axis=2)
    Jinv = np.linalg.inv(J)                            # rows: grad phi_1..3
    B = np.concatenate([-Jinv.sum(axis=1)[:, None, :], Jinv], axis=1)   # (nc, 4, 3)
    L = np.einsum("kai,kaj->kij", v[s.cells], B)
    ref = jaumann_update_numpy(s.sigma, L, dt, s.lmbda, s.mu)
    assert np.abs(sig - ref).max() <= 1e-12 * np.abs(ref).max()


def test_linear_and_hypoelastic_paths_agree_for_small_strain():
    """Same bar, tiny pulse: K u and the hypoelastic update differ by O(strain) only."""
    from fem.studies import bar_conditions

    msh, ft, ids = _bar(n=(10, 2, 2))
    out = []
    for kin in ("linear", "hypoelastic"):
        s = ExplicitSolver(msh, STEEL, bar_conditions("fixed", 10e-6, traction=1e5), ft, ids,
                           kinematics=kin)
        s.advance(0.8 * s.stable_dt(), 60)
        out.append(s.v.x.array.copy())
    # strain ~ 1e5 Pa / 2.8e11 Pa ~ 4e-7: geometric nonlinearity is that small
    assert np.abs(out[0] - out[1]).max() <= 1e-5 * np.abs(out[0]).max()


def test_stable_dt_matches_dense_eigenvalue():
    """SLEPc lambda_max(M^-1 K) against scipy's dense generalized eigensolver (small mesh)."""
    import scipy.linalg

    msh, ft, ids = _bar(n=(3, 2, 2))
    s = ExplicitSolver(msh, STEEL)
    K = s.stiffness()
    Kd = K.convert("dense").getDenseArray()
    lam = scipy.linalg.eigh(Kd, np.diag(s.m), eigvals_only=True).max()
    assert s.stable_dt() == pytest.approx(2.0 / np.sqrt(lam), rel=1e-5)
    assert s.stable_dt() <= 2.0 / np.sqrt(lam)        # the margin keeps it on the safe side
    s_damped = ExplicitSolver(msh, STEEL, rayleigh=(0.0, 1e-7))
    xi = 0.5 * 1e-7 * np.sqrt(lam)
    assert s_damped.stable_dt() == pytest.approx(2 / np.sqrt(lam) * (np.sqrt(1 + xi**2) - xi),
                                                 rel=1e-5)
