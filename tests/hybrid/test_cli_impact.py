"""`hybrid lab impact --speed V --json`: two blocks head-on, contacts compiled in.

Acceptance of issue 3: no energy created (peak total energy ≤ 1.005 × initial, total =
kinetic + elastic incl. contact springs + dissipated), momentum conserved to round-off.
Measured (size 6, dt = dt_stable/4): peak 1.00032 (fcc) / 1.00040 (sc) at 100 m/s,
1.0021 (fcc) / 1.0006 (sc) at 500 m/s; momentum error ≤ 2e-15.
"""
import json
import subprocess
import sys

import pytest

HYBRID = [sys.executable, "-m", "hybrid.cli"]


@pytest.mark.parametrize("speed, packing", [(100.0, "fcc"), (500.0, "sc")])
def test_lab_impact_json(speed, packing):
    p = subprocess.run(HYBRID + ["lab", "impact", "--speed", str(speed), "--packing", packing,
                                 "--size", "5", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    for key in ("speed", "packing", "automata", "steps", "peak_total_rel", "final_total_rel",
                "momentum_error", "separated", "physics"):
        assert key in out
    assert out["speed"] == speed and out["packing"] == packing and out["separated"]
    contact = out["physics"]["effects"]["contact"]
    assert contact["on"] and "2 bodies can touch" in contact["why"]
    assert out["peak_total_rel"] <= 1.005
    assert out["final_total_rel"] <= out["peak_total_rel"]
    assert out["momentum_error"] < 1e-12
    assert out["contact"]["skin_overruns"] == 0


def test_lab_impact_refuses_a_bad_speed():
    p = subprocess.run(HYBRID + ["lab", "impact", "--speed", "-3"], capture_output=True,
                       text=True, timeout=600)
    assert p.returncode != 0 and "--speed" in p.stderr


# Fast impacts (issue: the step stayed at the elastic limit whatever the speed; 34 / 143
# unhandled contact-list overruns at 2000 / 3000 m/s, and at 20000 m/s the blocks passed
# through each other, rebound ratio -1.003, exit 0). Now the step follows the kinematic limit,
# outrun chunks are redone, and speeds beyond the model's range are refused.
def _impact(speed, size, packing="sc"):
    p = subprocess.run(HYBRID + ["lab", "impact", "--speed", str(speed), "--packing", packing,
                                 "--size", str(size), "--json"],
                       capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def _assert_sound_rebound(out):
    assert out["separated"] and out["rebound_ratio"] > 0
    assert out["interface_gap"] > 0              # the upper block ends above the lower one
    assert out["contact"]["redos"] == out["contact"]["skin_overruns"]   # none left unhandled
    assert out["time_step"]["governing"] == "kinematic"
    assert out["peak_total_rel"] < 1.005 and abs(out["final_total_rel"] - 1) < 0.005
    assert out["momentum_error"] < 1e-12


@pytest.mark.parametrize("speed", [2000.0, 3000.0])
def test_fast_impact_small_blocks(speed):
    """Size 4 (2×125 automata). Measured: peak E/E0 1.00029 / 1.00054, rebound 0.817 /
    0.814, 0 / 1 overruns, all redone."""
    _assert_sound_rebound(_impact(speed, 4))


@pytest.mark.slow
@pytest.mark.parametrize("speed", [2000.0, 3000.0])
def test_fast_impact_default_blocks(speed):
    """Size 8 (2×729 automata). Measured: peak E/E0 1.00086 / 1.00157, rebound 0.820 /
    0.819, interface gap +1.1e-3 m, 1 overrun redone each."""
    _assert_sound_rebound(_impact(speed, 8))


@pytest.mark.parametrize("speed", ["5000", "20000", "1e9"])
def test_impact_outside_the_model_refused_within_a_second(speed):
    """Impact strain V/(2 c_P) above mca.limits.MAX_IMPACT_STRAIN (0.3: 3570 m/s for steel;
    5000 m/s ran with +2.3 % energy): exit 2 naming --speed and the largest accepted speed.
    Measured wall 0.3-0.4 s (machine shared)."""
    import time
    start = time.perf_counter()
    p = subprocess.run(HYBRID + ["lab", "impact", "--speed", speed, "--json"],
                       capture_output=True, text=True, timeout=60)
    wall = time.perf_counter() - start
    assert p.returncode == 2, p.stderr
    assert "--speed" in p.stderr and "largest accepted closing speed" in p.stderr
    assert "3570 m/s" in p.stderr and "Traceback" not in p.stderr
    assert wall < 1.0
