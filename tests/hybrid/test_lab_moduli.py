"""Virtual material lab: the MCA lattice gives back the material (mca-model §3–4, §7).

Tolerances: uniaxial strain → K + 4G/3 and hydrostatic → K, exact affine equilibria, within
3x the measured error (values at the tests); uniaxial stress → E and ν within 2 % for
ν ∈ {0.1, 0.3, 0.45}, SC and FCC; simple shear slope G within 2 % (explicit rotation), 3 %
(averaged), 2G ± 3 % without rotation (seed fig. 3.9, steel G = 79 GPa).
"""
import pytest

from hybrid.lab import run_test
from mca.errors import InputError
from mca.materials import STEEL, Material


# measured relative errors (strain 1e-4): SC 1.00e-4 and FCC 1.25e-4 (the second-order
# geometric term of an exact affine equilibrium), HCP −2.76e-3; bounds 3x
@pytest.mark.parametrize("packing, bound", [("sc", 3e-4), ("fcc", 4e-4), ("hcp", 8.3e-3)])
def test_uniaxial_strain_gives_p_wave_modulus(packing, bound):
    r = run_test("uniaxial-strain", STEEL, packing, "explicit", size=8)
    assert abs(r.relative_error["p_wave_modulus"]) < bound


@pytest.mark.parametrize("packing, size", [("sc", 8), ("fcc", 12)])
@pytest.mark.parametrize("nu", [0.1, 0.3, 0.45])
def test_uniaxial_stress_gives_young_modulus_and_poisson_ratio(packing, size, nu):
    """FCC needs the larger bar: on its free (100) faces the zero-traction closure of the
    oblique empty directions (§5) makes a surface layer whose effect on the apparent ν
    falls as 1/size (see the next test)."""
    material = Material.from_E_nu(200e9, nu, 7800.0)
    r = run_test("uniaxial-stress", material, packing, "explicit", size=size)
    print(packing, nu, r.relative_error)
    assert r.relative_error["young_modulus"] == pytest.approx(0, abs=0.02)
    assert r.relative_error["poisson_ratio"] == pytest.approx(0, abs=0.02)


@pytest.mark.slow
def test_fcc_free_face_effect_on_poisson_ratio_falls_as_one_over_size():
    material = Material.from_E_nu(200e9, 0.1, 7800.0)
    err = {n: run_test("uniaxial-stress", material, "fcc", "explicit", size=n).relative_error["poisson_ratio"]
           for n in (8, 16)}
    print("fcc nu=0.1 relative error of nu by size:", err)
    assert abs(err[16]) < 0.65 * abs(err[8])  # 1/size would give 0.5


@pytest.mark.parametrize("packing", ["sc", "fcc"])
@pytest.mark.parametrize("rotation, tol", [("explicit", 0.02), ("averaged", 0.03), ("none", 0.03)])
def test_simple_shear_slope_is_G_with_rotation_and_2G_without(packing, rotation, tol):
    r = run_test("simple-shear", STEEL, packing, rotation, size=8)
    expected = STEEL.G * (2.0 if rotation == "none" else 1.0)
    assert r.expected["shear_slope"] == expected
    assert r.measured["shear_slope"] == pytest.approx(expected, rel=tol)


@pytest.mark.parametrize("packing", ["sc", "fcc"])
def test_hydrostatic_gives_bulk_modulus(packing):
    """Measured 3.33e-5 for both (ε/3 at volumetric strain 1e-4: second order); bound 3x."""
    r = run_test("hydrostatic", STEEL, packing, "explicit", size=8)
    assert abs(r.relative_error["bulk_modulus"]) < 1e-4


@pytest.mark.parametrize("kw, match", [({"test": "bend"}, "unknown lab test"),
                                       ({"packing": "square"}, "3D packing"),
                                       ({"size": 3}, "at least 6"),
                                       ({"strain": 0.5}, "linear response")])
def test_bad_lab_input(kw, match):
    args = dict(test="uniaxial-strain", material=STEEL, packing="sc", rotation="explicit", size=8)
    args.update(kw)
    with pytest.raises(InputError, match=match):
        run_test(**args)
