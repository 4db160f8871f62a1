"""Bodies of one linked group are bonded across their interface (a coating on a substrate).

Regressions of bodies in one group having no bond between them (bonds only at exactly
a_i + a_j, each body's lattice at its own corner, ``fill(origin=...)`` without effect):
the FCC composite of the kernel tests had 0 mixed bonds, a coating under tension flew off.
"""
import numpy as np
import pytest
from conftest import D, SOFT, bond_force_scale

from mca.errors import InputError
from mca.lattice import fill
from mca.materials import STEEL, Material
from mca.packings import get_packing
from mca.system import Body, System

ZRO2 = Material(K=70e9, G=30e9, rho=5600.0, name="ZrO2")   # mca-model §8


def _mixed_bonds(s):
    return int(np.count_nonzero(s.kind[s.pair_i] != s.kind[s.pair_j]))


def test_fill_origin_places_the_lattice():
    """Old code: origin ignored (x mod d = 0 instead of 0.25 d)."""
    pts = fill(((0, 0, 0), (3 * D, 3 * D, 3 * D)), get_packing("sc"), D, origin=(0.25 * D, 0.5 * D, 7 * D))
    for axis, off in enumerate((0.25, 0.5, 0.0)):
        frac = np.mod(pts[:, axis] / D - off + 0.5, 1.0) - 0.5
        assert np.abs(frac).max() < 1e-9
    assert pts[:, 0].min() == pytest.approx(0.25 * D)
    assert len(pts) == 3 * 3 * 4


def _fcc_composite():
    return System([Body("a", ((0, 0, 0), (4 * D, 4 * D, 2 * D)), STEEL, "fcc", D, group="g"),
                   Body("b", ((0, 0, 2.5 * D), (4 * D, 4 * D, 4 * D)), SOFT, "fcc", D, group="g")])


def test_composite_at_rest_stays_at_rest():
    """Interface bonds at their initial distance (here 1.086 d against a_i + a_j = d): no
    ghost force. Old code: 0 mixed bonds. Measured max |F| 1e-10 N = 4e-12 of a bond force."""
    s = _fcc_composite()
    assert _mixed_bonds(s) == s.n_interface_bonds == 18
    offsets = s.shift[:, 3][s.kind[s.pair_i] != s.kind[s.pair_j]]
    assert np.abs(offsets).max() > 0.05 * D          # the rest lengths differ from a_i + a_j
    scale = bond_force_scale(s)
    assert np.abs(s.evaluate().force).max() < 1e-10 * scale
    s.set_dt(0.5 * s.stable_dt())
    s.advance(200)
    assert np.abs(s.positions - s.reference_positions).max() < 1e-12 * D
    assert np.abs(s.velocities()).max() < 1e-9   # m/s


def test_group_without_a_shared_bond_is_refused():
    with pytest.raises(InputError, match="share no bond"):
        System([Body("a", ((0, 0, 0), (2 * D, 2 * D, 2 * D)), STEEL, "sc", D, group="g"),
                Body("b", ((0, 0, 5 * D), (2 * D, 2 * D, 7 * D)), SOFT, "sc", D, group="g")])


GAP = 1.05   # first coating layer 1.05 d above the substrate's top: 5 % off a_s + a_c


def _coating(sub_top=6 * D, coat_top=10 * D):
    """Steel SC substrate (d) under a ZrO2 SC coating (d): 5x5 automata cross-section; the
    interface bonds have rest length 1.05 d (the old code bonded only at exactly d)."""
    z0 = sub_top + GAP * D
    return System([Body("substrate", ((0, 0, 0), (4 * D, 4 * D, sub_top)), STEEL, "sc", D, group="g"),
                   Body("coating", ((0, 0, z0), (4 * D, 4 * D, coat_top)), ZRO2, "sc", D, group="g",
                        origin=(0, 0, z0))])


