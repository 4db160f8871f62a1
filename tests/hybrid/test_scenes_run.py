"""Scene runs: Ctrl-C leaves a checkpoint and --resume continues it bit-identically; a run
writes the results folder of design/scenes.md and never overwrites an existing one; the
energy balance of a driven run is booked from the drive's reactions (issue: scenes)."""
from __future__ import annotations

import json
import os
import signal
import tomllib

import numpy as np
import pytest

from hybrid.scenes.runner import Interrupted, SceneRun
from hybrid.scenes.schema import parse_scene
from tests.hybrid.test_scenes_validation import BASE


def _mini(steps_per_chunk=40, duration=6e-11, extra=""):
    text = BASE.replace("duration = 1e-10\n", f"duration = {duration!r}\npreload_steps = 60\n"
                        f"chunk_steps = {steps_per_chunk}\ncheckpoint_every = 1000\n{extra}")
    text += "\n[effects]\nparallel = false\n"
    return parse_scene(tomllib.loads(text), "mini.toml")


def _state(run):
    s = run.system
    return [s.positions.copy(), s.half_step_velocities.copy(), s.angular_velocities.copy(),
            s.history.copy()]


def interrupted_run(run, monkeypatch, chunks=3):
    """Execute ``run`` with a real SIGINT (what Ctrl-C sends) after chunk ``chunks``; the
    Interrupted it raises."""
    original = SceneRun._after_chunk
    calls = {"n": 0}

    def after_chunk(self):
        original(self)
        calls["n"] += 1
        if calls["n"] == chunks:
            os.kill(os.getpid(), signal.SIGINT)
    monkeypatch.setattr(SceneRun, "_after_chunk", after_chunk)
    try:
        with pytest.raises(Interrupted) as stop:
            run.execute()
    finally:
        monkeypatch.setattr(SceneRun, "_after_chunk", original)
    return stop.value


def test_interrupted_run_resumes_bit_identically(tmp_path, monkeypatch):
    """Reference: an uninterrupted run. Then the same scene interrupted by a real SIGINT
    after chunk 3, resumed from its checkpoint in a fresh SceneRun: final positions,
    velocities, spins, pair history and every record equal to the last bit."""
    scene = _mini()
    ref = SceneRun(scene, tmp_path / "ref")
    (tmp_path / "ref").mkdir()
    ref_rec = ref.execute()
    assert ref.run_step > 6 * 40 * 0.9            # ~ duration / dt steps in 40-step chunks

    (tmp_path / "cut").mkdir()
    cut = SceneRun(scene, tmp_path / "cut")
    stop = interrupted_run(cut, monkeypatch)
    assert cut.run_step == 3 * 40 and "--resume" in str(stop)
    assert (tmp_path / "cut" / "checkpoint" / "system.npz").is_file()

    resumed = SceneRun(scene, tmp_path / "cut")
    resumed.load_checkpoint()
    rec = resumed.execute()
    assert resumed.run_step == ref.run_step
    for a, b in zip(_state(ref), _state(resumed)):
        assert np.array_equal(a, b)
    assert rec.keys() == ref_rec.keys()
    for key in rec:
        assert np.array_equal(rec[key], ref_rec[key]), key


def test_resume_refuses_a_checkpoint_of_another_scene(tmp_path, monkeypatch):
    from hybrid.scenes.reader import SceneError
    scene = _mini()
    (tmp_path / "a").mkdir()
    run = SceneRun(scene, tmp_path / "a")
    run.execute()
    run.save_checkpoint()
    other = _mini(duration=8e-11)
    with pytest.raises(SceneError, match="another scene"):
        SceneRun(other, tmp_path / "a").load_checkpoint()


def test_drive_work_balances_the_energy_change_to_second_order(tmp_path):
    """E_kin + E_el + dissipated − E_start against the drive's work W = Σ R·v·dt from the
    recorded reactions: booked independently (the engine's energy evaluation vs the
    reaction monitor), they differ by the integrator's error, at least O(dt²). Measured over
    1 ns of frictionless sliding: |balance| / energy scale 4.1e-4 at dt = 0.5 of the stable
    step, 1.6e-5 at 0.25 (ratio 27). (Without the normal pull of the linked pairs'
    tangential spring, whose law then had an energy source of its own: 9.8e-4 and 2.3e-4,
    ratio 4.2.)"""
    errors = []
    for factor in (0.5, 0.25):
        scene = _mini(duration=1e-9, steps_per_chunk=500, extra=f"dt_factor = {factor}\n")
        (tmp_path / str(factor)).mkdir()
        rec = SceneRun(scene, tmp_path / str(factor)).execute()["energy"]
        work, balance = rec[-1, 5], rec[-1, 6]
        scale = max(abs(work), np.max(np.abs(rec[:, 1]) + np.abs(rec[:, 2])))
        assert work > 0                               # the drive pushes the tip through the lattice
        errors.append(abs(balance) / scale)
    print(f"balance / scale at dt factors 0.5, 0.25: {errors[0]:.2e}, {errors[1]:.2e}")
    assert errors[0] < 1.2e-3 and errors[1] < 5e-5, errors
    assert errors[0] / errors[1] > 3.0, errors        # at least second order


