"""Hard cases that meet in the hybrid package (issue 10): impacts, the time step of a scene
at 0.95 and 1.05 of the stable limit, the overlap interface under a strong pulse. Each runs
with bounded energy or is refused with a message — never a NaN, never a silent blow-up.

The automata's hard cases (10⁶-step drift, stiff contrast across a bonded interface, the
step at 0.95 of the limit, bond-breaking cascades, large rigid rotations, ν = 0.49) are in
tests/mca/test_mca_hard_cases.py, the continuum's (rigid rotations, a sliver cell, ν = 0.49) in
tests/fem/test_fem_hard_cases.py.

Already covered and not repeated: `hybrid lab impact` at 100 and 500 m/s through the CLI
and 2000/3000 m/s with the kinematic step, speeds above 3570 m/s refused
(tests/hybrid/test_cli_impact.py); a scene step far above the stable one refused
(tests/hybrid/test_scenes_validation.py); the overlap's weighted energy under a weak bump
(tests/hybrid/test_coupling_3d.py, 0.05 m/s, 2e-9) and wave packets through it
(tests/hybrid/test_coupling_waves.py).
"""
import json

import numpy as np
import pytest
from test_coupling_3d import block as hybrid_block
from test_coupling_3d import bump
from test_scenes_validation import BASE

from hybrid.cli import main
from hybrid.impact import run_impact
from mca.materials import STEEL


# ---------------------------------------------------------------- 3. impacts
@pytest.mark.parametrize("speed, packing, bound", [
    (500.0, "sc", 2.2e-3), (1000.0, "sc", 2.2e-3), (500.0, "fcc", 6e-4),
    (1000.0, "fcc", 6e-4)])
def test_impact_peak_energy_error(speed, packing, bound):
    """Two 5³-automata steel blocks head-on at 500 and 1000 m/s (impact strain V/(2 c_P) =
    0.04 and 0.08), dt = dt_stable/4 or the kinematic limit: the peak of (E +
    dissipated)/E0 − 1 (E = kinetic + elastic incl. contact springs) stays small, the final
    balance too, momentum is conserved to round-off and the blocks rebound. Measured peak
    (final): sc 7.4e-4 (2.9e-4) / 8.1e-4 (5.8e-4), fcc 0 (−1.9e-4) / 0 (−2.0e-4).
    Regression: without the normal pull of the linked pairs' tangential spring (its energy
    |τ|² S r / (2 (G_a + G_b)) depends on r at a fixed shear angle, mca/kernels/sweep.py)
    the FCC blocks' vibrating lattices gained energy after the contact had ended, whatever
    the step: 1000 m/s peak 1.10e-2 (final 1.07e-2), 500 m/s 1.33e-3."""
    r = run_impact(speed, STEEL, packing, size=4)
    print(f"{speed} m/s {packing}: peak {r.peak_total_rel - 1:.2e}, final {r.final_total_rel - 1:.2e}, "
          f"rebound {r.rebound_ratio:.3f}, momentum {r.momentum_error:.1e}")
    assert r.separated and r.rebound_ratio > 0 and r.interface_gap > 0
    assert r.momentum_error < 1e-12
    assert r.peak_total_rel - 1 < bound
    assert abs(r.final_total_rel - 1) < bound


@pytest.mark.slow
@pytest.mark.parametrize("speed, packing, bound", [
    (500.0, "fcc", 3e-4), (1000.0, "sc", 1.3e-3),
    (1000.0, "fcc", 5e-3)])
def test_impact_peak_energy_error_default_blocks(speed, packing, bound):
    """The same with 9³ automata per block (`hybrid lab impact` default size 8). Measured
    peak (final): fcc 500 m/s 0 (−9.0e-5), sc 1000 m/s 4.4e-4 (3.1e-4), fcc 1000 m/s 3.6e-3
    (3.5e-3); without the tangential spring's pull fcc 1000 m/s was 1.0e-2."""
    r = run_impact(speed, STEEL, packing, size=8)
    print(f"{speed} m/s {packing} size 8: peak {r.peak_total_rel - 1:.2e}, final {r.final_total_rel - 1:.2e}")
    assert r.separated and r.rebound_ratio > 0
    assert r.momentum_error < 1e-12
    assert r.peak_total_rel - 1 < bound
    assert abs(r.final_total_rel - 1) < bound


