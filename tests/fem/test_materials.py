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


@pytest.mark.parametrize("kinematics", ["linear", "hypoelastic"])
def test_interface_splits_a_plane_wave_by_the_impedances(kinematics):
    """On both paths (the hypoelastic step gathers each cell's constants). Measured:
    +1.722 % linear, +1.722 % hypoelastic; 1.46e-3 near the interface and 4.14e-4 in
    the far quarter on both."""
    s = _bar(1.0 / 80, kinematics=kinematics)
    assert s.kinematics == kinematics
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
    (dict(kinematics="hypoelastic", backend="dolfinx"), "backend='numba'"),
    (dict(kinematics="hypoelastic", updated_geometry=False), "updated_geometry=True"),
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


def test_hypoelastic_one_material_through_the_per_cell_path_is_the_plain_solver():
    """Two copies of steel on the hypoelastic path: the per-cell step (its own block
    arithmetic) gives the one-material step's trajectory to round-off."""
    a = _bar(1.0 / 20, mats=(STEEL, STEEL), kinematics="hypoelastic")
    msh = bar_mesh(MPI.COMM_WORLD, 1.0, 0.1, 1.0 / 20)
    ft, ids = bcs.box_facet_tags(msh)
    b = ExplicitSolver(msh, STEEL, bar_conditions("absorbing", PULSE), ft, ids,
                       kinematics="hypoelastic")
    dt = 0.8 * b.stable_dt()
    a.advance(dt, 60)
    b.advance(dt, 60)
    scale = np.max(np.abs(b.v.x.array))
    assert np.max(np.abs(a.v.x.array - b.v.x.array)) < 1e-12 * scale
    assert np.max(np.abs(a.sigma - b.sigma)) < 1e-12 * np.max(np.abs(b.sigma))
    assert a.energies()["stored_elastic"] == pytest.approx(b.energies()["stored_elastic"],
                                                       rel=1e-12)


@pytest.mark.parametrize("threads", [1, 2])
def test_per_cell_hypoelastic_step_is_each_material_s_own_step(threads):
    """The fused several-material step (fem.blocked, and its threaded parts) against the
    unblocked one-material kernel (fem.kernels.hypoelastic_step_force) run on each
    material's cells alone, on a randomly distorted and moving bar: stresses, nodal
    forces and stored energy to round-off."""
    from fem import kernels
    from fem.blocked import cell_lame, hypoelastic_step_force_blocked
    from fem.threaded import PartedStep

    msh = bar_mesh(MPI.COMM_WORLD, 1.0, 0.1, 1.0 / 20)
    s = ExplicitSolver(msh, [STEEL, ZRO2], material_of=_right_half, kinematics="hypoelastic")
    rng = np.random.default_rng(3)
    x = s.X + 1e-3 * rng.standard_normal(s.X.shape)
    v = rng.standard_normal(s.X.shape)
    sigma0 = 1e8 * rng.standard_normal((s.n_cells, 6))
    dt = 1e-6
    mat = s.cell_material[: s.n_cells]
    lame = cell_lame([m.lame for m in s.materials], mat)
    cells_u = s.cells.astype(np.uint32)
    sig, f = sigma0.copy(), np.zeros_like(x)
    if threads == 1:
        bad, energy = hypoelastic_step_force_blocked(cells_u, x, v, dt, 1.0, 1.0, s.sign6, sig,
                                                     f, True, lame=lame)
    else:
        bad, energy = PartedStep(cells_u, s.n_nodes, threads)(
            cells_u, x, v, dt, 1.0, 1.0, s.sign6, sig, f, True, lame=lame)
    assert bad == -1
    sig_ref, f_ref, e_ref = np.empty_like(sigma0), np.zeros_like(x), 0.0
    for k, m in enumerate(s.materials):
        sel = np.flatnonzero(mat == k)
        part = sigma0[sel].copy()
        b, e = kernels.hypoelastic_step_force(np.ascontiguousarray(s.cells[sel]), x, v, dt,
                                              *m.lame, s.sign6[sel], part, f_ref, True)
        assert b == -1
        sig_ref[sel], e_ref = part, e_ref + e
    assert np.max(np.abs(sig - sig_ref)) < 1e-12 * np.max(np.abs(sig_ref))
    assert np.max(np.abs(f - f_ref)) < 1e-11 * np.max(np.abs(f_ref))
    assert energy == pytest.approx(e_ref, rel=1e-12)


def test_auto_path_with_two_materials_switches_to_hypoelastic_when_strains_grow():
    """A finite rotation of a steel/ZrO2 box under "auto" (tests/fem/test_explicit_errors.py's
    motion): the run leaves the linear path at the first check, each cell's small-strain
    stress carried over in its own material, and then follows the always-hypoelastic
    two-material run to within the small-strain error of the few linear steps. Measured:
    displacement 2.9e-5, stress 2.4e-4 of the largest (the steel's constants carried over
    into every cell gave 9.1e-4 and 8.3e-3)."""
    from dolfinx import mesh

    def solver(**kw):
        msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array([0.2, 0.1, 0.1])],
                              [4, 2, 2])
        ft, ids = bcs.box_facet_tags(msh)
        conds = [bcs.Fixed("x-max"), bcs.Velocity("x-min", (0.0, 30.0, 0.0))]
        return ExplicitSolver(msh, [STEEL, ZRO2], conds, ft, ids,
                              material_of=lambda c: (c[:, 0] > 0.1).astype(np.int64), **kw)

    s, ref = solver(check_every=5), solver(kinematics="hypoelastic")
    assert s.kinematics == "linear"
    dt = 0.9 * s.stable_dt()
    s.advance(dt, 300)
    ref.advance(dt, 300)
    assert s.kinematics == "hypoelastic" and "switched from linear" in s.kinematics_reason
    assert np.abs(s.u.x.array - ref.u.x.array).max() < 1e-4 * np.abs(ref.u.x.array).max()
    assert np.abs(s.sigma - ref.sigma).max() < 7e-4 * np.abs(ref.sigma).max()