def _check_results_folder(folder, summary):
    """The results folder of design/scenes.md, read back."""
    from hybrid.results.series import read_header, read_series
    names = {p.name for p in folder.iterdir()}
    for f in ("summary.json", "friction.csv", "energy.csv", "friction-spectrum.csv",
              "friction-spectrum.png", "friction.png", "sample.png", "automata.pvd",
              "automata_0000.vtu", "checkpoint"):
        assert f in names, (f, sorted(names))
    assert read_header(folder / "friction.csv")[:2] == [("t", "s"), ("friction_x", "N")]
    assert read_header(folder / "friction-spectrum.csv") == [("frequency", "Hz"), ("amplitude", "N")]
    series = read_series(folder / "friction.csv")
    assert len(series["friction_x"]) == summary["records"]["friction"]["samples"]
    for key in ("scene", "scene_hash", "physics", "sizes", "time_step", "timing_s", "energy",
                "records", "spectra", "warnings", "overrides"):
        assert key in summary, key
    assert summary["physics"]["effects"]["contact"]["on"] is True
    assert summary["sizes"]["automata"] == sum(summary["sizes"]["bodies"].values())
    spectrum = summary["spectra"]["friction-spectrum"]
    assert {"peaks", "noise_floor", "expected_lines", "bin_hz"} <= spectrum.keys()
    import meshio
    snap = meshio.read(folder / "automata_0000.vtu")
    assert len(snap.points) == summary["sizes"]["automata"]
    assert {"velocity", "stress", "body_id", "broken_bonds"} <= set(snap.point_data)


def test_run_writes_the_results_folder_and_never_overwrites(tmp_path, capsys):
    """`hybrid run` of the embedded default (shortened by --set: the whole default is the
    slow test of tests/hybrid/test_tribo_spectrum.py) writes every output; a second run into the same folder goes to a new
    numbered folder and says so; the first is untouched."""
    from hybrid.cli import main
    out = tmp_path / "res"
    argv = ["run", "--out", str(out), "--set", "scene.duration=3e-9",
            "--set", "scene.snapshot_interval=2e-9", "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["scene"] == "tribo-reduced"
    assert summary["overrides"][0] == "scene.duration=3e-9"
    _check_results_folder(out, summary)
    # five lattice periods d/V in the analysed record: the V/d line within one bin
    lines = summary["spectra"]["friction-spectrum"]["expected_lines"]
    lattice = next(m for m in lines if m["name"] == "lattice V/d" and m["harmonic"] == 1)
    assert lattice["frequency_hz"] is not None and abs(lattice["offset_bins"]) <= 1.0, lines
    # too short for two pore periods: the estimate is skipped with a warning, not a crash
    assert any("not estimated" in w for w in summary["warnings"])
    before = (out / "summary.json").read_bytes()
    argv[argv.index("scene.duration=3e-9")] = "scene.duration=1e-10"    # a short second run
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert f"{out} exists; writing to {out}-1 instead" in captured.err
    assert (out / "summary.json").read_bytes() == before
    assert (tmp_path / "res-1" / "summary.json").is_file()


def test_sliding_scene_balances_drive_and_pressure_work(tmp_path, capsys):
    """The shipped sliding scene (the lab's sliding test as a scene): a block under 20 MPa
    slid by its top at 5 m/s; contact friction dissipates nearly all the drive's work. The
    balance counts the drive's work from its reaction and the pressure's F·Δx. Measured
    over the scene's 0.6 ns: largest |E − E0 − W| 1.85e-3 of W (without the pressure's
    work it was 1.6e-2); dissipated / W = 0.987."""
    from hybrid.cli import main
    assert main(["run", "sliding", "--out", str(tmp_path / "s"), "--json"]) == 0
    e = json.loads(capsys.readouterr().out)["energy"]
    assert e["largest_balance_error_relative"] < 5e-3
    assert 0.95 < e["dissipated_J"] / e["external_work_J"] < 1.0


def _at_rest():
    """The mini scene with its drive at rest and the tip clear of the coating: nothing
    moves, every energy is round-off (measured ~1e-41 J)."""
    text = BASE.replace("velocity = [5.0, 0.0, 0.0]", "velocity = [0.0, 0.0, 0.0]")
    text = text.replace("gap = 0.9", "gap = 1.05")
    text = text.replace("duration = 1e-10\n", "duration = 2e-10\npreload_steps = 60\n")
    return parse_scene(tomllib.loads(text + "\n[effects]\nparallel = false\n"), "rest.toml")


def test_a_scene_at_rest_is_not_an_energy_failure(tmp_path):
    """Energies of round-off size balance to round-off: the check's scale has a floor (the
    automata moving together at BALANCE_FLOOR_SPEED), which a real failure passes (was:
    "energy balance broken" on 6e-41 J against 9e-41 J, a zero-velocity run stopped)."""
    from hybrid.scenes.runner import BALANCE_FLOOR_SPEED

    rec = SceneRun(_at_rest(), tmp_path).execute()["energy"]
    assert np.max(np.abs(rec[:, 1:3])) < 1e-30           # at rest: round-off energies
    run = SceneRun(_at_rest(), tmp_path / "b")
    floor = 0.5 * float(np.sum(run.system.mass)) * BALANCE_FLOOR_SPEED ** 2
    assert np.max(np.abs(rec[:, 6])) < 1e-6 * floor


def test_the_energy_check_still_stops_a_balance_above_the_floor(tmp_path, monkeypatch):
    """The same scene with a fake drive work of 2x the floor: stopped, naming the step."""
    from hybrid.scenes.runner import BALANCE_FLOOR_SPEED
    from mca.errors import NumericalError

    run = SceneRun(_at_rest(), tmp_path)
    floor = 0.5 * float(np.sum(run.system.mass)) * BALANCE_FLOOR_SPEED ** 2
    monkeypatch.setattr(SceneRun, "drive_work", lambda self: 2.0 * floor if self.e_start is not None else 0.0)
    with pytest.raises(NumericalError, match="energy balance broken at step"):
        run.execute()
