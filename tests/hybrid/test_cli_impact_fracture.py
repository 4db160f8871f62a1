"""`hybrid lab impact` with a material strength reports the broken bonds.

Steel (K = 170 GPa, G = 79 GPa) sc blocks of 4³ automata at 500 m/s. The impact stress
is about ρ v_P V/2 = 7800 · 5950 · 250 ≈ 12 GPa, so a strength of 1 GPa must break bonds.
Measured (with the rigorous stable step and the kinematic limit): 328 bonds broken, the
first at step 20 (the first check after the blocks meet); momentum error 8e-17; peak total
energy 1.000055 of the initial, final 0.983 (the elastic energy of the broken bonds leaves
with them, booked as the fracture energy, 0.0182; 0.0148 before the kick across a break
took the old forces for its first half, System._kick_across_the_break); E + fracture
1.00082 at the end (1.00088 before). A strength too high to reach is covered by
tests/mca/test_fracture_engine.py (bit-identical to no strength).
"""
import json
import subprocess
import sys

from hybrid.impact import run_impact
from mca.materials import Material

HYBRID = [sys.executable, "-m", "hybrid.cli"]


def test_lab_impact_reports_broken_bonds():
    p = subprocess.run(HYBRID + ["lab", "impact", "--speed", "500", "--packing", "sc",
                                 "--size", "4", "--material",
                                 "K=170e9,G=79e9,rho=7800,strength=1e9", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    fracture = out["physics"]["effects"]["fracture"]
    assert fracture["on"] and "strength 1e+09 Pa" in fracture["why"]
    assert out["broken_bonds"] > 0 and out["first_break_step"] >= 10
    assert out["momentum_error"] < 1e-12
    assert out["peak_total_rel"] <= 1.0002                # measured 1.000055
    assert out["final_total_rel"] < 1.0          # fracture takes energy, never gives it
    # the energy account closes with the fracture term: E + fracture stays the initial
    # (measured 1.00082, bound 3x) while fracture itself is far larger than that (0.0182)
    assert out["fracture_rel"] > 0.01
    assert abs(out["final_balance_rel"] - 1) < 0.0027, out
    assert out["peak_balance_rel"] <= 1.0027


def test_lab_impact_without_strength_reports_no_count():
    r = run_impact(500.0, Material(K=170e9, G=79e9, rho=7800.0), packing="sc", size=3)
    assert r.broken_bonds is None and r.first_break_step is None
    assert not r.physics["effects"]["fracture"]["on"]
