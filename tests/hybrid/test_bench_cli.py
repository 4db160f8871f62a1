"""Benchmarks print figures (they are not timed tests): their JSON contracts hold."""
import json
import subprocess
import sys

HYBRID = [sys.executable, "-m", "hybrid.cli"]


def test_bench_mca_json():
    p = subprocess.run(HYBRID + ["bench", "mca", "--packing", "sc", "--automata", "2000", "--steps", "5",
                                 "--threads", "1", "--repeat", "1", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["automaton_steps_per_s"] > 0 and out["threads"] == 1
    assert abs(sum(out["split_fraction"].values()) - 1.0) < 0.01
    assert out["effects"]["shear"] is True and out["effects"]["contact"] is False
    # memory: at least the double-buffered state (x, v, ω: 2 × 72 B) and pair history
    # (2 × 48 B per pair) of every automaton; measured 1817 B (FCC 10⁵), here SC 2000
    n, pairs = out["automata"], out["pairs"]
    assert out["bytes_per_automaton"] >= (2 * 72 * n + 2 * 48 * pairs) / n
    assert out["bytes_per_automaton"] < 10 * (2 * 72 * n + 2 * 48 * pairs) / n
    # the minimal traffic: x, v, ω, history, ξ̄ read and written, neighbour tables read
    assert out["streamed_bytes_per_automaton_step"] >= (2 * (72 + 8) * n + 2 * 48 * pairs) / n
    assert out["copy_bandwidth_gb_s"] > 0.5 and 0 < out["bandwidth_fraction"] < 1
    # the stable bound: a full and an incremental re-derivation (one bond's ends: the ends,
    # their neighbours)
    assert out["stable_over_step"] > 0 and out["stable_incremental_rows"] <= 14


def test_bench_mca_central_only_switches_effects_off():
    p = subprocess.run(HYBRID + ["bench", "mca", "--packing", "fcc", "--automata", "2000", "--steps", "5",
                                 "--repeat", "1", "--central-only", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["rotation"] == "none" and not out["effects"]["shear"] and not out["effects"]["bending"]


def test_bench_lab_error_versus_time_lines():
    p = subprocess.run(HYBRID + ["bench", "lab", "--packings", "sc", "--sizes", "6", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    rows = [json.loads(line) for line in p.stdout.splitlines()]
    assert len(rows) == 8
    assert all(r["wall_s"] > 0 and r["relative_error"] for r in rows)


def test_bench_fem_json_memory_and_stable_step():
    p = subprocess.run(HYBRID + ["bench", "fem", "--cells", "2000", "--steps", "3", "--repeat", "1",
                                 "--mesh", "structured", "--threads", "2", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    for path in ("linear", "hypoelastic"):
        # u, v, f (3 doubles per dof) read and written at least; K's entries on the linear path
        assert out[f"streamed_bytes_per_dof_{path}"] >= 3 * 2 * 8
        # a fraction of the DRAM copy bandwidth: no upper bound at this size — 2000 cells
        # (a few hundred kB) stay in cache, where the copy of 256 MiB arrays is no limit
        # (a cold CI run measured 1.006 on the linear path; 44-81 % at 10⁵-10⁶ dofs)
        assert out[f"bandwidth_fraction_{path}"] > 0
        assert out[f"stable_dt_over_step_{path}"] > 0
    assert out["streamed_bytes_per_dof_linear"] > out["streamed_bytes_per_dof_hypoelastic"]
    assert out["peak_rss_bytes"] > out["baseline_rss_bytes"] > 0
    # the threaded step, timed alternating with one thread (a ratio only: no bound on a
    # shared machine); the parts' cuts hold a minority of the nodes
    t = out["hypoelastic_threads"]
    assert t["threads"] == 2 and t["speedup"] > 0 and t["step_threads_us"] > 0
    assert 0 < t["shared_node_fraction"] < 0.5
