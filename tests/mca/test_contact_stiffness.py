"""A pressed (unbonded) interface against a bonded one: the contact law has no many-body
pressure term, so its normal stiffness per area is c_a c_b/(c_a + c_b) = 2G/d for equal
automata, not the (K + 4G/3)/d of a bonded layer (decision documented in
mca/kernels/contact_pass.py)."""
import numpy as np
import pytest

from mca.materials import STEEL
from mca.system import Body, System

D = 1e-3
LAYERS = 4
SIGMA = 1e7   # Pa, compression on the top face


def _pressed_column(group):
    """Two 3x3xLAYERS SC steel blocks stacked along z at exactly d (touching), bottom held
    along z, the top pressed quasi-statically (local damping). Returns the top's mean
    displacement (m, negative)."""
    lo = Body("lo", ((0, 0, 0), (2 * D, 2 * D, (LAYERS - 1) * D)), STEEL, "sc", D, group=group)
    hi = Body("hi", ((0, 0, LAYERS * D), (2 * D, 2 * D, (2 * LAYERS - 1) * D)), STEEL, "sc", D,
              group=group)
    s = System([lo, hi], parallel=False)
    assert s.physics().kernel.contact == (group is None)
    x = s.positions
    bottom = np.flatnonzero(x[:, 2] < 1e-9)
    top = np.flatnonzero(x[:, 2] > x[:, 2].max() - 1e-9)
    s.prescribe_velocity(bottom, (0, 0, 0), components=(2,))
    s.apply_pressure(top, SIGMA, "+z")
    s.set_damping(0.05)
    s.set_dt(0.5 * s.stable_dt())
    s.advance(9000)
    return (s.positions[top, 2] - s.reference_positions[top, 2]).mean()


def test_pressed_interface_is_2G_over_d_stiff_not_a_bond():
    """Interface compliance = extra shortening of the contact column over the bonded one,
    1/k_c = 1/k_b + Δu/σ with k_b = E/d (a bond layer in uniaxial stress, free sides).
    Measured: k_c d/(2G) = 0.929 (the free-surface contact points move with the Poisson
    contraction), k_c d/(K + 4G/3) = 0.534; bounds 10 % around 2G/d, and clearly below a bond."""
    bonded = _pressed_column("g")
    contact = _pressed_column(None)
    du = contact - bonded
    k_b = STEEL.E / D
    k_c = 1.0 / (1.0 / k_b + du / -SIGMA)
    ratio_2g = k_c * D / (2 * STEEL.G)
    ratio_bond = k_c * D / STEEL.p_wave_modulus
    print(f"k_c d/(2G) = {ratio_2g:.4f}, k_c d/(K+4G/3) = {ratio_bond:.4f}")
    assert ratio_2g == pytest.approx(1.0, abs=0.10)
    assert ratio_bond < 0.6
