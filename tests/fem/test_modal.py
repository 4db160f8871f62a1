"""Modal analysis of the steel cantilever 1 x 0.1 x 0.1 m clamped at x-min (E = 210 GPa,
nu = 0.3, rho = 7800 kg/m^3): P2 frequencies against Timoshenko / Saint-Venant / rod, P1
convergence order fitted by ``hybrid converge``'s own functions, no spurious Dirichlet modes,
rigid modes of a free body, and the analytic references against an independent 1-D FE."""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from mpirun_util import mpirun_json
from mpi4py import MPI

pytest.importorskip("dolfinx")

from fem import analytic  # noqa: E402
from fem.forms import moduli_from  # noqa: E402

E, NU, RHO, BAR = 210e9, 0.3, 7800.0, (1.0, 0.1, 0.1)
K, G = moduli_from(E=E, nu=NU)


def _bar(h, comm=MPI.COMM_SELF):
    from fem.mesh_io import build_mesh

    return build_mesh("box", comm, size=BAR, h=h)


def _modal(h, degree, nev=6, fixed=("x-min",), **kw):
    from fem.modal import modal_analysis

    return modal_analysis(_bar(h), K, G, RHO, fixed=list(fixed), degree=degree, nev=nev, **kw)


# --- analytic references -------------------------------------------------------------------

def test_euler_bernoulli_roots():
    # classical clamped-free eigenvalues beta_n L (e.g. Blevins, Formulas for natural frequency)
    np.testing.assert_allclose(analytic.euler_bernoulli_roots(4),
                               [1.875104, 4.694091, 7.854757, 10.995541], atol=2e-6)


def _timoshenko_fe(E, nu, rho, L, A, I, kappa, n_el=800, n=4):
    """Independent 1-D Timoshenko FE (linear w and psi, one-point shear integration), Hz."""
    from scipy.sparse import lil_matrix
    from scipy.sparse.linalg import eigsh

    G_ = E / (2 * (1 + nu))
    le, ndof = L / n_el, 2 * (n_el + 1)
    Kg, Mg = lil_matrix((ndof, ndof)), lil_matrix((ndof, ndof))
    kb = E * I / le * np.array([[0, 0, 0, 0], [0, 1, 0, -1], [0, 0, 0, 0], [0, -1, 0, 1.0]])
    bs = np.array([-1 / le, -0.5, 1 / le, -0.5])
    ks = kappa * G_ * A * le * np.outer(bs, bs)
    m1 = le / 6 * np.array([[2, 1], [1, 2.0]])
    me = np.zeros((4, 4))
    me[np.ix_([0, 2], [0, 2])] = rho * A * m1
    me[np.ix_([1, 3], [1, 3])] = rho * I * m1
    for e in range(n_el):
        idx = slice(2 * e, 2 * e + 4)
        Kg[idx, idx] += kb + ks
        Mg[idx, idx] += me
    Kc, Mc = Kg.tocsc()[2:, 2:], Mg.tocsc()[2:, 2:]      # clamp w and psi at x = 0
    lam = eigsh(Kc, k=n, M=Mc, sigma=0.0, which="LM", return_eigenvectors=False)
    return np.sort(np.sqrt(lam)) / (2 * math.pi)


def test_timoshenko_frequency_equation_against_independent_fe():
    A, I = 0.01, 0.1**4 / 12
    kappa = analytic.cowper_kappa_rectangle(NU)
    assert kappa == pytest.approx(0.8497, abs=1e-4)
    exact = analytic.timoshenko_cantilever(E, NU, RHO, 1.0, A, I, kappa, 4)
    # the 1-D FE converges as h^2: with 800 elements its error is < 1e-4 for mode 4
    np.testing.assert_allclose(exact, _timoshenko_fe(E, NU, RHO, 1.0, A, I, kappa), rtol=1e-4)
    eb = analytic.euler_bernoulli_cantilever(E, RHO, 1.0, A, I, 4)
    assert np.all(exact < eb)                      # shear and rotary inertia soften
    slender = analytic.timoshenko_cantilever(E, NU, RHO, 1.0, 1e-6, 1e-12 / 12, kappa, 2)
    np.testing.assert_allclose(slender, analytic.euler_bernoulli_cantilever(E, RHO, 1.0, 1e-6, 1e-12 / 12, 2),
                               rtol=1e-5)        # L/h = 1000: Timoshenko -> Euler-Bernoulli


