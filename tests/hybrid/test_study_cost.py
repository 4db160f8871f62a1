"""``hybrid study cost`` (hybrid/studies/cost.py, cost_cases.py): the knob grid, each run in
its own child process, errors, the table, the Pareto plot and the summary.

References independent of the study: the cantilever's formulas recomputed here
(Euler-Bernoulli for the bending mode, which Timoshenko's lies just below; Saint-Venant
torsion of the square with J = 0.1406 a^4; the rod sqrt(E/rho)/(4L)), and the child's own
VmHWM for the peak memory that the parent reads from os.wait4. Fast tier: the cantilever's
FEM P2 over three element sizes and its automata over three sizes (a few seconds each run).
"""
from __future__ import annotations

import json
import math

import pytest

from hybrid.studies.cost import SCHEMA, add_finest_errors, grid, pareto, parse_vary
from hybrid.studies.cost_cases import CASES
from mca.errors import InputError

E, NU, RHO, L, A = 210e9, 0.3, 7800.0, 1.0, 0.1


def _cli(tmp_path, capsys, argv):
    from hybrid.cli import main
    rc = main(["study", "cost", "cantilever"] + argv + ["--json", "--output", str(tmp_path / "out")])
    assert rc == 0
    return json.loads(capsys.readouterr().out)


