"""Tribospectroscopy (seed ch. 3.3, design/mca-model.md §8): the friction force of a cone
sliding over a coated sample carries the lattice line V/d, and with subsurface pores at a
period P the pore line V/P, which the same scene without pores lacks; the pore period is
estimated from the friction record (issue: scenes, acceptance).

The shipped reduced scene (3615 automata, three pore periods of 30 nm at 5 m/s, 120k
steps) and its no-pore reference: slow (2 × ~3 min). The fast instance is
tests/hybrid/test_scenes_run.py::test_run_writes_the_results_folder_and_never_overwrites
(the default scene over 3 ns: the lattice line V/d within one bin).
"""
from __future__ import annotations

import json
import tomllib

import pytest

from hybrid.scenes import library
from hybrid.scenes.report import analyse
from hybrid.scenes.runner import SceneRun
from hybrid.scenes.schema import parse_scene

V, D, P = 5.0, 3e-9, 30e-9


def _scene(pores: bool):
    """The shipped reduced scene (the default of `hybrid run`) or its no-pore reference,
    without snapshots."""
    data = tomllib.loads(library.read_text("tribo-reduced" if pores else "tribo-reduced-nopores")[0])
    data["scene"]["snapshot_interval"] = 0.0
    return parse_scene(data, f"tribo-reduced{'' if pores else '-nopores'}")


def _spectrum(scene, folder):
    folder.mkdir()
    run = SceneRun(scene, folder)
    records = run.execute()
    entry, _, _ = analyse(scene.analyses[0], records["friction"])
    return entry


@pytest.mark.slow
def test_pore_line_appears_with_pores_only_and_gives_the_period(tmp_path):
    """Measured (tribo-reduced, 120k steps each): the lattice line at 1.6670 / 1.6667 GHz
    (V/d = 1.6667 GHz, 0.006 / 0.0003 bin; bin 61.7 MHz) with / without pores; the pore
    line at 0.1713 GHz (V/P = 0.1667 GHz) 7.4x above the noise floor with pores, absent
    from the no-pore peaks (and then no period estimate); line height within half a bin
    of V/P with/without pores 7.9e-11 / 3.5e-11 N = 2.3; pore period 30.7 ± 1.0 nm for
    30 nm (+2.3 %, three periods of record). (Before the linked pairs' law was made
    conservative: 0.1744 GHz, 28.0 ± 0.6 nm, −6.6 %, height ratio 3.5.)"""
    with_pores = _spectrum(_scene(True), tmp_path / "pores")
    without = _spectrum(_scene(False), tmp_path / "none")
    for entry in (with_pores, without):
        lattice = next(m for m in entry["expected_lines"] if m["name"] == "lattice V/d" and m["harmonic"] == 1)
        assert lattice["frequency_hz"] is not None, entry["expected_lines"]
        assert abs(lattice["offset_bins"]) <= 1.0
    def pore_line(entry):
        return next(m for m in entry["expected_lines"] if m["name"] == "pores V/P" and m["harmonic"] == 1)
    assert pore_line(with_pores)["frequency_hz"] is not None, with_pores["expected_lines"]
    assert abs(pore_line(with_pores)["offset_bins"]) <= 1.0
    assert pore_line(without)["frequency_hz"] is None, without["expected_lines"]
    ratio = with_pores["line_amplitudes"]["pores V/P"] / without["line_amplitudes"]["pores V/P"]
    print(json.dumps({"ratio": ratio, "with": with_pores["line_amplitudes"], "without": without["line_amplitudes"],
                      "period": with_pores["pore_period_estimate_m"], "sigma": with_pores["pore_period_uncertainty_m"]}))
    assert ratio > 2.0                       # measured 2.3
    err = with_pores["pore_period_estimate_m"] / P - 1.0
    assert abs(err) < 0.07, (with_pores["pore_period_estimate_m"], with_pores["pore_period_uncertainty_m"])   # +2.3 %
