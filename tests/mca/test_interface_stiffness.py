"""The interface of a coating bonded to a substrate of another packing or automaton size
(lattice.interface_bonds): its stiffness against two springs in series, and its energy.

Set-up of the stiffness tests: a column periodic in x and y (period 2 mm), steel substrate
8 mm under a ZrO2 coating 8 mm (mca-model §8), the coating's first layer 5 % beyond
a_s + a_c from the substrate's top layer; bottom layer held along z, 10 MPa of tension on
the top layer, relaxed with local damping over 6000 steps (J within 2e-3 d of its value at 10 000). The
lateral periodicity makes it uniaxial strain, whose modulus M = K + 4G/3 every packing
reproduces exactly in its interior (the free faces at the ends disturb ~3 layers). Measured:
the displacement difference Δu between the layers nearest 3 mm below and 3 mm above the
interface plane (mid-way between the two bodies' facing layers), against the series springs
σ (L_s/M_s + L_c/M_c) over the same lengths; the excess J = Δu − series is given in
automaton sizes of substrate, J M_s/(σ d). A perfect interface has J = 0.

The interface model decided here (lattice.interface_bonds): each interface bond carries the
area of the faces it joins, shared among the partners that face them, and counts as
m = S_p/S_i of its automaton's bond directions, so the force stays the gradient of the
energy. Before it, each bond had one packing face (min(S_a, S_b)), at most as many bonds as
an automaton's own empty directions (nearest first, within 20 %), and every other empty
direction stayed a zero-traction free face; the mixed pairs' force was then not the
gradient of the energy; interface bonds across a periodic face were not searched. Measured
on that code with these columns: J = −0.089 (SC/SC), 4.60 (SC under SC d/2), 9.59 (SC under
FCC d/√2), 8.60 (FCC d/√2 under SC), 1.82 d (FCC on shifted FCC); with free sides (5 × 5 d
cross-section) 6.4 d for SC steel under FCC ZrO2 of one size, 4.1 d for FCC on FCC right
above it.
"""
import numpy as np
import pytest
from conftest import D

from mca.lattice import fill
from mca.materials import STEEL, Material
from mca.packings import get_packing
from mca.system import Body, System

ZRO2 = Material(K=70e9, G=30e9, rho=5600.0, name="ZrO2")
SIGMA = 1e7          # Pa, tension
PERIOD = 2 * D


def _modulus(m):
    return m.K + 4 * m.G / 3


def _column(sub, d_s, coat, d_c, offset=(0.0, 0.0), gap=1.05, height=8 * D):
    eps = 1e-6 * D
    sub_region = ((0, 0, 0), (PERIOD - eps, PERIOD - eps, height))
    top = fill(sub_region, get_packing(sub), d_s)[:, 2].max()
    z0 = top + gap * 0.5 * (d_s + d_c)
    origin = (offset[0] * D, offset[1] * D, z0)
    return System([Body("substrate", sub_region, STEEL, sub, d_s, group="g"),
                   Body("coating", ((0, 0, z0), (PERIOD - eps, PERIOD - eps, z0 + height)), ZRO2,
                        coat, d_c, group="g", origin=origin)],
                  periodic=(PERIOD, PERIOD, 0), parallel=False)


def _excess(system, steps=6000):
    """(J in automaton sizes of substrate, Δu / series) of a relaxed column in tension."""
    ref = system.reference_positions
    z = ref[:, 2]
    system.prescribe_velocity(np.flatnonzero(z < z.min() + 1e-9), (0, 0, 0), components=(2,))
    system.apply_pressure(np.flatnonzero(z > z.max() - 1e-9), -SIGMA, "+z", area=PERIOD ** 2)
    system.set_damping(0.05)
    system.set_dt(0.5 * system.stable_dt())
    system.advance(steps)
    uz = system.positions[:, 2] - z
    sub = system.kind == 0
    z_i = 0.5 * (z[sub].max() + z[~sub].min())

    def layer(mask, target):
        levels = np.unique(np.round(z[mask] / D, 6)) * D
        level = levels[np.argmin(np.abs(levels - target))]
        return level, uz[mask & np.isclose(z, level)].mean()

    z_s, u_s = layer(sub, z_i - 3 * D)
    z_c, u_c = layer(~sub, z_i + 3 * D)
    series = SIGMA * ((z_i - z_s) / _modulus(STEEL) + (z_c - z_i) / _modulus(ZRO2))
    jump = (u_c - u_s) - series
    return jump * _modulus(STEEL) / (SIGMA * D), (u_c - u_s) / series


@pytest.mark.parametrize("sub, d_s, coat, d_c, offset, bound", [
    # same lattice in registry: −0.089 (the 5 % gap's bond is as stiff as one of a_s + a_c)
    ("sc", 1.0, "sc", 1.0, (0, 0), 0.15),
    # SC under SC of half the size: 0.891 (J before the shares were balanced: 0.86–1.02)
    ("sc", 1.0, "sc", 0.5, (0, 0), 1.0),
    # SC under FCC of size d/√2 (cubic cell d): 0.469
    ("sc", 1.0, "fcc", 2 ** -0.5, (0, 0), 0.6),
    # FCC of size d/√2 under SC: 0.728
    ("fcc", 2 ** -0.5, "sc", 1.0, (0, 0), 0.9),
    # FCC on FCC, the coating's lattice shifted by (d/4, d/4): 0.047
    ("fcc", 2 ** -0.5, "fcc", 2 ** -0.5, (0.25, 0.25), 0.1),
], ids=["sc-sc", "sc-sc-half", "sc-fcc", "fcc-sc", "fcc-fcc-shifted"])
def test_interface_against_two_springs_in_series(sub, d_s, coat, d_c, offset, bound):
    s = _column(sub, d_s * D, coat, d_c * D, offset)
    assert s.n_interface_bonds > 0
    excess, ratio = _excess(s)
    print(f"{sub} {d_s} / {coat} {d_c:.4f}: {s.n_interface_bonds} interface bonds, "
          f"J = {excess:+.4f} d, delta u / series springs = {ratio:.4f}")
    assert abs(excess) < bound


def test_mixed_packing_interface_conserves_energy(rng):
    """SC steel under FCC ZrO2 of one size (free sides), thermal noise in translation and
    rotation: the interface bonds' force is the gradient of the energy, so the total stays
    within its leapfrog fluctuation. Measured max |E/E0 − 1| over 4000 steps 1.35e-3 (a
    same-lattice SC/SC body of this size: 1.9e-3); before (force S_min σ, bond counted once
    in the mean strain): 2.25e-2."""
    z0 = 3 * D + 1.05 * D
    s = System([Body("substrate", ((0, 0, 0), (3 * D, 3 * D, 3 * D)), STEEL, "sc", D, group="g"),
                Body("coating", ((0, 0, z0), (3 * D, 3 * D, z0 + 3 * D)), ZRO2, "fcc", D, group="g",
                     origin=(0, 0, z0))])
    assert s.n_interface_bonds > 0
    s.set_dt(0.3 * s.stable_dt())
    s.half_step_velocities[:] = 0.5 * rng.standard_normal((s.n, 3))
    s.angular_velocities[:] = 0.5 * rng.standard_normal((s.n, 3)) / D
    s.advance(100)        # past the one-off O((ω dt)²) offset of white noise (test_invariants)
    e0 = s.energies()["total"]
    worst = 0.0
    for _ in range(20):
        s.advance(200)
        worst = max(worst, abs(s.energies()["total"] / e0 - 1.0))
    print(f"mixed-packing interface: max |E/E0 - 1| = {worst:.2e}")
    assert worst < 4e-3
