"""``hybrid bench scenes``: per-step cost of scenes side by side (a benchmark: the test checks
what it reports, not how fast). Two small scene files — an auto coating on a fem substrate
and its all-automata twin (tests/hybrid/test_scenes_stack.py) — one round of a few steps."""
import json
import subprocess
import sys

from tests.hybrid.test_scenes_stack import stack_text


def test_bench_scenes_reports_each_scene_and_the_coupled_split(tmp_path):
    auto, twin = tmp_path / "auto.toml", tmp_path / "twin.toml"
    auto.write_text(stack_text("fem", "auto"))
    twin.write_text(stack_text("mca", "mca"))
    res = subprocess.run([sys.executable, "-m", "hybrid.cli", "bench", "scenes", str(auto),
                          str(twin), "--steps", "5", "--rounds", "2", "--warmup", "2", "--json"],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-1500:]
    out = json.loads(res.stdout[res.stdout.index("{"):])["scenes"]
    a, t = out[str(auto)], out[str(twin)]
    assert a["automata"] < t["automata"] and a["fem_cells"] > 0 and t["fem_cells"] == 0
    for r in (a, t):
        assert len(r["ms_per_step_rounds"]) == 2 and r["ms_per_step_median"] > 0
        assert r["projected_run_s"] == r["ms_per_step_median"] / 1e3 * r["run_steps"]
    assert set(a["coupled_step_split"]) == {"discrete", "continuum", "coupling"}
    assert abs(sum(a["coupled_step_split"].values()) - 1.0) < 1e-12
    assert "coupled_step_split" not in t


def test_bench_scenes_refuses_a_bad_scene_with_exit_2(tmp_path):
    res = subprocess.run([sys.executable, "-m", "hybrid.cli", "bench", "scenes",
                          str(tmp_path / "missing.toml")], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 2 and "missing.toml" in res.stderr
