"""Scenes with a body of model 'auto' (issue: scenes; the coupling issue's "coupled scene"):
the body is discrete in a slab under its top face and continuum beneath, tied through an
overlap (hybrid.coupling). Reproduces: the friction force of a small tribo scene equals the
one of the same scene with the body of automata throughout (the reference, an independent
computation); a resumed coupled run is bit-identical to an uninterrupted one; each way an
auto body can be mis-specified gives one message naming the key."""
from __future__ import annotations

import subprocess
import sys
import tomllib

import numpy as np
import pytest

from hybrid.scenes.reader import SceneError
from hybrid.scenes.report import _step_split
from hybrid.scenes.runner import SceneRun
from hybrid.scenes.schema import parse_scene
from tests.hybrid.test_scenes_run import interrupted_run
from tests.hybrid.test_scenes_validation import BASE


def _text(model="auto", duration=2e-10, chunk=40, auto_keys="overlap_rows = 2\nmesh_size = 6e-9\n"):
    """BASE with a 7-row steel base (auto: 2 zone rows, 2 overlap rows, 3 rows of elements
    graded from d to 2 d, bottom fixed), the coating (with its pores) and the cone above."""
    t = BASE.replace("duration = 1e-10\n", f"duration = {duration!r}\npreload_steps = 60\n"
                     f"chunk_steps = {chunk}\ncheckpoint_every = 1000\n")
    t = t.replace('hi = [30e-9, 15e-9, 9e-9] }\nmaterial = "steel"\n',
                  f'hi = [30e-9, 15e-9, 21e-9] }}\nmaterial = "steel"\nmodel = "{model}"\n'
                  + (auto_keys if model == "auto" else ""))
    t = t.replace("lo = [0.0, 0.0, 9e-9], hi = [30e-9, 15e-9, 18e-9]",
                  "lo = [0.0, 0.0, 21e-9], hi = [30e-9, 15e-9, 30e-9]")
    t = t.replace("lo = [6e-9, 0.0, 12e-9], hi = [12e-9, 15e-9, 15e-9]",
                  "lo = [6e-9, 0.0, 24e-9], hi = [12e-9, 15e-9, 27e-9]")
    t = t.replace("base_center = [9e-9, 7.5e-9, 30e-9]", "base_center = [9e-9, 7.5e-9, 42e-9]")
    return t + "\n[effects]\nparallel = false\n"


def _scene(text):
    return parse_scene(tomllib.loads(text), "mini.toml")


def _run(scene, folder):
    folder.mkdir()
    run = SceneRun(scene, folder)
    return run, run.execute()


def test_auto_base_gives_the_friction_of_the_all_automata_base(tmp_path):
    """200 ps of sliding at 5 m/s. Measured: mean F_x hybrid/full − 1 = −0.07 %, mean F_z
    −0.05 %; the energy balance −0.03 % of the drive's work (full MCA: +0.08 %). (With the
    lowest overlap row of automata wrongly held by the fixed bottom, the balance was −4.4 %
    and F_z +0.31 %.)"""
    hyb, rh = _run(_scene(_text("auto")), tmp_path / "auto")
    full, rf = _run(_scene(_text("mca")), tmp_path / "mca")
    assert hyb.model is not None and full.model is None
    assert hyb.system.n < full.system.n                      # 349 vs 499 automata
    for c in (1, 3):                                          # x (friction), z (normal)
        ratio = rh["friction"][:, c].mean() / rf["friction"][:, c].mean()
        assert abs(ratio - 1) < 0.01, (c, ratio)
    e = rh["energy"]
    share = e[-1, 6] / e[-1, 5]                               # balance / drive work
    assert abs(share) < 3e-3, share                           # measured −2.9e-4
    # the coupled step's time by side: the three parts sum to the steps' time, inside
    # the preload and run phases' own clocks
    split = _step_split(hyb.model)["coupled_step_split"]
    assert set(split) == {"discrete", "continuum", "coupling"}
    assert all(v > 0 for v in split.values())
    assert sum(split.values()) < hyb.timing["preload"] + hyb.timing["run"]
    assert _step_split(full.model) == {}


def _state(run):
    s, f = run.system, run.model.solver.state()
    return [s.positions.copy(), s.half_step_velocities.copy(), s.angular_velocities.copy(),
            s.history.copy(), f["u"], f["v"], f["sigma"]]


