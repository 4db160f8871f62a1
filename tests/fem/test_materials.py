"""Several materials in one continuum (``ExplicitSolver(..., material_of=...)``): density,
moduli and dashpots per cell.

What is reproduced: a plane P wave at normal incidence on the interface of two elastic
half-spaces splits its energy as R² : 1 − R², R = (Z₁ − Z₂)/(Z₁ + Z₂), Z = ρ v_P (1-D wave
theory; independent of the discretisation). The bar: x ∈ [0, 0.5] m steel, [0.5, 1] m ZrO2,
lateral rollers (uniaxial strain), a 40 µs half-sine traction at x = 0; the energies are
taken once both pulses have left the interface, as the kinetic energy on each side (a
travelling plane wave carries equal kinetic and stored energy). Measured reflected
fraction against R² = 0.09513: +7.4 % at h = L/40, +1.7 % at L/80, +0.29 % at L/160
(second order); the test runs L/80 with a bound of 3 %.

The far end x = 1 m is absorbing in the ZrO2: its dashpots must take the ZrO2's
impedance (each triangle its own cell's ρ v_P, ρ v_S). What stays in the far quarter after
the transmitted pulse has reached it: measured 4.1e-4 of its kinetic energy at L/80; a
dashpot with the steel's impedance would reflect R² = 9.5 % of it.
"""
import math

import numpy as np
import pytest
from mpi4py import MPI

from fem import bcs
from fem.errors import InputError
from fem.explicit import STEEL, ExplicitSolver, Material
from fem.studies import bar_conditions, bar_mesh

ZRO2 = Material.from_constants(5600.0, K=70e9, G=30e9)
PULSE = 40e-6


def _right_half(centroids):
    return (centroids[:, 0] > 0.5).astype(np.int64)


def _bar(h, far="absorbing", mats=(STEEL, ZRO2), **kw):
    msh = bar_mesh(MPI.COMM_WORLD, 1.0, 0.1, h)
    ft, ids = bcs.box_facet_tags(msh)
    return ExplicitSolver(msh, list(mats), bar_conditions(far, PULSE), ft, ids,
                          material_of=_right_half, **kw)


def _kinetic(s, mask):
    v = s.v.x.array.reshape(-1, 3)
    return 0.5 * float(np.sum(s.m.reshape(-1, 3)[mask] * v[mask] ** 2))


def test_interface_splits_a_plane_wave_by_the_impedances():
    s = _bar(1.0 / 80)
    dt = 0.8 * s.stable_dt()
    c1, c2 = STEEL.vP, ZRO2.vP
    z1, z2 = STEEL.rho * c1, ZRO2.rho * c2
    r2 = ((z1 - z2) / (z1 + z2)) ** 2                       # 0.09513
    x = s.X[:, 0]
    left, right = x < 0.5 - 1e-9, x > 0.5 + 1e-9
    # both pulses clear of the interface, neither at an end
    s.advance(dt, int(math.ceil((0.5 / c1 + 0.6 * min(0.5 / c1, 0.5 / c2)) / dt)))
    k_ref, k_tr = _kinetic(s, left), _kinetic(s, right)
    assert k_ref / (k_ref + k_tr) == pytest.approx(r2, rel=0.03)   # measured +1.7 %
    assert _kinetic(s, np.abs(x - 0.5) < 0.05) < 5e-3 * (k_ref + k_tr)  # measured 1.5e-3
    # the transmitted pulse reaches the absorbing end in the ZrO2
    t_far = 0.5 / c1 + 0.5 / c2 + PULSE + 0.15 / c2
    s.advance(dt, int(math.ceil((t_far - s.t) / dt)))
    assert _kinetic(s, x > 0.75) < 1.2e-3 * k_tr                   # measured 4.1e-4
    assert s.energies()["balance"] == pytest.approx(0.0, abs=1e-12 * s.energies()["external_work"])


def test_one_material_through_the_per_cell_path_is_the_plain_solver():
    """Two copies of steel through material_of: the same stable step and trajectory as the
    one-material solver (to round-off of the assembled forms)."""
    a = _bar(1.0 / 20, mats=(STEEL, STEEL))
    msh = bar_mesh(MPI.COMM_WORLD, 1.0, 0.1, 1.0 / 20)
    ft, ids = bcs.box_facet_tags(msh)
    b = ExplicitSolver(msh, STEEL, bar_conditions("absorbing", PULSE), ft, ids)
    assert a.stable_dt() == pytest.approx(b.stable_dt(), rel=1e-12)
    dt = 0.8 * b.stable_dt()
    a.advance(dt, 60)
    b.advance(dt, 60)
    scale = np.max(np.abs(b.v.x.array))
    assert np.max(np.abs(a.v.x.array - b.v.x.array)) < 1e-12 * scale
    assert a.boundary.dashpot_c == pytest.approx(b.boundary.dashpot_c, rel=1e-12)
    assert a.stress() == pytest.approx(b.stress(), rel=1e-9, abs=1e-9 * np.max(np.abs(b.stress())))


def test_stable_step_follows_the_stiffer_material():
    """A mesh of cells of two materials: the limit of the steel cells (v_P 6020 m/s against
    the ZrO2's 4432 m/s), within what the interface nodes of mixed mass change (measured
    both/steel = 1.0000x); each material through the map is the plain solver's limit."""
    msh = bar_mesh(MPI.COMM_WORLD, 1.0, 0.1, 1.0 / 20)
    plain = {m.rho: ExplicitSolver(msh, m).stable_dt() for m in (STEEL, ZRO2)}
    both = _bar(1.0 / 20).stable_dt()
    steel = _bar(1.0 / 20, mats=(STEEL, STEEL)).stable_dt()
    zro2 = _bar(1.0 / 20, mats=(ZRO2, ZRO2)).stable_dt()
    assert steel == pytest.approx(plain[STEEL.rho], rel=1e-12)
    assert zro2 == pytest.approx(plain[ZRO2.rho], rel=1e-12)
    assert steel <= both * (1 + 1e-12) and both == pytest.approx(steel, rel=1e-6)  # 4e-9


@pytest.mark.parametrize("kw, needle", [
    (dict(kinematics="hypoelastic"), "linear path"),
    (dict(material_of=lambda c: np.full(len(c), 2)), "indices must lie in 0..1"),
    (dict(material_of=lambda c: np.zeros(3, np.int64)), "expected ("),
    (dict(material_of=lambda c: np.zeros(len(c))), "integer indices"),
    (dict(material_of=7), "callable"),
])
def test_bad_material_maps_are_refused(kw, needle):
    msh = bar_mesh(MPI.COMM_WORLD, 1.0, 0.1, 1.0 / 10)
    args = dict(material_of=_right_half)
    args.update(kw)
    with pytest.raises(InputError, match=None) as err:
        ExplicitSolver(msh, [STEEL, ZRO2], **args)
    assert needle in str(err.value)


def test_a_list_without_a_map_is_refused():
    msh = bar_mesh(MPI.COMM_WORLD, 1.0, 0.1, 1.0 / 10)
    with pytest.raises(InputError, match="material_of"):
        ExplicitSolver(msh, [STEEL, ZRO2])
