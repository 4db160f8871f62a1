"""``hybrid modal --model mca``: the automata bar's eigenfrequencies (modal route), their labels
by the FEM's rule, and the dynamic route (free vibration after an impulse, FFT peaks)."""
import json

import numpy as np
import pytest

from hybrid.cli import main

STEEL = {"K": 175e9, "G": 210e9 / 2.6, "rho": 7800.0}
SMALL = ["--size", "0.06,0.012,0.012", "--material", "E=210e9,nu=0.3,rho=7800", "--fixed", "x-min"]


def _run(capsys, argv):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_json_has_the_fem_shape_and_the_fem_labels(capsys):
    """Same keys as --model fem; on the steel cantilever (SC, d = l/3) the six lowest modes
    come in the FEM's order (P2, tests/fem/test_modal.py): two bending pairs, torsion, axial."""
    code, out, _ = _run(capsys, ["modal", "--model", "mca", "--packing", "sc", "--d", str(0.1 / 3),
                                 "--rotation", "explicit", "--modes", "6", "--json"])
    assert code == 0
    s = json.loads(out)
    assert {"frequencies_hz", "labels", "keys", "analytic", "dofs", "wall_s"} <= set(s)
    assert s["frequencies_hz"] == sorted(s["frequencies_hz"])
    assert s["keys"] == ["bending#1", "bending#2", "bending#3", "bending#4", "torsion#1", "axial#1"]
    assert {lab[:-2] for lab in s["labels"][:4]} == {"bending-y", "bending-z"}
    assert s["automata"] == 30 * 3 * 3 and s["dofs"] == 6 * (s["automata"] - 9)
    assert s["effective_size"] == pytest.approx([1.0, 0.1, 0.1], rel=1e-12)
    assert [m["source"] for m in s["analytic"]["modes"]] == ["timoshenko"] * 4 + ["saint-venant", "rod"]
    # the degenerate pairs turned to the section axes: the other transverse direction's
    # share is measured 5.4e-7 (first pair), 1.9e-5 (second)
    for sh, lab in zip(s["shares"][:4], s["labels"][:4]):
        other = {"bending-y": "z", "bending-z": "y"}[lab[:-2]]
        assert sh[other] < 6e-5


@pytest.mark.parametrize("extra, message", [
    ([], "d: the automaton size"),
    (["--d", "0.004", "--shape", "cylinder"], "shape: --model mca fills a box"),
    (["--d", "0.004", "--dynamic", "-1"], "dynamic: the simulated time must be positive"),
    (["--d", "-0.004"], "d: automaton size must be positive"),
    (["--d", "0.004", "--size", "0.06,0,0.012"], "size: box sides must be positive"),
    (["--d", "1e-5"], "exceed what the modal solve handles"),
    (["--d", "0.004", "--material", "E=210e9,nu=0.3"], "rho"),
])
def test_bad_input_exits_2_naming_the_key(capsys, extra, message):
    code, out, err = _run(capsys, ["modal", "--model", "mca", *SMALL, *extra])
    assert code == 2 and message in err, err
    assert out == ""


def _dynamic_vs_modal(packing, rotation, size, d, periods, samples=2048):
    """(modal first frequency per family, dynamic peaks) of a clamped bar; the record spans
    ``periods`` of the Euler–Bernoulli estimate of the first bending mode (independent of
    the lattice's answer)."""
    from fem.analytic import euler_bernoulli_cantilever
    from fem.modal import family

    from hybrid import mca_modal
    from hybrid.free_vibration import dynamic_frequencies

    modal = mca_modal.solve(size, STEEL, packing, d, rotation, ["x-min"], 12, parallel=False)
    first = {}
    for f, lab in zip(modal["frequencies_hz"], modal["labels"]):
        first.setdefault(family(lab), f)
    b = size[1]
    f_eb = euler_bernoulli_cantilever(210e9, 7800.0, size[0], b * b, b ** 4 / 12.0, 1)[0]
    system, fixed, _ = mca_modal.build(size, STEEL, packing, d, rotation, ["x-min"], parallel=False)
    return first, dynamic_frequencies(system, fixed, periods / f_eb, samples)


def test_dynamic_route_agrees_with_the_modal_one_within_one_bin():
    """SC, explicit rotation, 135 automata, 12 288 steps over 12 periods (bin 233 Hz ≈ 8 % of
    the first bending frequency). Measured: peak bins −0.39, +0.07, −0.39 bins from the
    modal bending, axial and torsion frequencies; interpolated peaks +0.013, +0.005, +0.015."""
    first, dyn = _dynamic_vs_modal("sc", "explicit", (0.06, 0.012, 0.012), 0.004, 12)
    for fam in ("bending", "axial", "torsion"):
        p = dyn[fam]
        assert abs(p["bin_hz"] - first[fam]) <= p["resolution_hz"], fam          # acceptance
        assert abs(p["interpolated_hz"] - first[fam]) <= 0.045 * p["resolution_hz"], fam