# ---------------------------------------------------------------- 4. a scene's time step
#: the validation tests' small coated block under a cone, the tip set on the coating at
#: contact distance instead of pressed in by 0.1 d (a press-in launches the apex automaton
#: at ~290 m/s in the first steps, and the kinematic limit then lowers the step below the
#: requested one)
SCENE = BASE.replace('place = { on = "coating", gap = 0.9 }', 'place = { on = "coating", gap = 1.0 }')


def _scene_check(tmp_path, capsys, dt=None):
    text = SCENE if dt is None else SCENE.replace("duration = 1e-10\n", f"duration = 1e-10\ndt = {dt!r}\n")
    path = tmp_path / "mini.toml"
    path.write_text(text)
    code = main(["scene", "check", str(path), "--json"])
    out, err = capsys.readouterr()
    return code, out, err, str(path)


def test_scene_step_at_095_runs_and_at_105_is_refused(tmp_path, capsys):
    """A scene's explicit step against the stable step of its built lattice (hybrid.scenes
    build; the step the check then reports is re-derived after its trial steps, where the
    contact list was rebuilt): 1.05 × is refused before running (exit 2, naming scene.dt,
    the file and the stable step); 0.95 × runs (the check's 55 steps, finite, reported as
    0.95 of the stable step)."""
    from hybrid.scenes import library
    from hybrid.scenes.build import build

    assert SCENE != BASE
    path = tmp_path / "mini.toml"
    path.write_text(SCENE)
    stable = build(library.load(str(path))).system.stable_dt()
    code, out, err, path = _scene_check(tmp_path, capsys, 1.05 * stable)
    assert code == 2 and out == ""
    assert "scene.dt" in err and "above the stable step" in err and path in err
    assert f"stable step {stable:g} s" in err and "Traceback" not in err
    code, out, err, _ = _scene_check(tmp_path, capsys, 0.95 * stable)
    assert code == 0, err
    report = json.loads(out)
    assert report["dt_s"] == 0.95 * stable
    # measured 0.95 (the limit re-derived after the trial steps; a rebuilt contact list
    # could move it by ~1e-4, as with the tip pressed in)
    assert report["dt_factor"] == pytest.approx(0.95, rel=1e-3)


# ---------------------------------------------------------------- 7. overlap, strong pulse
def strong_pulse(amplitude, samples=5, every=100):
    """Max |ΔE/E0| of E_MCA + E_FEM (weighted, both sides) after a velocity bump of
    ``amplitude`` m/s crossing the overlap of the free hybrid block of test_coupling_3d."""
    model = hybrid_block("sc", conditions=False)
    bump(model, amplitude)
    model.advance(1)
    e0 = model.energies()["total"]
    dev = []
    for _ in range(samples):
        model.advance(every)
        e = model.energies()
        assert np.isfinite(e["total"])
        dev.append(e["total"] / e0 - 1.0)
    return np.abs(dev).max(), model


def test_overlap_under_a_strong_pulse_keeps_the_energy_of_both_sides():
    """A 100 m/s bump (2000 × the weak one of test_coupling_3d; strain ≈ 100/v_P = 1.7e-2
    at its peak) through the overlap: the continuum leaves its linear path (auto →
    hypoelastic at its first check, gradient 4.6e-3), the ties hold to round-off (measured
    relative residual 3e-16) and E_MCA + E_FEM stays within 3.8e-5 of E0 over 500 steps
    (20 m/s: 5.7e-7, the continuum still linear; 300 m/s: 1.4e-4)."""
    dev, model = strong_pulse(100.0)
    print(f"strong pulse: max |dE/E0| {dev:.2e}; continuum {model.solver.kinematics} "
          f"({model.solver.kinematics_reason}); tie residual {model.step.max_residual:.1e}")
    assert model.solver.kinematics == "hypoelastic"
    assert model.step.max_residual < 1e-14
    assert dev < 1.1e-4
