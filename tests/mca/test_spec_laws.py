"""Spec-level checks of the pair laws, each from design/mca-model.md formulas written out by
hand here (not through mca/reference.py, which copies the kernels' choices): two automata,
the law's prediction in closed form, the engine's force compared with it."""
import numpy as np
import pytest

from mca.materials import STEEL, Material
from mca.system import Body, System

D = 1e-3
A = D / 2
SOFT = Material.from_E_nu(70e9, 0.33, 2700.0, name="aluminium")


def _pair(material_j=STEEL, **kw):
    """Two SC automata bonded along x (one body, or a group of two when the materials
    differ: the interface bond at exactly d)."""
    if material_j is STEEL:
        bodies = [Body("pair", ((0, 0, 0), (D, 0, 0)), STEEL, "sc", D)]
    else:
        bodies = [Body("i", ((0, 0, 0), (0, 0, 0)), STEEL, "sc", D, group="g"),
                  Body("j", ((D, 0, 0), (D, 0, 0)), material_j, "sc", D, group="g")]
    s = System(bodies, parallel=False, **kw)
    assert s.n == 2 and s.n_pairs == 1
    return s


def test_central_law_of_a_stretched_pair():
    """§3 + §5 for a lone SC pair stretched by ε: ξ_ij = ε (q = r/2), five empty directions
    with ξ_c = ξ̄ (1 − 3K/(2G)) (zero traction), so ξ̄ = ε / (1 + 7.5 K/G); the stress
    σ = −2G (ε − ξ̄) − 3K ξ̄ (compression +) acts over S = d² along n."""
    s = _pair()
    eps = 1e-4
    s.positions[1, 0] = D * (1 + eps)
    G, K = STEEL.G, STEEL.K
    xi_bar = eps / (1 + 7.5 * K / G)
    sigma = -2 * G * (eps - xi_bar) - 3 * K * xi_bar
    snap = s.evaluate()
    # exact in ε (q = r/2 is linear): measured 7.7e-13 (ξ̄) and 5.9e-13 (force), round-off
    assert snap.xi_bar[1] == pytest.approx(xi_bar, rel=2.5e-12)
    np.testing.assert_allclose(snap.force[1], [sigma * D * D, 0, 0], rtol=2e-12, atol=0)
    np.testing.assert_array_equal(snap.force[0], -snap.force[1])


def test_shear_law_of_a_pair_sheared_without_spin():
    """§4 with ω_i = ω_j = 0: γ̇ = (n × Δv/r) × n = Δv_t/r for each automaton, so
    τ = −(G_i + G_j) Δv t / r; after k steps of v along y the force on j is τ S along y."""
    s = _pair()
    s.set_dt(0.2 * s.stable_dt())
    v, k = 1e-2, 20
    s.prescribe_velocity([0], (0, 0, 0))
    s.prescribe_velocity([1], (0, v, 0))
    s.prescribe_spin([0, 1], (0, 0, 0))
    s.advance(k)
    s.stop()                                  # history committed to t_n
    y = s.positions[1, 1]
    assert y == pytest.approx(v * k * s.dt, rel=1e-12)
    r = np.hypot(D, y)
    tau = -2 * STEEL.G * y / r
    f = s.evaluate().force
    # plus the spring's normal pull −S τ²/(2 (G_i + G_j)) along n (the r-dependence of its
    # energy |τ|² S r/(2 (G_i + G_j)), a documented addition to §4): its y part is
    # (y/r)²/2 of τ S, 4.4e-11 here; the central part adds σ n_y with σ = O((y/d)²), measured 1.4e-11
    pull = -D * D * tau ** 2 / (2 * 2 * STEEL.G)
    print(f"relative difference {f[1, 1] / (tau * D * D + pull * y / r) - 1:.2e}")
    assert f[1, 1] == pytest.approx(tau * D * D + pull * y / r, rel=4e-11)


@pytest.mark.parametrize("material_j", [STEEL, SOFT], ids=["steel-steel", "steel-alu"])
def test_bending_law_turns_only_and_scales_with_G_sum(material_j):
    """§4: relative rotation about the bond axis (torsion, no shear: ω ∥ n) is resisted by
    a torque ∝ (G_i + G_j)(θ_j − θ_i) that turns the automata and never translates them."""
    s = _pair(material_j)
    s.set_dt(0.2 * s.stable_dt())
    omega, k = 10.0, 10
    s.prescribe_velocity([0, 1], (0, 0, 0))
    s.prescribe_spin([0], (0, 0, 0))
    s.prescribe_spin([1], (omega, 0, 0))
    s.advance(k)
    s.stop()
    snap = s.evaluate()
    # no force beyond the round-off of the unstrained central law: measured 1.4e-12 N,
    # 5e-14 of a bond's force at strain 1e-4 (27 N)
    assert np.abs(snap.force).max() < 1e-13 * STEEL.p_wave_modulus * 1e-4 * D * D
    np.testing.assert_array_equal(snap.torque[0], -snap.torque[1])
    theta = omega * k * s.dt
    per_gsum = snap.torque[0, 0] / ((STEEL.G + material_j.G) * theta)
    assert snap.torque[0, 0] > 0 and abs(snap.torque[0, 1:]).max() == 0.0
    # the factor S²/(12 (a_i + a_j)) (the documented area × lever choice) is the same for both
    assert per_gsum == pytest.approx(D**4 / (12 * D), rel=1e-9)


def test_contact_law_of_two_lone_automata():
    """§5: a lone automaton has ξ̄ = 0, so q_ic = a; two of different bodies at r = 2a − δ
    press with σ = c_i c_j/(c_i + c_j) δ = (G/a) δ over S = d² (c = 2G/a)."""
    delta = 1e-6 * D
    s = System([Body("i", ((0, 0, 0), (0, 0, 0)), STEEL, "sc", D),
                Body("j", ((D - delta, 0, 0), (D - delta, 0, 0)), STEEL, "sc", D)], parallel=False)
    assert s.physics().kernel.contact and s.n_pairs == 0
    f = s.evaluate().force
    sigma = STEEL.G / A * delta
    # overlap 1e-9 m from mm coordinates: round-off 1e-10 relative (measured 9.3e-11)
    np.testing.assert_allclose(f[1], [sigma * D * D, 0, 0], rtol=3e-10, atol=0)
    np.testing.assert_array_equal(f[0], -f[1])
