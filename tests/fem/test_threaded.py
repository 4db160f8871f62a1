"""The hypoelastic step on threads (fem/threaded.py) against the one-thread kernel.

What it reproduces: the parts kernel computes the same cell arithmetic as
``fem.blocked.hypoelastic_step_force_blocked`` (itself tested against the scalar kernels and
the dolfinx form path in test_explicit_paths.py), so stresses and the forces of nodes inside
one part agree with the one-thread kernel to round-off (a cell may fall in a vector lane in one and the scalar
remainder loop in the other: measured ≤ 9.4e-17 of max |σ|, 3.6e-17 of max |f|), the nodes on
the parts' cuts to the round-off of a reordered sum (measured ≤ 2.2e-16 of max |f|); the node
split is checked against a brute-force classification; a solver on two threads follows the
one-thread solver's trajectory to round-off and repeats itself bit for bit.
"""
import numpy as np
import pytest
from mpi4py import MPI

from fem import bcs, blocked
from fem.errors import InputError
from fem.explicit import STEEL, ExplicitSolver
from fem.threaded import PartedStep, split_parts

# several numba threads: make test runs these apart from its parallel workers
pytestmark = pytest.mark.threads


def _box(n=(10, 5, 5)):
    from dolfinx import mesh

    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array([0.2, 0.1, 0.1])], list(n))
    ft, ids = bcs.box_facet_tags(msh)
    return msh, ft, ids


def _state(s, seed=0):
    rng = np.random.default_rng(seed)
    x = s.X + 1e-4 * rng.standard_normal(s.X.shape)
    v = rng.standard_normal(s.X.shape)
    sigma = 1e7 * rng.standard_normal(s.sigma.shape)
    return x, v, sigma


@pytest.mark.parametrize("parts", [2, 3, 5])
def test_split_matches_brute_force(parts):
    msh, ft, ids = _box()
    s = ExplicitSolver(msh, STEEL, kinematics="hypoelastic")
    bounds, slot, shared = split_parts(s.cells, s.n_nodes, parts)
    assert bounds[0] == 0 and bounds[-1] == s.n_cells and len(bounds) == parts + 1
    assert np.diff(bounds).max() - np.diff(bounds).min() <= 1          # equal shares
    owners = [set() for _ in range(s.n_nodes)]
    for p in range(parts):
        for cell in s.cells[bounds[p]:bounds[p + 1]]:
            for node in cell:
                owners[node].add(p)
    expect = np.array([len(o) > 1 for o in owners])
    assert np.array_equal(slot >= 0, expect)
    assert np.array_equal(shared, np.flatnonzero(expect))
    assert np.array_equal(slot[shared], np.arange(shared.size))


