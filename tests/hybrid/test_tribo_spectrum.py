"""Tribospectroscopy (seed ch. 3.3, design/mca-model.md §8): the friction force of a cone
sliding over a coated sample carries the lattice line V/d, and with subsurface pores at a
period P the pore line V/P, which the same scene without pores lacks; the pore period is
estimated from the friction record (issue: scenes, acceptance).

Fast tier: a small scene (sample 60 × 15 × 21 nm, d = 3 nm, pores at P = 15 nm, three
periods of sliding at 5 m/s). Slow: the shipped reduced default and its no-pore reference.
"""
from __future__ import annotations

import json
import tomllib

import pytest

from hybrid.scenes import library
from hybrid.scenes.report import analyse
from hybrid.scenes.runner import SceneRun
from hybrid.scenes.schema import parse_scene

V, D, P = 5.0, 3e-9, 15e-9


def _small(pores: bool):
    data = tomllib.loads(library.read_text("tribo-reduced")[0])
    data["scene"].update(name=f"tribo-small-{'pores' if pores else 'none'}", duration=3 * P / V,
                         snapshot_interval=0.0)
    sub, coat, tip = data["bodies"]
    sub["shape"]["hi"] = [60e-9, 15e-9, 9e-9]
    coat["shape"].update(lo=[0.0, 0.0, 9e-9], hi=[60e-9, 15e-9, 21e-9])
    if pores:     # w = 6 nm, h = 3 nm, 4.5 nm under the surface (centre), across y
        coat["pores"] = [{"shape": {"type": "box", "lo": [9e-9, 0.0, 15e-9], "hi": [15e-9, 15e-9, 18e-9]},
                          "period": [P, 0.0, 0.0], "count": [4, 1, 1]}]
    else:
        coat.pop("pores")
    tip["shape"].update(base_center=[9e-9, 7.5e-9, 40e-9], base_radius=7.5e-9, height=10e-9)
    an = data["analysis"][0]
    an["expected"][1]["length"] = P
    data["effects"] = {"parallel": False}
    return parse_scene(data, f"small tribo scene ({'pores' if pores else 'no pores'})")


def _spectrum(scene, folder):
    folder.mkdir()
    run = SceneRun(scene, folder)
    records = run.execute()
    entry, _, _ = analyse(scene.analyses[0], records["friction"])
    return entry


def test_pore_line_appears_with_pores_only_and_gives_the_period(tmp_path):
    with_pores = _spectrum(_small(True), tmp_path / "pores")
    without = _spectrum(_small(False), tmp_path / "none")
    for entry in (with_pores, without):
        lattice = next(m for m in entry["expected_lines"] if m["name"] == "lattice V/d" and m["harmonic"] == 1)
        assert lattice["frequency_hz"] is not None, entry["expected_lines"]
        assert abs(lattice["offset_bins"]) <= 1.0
    pore = next(m for m in with_pores["expected_lines"] if m["name"] == "pores V/P" and m["harmonic"] == 1)
    assert pore["frequency_hz"] is not None and abs(pore["offset_bins"]) <= 1.0, with_pores["expected_lines"]
    ratio = with_pores["line_amplitudes"]["pores V/P"] / without["line_amplitudes"]["pores V/P"]
    print(json.dumps({"ratio": ratio, "with": with_pores["line_amplitudes"], "without": without["line_amplitudes"],
                      "period": with_pores["pore_period_estimate_m"], "sigma": with_pores["pore_period_uncertainty_m"]}))
    assert ratio > 5.0
    err = with_pores["pore_period_estimate_m"] / P - 1.0
    assert abs(err) < 0.05, (with_pores["pore_period_estimate_m"], with_pores["pore_period_uncertainty_m"])
