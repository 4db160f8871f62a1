"""Sliding over a substrate discrete only near the interface (issue #8: ``hybrid lab sliding
--substrate hybrid``): the friction ratio equals the full-MCA run's on the same deep
substrate (the same automata where both have automata) within 2 %.

The reference is the all-automata substrate, an independent computation of the same scene;
μ itself (Coulomb's law of the contact) is checked as in tests/hybrid/test_sliding.py.
"""
import subprocess
import sys

import pytest

from hybrid.sliding import run_sliding
from mca.materials import Material

STEEL = Material(K=170.3e9, G=79.37e9, rho=7800.0, name="steel")


def _pair(packing, **kw):
    full = run_sliding(0.3, STEEL, packing=packing, substrate="mca", **kw)
    hyb = run_sliding(0.3, STEEL, packing=packing, substrate="hybrid", **kw)
    return full, hyb


def test_hybrid_substrate_friction_ratio_equals_the_full_mca_one_sc_small():
    full, hyb = _pair("sc", depth=10, zone_depth=2, periods=1, run_in=0.5)
    assert hyb.substrate["model"] == "hybrid" and full.substrate["model"] == "mca"
    assert hyb.substrate["fem_cells"] > 0 and 0 < hyb.substrate["tied_automata"] < hyb.automata
    assert hyb.automata < full.automata            # 1683 vs 2475
    # measured: 0.30231 vs 0.30281 (-0.17 %)
    assert hyb.ratio / full.ratio - 1 == pytest.approx(0.0, abs=6e-3)
    assert hyb.drive_ratio / full.drive_ratio - 1 == pytest.approx(0.0, abs=6e-3)  # -0.12 %
    # Coulomb's μ and the contact's energy balance hold on the hybrid too
    assert abs(hyb.ratio - 0.3) <= 0.03 * 0.3
    assert abs(hyb.energy_ratio - 1) < 0.03
    assert abs(hyb.normal_force / hyb.normal_force_applied - 1) < 0.01
    assert hyb.contact["skin_overruns"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("packing", ["sc", "fcc"])
def test_hybrid_substrate_friction_ratio_equals_the_full_mca_one(packing):
    """Default scene (3 periods, 12 rows, zone 3); measured SC 0.30186 vs 0.30348 (-0.53 %),
    FCC 0.30111 vs 0.30101 (+0.03 %)."""
    full, hyb = _pair(packing, depth=12)
    assert abs(hyb.ratio / full.ratio - 1) < 0.015


def test_cli_refuses_a_hybrid_substrate_without_continuum():
    out = subprocess.run([sys.executable, "-m", "hybrid.cli", "lab", "sliding", "--substrate",
                          "hybrid", "--depth", "6", "--json"], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 2, out.stderr
    assert "--depth" in out.stderr and "no continuum" in out.stderr