@pytest.mark.slow
@pytest.mark.parametrize("packing, rotation, size, d, periods, families", [
    ("fcc", "explicit", (0.06, 0.012, 0.012), 0.004, 12, ("bending", "axial", "torsion")),
    ("fcc", "none", (0.06, 0.012, 0.012), 0.004, 12, ("bending", "axial")),
    ("sc", "none", (0.06, 0.012, 0.012), 0.004, 12, ("bending", "axial")),
    ("sc", "explicit", (0.24, 0.04, 0.04), 0.005, 20, ("bending", "axial", "torsion")),
])
def test_dynamic_route_agrees_with_the_modal_one_slow(packing, rotation, size, d, periods, families):
    """More packings and rotation modes, and a bigger bar (SC 48 × 8 × 8). Without rotation
    torsion lies above the 12 modes solved (the rotation-locked lattice resists it by the
    shear of its pairs). Measured, interpolated peak − modal in bins (bending, axial, torsion):
    fcc explicit −0.0045, +0.011, −0.010; fcc none +0.0075, +0.020; sc none +0.021, +0.021;
    sc 48 × 8 × 8 +0.0053, +0.015, +0.0025 (peak bins within 0.47)."""
    first, dyn = _dynamic_vs_modal(packing, rotation, size, d, periods)
    for fam in families:
        p = dyn[fam]
        dev = (p["interpolated_hz"] - first[fam]) / p["resolution_hz"]
        print(f"{packing} {rotation} {fam}: bin {(p['bin_hz'] - first[fam]) / p['resolution_hz']:+.3f}, "
              f"interpolated {dev:+.4f} bins")
        assert abs(p["bin_hz"] - first[fam]) <= p["resolution_hz"], fam
        assert abs(dev) <= 0.06, fam


FAMILIES = ("bending#1", "torsion#1", "axial#1")
_FEM_P2 = {}


def _fem_p2(capsys):
    """First bending, torsion and axial frequencies of the steel cantilever 1 × 0.1 × 0.1 m,
    FEM P2 at h = 0.025 m (0.05 % from h = 0.0125 m; 0.5 % above the beam formulas)."""
    pytest.importorskip("dolfinx")
    if not _FEM_P2:
        code, out, _ = _run(capsys, ["modal", "--model", "fem", "--mesh-size", "0.025",
                                     "--degree", "2", "--modes", "8", "--json"])
        assert code == 0
        s = json.loads(out)
        _FEM_P2.update({k: f for f, k in zip(s["frequencies_hz"], s["keys"]) if k in FAMILIES})
    return _FEM_P2


@pytest.mark.slow
@pytest.mark.parametrize("packing, sizes, bound", [
    # measured at d = 0.01 against FEM P2 (h = 0.025 m): +0.77, +0.68, +0.39 %
    ("sc", (0.02, 0.1 / 7, 0.01), {"bending#1": 0.023, "torsion#1": 0.021, "axial#1": 0.012}),
    # whole FCC layers across the section (d = √2·0.1/n, n = 6, 8, 10), then d = 0.01 (14
    # layers, section 0.099 m): measured at d = 0.01 −8.18, −6.44, −3.74 % (the acceptance
    # bound is the tighter one here)
    ("fcc", (np.sqrt(2) * 0.1 / 6, np.sqrt(2) * 0.1 / 8, np.sqrt(2) * 0.1 / 10, 0.01),
     {"bending#1": 0.10, "torsion#1": 0.10, "axial#1": 0.10}),
])
def test_cantilever_mca_within_10_percent_of_fem_at_l_over_10_and_converging(capsys, packing,
                                                                             sizes, bound):
    """Acceptance of the MCA eigenfrequencies (explicit rotation): first bending, torsion and
    axial within 10 % of FEM P2 at d = l/10 (l = 0.1 m, the section), the difference
    shrinking with every refinement, observed order printed (measured: SC 1.05, 1.37, 1.04
    over d = 0.02 … 0.01; FCC 0.91, 0.97, 1.10 over d = 0.024 … 0.010 — the FCC lattice's bar
    is softer by a surface layer whose share of the section falls as d). About 6 min."""
    from hybrid import mca_modal

    fem = _fem_p2(capsys)
    errors = []
    for d in sizes:
        s = mca_modal.solve((1.0, 0.1, 0.1), STEEL, packing, d, "explicit", ["x-min"], 10)
        f = {k: v for v, k in zip(s["frequencies_hz"], s["keys"]) if k in FAMILIES}
        errors.append({k: f[k] / fem[k] - 1.0 for k in FAMILIES})
        print(f"{packing} d={d:.5f}: " + ", ".join(f"{k} {100 * errors[-1][k]:+.2f} %" for k in FAMILIES)
              + f" ({s['dofs']} DOF, {s['wall_s']['total']:.1f} s)")
    for k in FAMILIES:
        mags = [abs(e[k]) for e in errors]
        order = np.polyfit(np.log(sizes), np.log(mags), 1)[0]
        print(f"{packing} {k}: observed order {order:.2f}")
        assert all(a > b for a, b in zip(mags, mags[1:])), f"{k} not converging: {mags}"
        assert abs(errors[-1][k]) < bound[k], f"{k} at d = {sizes[-1]}: {errors[-1][k]:+.4f}"


def test_scipy_and_slepc_solve_the_same_pencil():
    """mca.modal's SuperLU + ARPACK against fem.eigen's MUMPS + Krylov–Schur on the FCC bar
    (d = l/3, explicit rotation): the same frequencies to the solvers' tolerance 1e-10
    (measured 1.3e-11)."""
    pytest.importorskip("slepc4py")
    from hybrid import mca_modal

    f = [mca_modal.solve((1.0, 0.1, 0.1), STEEL, "fcc", 0.1 / 3, "explicit", ["x-min"], 8,
                         solver=name)["frequencies_hz"] for name in ("scipy", "slepc")]
    assert f[0] == pytest.approx(f[1], rel=4e-11)