def _continuum_fields(folder):
    """{file: {dataset: array}} of every continuum snapshot's HDF5 file in ``folder``."""
    import h5py

    out = {}
    for path in sorted(folder.glob("continuum_*.h5")):
        with h5py.File(path, "r") as h:
            arrays = {}
            h.visititems(lambda name, obj: arrays.__setitem__(name, obj[()])
                         if isinstance(obj, h5py.Dataset) else None)
        out[path.name] = arrays
    return out


def test_interrupted_auto_run_resumes_bit_identically(tmp_path, monkeypatch):
    """As the MCA-only test (test_scenes_run.py) with the continuum's state and the coupled
    step's clock in the checkpoint: a real SIGINT after chunk 3, then --resume; the
    continuum's snapshots (one XDMF + HDF5 per snapshot) are the same files, bit for bit."""
    text = _text(duration=6e-11).replace("[scene]\n", "[scene]\nsnapshot_interval = 1.5e-11\n")
    scene = _scene(text)
    ref, ref_rec = _run(scene, tmp_path / "ref")
    (tmp_path / "cut").mkdir()
    cut = SceneRun(scene, tmp_path / "cut")
    interrupted_run(cut, monkeypatch)
    assert (tmp_path / "cut" / "checkpoint" / "continuum.npz").is_file()
    resumed = SceneRun(scene, tmp_path / "cut")
    resumed.load_checkpoint()
    rec = resumed.execute()
    assert resumed.run_step == ref.run_step and resumed.model.step.step_count == ref.model.step.step_count
    for a, b in zip(_state(ref), _state(resumed)):
        assert np.array_equal(a, b)
    for key in rec:
        assert np.array_equal(rec[key], ref_rec[key]), key
    ref_fields, cut_fields = _continuum_fields(tmp_path / "ref"), _continuum_fields(tmp_path / "cut")
    assert len(ref_fields) == len(ref.continuum_snapshots.times) >= 4
    assert ref_fields.keys() == cut_fields.keys()
    for name, arrays in ref_fields.items():
        assert arrays.keys() == cut_fields[name].keys()
        for key, value in arrays.items():
            assert np.array_equal(value, cut_fields[name][key]), (name, key)


def _read_xdmf(path):
    """(time, points, {attribute: array}) of a one-time XDMF file, read with ElementTree and
    h5py (not through dolfinx, which wrote it)."""
    import xml.etree.ElementTree as ET

    import h5py

    root = ET.parse(path).getroot()

    def data(item):
        h5, dataset = item.text.strip().split(":")
        with h5py.File(path.parent / h5, "r") as h:
            return h[dataset][()]
    points = data(root.find(".//Geometry/DataItem"))
    times, fields = set(), {}
    for grid in root.iter("Grid"):
        if grid.get("GridType") == "Uniform" and grid.find("Attribute") is not None:
            times.add(float(grid.find("Time").get("Value")))
            att = grid.find("Attribute")
            fields[att.get("Name")] = data(att.find("DataItem"))
    assert len(times) == 1, times
    return times.pop(), points, fields


def test_continuum_snapshot_holds_the_solver_fields(tmp_path):
    """A snapshot read back with ElementTree and h5py: the mesh's points, displacement and
    velocity at them equal the solver's node positions and fields, the stress is there per
    cell, and every field has the time stamp given."""
    from hybrid.results.snapshots import ContinuumSnapshots

    run, _ = _run(_scene(_text(duration=2e-11)), tmp_path / "run")
    f = run.model.solver
    series = ContinuumSnapshots(tmp_path / "run", "extra")
    series.write(f, 1.25e-11)
    t, points, fields = _read_xdmf(tmp_path / "run" / "extra_0000.xdmf")
    assert t == 1.25e-11
    X = f.X                                        # (nn, 3) reference node positions
    order = [int(np.argmin(np.sum((X - p) ** 2, axis=1))) for p in points]
    assert np.max(np.abs(X[order] - points)) < 1e-20
    u = f.u.x.array.reshape(-1, 3)[order]
    v = f.v.x.array.reshape(-1, 3)[order]
    assert np.max(np.abs(u)) > 0 and np.max(np.abs(v)) > 0     # the preload moved it
    # the writer interpolates into the geometry's P1 space: equal to round-off (measured
    # 9.4e-16 of max |u|, 1.8e-15 of max |v|)
    for name, field in (("displacement", u), ("velocity", v)):
        assert np.max(np.abs(fields[name] - field)) < 1e-14 * np.max(np.abs(field)), name
    assert fields["stress"].shape == (f.n_cells, 9) and np.all(np.isfinite(fields["stress"]))
    with pytest.raises(Exception, match="refusing to overwrite"):
        ContinuumSnapshots(tmp_path / "run", "extra")
    (tmp_path / "run" / "extra_0001.xdmf").write_text("left by an interrupted run")
    (tmp_path / "run" / "extra_0001.h5").write_text("")
    ContinuumSnapshots.from_state(tmp_path / "run", "extra", series.state())
    assert sorted(p.name for p in (tmp_path / "run").glob("extra_*")) == ["extra_0000.h5",
                                                                         "extra_0000.xdmf"]


