"""Scenes whose continuum has two materials: an auto coating on a substrate of model
'fem' (the continuum of the coating's lower part and of the whole substrate, one mesh cut
at their interface, each cell its own material; hybrid.scenes.build._coupled).

Reproduces, against the same scene with automata throughout (an independent computation):
the friction and normal force of a small tribo scene, and — the test that the substrate's
material reaches the continuum — the change of the normal force when the substrate's
steel is replaced by ZrO2. Each way to mis-specify a 'fem' body is one message naming the
key."""
from __future__ import annotations

import tomllib

import numpy as np
import pytest

from hybrid.scenes.reader import SceneError
from hybrid.scenes.schema import parse_scene
from tests.hybrid.test_scenes_auto import _run as run_scene
from tests.hybrid.test_scenes_validation import BASE


def stack_text(sub="fem", coat="auto", substrate="steel", duration=2e-10):
    """BASE with a 12 nm substrate (``sub``: 'fem' or 'mca', of ``substrate``) under an
    18 nm ZrO2 coating (``coat``: 'auto' — 3 zone rows with the pores, 2 overlap rows, one
    row of continuum ZrO2 — or 'mca'), the cone above, bottom fixed."""
    t = BASE.replace("duration = 1e-10\n", f"duration = {duration!r}\npreload_steps = 60\n"
                     "chunk_steps = 40\ncheckpoint_every = 1000\n")
    t = t.replace('hi = [30e-9, 15e-9, 9e-9] }\nmaterial = "steel"\n',
                  f'hi = [30e-9, 15e-9, 12e-9] }}\nmaterial = "{substrate}"\nmodel = "{sub}"\n')
    auto = "zone_rows = 3\noverlap_rows = 2\nmesh_size = 6e-9\n" if coat == "auto" else ""
    t = t.replace('lo = [0.0, 0.0, 9e-9], hi = [30e-9, 15e-9, 18e-9] }\nmaterial = "zro2"\n',
                  'lo = [0.0, 0.0, 12e-9], hi = [30e-9, 15e-9, 30e-9] }\nmaterial = "zro2"\n'
                  f'model = "{coat}"\n' + auto)
    t = t.replace("lo = [6e-9, 0.0, 12e-9], hi = [12e-9, 15e-9, 15e-9]",
                  "lo = [6e-9, 0.0, 24e-9], hi = [12e-9, 15e-9, 27e-9]")
    t = t.replace("base_center = [9e-9, 7.5e-9, 30e-9]", "base_center = [9e-9, 7.5e-9, 42e-9]")
    return t + "\n[effects]\nparallel = false\n"


def _scene(text):
    return parse_scene(tomllib.loads(text), "stack.toml")


def _run(text, folder):
    return run_scene(_scene(text), folder)


def _forces(rec):
    return rec["friction"][:, 1].mean(), rec["friction"][:, 3].mean()


def test_stacked_continuum_gives_the_forces_of_the_all_automata_scene(tmp_path):
    """200 ps of sliding at 5 m/s. Measured, hybrid against all automata: F_x −1.66 %, F_z
    −2.42 % (−1.34 / −2.58 % with a ZrO2 substrate: the shallow 3-row zone's, not the
    interface's); energy balance −4.45e-4 of the drive's work (all automata +7.8e-4).
    Steel → ZrO2 under the coating lowers |F_z| by 1.22 % in the hybrid and 1.07 % with
    automata throughout (ratio 1.15); were the substrate's material lost, it would not move.
    The two-material continuum leaves the linear path for the hypoelastic one at step 60
    (displacement gradient 1.6e-3; before the several-material hypoelastic step it stayed
    linear: F_x −1.7 %, F_z −2.4 %, ratio 1.15, the same to the digits given)."""
    out = {}
    for sub, coat, mat in (("fem", "auto", "steel"), ("mca", "mca", "steel"),
                           ("fem", "auto", "zro2"), ("mca", "mca", "zro2")):
        run, rec = _run(stack_text(sub, coat, mat), tmp_path / f"{sub}-{mat}")
        out[sub, mat] = _forces(rec), rec["energy"], run
    (hx, hz), e, hyb = out["fem", "steel"]
    (fx, fz), _, full = out["mca", "steel"]
    assert hyb.system.n < full.system.n                       # 183 against 499 automata
    assert hx / fx - 1 == pytest.approx(-0.017, abs=0.02)
    assert hz / fz - 1 == pytest.approx(-0.024, abs=0.02)
    assert abs(e[-1, 6] / e[-1, 5]) < 2e-3                    # measured −4.4e-4
    dh = 1 - out["fem", "zro2"][0][1] / hz                    # 0.0124
    df = 1 - out["mca", "zro2"][0][1] / fz                    # 0.0108
    assert df > 0.005 and dh / df == pytest.approx(1.15, abs=0.3)
    solver = hyb.model.solver
    below = solver.X[solver.cells[:, :]].mean(axis=1)[:, 2] < 12e-9
    rho = np.array([m.rho for m in solver.materials])[solver.cell_material[:solver.n_cells]]
    assert np.all(rho[below] == 7800.0) and np.all(rho[~below] == 5600.0)
    assert below.any() and (~below).any()
    assert solver.kinematics == "hypoelastic" and "switched from linear" in solver.kinematics_reason


