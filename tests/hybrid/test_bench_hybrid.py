"""``hybrid bench hybrid``: the hybrid against full MCA on one small block (fast tier).

Reproduces the equivalence of issue #8 at a small size: the x velocity at a probe in the
discrete zone of a hybrid block (zone 6³ d, 4 overlap rows, elements of d in the overlap
graded to 2 d) follows the full-MCA block's under the same impulse, before the far boundary's
echo returns. The reference is the full lattice, an independent computation.
"""
import json
import subprocess
import sys

HYBRID = [sys.executable, "-m", "hybrid.cli"]


def test_bench_hybrid_small_block_matches_full_mca():
    res = subprocess.run(HYBRID + ["bench", "hybrid", "--sizes", "24", "--zone", "6", "--rows", "4",
                                   "--h-far", "2", "--repeat", "2", "--rounds", "2", "--threads", "1",
                                   "--json"],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    (row,) = out["rows"]
    for key in ("block_volume_over_zone", "automata_full", "automata_hybrid", "fem_cells",
                "wall_full_s", "wall_hybrid_s", "speedup", "probe_error", "peak_rss_full_mb",
                "peak_rss_hybrid_mb", "coupling_share", "hybrid_split_s_per_step"):
        assert key in row, key
    assert row["automata_full"] == 24 ** 3 and row["automata_hybrid"] == 14 ** 3
    # repeat x rounds timed runs each; the rounds' series were checked equal across processes
    assert len(row["wall_full_runs_s"]) == len(row["wall_hybrid_runs_s"]) == 4
    # measured 1.227 % (deterministic: same build, same steps)
    assert row["probe_error"] < 0.015
    assert 0.0 < row["coupling_share"] < 1.0


def test_bench_hybrid_refuses_a_block_without_continuum():
    res = subprocess.run(HYBRID + ["bench", "hybrid", "--sizes", "16", "--zone", "12", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "--sizes" in res.stderr