def test_coating_under_tension_is_two_springs_in_series():
    """Bottom held along z, top pulled by 10 MPa, quasi-static (local damping): the top's
    displacement is σ (L_s/E_s + L_c/E_c), the lengths measured to the interface plane.
    Measured ratio 1.0077 (the free-surface strain of the loaded layers); bound 2 %.
    Old code: the coating (5 % gap) is not bonded and leaves (|u| grows without bound)."""
    s = _coating()
    assert s.n_interface_bonds == 25
    x = s.positions
    bottom = np.flatnonzero(x[:, 2] < 1e-9)
    top = np.flatnonzero(x[:, 2] > x[:, 2].max() - 1e-9)
    s.prescribe_velocity(bottom, (0, 0, 0), components=(2,))
    sigma = 1e7
    force = s.apply_pressure(top, -sigma, "+z")      # tension: pulls along +z
    s.set_damping(0.05)
    s.set_dt(0.5 * s.stable_dt())
    s.advance(18000)                    # relaxed: the ratio settles to 1e-9 by 15000 steps
    u = (s.positions[top, 2] - s.reference_positions[top, 2]).mean()
    area = 25 * D * D
    # lengths to the mid-plane of the interface bonds; a bond of rest length r0 has the
    # stiffness of one at a_i + a_j (the law sees r − δ), so its excess δ adds no compliance
    L_s = 6.5 * D
    L_c = s.reference_positions[:, 2].max() - (6.5 + GAP - 1.0) * D
    series = -force / area * (L_s / STEEL.E + L_c / ZRO2.E)
    assert u / series == pytest.approx(1.0, abs=0.02)
    # the load is transmitted: the bonds pull the held layer up by the applied pull
    # (measured 1.3e-12 .. 2.9e-12 relative from 18000 steps on)
    assert s.reaction(bottom)[2] == pytest.approx(-force, rel=1e-11)


def test_bodies_of_a_group_do_not_pass_through_each_other():
    """The coating thrown at 20 m/s against its substrate: over the time it would need to
    cross three layers it stays on top. Old code: no bond, no contact, it passed through
    (gap −1.95 d at the end; now +1.05 d, measured)."""
    s = _coating(sub_top=3 * D, coat_top=6 * D)
    coat = np.flatnonzero(s.kind == 1)
    s.half_step_velocities[coat, 2] = -20.0
    s.set_dt(0.5 * s.stable_dt())
    steps = int(3 * D / 20.0 / s.dt)
    s.advance(steps)
    x = s.positions
    gap = x[coat, 2].min() - x[s.kind == 0, 2].max()
    assert gap > 0.9 * D          # the interface bonds (1.05 d) are compressed, not crossed


def test_interface_bonds_conserve_angular_momentum_and_energy(rng):
    """Interface bonds of rest length ≠ a_i + a_j keep q_a + q_b = r (the gap shared by the
    contact point), so the tangential forces' torques balance: L conserved to round-off
    (measured 7e-17 of the scale), energy within its leapfrog fluctuation (measured 1.4 %,
    the O((ω dt)²) offset of the top modes the random spins excite)."""
    s = _fcc_composite()
    s.set_dt(0.3 * s.stable_dt())
    s.half_step_velocities[:] = 0.5 * rng.standard_normal((s.n, 3))
    s.angular_velocities[:] = 0.5 * rng.standard_normal((s.n, 3)) / D
    s.half_step_velocities[:] -= s.momentum() / s.mass.sum()
    L0 = s.angular_momentum()
    e0 = s.energies()["total"]
    x = s.positions
    scale = (np.abs(np.cross(x, s.mass[:, None] * s.velocities())).sum()
             + (s.inertia[:, None] * np.abs(s.angular_velocities)).sum())
    s.advance(1000)
    dL = np.abs(s.angular_momentum() - L0).max() / scale
    dE = abs(s.energies()["total"] / e0 - 1.0)
    print(f"interface: |dL|/scale {dL:.2e}, |dE|/E {dE:.2e}")
    assert dL < 1e-14
    assert dE < 0.02