@pytest.mark.parametrize("parts", [2, 3])
def test_parts_kernel_matches_the_one_thread_kernel(parts):
    msh, ft, ids = _box()
    s = ExplicitSolver(msh, STEEL, kinematics="hypoelastic")
    assert s.n_cells > 4 * blocked.B and (s.n_cells // parts) % blocked.B   # unaligned cuts
    x, v, sigma0 = _state(s)
    dt = 1e-7
    sig_a, f_a = sigma0.copy(), np.zeros_like(x)
    bad_a, e_a = blocked.hypoelastic_step_force_blocked(s._cells_u, x, v, dt, s.lmbda, s.mu,
                                                        s.sign6, sig_a, f_a, True)
    step = PartedStep(s._cells_u, s.n_nodes, parts)
    sig_b, f_b = sigma0.copy(), np.zeros_like(x)
    bad_b, e_b = step(s._cells_u, x, v, dt, s.lmbda, s.mu, s.sign6, sig_b, f_b, True)
    assert bad_a == bad_b == -1
    scale = np.abs(f_a).max()
    assert np.abs(sig_b - sig_a).max() <= 3e-16 * np.abs(sig_a).max()     # measured 9.4e-17
    inner = step.slot < 0
    assert np.abs(f_b[inner] - f_a[inner]).max() <= 1e-16 * scale         # measured 3.6e-17
    assert np.abs(f_b - f_a).max() <= 6e-16 * scale                       # measured 2.2e-16
    assert e_b == pytest.approx(e_a, rel=5e-16)                          # measured 1.7e-16
    assert 0 < step.shared.size < 0.5 * s.n_nodes
    # the scratch is reused: a second call gives the same again
    sig_c, f_c = sigma0.copy(), np.zeros_like(x)
    step(s._cells_u, x, v, dt, s.lmbda, s.mu, s.sign6, sig_c, f_c, True)
    assert np.array_equal(sig_c, sig_b) and np.array_equal(f_c, f_b)


def test_parts_kernel_reports_the_first_bad_cell():
    """An inverted cell in the second part and a NaN node in the third: the first bad cell
    in cell order, as the one-thread kernel reports it."""
    msh, ft, ids = _box()
    s = ExplicitSolver(msh, STEEL, kinematics="hypoelastic")
    step = PartedStep(s._cells_u, s.n_nodes, 3)
    x, v = s.X.copy(), np.zeros_like(s.X)
    c1 = int(step.bounds[1]) + 7
    a, b = s.cells[c1, 1], s.cells[c1, 2]
    x[[a, b]] = x[[b, a]]                        # swap two nodes: cell c1 (and others) turn
    late = int(step.bounds[2]) + 3
    x[s.cells[late, 0], 2] = np.nan
    results = []
    for fn in (blocked.hypoelastic_step_force_blocked, step):
        bad, _ = fn(s._cells_u, x, v, 1e-7, s.lmbda, s.mu, s.sign6, s.sigma.copy(),
                    np.zeros_like(x), True)
        results.append(bad)
    assert results[0] == results[1] and results[0] >= 0
    assert results[0] < step.bounds[2]           # the swap's cells come before the NaN one


def test_two_threads_follow_one_thread():
    """100 steps of a bar pulled at one end with a dashpot face: two threads against one,
    to round-off (measured max |Δu| 6.1e-16 of max |u|, |Δσ| 1.4e-15 of max |σ|, stored
    energy equal), and two threads repeat themselves
    bit for bit."""
    runs = []
    for threads in (1, 2, 2):
        msh, ft, ids = _box()
        conds = [bcs.Fixed("x-min"), bcs.Velocity("x-max", (2.0, 1.0, -0.5)),
                 bcs.Absorbing("y-max")]
        s = ExplicitSolver(msh, STEEL, conds, ft, ids, kinematics="hypoelastic",
                           initial_stress=np.diag([1e8, -2e8, 3e7]), threads=threads)
        s.advance(0.5 * s.stable_dt(), 100)
        runs.append(s)
    one, two, again = runs
    u1, u2 = one.u.x.array, two.u.x.array
    assert np.abs(u2 - u1).max() <= 2e-15 * np.abs(u1).max()
    assert np.abs(two.sigma - one.sigma).max() <= 4e-15 * np.abs(one.sigma).max()
    assert two.energies()["stored_elastic"] == pytest.approx(one.energies()["stored_elastic"],
                                                             rel=1e-15)
    assert np.array_equal(again.u.x.array, u2) and np.array_equal(again.sigma, two.sigma)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_threads_refused(bad):
    msh, ft, ids = _box((2, 1, 1))
    with pytest.raises(InputError, match="threads"):
        ExplicitSolver(msh, STEEL, kinematics="hypoelastic", threads=bad)


def test_threaded_vector_updates_match_the_one_thread_kernels():
    """The velocity update elementwise (the same bits); the displacement update to one
    rounding of u + dt v (the loops' remainders may or may not fuse the multiply-add:
    measured 7 of 3001 entries differ, the largest by 0.93 of the rounding bound below),
    its energy sums reduced per thread (measured 4.6e-18, 1.5e-16, 3.6e-16 of their
    magnitudes)."""
    from fem import kernels
    from fem.threaded import (displacement_update_and_power_parallel,
                              velocity_update_parallel)
    rng = np.random.default_rng(5)
    n = 3001
    v, vo, fi, fe, fv, inv_m, m, u, x = (rng.standard_normal(n) for _ in range(9))
    a = [arr.copy() for arr in (v, vo)]
    b = [arr.copy() for arr in (v, vo)]
    kernels.velocity_update(a[0], a[1], fi, fe, fv, inv_m, 1e-3, 0.99, 0.98)
    velocity_update_parallel(b[0], b[1], fi, fe, fv, inv_m, 1e-3, 0.99, 0.98)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    ua, xa, ub, xb = u.copy(), x.copy(), u.copy(), x.copy()
    ka, wa, va = kernels.displacement_update_and_power(ua, xa, v, vo, fi, fe, fv, m, 1e-3,
                                                       1.1e-3, 0.3, n - 7)
    kb, wb, vb = displacement_update_and_power_parallel(ub, xb, v, vo, fi, fe, fv, m, 1e-3,
                                                        1.1e-3, 0.3, n - 7)
    for a_, b_ in ((ua, ub), (xa, xb)):
        assert np.all(np.abs(a_ - b_) <= 2.3e-16 * (np.abs(a_) + 1.1e-3 * np.abs(v)))
    scale = np.sum(np.abs(m * vo * v))                  # the sums' own magnitude
    assert abs(ka - kb) <= 2e-17 * scale and abs(va - vb) <= 5e-16 * np.sum(v * v)
    assert np.abs(wa - wb).max() <= 1e-15 * np.abs(wa).max()