def test_torsion_and_axial_formulas():
    f_t = analytic.saint_venant_torsion_square(G, RHO, 1.0, 0.1)[0]
    assert f_t == pytest.approx(1 / 4 * math.sqrt(G * 0.1406 / (RHO / 6)), rel=1e-12)
    assert analytic.axial_rod(E, RHO, 1.0)[0] == pytest.approx(math.sqrt(E / RHO) / 4, rel=1e-12)


# --- 3-D modal analysis ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def p2_bar(tmp_path_factory):
    out = tmp_path_factory.mktemp("modes")
    # 12 modes reach the fourth bending pair (B4 ~2400 Hz; torsion-2 lies in between)
    return _modal(0.025, 2, nev=12, output_dir=str(out)), out


def test_p2_cantilever_matches_beam_theory_within_one_percent(p2_bar):
    """1 %: the 3-D bar differs from Timoshenko by ~0.45 % (3-D and shear-coefficient
    effects at L/h = 10, design notes §4) and P2 at h = 0.025 adds < 0.3 %. Regression
    (issue 7, item 11): only the first bending pair was checked; now pairs 1-4."""
    from fem.modal import mode_keys, reference_by_key

    res, _ = p2_bar
    refs = reference_by_key(analytic.cantilever_references(E, NU, RHO, BAR))
    keys = mode_keys(res.labels)
    assert sorted(res.labels[:2]) == ["bending-y-1", "bending-z-1"]
    assert {"torsion-1", "axial-1"} <= set(res.labels)
    # bending #1-#8: the first four bending orders of each direction (pairs 1-4), measured
    # +0.52, +0.53, +0.57, +0.64 % against Timoshenko
    for key in [f"bending#{k}" for k in range(1, 9)] + ["torsion#1", "axial#1"]:
        f = res.frequencies_hz[keys.index(key)]
        assert f == pytest.approx(refs[key][0], rel=0.01), (key, f, refs[key])
    assert max(res.relative_errors) < 1e-8


def test_no_spurious_dirichlet_modes(p2_bar):
    # diagonal 1 on K and M would put modes at 1/(2 pi) = 0.159 Hz; nothing below B1
    res, _ = p2_bar
    eb1 = analytic.euler_bernoulli_cantilever(E, RHO, 1.0, 0.01, 0.1**4 / 12, 1)[0]
    assert min(res.frequencies_hz) > 0.95 * eb1


def test_mode_shapes_written_for_paraview(p2_bar):
    res, out = p2_bar
    xdmf = out / "modes.xdmf"
    assert str(xdmf) in res.files and (out / "modes.h5").stat().st_size > 0
    text = xdmf.read_text()
    assert text.count('<Attribute Name="mode"') == len(res.frequencies_hz)


def test_free_body_has_six_rigid_modes():
    res = _modal(0.05, 1, nev=8, fixed=())
    f = np.array(res.frequencies_hz)
    assert res.labels[:6] == ["rigid"] * 6
    assert np.all(f[:6] < 1e-3 * f[6]) and f[6] > 100.0


def test_p1_observed_order_fitted_by_converge():
    """P1 frequencies converge at order ~2 (notes: 1.8-2.0). Fitted by hybrid converge's own
    functions: the observed order against an independent fine reference (P2 at h = 0.025,
    whose own error, < 0.1 %, is < 5 % of the P1 errors on bending and torsion) and the
    measured element sizes; the Richardson fit's order is reported beside it, and the order
    against the Richardson limit restates that fit (equal to its p through 3 sizes).
    Measured: observed 1.95-1.99 (bending), 1.81 (torsion); Richardson 1.91-2.08."""
    from types import SimpleNamespace

    from hybrid.commands.converge import _sweep_modal, fine_reference_modal, tabulate

    args = SimpleNamespace(model="fem", shape="box", size="1,0.1,0.1", mesh_file=None,
                           material=f"E={E},nu={NU},rho={RHO}", fixed="x-min", degree=1, modes=6,
                           fine_size=0.025, fine_degree=2)
    sizes = [0.025, 0.0166667, 0.0125]
    runs = _sweep_modal(args, sizes, MPI.COMM_SELF)
    fine = fine_reference_modal(args, sizes, MPI.COMM_SELF)
    _, fits = tabulate(runs, "auto", "modal", fine)
    assert set(fits) == {"bending#1", "bending#2", "bending#3", "bending#4", "torsion#1", "axial#1"}
    h_meas = [r["h_measured"] for r in runs]
    assert all(0.5 * h < hm < 0.7 * h for h, hm in zip(sizes, h_meas))   # gmsh: (V/N)^(1/3) ~ 0.58 h
    for key, fit in fits.items():
        assert fit["order_vs_reference"] == pytest.approx(fit["richardson_order"], rel=1e-6)
        if key == "axial#1":
            continue               # error 0.07 % at the finest mesh: pre-asymptotic (notes §4)
        assert 1.7 < fit["observed_order"] < 2.3, (key, fit)


