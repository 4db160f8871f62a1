"""``hybrid study modes`` (hybrid/studies/modes.py): eigenfrequencies by formula, FEM and the
automata, with the MAC of their shapes.

References independent of the study: the seed's wave speeds (v_P = 4432 m/s, v_S = 2315 m/s
for ZrO2) in v/(4l) and v/(2l), fem.analytic's Timoshenko / Saint-Venant / rod values for
the cantilever, and a direct solve of the automata at the rod's real size (60 nm) for the
scaling the study uses. Fast tier: small instances (SC only, two d); slow: the full table.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hybrid.studies.modes import SCHEMA, run_study


def _row(case, mode):
    return next(r for r in case["modes"] if r["mode"] == mode)


def _mca(row, packing, d):
    return next(e for e in row["mca"] if e["packing"] == packing and abs(e["d_over_l"] - d) < 1e-12)


@pytest.fixture(scope="module")
def rod():
    return run_study(["coating", "width", "indenter"], d_list=[0.1, 0.05], h_list=[0.1],
                     degrees=[2], packings=["sc"])


@pytest.fixture(scope="module")
def cantilever():
    return run_study(["cantilever"], d_list=[0.25, 0.1], h_list=[0.25], degrees=[2], packings=["sc"])


def test_rod_formulas_are_the_seeds_estimates(rod):
    seed_speeds = {"longitudinal": 4432.0, "shear": 2315.0}      # seed §3, ZrO2
    for case in rod["cases"]:
        l = case["length_m"]
        for row in case["modes"]:
            kind, ends = row["mode"].split()
            expected = seed_speeds[kind] / ((4.0 if ends == "fixed-free" else 2.0) * l)
            # the seed's speeds are rounded to 1 m/s: 2e-4 relative at most
            assert abs(row["analytic_hz"] / expected - 1.0) < 2e-4
    width = next(c for c in rod["cases"] if c["case"] == "width")
    # the seed's number for l = 125 nm, free-free longitudinal: 17.7 GHz
    assert abs(_row(width, "longitudinal free-free")["analytic_hz"] / 17.7e9 - 1.0) < 3e-3


def test_rod_fem_is_exact_and_automata_converge(rod):
    coating = next(c for c in rod["cases"] if c["case"] == "coating")
    # FEM P2 at h = l/10 against the formula (the 1D mode is exact under the rollers):
    # measured 2.9e-7, 4.4e-7, 4.3e-6, 6.4e-6
    for row in coating["modes"]:
        (fem,) = row["fem"]
        assert abs(fem["relative_to_analytic"]) < 2e-5
    # automata (SC, explicit rotation) vs FEM at d = l/10 and l/20, measured (%):
    measured = {"longitudinal fixed-free": (-7.448, -4.480), "shear fixed-free": (-9.849, -5.062),
                "longitudinal free-free": (-11.659, -6.383), "shear free-free": (-17.964, -9.057)}
    for mode, (r10, r20) in measured.items():
        row = _row(coating, mode)
        got = [100 * _mca(row, "sc", d)["relative_to_fem"] for d in (0.1, 0.05)]
        assert got[0] == pytest.approx(r10, abs=0.3)
        assert got[1] == pytest.approx(r20, abs=0.3)
        # observed order over d (measured 0.73, 0.96, 0.87, 0.99)
        assert 0.6 < row["order"]["sc"]["vs_fem"] < 1.2
        # MAC of the automata vs the sampled FEM shape (measured >= 0.9915 at l/10,
        # >= 0.9981 at l/20)
        assert _mca(row, "sc", 0.1)["mac"] > 0.985
        assert _mca(row, "sc", 0.05)["mac"] > 0.996


def test_rods_share_one_solve_scaled_by_length(rod):
    by = {c["case"]: c for c in rod["cases"]}
    for mode in ("longitudinal fixed-free", "shear free-free"):
        f60 = _mca(_row(by["coating"], mode), "sc", 0.1)["frequency_hz"]
        f40 = _mca(_row(by["indenter"], mode), "sc", 0.1)["frequency_hz"]
        assert f40 / f60 == pytest.approx(60.0 / 40.0, rel=1e-12)


def test_unit_rod_scaling_matches_a_direct_solve_at_60_nm(rod):
    from hybrid.studies.modes import LATERAL, ZRO2, material
    from hybrid.studies.modes_solvers import solve_mca

    l = 60e-9
    res = solve_mca((l, 0.2 * l, 0.2 * l), material(ZRO2), "sc", 0.1 * l, "explicit",
                    ("x-min",), {f: (1, 2) for f in LATERAL}, n_modes=4)
    i = next(k for k, lab in enumerate(res["labels"]) if lab.startswith("axial"))
    coating = next(c for c in rod["cases"] if c["case"] == "coating")
    scaled = _mca(_row(coating, "longitudinal fixed-free"), "sc", 0.1)["frequency_hz"]
    assert res["frequencies_hz"][i] == pytest.approx(scaled, rel=1e-12)  # measured 3e-15


def test_cantilever_small_instance(cantilever):
    from fem.analytic import cantilever_references

    (case,) = cantilever["cases"]
    refs = cantilever_references(210e9, 0.3, 7800.0, (1.0, 0.1, 0.1))
    assert _row(case, "bending-1a")["analytic_hz"] == pytest.approx(refs["bending-y-1"]["timoshenko"])
    assert _row(case, "longitudinal-1")["analytic_hz"] == pytest.approx(
        math.sqrt(210e9 / 7800.0) / 4.0, rel=1e-12)
    # FEM P2, h = 0.025 m vs formulas (%): measured +0.519 (both bending), +0.401, +0.310
    fem_measured = {"bending-1a": 0.519, "bending-1b": 0.519, "torsion-1": 0.401, "longitudinal-1": 0.310}
    # automata SC d = l/10 = 0.01 m vs FEM (%): measured +0.769, +0.769, +0.685, +0.390;
    # orders over d = 0.25 l, 0.1 l: 1.03, 1.03, 1.33, 1.04
    mca_measured = {"bending-1a": 0.769, "bending-1b": 0.769, "torsion-1": 0.685, "longitudinal-1": 0.390}
    for mode in fem_measured:
        row = _row(case, mode)
        (fem,) = row["fem"]
        assert abs(fem["relative_to_analytic"]) < 0.01                       # acceptance
        assert 100 * fem["relative_to_analytic"] == pytest.approx(fem_measured[mode], abs=0.05)
        e = _mca(row, "sc", 0.1)
        assert abs(e["relative_to_fem"]) < 0.10                               # acceptance
        assert 100 * e["relative_to_fem"] == pytest.approx(mca_measured[mode], abs=0.15)
        assert e["mac"] > 0.9995                                             # measured >= 0.99994
        assert 0.8 < row["order"]["sc"]["vs_fem"] < 1.6


def test_cantilever_bending_pair_is_matched_by_direction(cantilever):
    (case,) = cantilever["cases"]
    for mode in ("bending-1a", "bending-1b"):
        row = _row(case, mode)
        fem_dir = row["fem"][0]["label"].split("-")[1]
        for e in row["mca"]:
            # paired by the best MAC, the automata's mode bends the same way (its label comes
            # from its energy shares, not from the pairing)
            assert e["label"].split("-")[1] == fem_dir
    dirs = {_row(case, m)["fem"][0]["label"] for m in ("bending-1a", "bending-1b")}
    assert dirs == {"bending-y-1", "bending-z-1"}


def test_mac():
    from hybrid.studies.modes_solvers import mac

    rng = np.random.default_rng(0)
    a = rng.standard_normal((50, 3))
    assert mac(a, -3.0 * a) == pytest.approx(1.0, abs=1e-14)
    b = rng.standard_normal((50, 3))
    b -= np.sum(a * b) / np.sum(a * a) * a                 # orthogonal to a
    assert mac(a, b) < 1e-28
    c = a + 0.1 * b
    expected = np.sum(a * a) ** 2 / (np.sum(a * a) * np.sum(c * c))
    assert mac(a, c) == pytest.approx(expected, rel=1e-12)


def test_cli_json_and_output(tmp_path, capsys):
    from hybrid.cli import main

    out = tmp_path / "modes"
    rc = main(["study", "modes", "--case", "indenter", "--d", "0.1,0.05", "--mesh-size", "0.1",
               "--degree", "2", "--packing", "sc", "--json", "--output", str(out)])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert res["schema"] == SCHEMA
    (case,) = res["cases"]
    assert case["case"] == "indenter" and case["length_m"] == 40e-9
    assert [r["mode"] for r in case["modes"]] == ["longitudinal fixed-free", "shear fixed-free",
                                                 "longitudinal free-free", "shear free-free"]
    row = case["modes"][0]
    assert set(row) >= {"analytic_hz", "fem_reference_hz", "fem", "mca", "order"}
    assert set(row["mca"][0]) >= {"packing", "d_m", "rotation", "frequency_hz", "relative_to_fem", "mac"}
    assert row["mca"][0]["d_m"] == pytest.approx(4e-9)
    files = res["files"]
    assert files[0].endswith("modes.json") and json.load(open(files[0]))["schema"] == SCHEMA
    assert open(files[1], "rb").read(8) == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv", [["--packing", "hcp"], ["--degree", "3"], ["--d", "0,0.1"]])
def test_cli_refuses_bad_options(argv):
    from hybrid.cli import main

    assert main(["study", "modes", "--case", "coating"] + argv) == 2


@pytest.mark.slow
def test_full_table_acceptance():
    """The README table: defaults of every case (SC and FCC, P1 and P2)."""
    res = run_study(["cantilever", "coating"])
    cant = res["cases"][0]
    for row in cant["modes"]:
        ref = next(e for e in row["fem"] if e["reference"])
        assert ref["degree"] == 2 and abs(ref["relative_to_analytic"]) < 0.01
        for pk in ("sc", "fcc"):
            e = _mca(row, pk, 0.1)
            assert abs(e["relative_to_fem"]) < 0.10          # acceptance of #10
            assert e["mac"] > 0.999
            coarse = _mca(row, pk, 0.25)
            assert abs(e["relative_to_fem"]) < abs(coarse["relative_to_fem"])   # converging
            assert 0.5 < row["order"][pk]["vs_fem"] < 2.0
    for row in res["cases"][1]["modes"]:
        for e in row["fem"]:
            if e["degree"] == 2:
                assert abs(e["relative_to_analytic"]) < 1e-4
        for pk in ("sc", "fcc"):
            errs = [abs(_mca(row, pk, d)["relative_to_fem"]) for d in (0.1, 0.05, 0.025)]
            assert errs[0] > errs[1] > errs[2]
