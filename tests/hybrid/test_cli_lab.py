"""The `hybrid` CLI for the MCA lab: JSON contract, physics record, exit codes."""
import json
import subprocess
import sys

import pytest

HYBRID = [sys.executable, "-m", "hybrid.cli"]


def run(*args):
    return subprocess.run(HYBRID + list(args), capture_output=True, text=True, timeout=600)


def test_lab_json_contract():
    p = run("lab", "uniaxial-strain", "--packing", "sc", "--material", "E=200e9,nu=0.3,rho=7800", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    for key in ("test", "packing", "rotation", "measured", "expected", "relative_error", "automata", "wall_s"):
        assert key in out
    assert out["test"] == "uniaxial-strain" and out["packing"] == "sc" and out["rotation"] == "explicit"
    m = 200e9 * 0.7 / (1.3 * 0.4)  # K + 4G/3 = E(1−ν)/((1+ν)(1−2ν))
    assert out["expected"]["p_wave_modulus"] == pytest.approx(m, rel=1e-12)
    assert abs(out["relative_error"]["p_wave_modulus"]) < 0.01
    assert out["physics"]["effects"]["contact"]["on"] is False


def test_lab_text_prints_the_physics_record():
    p = run("lab", "hydrostatic", "--packing", "sc")
    assert p.returncode == 0, p.stderr
    assert "physics (rotation mode: explicit)" in p.stdout and "bulk_modulus" in p.stdout
    assert "fracture" in p.stdout and "no material has a strength" in p.stdout


@pytest.mark.parametrize("args, message", [
    (("lab", "uniaxial-strain", "--packing", "bcc"), "unknown packing 'bcc'"),
    (("lab", "uniaxial-strain", "--material", "E=200e9,nu=0.5,rho=7800"), "nu must be in (-1, 0.5)"),
    (("lab", "uniaxial-strain", "--material", "K=-5,G=80e9,rho=7800"), "K must be > 0"),
    (("lab", "uniaxial-strain", "--material", "E=200e9,nu=0.3"), "rho"),
    (("run", "no-such-scene.toml"), "no-such-scene.toml"),
    (("lab", "hydrostatic", "--dt-factor", "1.2"), "largest stable step is"),
])
def test_bad_input_exits_2_with_a_clear_message(args, message):
    p = run(*args)
    assert p.returncode == 2
    assert message in p.stderr


def test_help_lists_subcommands():
    p = run("--help")
    assert p.returncode == 0
    for name in ("run", "lab", "bench"):
        assert name in p.stdout