BAD = [
    # (replace, by, key, message)
    ('model = "auto"\n', 'model = "auto"\nzone_rows = 5\n', "bodies[0].zone_rows",
     "no continuum left"),
    ("overlap_rows = 2\n", "overlap_rows = 1\n", "bodies[0].overlap_rows", "must be in [2"),
    ('name = "coating"\n', 'name = "coating"\nzone_rows = 2\n', "bodies[1].zone_rows",
     "only for a body of model 'auto'"),
    ('name = "coating"\n', 'name = "coating"\noverlap_mesh_size = 2e-9\n',
     "bodies[1].overlap_mesh_size", "must be"),       # validated on any body
    ("overlap_rows = 2\n", "overlap_rows = 2\noverlap_mesh_size = 2e-9\n",
     "bodies[0].overlap_mesh_size", "must be"),
    ('name = "tip"\n', 'name = "tip"\nmodel = "auto"\n', "bodies[2].model", "must be a box"),
    ('[[boundaries]]\nname = "base"', '[[bodies]]\nname = "extra"\nshape = { type = "box", '
     'lo = [100e-9, 0.0, 0.0], hi = [130e-9, 15e-9, 30e-9] }\nmaterial = "steel"\nmodel = "auto"\n'
     'd = 3e-9\n[[boundaries]]\nname = "base"', "bodies", "one coupled body"),
    ('face = "bottom"\ntype = "fixed"', 'face = "x-min"\ntype = "fixed"', "boundaries[0].type",
     "takes 'absorbing', not 'fixed'"),
    ('face = "bottom"\ntype = "fixed"', 'face = "bottom"\ntype = "pressure"\npressure = 1e6',
     "boundaries[0].type", "the continuum's"),
    ('group = "sample"\n[[bodies]]\nname = "coating"', 'group = "sample"\nzone_rows = 1\n'
     '[[bodies.pores]]\nshape = { type = "box", lo = [3e-9, 0.0, 12e-9], hi = [9e-9, 15e-9, 15e-9] }'
     '\n[[bodies]]\nname = "coating"', "bodies[0].zone_rows",
     "do not reach the deepest pore"),
]


@pytest.mark.parametrize("old, new, key, message", BAD)
def test_a_misspecified_auto_body_is_refused_naming_the_key(old, new, key, message):
    text = _text()
    assert old in text
    with pytest.raises(SceneError) as err:
        _scene(text.replace(old, new, 1))
    assert err.value.key == key and message in err.value.reason, str(err.value)