def _check_outputs(result):
    files = result["files"]
    assert [f.rsplit("/", 1)[1] for f in files] == ["cost.json", "cost.txt", "cost.png"]
    with open(files[2], "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    on_disk = json.loads(open(files[0]).read())
    assert on_disk["schema"] == SCHEMA and on_disk["runs"] == result["runs"]
    table = open(files[1]).read()
    assert table.startswith("== cost cantilever")
    assert len(table.splitlines()) == 4 + len(result["runs"])


def _check_costs(runs):
    for r in runs:
        assert r["returncode"] == 0 and r["error"] is None
        # the wall clock around the child holds the child's own timed part and the solve
        assert r["wall_s"] > r["child_wall_s"] > r["figures"]["solve_s"] > 0
        # the peak is the child's own VmHWM; ru_maxrss of the reaped child is at least that
        # (-0.04 % to +1.2 % apart from a small parent: 167.4 / 165.5 MB FEM, 202.05 / 202.13
        # MB automata), and at least the parent's resident set at the fork: 1.78 GB from a
        # full pytest run, which is why it is not the peak
        assert r["peak_rss_bytes"] >= r["vm_hwm_bytes"]            # the max over --repeat
        assert r["ru_maxrss_bytes"] > 0.99 * r["vm_hwm_bytes"]
        assert r["peak_rss_bytes"] > 50 * 2**20      # numpy, dolfinx or numba loaded


def test_cantilever_formulas_are_the_textbook_values(tmp_path, capsys):
    from hybrid.studies.cost_cases import cantilever_references
    refs = cantilever_references()
    G = E / (2 * (1 + NU))
    rod = math.sqrt(E / RHO) / (4 * L)
    torsion = math.sqrt(G * 0.1406 * A**4 / (RHO * A**4 / 6)) / (4 * L)
    euler = 1.87510**2 / (2 * math.pi * L**2) * math.sqrt(E * A**2 / (12 * RHO))
    assert refs["longitudinal"][0] == pytest.approx(rod, rel=1e-12)
    # Saint-Venant's 0.1406 is rounded to 4 digits: 1e-4
    assert refs["torsion"][0] == pytest.approx(torsion, rel=1e-4)
    # Timoshenko (shear and rotary inertia) below Euler-Bernoulli: measured -0.78 %
    assert -0.012 < refs["bending"][0] / euler - 1.0 < -0.004


def test_fem_error_falls_with_the_mesh(tmp_path, capsys):
    r = _cli(tmp_path, capsys, ["--vary", "h=0.1,0.05,0.025"])
    assert r["case"] == "cantilever" and r["reference"] == "analytic"
    assert r["varied"] == {"h": [0.1, 0.05, 0.025]} and r["fixed"]["degree"] == 2
    _check_outputs(r)
    _check_costs(r["runs"])
    errs = {k: [run["errors"][k] for run in r["runs"]] for k in ("bending", "torsion", "longitudinal")}
    # measured (FEM P2, h = 0.1, 0.05, 0.025 m; the mesh is deterministic, 1e-3 relative):
    measured = {"bending": [8.784e-3, 6.179e-3, 5.190e-3],
                "torsion": [4.323e-2, 2.084e-2, 4.007e-3],
                "longitudinal": [4.003e-3, 3.364e-3, 3.103e-3]}
    for key, vals in errs.items():
        assert vals == pytest.approx(measured[key], rel=1e-3)
        assert vals[0] > vals[1] > vals[2] > 0        # stiff FEM: from above, falling
    assert [run["errors"]["max_abs"] for run in r["runs"]] == pytest.approx(
        [4.323e-2, 2.084e-2, 5.190e-3], rel=1e-3)
    # the finest mesh is the most accurate: on the Pareto front whatever the timings
    assert 2 in r["pareto"]


def test_automata_error_falls_with_d(tmp_path, capsys):
    r = _cli(tmp_path, capsys, ["--fix", "model=mca", "--vary", "d=0.05,0.025,0.02"])
    _check_outputs(r)
    _check_costs(r["runs"])
    assert [run["figures"]["automata"] for run in r["runs"]] == [20 * 2 * 2, 40 * 4 * 4, 50 * 5 * 5]
    # measured (SC, explicit rotation, d = 0.05, 0.025, 0.02 m; deterministic, 1e-3):
    measured = {"bending": [3.705e-2, 2.499e-2, 2.119e-2],
                "torsion": [5.497e-2, 2.721e-2, 2.176e-2],
                "longitudinal": [2.336e-2, 1.324e-2, 1.118e-2]}
    for key, vals in measured.items():
        got = [run["errors"][key] for run in r["runs"]]
        assert got == pytest.approx(vals, rel=1e-3)
        assert got[0] > got[1] > got[2] > 0


# ------------------------------------------------------------------ the grid and the reference
def test_grid_is_the_full_product_over_defaults():
    case = CASES["cantilever"]
    varied = parse_vary(["model=fem,mca", "h=0.1,0.05"], case)
    g = grid(case, varied, {"degree": 1})
    assert [(k["model"], k["h"]) for k in g] == [("fem", 0.1), ("fem", 0.05), ("mca", 0.1), ("mca", 0.05)]
    assert all(k["degree"] == 1 and k["d"] == case.knobs["d"].default for k in g)


@pytest.mark.parametrize("items", [["q=1,2"], ["h=0.1,-1"], ["h"], ["h="], ["degree=1.5"],
                                   ["model=fem,x"], ["h=1", "h=2"]])
def test_bad_vary_is_refused(items):
    with pytest.raises(InputError):
        parse_vary(items, CASES["cantilever"])


def test_cli_refuses_an_unknown_knob(capsys):
    from hybrid.cli import main
    assert main(["study", "cost", "cantilever", "--vary", "mesh=1,2"]) == 2
    assert "no knob 'mesh'" in capsys.readouterr().err


def _run(knobs, figures, wall):
    return {"knobs": knobs, "figures": figures, "errors": {}, "wall_s": wall, "error": None}


def test_errors_against_the_finest_run_are_flagged():
    case = CASES["tribo-reduced"]
    runs = [_run({"d": d, "dt_factor": f, "duration": 1.0}, {"pore_period_m": p, "lattice_amplitude_N": 1.0,
                                                              "pore_amplitude_N": a}, w)
            for d, f, p, a, w in [(3e-9, 0.5, 31e-9, 2.0, 1.0), (3e-9, 0.25, 30e-9, 1.0, 2.0),
                                  (2e-9, 0.5, 33e-9, 4.0, 3.0), (2e-9, 0.25, 40e-9, 8.0, 4.0)]]
    idx = add_finest_errors(case, runs)
    assert idx == 3 and runs[3]["finest"] and not any(r["finest"] for r in runs[:3])
    assert runs[0]["errors"]["pore_period_vs_finest"] == pytest.approx(31 / 40 - 1)
    assert runs[1]["errors"]["pore_amplitude_vs_finest"] == pytest.approx(1 / 8 - 1)
    assert runs[3]["errors"]["pore_period_vs_finest"] == 0.0
    assert runs[0]["errors_reference"]["pore_period_vs_finest"] == "finest"
    # no run finest in every knob: no reference, errors null
    part = [runs[1], runs[2]]
    assert add_finest_errors(case, part) is None
    assert part[0]["errors"]["pore_period_vs_finest"] is None
    # finest in every ordered knob but two of them, differing in an unordered one: none
    case_c = CASES["cantilever"]
    pair = [_run({**{k: kn.default for k, kn in case_c.knobs.items()}, "packing": p}, {}, 1.0)
            for p in ("sc", "fcc")]
    from hybrid.studies.cost import finest_index
    assert finest_index(case_c, pair) is None
    assert finest_index(case_c, pair[:1]) == 0


def test_pareto_front():
    runs = [{"wall_s": w, "errors": {"e": e}} for w, e in [(1, 0.5), (2, 0.6), (3, 0.1), (4, 0.1), (5, None)]]
    assert pareto(runs, "e") == [0, 2]


def test_repeat_keeps_the_fastest_run():
    from hybrid.studies.cost import run_study
    r = run_study("cantilever", {"h": [0.1]}, {"degree": 1}, repeat=2)
    (run,) = r["runs"]
    assert len(run["wall_s_repeats"]) == 2 and run["wall_s"] == min(run["wall_s_repeats"])
    # deterministic: the same error as the P1 row of the h sweep (measured +50.04 % bending)
    assert run["errors"]["bending"] == pytest.approx(0.5004, rel=1e-3)


# ---------------------------------------------------------------- slow: the other cases
@pytest.mark.slow
def test_lamb_error_falls_with_d():
    from hybrid.studies.cost import run_study
    r = run_study("lamb", {"d": [0.0045, 0.0025]})
    coarse, fine = (run["errors"] for run in r["runs"])
    # measured (SC explicit, 0.09 m cube, dt factor 0.5): surface RMS 0.0734 -> 0.0562,
    # Rayleigh -1.90 % -> -1.38 %, P -1.88 % -> +0.69 %; deterministic, 1e-3 relative
    assert coarse["surface_rms"] == pytest.approx(0.07339, rel=1e-3)
    assert fine["surface_rms"] == pytest.approx(0.05618, rel=1e-3)
    assert abs(fine["rayleigh"]) < abs(coarse["rayleigh"])
    assert abs(fine["p"]) < abs(coarse["p"])
    assert coarse["s"] is None        # the S lobe is cut by the clean record at d = 4.5 mm
    assert "S arrival" in r["runs"][0]["figures"]["notes"]["s"]


@pytest.mark.slow
def test_overlap_reflection_and_the_all_continuum_bar():
    from hybrid.studies.cost import run_study
    r = run_study("overlap-wave", {"model": ["hybrid", "fem"]}, {"wavelength": 6.0})
    hybrid, fem = (run["errors"]["reflected"] for run in r["runs"])
    # measured (P, lambda = 6 h, d = 1 mm, 3 rows): hybrid 2.86 %, all-continuum 27.8 %
    assert hybrid == pytest.approx(0.02858, rel=1e-2)
    assert fem == pytest.approx(0.2777, rel=1e-2)


def test_a_run_past_the_timeout_is_killed_and_reported():
    from hybrid.studies.cost import format_table, run_study
    r = run_study("cantilever", {"h": [0.1]}, timeout=0.3)
    (run,) = r["runs"]
    assert run["returncode"] == -9 and run["error"].startswith("exit -9")
    assert run["errors"] == {} and 0.3 <= run["wall_s"] < 5.0
    assert "FAILED" in format_table(r)


def test_peak_memory_is_the_childs_own_not_the_parents():
    """A parent holding 1 GiB (a long pytest run held 1.8 GB): the child's ru_maxrss from
    wait4 carries the parent's resident set over the fork and exec; the peak reported is the
    child's own VmHWM (a cantilever FEM run: ~170 MB)."""
    import numpy as np
    from hybrid.studies.cost import run_child
    ballast = np.ones(2**27)                      # 1 GiB, touched
    r = run_child("cantilever", {"model": "fem", "degree": 1, "h": 0.1})
    assert r["error"] is None, r["error"]
    assert r["ru_maxrss_bytes"] > 2**30 * 0.95
    assert r["peak_rss_bytes"] == r["vm_hwm_bytes"] < 0.5 * 2**30
    del ballast
