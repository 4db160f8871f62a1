"""The numba passes agree with the plain-numpy reference (mca/reference.py) to round-off,
for every rotation mode, with viscosity, and for a two-material composite."""
import numpy as np
import pytest
from conftest import D, SOFT, project_history_on_previous_axes

from mca import reference
from mca.materials import STEEL, Material
from mca.system import Body, System

VISCOUS = Material(K=STEEL.K, G=STEEL.G, rho=STEEL.rho, name="viscous", eta_n=50.0, eta_t=30.0)


def _perturbed(system, rng, dt):
    n = system.n
    system.positions[:] += 1e-3 * D * rng.standard_normal((n, 3))
    system.half_step_velocities[:] = rng.standard_normal((n, 3))
    system.angular_velocities[:] = rng.standard_normal((n, 3)) / D
    system.history[:, :3] = 1e6 * rng.standard_normal((system.n_pairs, 3))
    project_history_on_previous_axes(system, dt)
    system.history[:, 3:] = 1e-3 * rng.standard_normal((system.n_pairs, 3))
    system.set_dt(dt)
    system._history_current = False  # a mid-run state: the history is at t_{n-1}


@pytest.mark.parametrize("rotation", ["explicit", "averaged", "none"])
@pytest.mark.parametrize("material", [STEEL, VISCOUS], ids=["elastic", "viscous"])
def test_force_pass_matches_reference(rotation, material, rng):
    s = System([Body("a", ((0, 0, 0), (4 * D, 4 * D, 2 * D)), material, "fcc", D, group="g"),
                Body("b", ((0, 0, 2.5 * D), (4 * D, 4 * D, 4 * D)), SOFT, "fcc", D, group="g")],
               rotation=rotation)
    # the interface bonds (rest length 1.086 d, not a_i + a_j) are exercised: 18 mixed pairs
    # (0 before interface bonds existed)
    assert np.count_nonzero(s.kind[s.pair_i] != s.kind[s.pair_j]) == 18
    _perturbed(s, rng, 0.3 * s.stable_dt())
    omega = s.angular_velocities.copy()
    f_ref, t_ref, h_ref = reference.forces(s, s.positions, s.half_step_velocities, omega, s.history, s.dt)
    snap = s.evaluate()
    # round-off bound: the per-automaton sums have 12 terms with random history ~100x
    # larger than their sum, added in a different order under fastmath
    f_scale = np.abs(f_ref).max()
    np.testing.assert_allclose(snap.force, f_ref, rtol=0, atol=1e-8 * f_scale)
    if rotation != "none":
        np.testing.assert_allclose(snap.torque, t_ref, rtol=0, atol=1e-8 * np.abs(t_ref).max())
    np.testing.assert_allclose(snap.history[:, :3], h_ref[:, :3], rtol=0, atol=1e-10 * np.abs(h_ref[:, :3]).max())
    if rotation == "explicit":
        np.testing.assert_allclose(snap.history[:, 3:], h_ref[:, 3:], rtol=0, atol=1e-10 * np.abs(h_ref[:, 3:]).max())


def test_pair_force_is_bit_identical_from_both_sides(rng):
    """The canonical pair evaluation: the sum of all internal forces vanishes to round-off."""
    s = System([Body("a", ((0, 0, 0), (5 * D, 5 * D, 5 * D)), STEEL, "hcp", D)])
    _perturbed(s, rng, 0.3 * s.stable_dt())
    f = s.evaluate().force
    assert np.abs(f.sum(axis=0)).max() < 1e-12 * np.abs(f).sum()


def test_mean_strain_matches_reference(rng):
    s = System([Body("a", ((0, 0, 0), (4 * D, 4 * D, 4 * D)), STEEL, "sc", D)])
    s.positions[:] *= 1.0 + 1e-4
    xi_ref, _, _ = reference.mean_strain(s, s.positions, s.half_step_velocities)
    snap = s.evaluate()
    np.testing.assert_allclose(snap.xi_bar, xi_ref, rtol=1e-12, atol=1e-15)
    # a uniform dilatation gives the bond strain to every full neighbourhood; on a free face
    # the empty directions take the zero-traction strain ξ̄ B/(2G) instead (§5), so there
    # ξ̄ = Σ ξ / (N − n_f B/(2G))
    full = s.n_nbr == 6
    np.testing.assert_allclose(snap.xi_bar[full], 1e-4, rtol=1e-9)
    m = STEEL
    B = 2 * m.G - 3 * m.K
    n_f = 6 - s.n_nbr[~full]
    np.testing.assert_allclose(snap.xi_bar[~full], s.n_nbr[~full] * 1e-4 / (6 - n_f * B / (2 * m.G)), rtol=1e-9)


def test_kind_pair_constants_reproduce_the_split_laws(rng):
    """The kernels evaluate the splits as multiply-adds with per-kind-pair constants; they
    must equal the laws' formulas (laws.geometric_split, laws.equal_stress_split)."""
    from mca.kernels import kinds as KC
    from mca.kernels.laws import equal_stress_split, geometric_split
    s = System([Body("a", ((0, 0, 0), (2 * D, 2 * D, 2 * D)), STEEL, "sc", D, group="g"),
                Body("b", ((0, 0, 3 * D), (2 * D, 2 * D, 5 * D)), SOFT, "sc", 1.2 * D, group="g")])
    assert np.count_nonzero(s.kind[s.pair_i] != s.kind[s.pair_j]) > 0   # 8 interface bonds
    kt = s.ktab
    for ka in (0, 1):
        for kb in (0, 1):
            col = KC.PAIR_BASE + kb * KC.NP
            for r, xa, xb in rng.uniform([0.9 * D, -1e-3, -1e-3], [1.2 * D, 1e-3, 1e-3], (5, 3)):
                a_a, c_a, B_a = kt[ka, KC.A], kt[ka, KC.C], kt[ka, KC.B]
                a_b, c_b, B_b = kt[kb, KC.A], kt[kb, KC.C], kt[kb, KC.B]
                q0 = geometric_split(r, a_a, c_a, a_b, c_b)
                xi0 = kt[ka, col + KC.P_XI_ALPHA] + kt[ka, col + KC.P_XI_BETA] * r
                assert xi0 == pytest.approx((q0 - a_a) / a_a, rel=1e-12, abs=1e-15)
                q = equal_stress_split(r, a_a, c_a, B_a, xa, a_b, c_b, B_b, xb)
                q_table = (kt[ka, col + KC.P_Q_ALPHA] + kt[ka, col + KC.P_Q_BETA] * r
                           + (B_a * xa - B_b * xb) * kt[ka, col + KC.P_INV_CSUM])
                assert q_table == pytest.approx(q, rel=1e-12)
