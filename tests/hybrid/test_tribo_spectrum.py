"""Tribospectroscopy (seed ch. 3.3, design/mca-model.md §8): the friction force of a cone
sliding over a coated sample carries the lattice line V/d, and with subsurface pores at a
period P the pore line V/P, which the same scene without pores lacks; the pore period is
estimated from the friction record (issue: scenes, acceptance).

Fast tier: the reduced scene at 10 m/s (see _small). Slow: the shipped reduced default
and its no-pore reference as they are (5 m/s).
"""
from __future__ import annotations

import json
import tomllib

import pytest

from hybrid.scenes import library
from hybrid.scenes.report import analyse
from hybrid.scenes.runner import SceneRun
from hybrid.scenes.schema import parse_scene

V, D, P, PERIODS = 5.0, 3e-9, 30e-9, 3


def _small(pores: bool):
    """The shipped reduced scene (tribo-reduced / tribo-reduced-nopores) driven twice as
    fast (10 m/s: still 0.4 % of the coating's shear wave speed) at 0.8 of the stable step:
    the same three pore periods in 3.6× fewer steps."""
    data = tomllib.loads(library.read_text("tribo-reduced" if pores else "tribo-reduced-nopores")[0])
    data["scene"].update(duration=PERIODS * P / V, dt_factor=0.8, snapshot_interval=0.0)
    data["boundaries"][1]["velocity"] = [V, 0.0, 0.0]
    an = data["analysis"][0]
    for line in an["expected"]:
        line["speed"] = V
    an["period"]["speed"] = V
    data["effects"] = {"parallel": False}
    return parse_scene(data, f"reduced tribo scene at {V} m/s ({'pores' if pores else 'no pores'})")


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