STACK = stack_text()


def _with(old, new):
    assert old in STACK, old
    return STACK.replace(old, new, 1)


FEM_BODY = 'hi = [30e-9, 15e-9, 12e-9] }\nmaterial = "steel"\nmodel = "fem"\n'


@pytest.mark.parametrize("text, key, words", [
    (STACK.replace('model = "auto"\nzone_rows = 3\noverlap_rows = 2\nmesh_size = 6e-9\n', ""),
     "bodies[0].model", "the scene has none"),
    (_with(FEM_BODY, FEM_BODY.replace("15e-9, 12e-9", "12e-9, 12e-9")),
     "bodies[0].shape", "it must have the auto body"),
    (_with(FEM_BODY, FEM_BODY.replace("12e-9] }", "9e-9] }")),
     "bodies[0].shape", "must lie right under"),
    (_with(FEM_BODY + 'd = 3e-9\ngroup = "sample"', FEM_BODY + 'd = 3e-9\ngroup = "base"'),
     "bodies[0].group", "same group"),
    (_with(FEM_BODY, FEM_BODY + 'velocity = [1.0, 0.0, 0.0]\n'),
     "bodies[0].velocity", "starts at rest"),
    (_with('place = { on = "coating", gap = 0.9 }', 'place = { on = "substrate", gap = 0.9 }'),
     "bodies[2].place.on", "no automata to place on"),
    (_with('body = "substrate"\nface = "bottom"\ntype = "fixed"',
           'body = "substrate"\nface = "top"\ntype = "fixed"'),
     "boundaries[0].type", "bonded to the body above it"),
    (_with('body = "substrate"\nface = "bottom"\ntype = "fixed"',
           'body = "coating"\nface = "bottom"\ntype = "fixed"'),
     "boundaries[0].face", "bonded to the 'fem' body beneath it"),
    (_with('body = "substrate"\nface = "bottom"\ntype = "fixed"',
           'body = "substrate"\nface = "x-min"\ntype = "absorbing"'),
     "boundaries[0].face", "declare it on each (missing: 'coating')"),
    (_with('body = "substrate"\nface = "bottom"\ntype = "fixed"',
           'body = "substrate"\nface = "y-max"\ntype = "fixed"'),
     "boundaries[0].type", "it takes 'absorbing'"),
    (_with('[[records]]\nname = "friction"\ntype = "reaction"\nboundary = "drive"',
           '[[records]]\nname = "friction"\ntype = "reaction"\nboundary = "base"'),
     "records[0].boundary", "reactions are recorded on automata"),
    (STACK + '\n[[records]]\nname = "p"\ntype = "probe"\nbody = "substrate"\npoint = [1e-9, 1e-9, 1e-9]\n',
     "records[1].body", "probes record automata"),
], ids=["no-auto", "lateral", "gap", "group", "velocity", "place-on", "top-face", "auto-bottom",
        "one-side", "side-fixed", "reaction", "probe"])
def test_a_misspecified_fem_body_is_refused_naming_the_key(text, key, words):
    with pytest.raises(SceneError) as err:
        _scene(text)
    assert err.value.key == key, (err.value.key, err.value.reason)
    assert words in err.value.reason, err.value.reason


def test_pores_in_a_fem_body_are_refused():
    text = _with(FEM_BODY + 'd = 3e-9\ngroup = "sample"\n',
                 FEM_BODY + 'd = 3e-9\ngroup = "sample"\n[[bodies.pores]]\n'
                 'shape = { type = "box", lo = [3e-9, 0.0, 3e-9], hi = [9e-9, 15e-9, 6e-9] }\n')
    with pytest.raises(SceneError) as err:
        _scene(text)
    assert err.value.key == "bodies[0].pores" and "discrete zone" in err.value.reason


def test_the_twin_of_a_stacked_scene_runs_with_automata_throughout():
    """``--set bodies.NAME.model=mca`` on both bodies gives the reference scene (the
    fem body's d is kept for it)."""
    from hybrid.scenes.library import apply_overrides

    data = apply_overrides(tomllib.loads(STACK), ["bodies.substrate.model=mca",
                                                  "bodies.coating.model=mca"], "stack.toml")
    for k in ("zone_rows", "overlap_rows"):
        del data["bodies"][1][k]
    scene = parse_scene(data, "stack.toml")
    assert [b.model for b in scene.bodies] == ["mca", "mca", "mca"]
    assert scene.bodies[0].d == 3e-9


def test_a_fem_body_without_an_auto_body_exits_2_naming_the_key(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "bad.toml"
    path.write_text(STACK.replace('model = "auto"\nzone_rows = 3\noverlap_rows = 2\n', ""))
    res = subprocess.run([sys.executable, "-m", "hybrid.cli", "scene", "check", str(path)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr[-1500:]
    assert "bad.toml: bodies[0].model" in res.stderr and "the scene has none" in res.stderr
