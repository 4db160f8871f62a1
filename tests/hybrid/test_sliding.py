"""Sliding acceptance (issue 3): a block sliding steadily on a flat body under a normal load
gives friction/normal = μ within 3 % for μ ∈ {0.1, 0.5}; with μ = 0 the tangential force
is the lattice roughness signal with zero mean (±2 % of the normal force).

Scene and measurement: hybrid/sliding.py (incommensurate slider of size √(2/3)·d, normal
load as a force on the slider's top layer, top driven at 5 m/s over whole substrate periods,
bulk viscosity ζ = 0.1 at ω_max). Fast tier: one run per μ, each on another packing; the
slow tier covers every packing × rotation mode.
"""
import json
import subprocess
import sys

import numpy as np
import pytest

from hybrid.cli import main
from hybrid.sliding import run_sliding
from mca.materials import Material

STEEL = Material(K=170.3e9, G=79.37e9, rho=7800.0, name="steel")


def _check_friction(r: dict, mu: float) -> None:
    # the steady ratio over the window of whole substrate periods
    assert abs(r["ratio"] - mu) <= 0.03 * mu, r
    # steadiness: no drift between periods beyond the roughness beat (the slider's and the
    # substrate's lattices beat over d·d_s/|d − d_s| ≈ 4.4 d, longer than one period)
    for value in r["ratio_per_period"]:
        assert abs(value - mu) <= 0.05 * mu, r["ratio_per_period"]
    # what the drive (the tribometer's holder) measures agrees with the interface force
    assert abs(r["drive_ratio"] - mu) <= 0.03 * mu, r["drive_ratio"]
    # the normal load is the applied force (not a fixed gap), and no Verlet-skin overruns
    assert abs(r["normal_force"] / r["normal_force_applied"] - 1) < 0.01
    assert r["contact"]["skin_overruns"] == 0
    # friction energy: the contact law's dissipation = friction work ∫F_t dx of the interface
    assert r["friction_work"] > 0
    assert abs(r["energy_ratio"] - 1) < 0.03, r["energy_ratio"]
    # the interface really travelled the window (whole substrate periods)
    assert r["sliding_distance"] == pytest.approx(r["periods"] * r["period"], rel=0.02)


def test_friction_ratio_mu_05_sc():
    _check_friction(run_sliding(0.5, STEEL, packing="sc").as_dict(), 0.5)


def test_cli_lab_sliding_json_mu_01_fcc(capsys):
    # in-process: the compiled step of this scene is shared with the other tests
    assert main(["lab", "sliding", "--friction", "0.1", "--packing", "fcc", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["packing"] == "fcc" and r["rotation"] == "explicit"
    assert "fluctuation" in r and r["physics"]["effects"]["contact"]["on"]
    _check_friction(r, 0.1)


def test_frictionless_tangential_force_is_zero_mean_roughness_hcp():
    r = run_sliding(0.0, STEEL, packing="hcp")
    assert abs(r.ratio) <= 0.02, r.as_dict()
    assert all(abs(v) <= 0.02 for v in r.ratio_per_period), r.ratio_per_period
    assert abs(r.drive_ratio) <= 0.02
    # the roughness signal is there (the lattices do interact) but averages out
    assert r.fluctuation > 1e-3
    # no friction dissipation at μ = 0 (round-off of the contact law only), against the work
    # a friction of μ = 1 would do over the window, F_N · distance (J)
    # (measured exactly 0.0; the old bound compared these joules with 1e-18 × newtons)
    assert abs(r.dissipated) <= 1e-12 * r.normal_force * r.sliding_distance
    assert abs(r.normal_force / r.normal_force_applied - 1) < 0.01


def test_cli_lab_sliding_text_and_series(capsys, tmp_path):
    csv = tmp_path / "f.csv"
    assert main(["lab", "sliding", "--friction", "0.0", "--normal-stress", "5e7",
                 "--output", str(csv)]) == 0
    out = capsys.readouterr().out
    assert "friction/normal ratio" in out and "P = 5e+07 Pa" in out
    assert "contact" in out and "per period" in out
    # the per-step series F(t): one row per measured step, uniform t, normal force ≈ P·A
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape[1] == 5 and len(data) > 1000
    dt = np.diff(data[:, 0])
    assert np.allclose(dt, dt[0], rtol=1e-9)
    assert data[:, 2].mean() > 0
    # an existing file is never overwritten: refused before the run, exit 2
    before = csv.read_bytes()
    run = subprocess.run([sys.executable, "-m", "hybrid.cli", "lab", "sliding", "--output",
                          str(csv)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and "not overwritten" in run.stderr
    assert csv.read_bytes() == before


@pytest.mark.parametrize("args, key", [(["--friction", "-0.1"], "--friction"),
                                       (["--normal-stress", "0"], "--normal-stress"),
                                       (["--speed", "-5"], "--speed"),
                                       (["--packing", "bcc"], "bcc")])
def test_cli_lab_sliding_refuses_bad_input(args, key):
    out = subprocess.run([sys.executable, "-m", "hybrid.cli", "lab", "sliding", *args, "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, out.stderr
    assert key in out.stderr


@pytest.mark.slow
@pytest.mark.parametrize("packing", ["sc", "fcc", "hcp"])
@pytest.mark.parametrize("rotation", ["explicit", "averaged", "none"])
@pytest.mark.parametrize("mu", [0.1, 0.5])
def test_friction_ratio_every_packing_and_rotation(packing, rotation, mu):
    _check_friction(run_sliding(mu, STEEL, packing=packing, rotation=rotation).as_dict(), mu)