@pytest.mark.parametrize("old, new, message", [
    ("mesh_size = 6e-9", "mesh_size = 1e-9", "finer than the overlap"),
    ("mesh_size = 6e-9", "mesh_size = 6e-9\noverlap_mesh_size = 7.5e-9",
     "the overlap must be at least one element thick"),
    ("mesh_size = 6e-9", "mesh_size = 4e-9\noverlap_mesh_size = 4.5e-9",
     "finer than the overlap"),
])
def test_build_refuses_what_only_the_layout_shows_with_exit_2(tmp_path, old, new, message):
    path = tmp_path / "bad.toml"
    path.write_text(_text().replace(old, new))
    res = subprocess.run([sys.executable, "-m", "hybrid.cli", "scene", "check", str(path)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr[-1500:]
    assert "bad.toml: bodies.substrate" in res.stderr and message in res.stderr, res.stderr[-800:]


def test_overlap_elements_of_1_5_d_lengthen_the_coupled_step():
    """``overlap_mesh_size``: the continuum's P1 tetrahedra of edge d set the coupled step
    (0.803 of the automata's, measured 2.305e-13 against 2.870e-13 s); of edge 1.5 d the
    step is 1.226 times longer (2.826e-13 s, 0.985 of the automata's) on half the cells
    (590 against 1214) and fewer overlap nodes (109 against 190) for the same 150 tied
    automata."""
    from hybrid.scenes.build import build

    keys = "overlap_rows = 2\nmesh_size = 6e-9\n"
    fine = build(_scene(_text(auto_keys=keys))).model
    coarse = build(_scene(_text(auto_keys=keys + "overlap_mesh_size = 4.5e-9\n"))).model
    mca = fine.step.discrete.stable_dt()
    assert coarse.step.discrete.stable_dt() == mca            # the same automata
    assert fine.step.stable_dt() == fine.step.continuum.stable_dt()
    assert fine.step.stable_dt() / mca == pytest.approx(0.803, abs=0.01)
    assert coarse.step.stable_dt() / fine.step.stable_dt() == pytest.approx(1.226, abs=0.02)
    assert coarse.step.stable_dt() <= mca
    assert coarse.solver.n_cells < 0.6 * fine.solver.n_cells
    assert len(coarse.weights.tied) == len(fine.weights.tied)


def test_a_continuum_mesh_error_names_the_auto_body(monkeypatch):
    """The continuum's own input errors (fem.errors.InputError, e.g. a sliver cell in the
    generated mesh: the 120 nm deep scene with overlap_rows = 2 and elements of 1.5 d makes
    one, radius ratio 0.0193) come out as a SceneError naming the file and the body, with
    the scene keys that change the mesh."""
    import hybrid.coupling.build as hb
    from fem.errors import InputError as FemInputError
    from hybrid.scenes.build import build

    def sliver(*args, **kwargs):
        raise FemInputError("shape box-with-cavity: 1 of 3896 cells are degenerate or slivers")
    monkeypatch.setattr(hb, "build_hybrid", sliver)
    with pytest.raises(SceneError) as err:
        build(_scene(_text()))
    assert err.value.key == "bodies.substrate" and err.value.source == "mini.toml"
    assert "degenerate or slivers" in err.value.reason and "overlap_mesh_size" in err.value.reason


def test_the_fixed_bottom_of_an_auto_body_holds_the_continuum_not_automata():
    """A fixed bottom of an auto body is the continuum's face: its nodes are held and no
    automaton is. (It once also fixed the lowest row of the overlap's automata: the ties
    then fought the prescription and the continuum beneath was clamped at the overlap.)"""
    from hybrid.scenes.build import build

    built = build(_scene(_text()))
    system, solver = built.system, built.model.solver
    assert set(built.faces) == {"drive"}                      # the cone's top only
    held = system.bc_mask.shape[0] == system.n and system.bc_mask[:, :3].any(axis=1)
    assert not np.any(held & (system.body_of == built.body_index["substrate"]))
    bottom = np.flatnonzero(np.isclose(solver.X[:, 2], 0.0, atol=1e-15))
    zero = set(solver.boundary.zero_dofs.tolist())
    assert len(bottom) > 0 and all(3 * n + c in zero for n in bottom for c in range(3))


def test_a_prescription_on_tied_automata_after_the_build_is_refused():
    """The ties are factorised with the masses at build: holding a tied automaton later
    would leave the solve on stale masses; the next advance refuses it, naming the row."""
    from hybrid.scenes.build import build
    from mca.errors import InputError

    built = build(_scene(_text()))
    tied = built.model.weights.tied
    built.system.prescribe_velocity(tied[:1], (0.0, 0.0, 0.0), components=(2,))
    with pytest.raises(InputError, match="tied automaton #0 of the overlap was prescribed"):
        built.model.advance(1)


def test_a_contact_limit_below_the_coupled_step_is_followed_by_both_sides():
    """A body fast enough that the automata's kinematic contact limit falls below the
    coupled step (the cone driven down at 3000 m/s: skin/2 within a few steps): the automata
    lower their step inside the call and the continuum takes the same step, so the two sides
    stay at one time and the ties hold. Measured: the step lowered once, 1.15e-13 ->
    1.0e-14 s; the three clocks equal bit for bit; the ties' residual 1.3e-16 of the
    speeds (round-off). Before, the coupled step refused the change."""
    from hybrid.scenes.build import build

    built = build(_scene(_text()))
    model, system = built.model, built.system
    dt0 = model.step.dt
    tip = np.flatnonzero(system.body_of == built.body_index["tip"])
    system.set_half_step_velocities(tip, np.tile([0.0, 0.0, -3000.0], (len(tip), 1)))
    model.advance(5)
    step = model.step
    print(f"dt {dt0:.3g} -> {step.dt:.3g} s; log {step.dt_log}; residual {step.max_residual:.2e}")
    assert step.dt_log and step.dt < 0.5 * dt0             # the kinematic step governs
    assert system.dt == step.dt
    assert system.t == step.t == model.solver.t            # one time on both sides
    assert model.solver._dt_last == step.dt
    assert step.max_residual < 1e-15                       # the ties still hold