def test_observed_order_uses_the_fine_reference_and_the_measured_sizes():
    """Synthetic sweep f = f0 (1 + c h_m^2) on measured sizes h_m that differ from the nominal
    h by a varying factor (as gmsh's do): the observed order against f0 is 2 exactly; the
    fit on the nominal sizes is not (old converge reported only the latter)."""
    from hybrid.commands.converge import tabulate

    f0, c = 100.0, 30.0
    nominal = [0.04, 0.03, 0.02, 0.01]
    measured = [h * k for h, k in zip(nominal, (0.55, 0.60, 0.57, 0.62))]
    runs = [{"h": h, "h_measured": hm, "dofs": 1, "cells": 1, "values": {"q": f0 * (1 + c * hm**2)},
             "analytic": {}, "wall_s": 0.0} for h, hm in zip(nominal, measured)]
    _, fits = tabulate(runs, "auto", "modal", {"values": {"q": f0}, "kind": "exact"})
    assert fits["q"]["observed_order"] == pytest.approx(2.0, rel=1e-9)
    assert fits["q"]["fine_reference_kind"] == "exact"
    assert abs(fits["q"]["order_vs_reference"] - 2.0) > 0.1


@pytest.mark.mpi
def test_two_ranks_give_the_serial_frequencies(tmp_path):
    cmd = [sys.executable, "-m", "hybrid.cli", "modal", "--mesh-size", "0.05", "--degree", "2",
           "--modes", "6", "--json"]
    env = dict(os.environ, OMPI_MCA_rmaps_base_oversubscribe="1")
    serial = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True, env=env).stdout)
    par = subprocess.run(["mpirun", "--allow-run-as-root", "-n", "2", *cmd], capture_output=True,
                         text=True, timeout=300, env=env)
    assert par.returncode == 0, par.stderr[-2000:]
    two = mpirun_json(par.stdout)
    assert two["mpi_ranks"] == 2 and two["dofs"] == serial["dofs"]
    # same discrete problem, SLEPc tolerance 1e-10 on the residual: frequencies agree to ~1e-10
    np.testing.assert_allclose(two["frequencies_hz"], serial["frequencies_hz"], rtol=1e-8)
    assert two["labels"] == serial["labels"]


@pytest.mark.slow
def test_p2_converges_towards_the_references_and_p1_order_on_finer_meshes():
    """Four P1 sizes down to h = 1 cm (31k dofs): order > 1.7 against the least-squares
    Richardson limit. P2 at h = 1.25 cm (123k dofs): torsion within 0.4 % of Saint-Venant
    (measured +0.18 %, warping inertia neglected by the formula) and bending within 0.6 % of
    Timoshenko (measured +0.47 %, the 3-D/beam-model gap of ~0.45 %)."""
    from fem.modal import mode_keys
    from hybrid.commands.converge import observed_order, richardson

    sizes = [0.025, 0.0166667, 0.0125, 0.01]
    p1 = [_modal(h, 1, nev=6) for h in sizes]
    for key in ("bending#1", "torsion#1"):
        vals = [dict(zip(mode_keys(r.labels), r.frequencies_hz))[key] for r in p1]
        f_inf, _ = richardson(sizes, vals)
        assert observed_order(sizes, np.array(vals) / f_inf - 1) > 1.7
    p2 = _modal(0.0125, 2, nev=6)
    refs = analytic.cantilever_references(E, NU, RHO, BAR)
    keys = dict(zip(mode_keys(p2.labels), p2.frequencies_hz))
    assert keys["torsion#1"] == pytest.approx(refs["torsion-1"]["saint_venant"], rel=4e-3)
    assert keys["bending#1"] == pytest.approx(refs["bending-y-1"]["timoshenko"], rel=6e-3)
