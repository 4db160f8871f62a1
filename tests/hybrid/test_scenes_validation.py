"""Scene files are validated before anything is built: every error class of design/scenes.md
is one message naming the file, the key and the reason, and exit 2 (issue: scenes).

The base scene is a small coated block under a cone; each row of the table changes one
value and names the key and the words the message must carry."""
from __future__ import annotations

import tomllib

import pytest
from hypothesis import given, settings, strategies as st

from hybrid.cli import main
from hybrid.scenes import library
from hybrid.scenes.reader import SceneError
from hybrid.scenes.schema import parse_scene

BASE = """
[scene]
name = "mini"
duration = 1e-10
[materials.steel]
vp = 5950.0
vs = 3190.0
rho = 7800.0
friction = 0.3
[materials.zro2]
K = 70e9
G = 30e9
rho = 5600.0
[[bodies]]
name = "substrate"
shape = { type = "box", lo = [0.0, 0.0, 0.0], hi = [30e-9, 15e-9, 9e-9] }
material = "steel"
d = 3e-9
group = "sample"
[[bodies]]
name = "coating"
shape = { type = "box", lo = [0.0, 0.0, 9e-9], hi = [30e-9, 15e-9, 18e-9] }
material = "zro2"
d = 3e-9
group = "sample"
[[bodies.pores]]
shape = { type = "box", lo = [6e-9, 0.0, 12e-9], hi = [12e-9, 15e-9, 15e-9] }
period = [12e-9, 0.0, 0.0]
count = [2, 1, 1]
[[bodies]]
name = "tip"
shape = { type = "cone", base_center = [9e-9, 7.5e-9, 30e-9], axis = [0.0, 0.0, -1.0], base_radius = 6e-9, height = 9e-9 }
material = "zro2"
d = 3e-9
place = { on = "coating", gap = 0.9 }
[[boundaries]]
name = "base"
body = "substrate"
face = "bottom"
type = "fixed"
[[boundaries]]
name = "drive"
body = "tip"
face = "top"
type = "velocity"
velocity = [5.0, 0.0, 0.0]
[[records]]
name = "friction"
type = "reaction"
boundary = "drive"
[[analysis]]
record = "friction"
expected = [{ name = "lattice", speed = 5.0, length = 3e-9 }]
"""


def _data():
    return tomllib.loads(BASE)


def _set(data, path, value):
    node = data
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node[k]
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return data


_DELETE = object()

# (change path, new value, key named in the message, words of the reason)
CASES = [
    ("scene.durration", 1e-9, "scene.durration", "did you mean 'duration'"),                 # unknown key
    ("bodies.0.materal", "steel", "bodies[0].materal", "did you mean 'material'"),
    ("bodies.1.shape.hi", [30e-9, 15e-9], "bodies[1].shape.hi", "array of 3 numbers"),     # wrong type
    ("scene.duration", "long", "scene.duration", "expected a number"),
    ("bodies.0.d", -3e-9, "bodies[0].d", "must be in (0.0, 1.0]"),                          # unit range
    ("materials.zro2.K", 0.0, "materials.zro2.K", "must be in (0.0"),
    ("materials.steel.vs", 5900.0, "materials.steel.vs", "bulk modulus would be"),          # K < 0
    ("scene.dt_factor", 1.2, "scene.dt_factor", "must be in (0.0, 1.0]"),
    ("scene.duration", _DELETE, "scene.duration", "required value missing"),                # missing
    ("bodies.2.material", "zro3", "bodies[2].material", "did you mean 'zro2'"),
    ("bodies.1.pores.0.count", [4, 1, 1], "bodies[1].pores[0].shape", "outside its body"),  # pore outside
    ("bodies.1.pores.0.shape.hi", [12e-9, 15e-9, 13e-9], "bodies[1].pores[0].shape", "below the automaton size"),
    ("bodies.0.d", 4e-9, "bodies[0].d", "fewer than 3 automata across"),                    # feature < 3 d
    ("boundaries.1.face", "topp", "boundaries[1].face", "did you mean 'top'"),
    ("records.0.boundary", "driv", "records[0].boundary", "did you mean 'drive'"),
    ("bodies.2.place.on", "coat", "bodies[2].place.on", "did you mean 'coating'"),
    ("analysis.0.record", "frictio", "analysis[0].record", "did you mean 'friction'"),
    ("analysis.0.band", [5e7, 6e7], "analysis[0].band", "frequencies of the spectrum"),     # record too short
]


@pytest.mark.parametrize("path,value,key,words", CASES, ids=[c[0] + "=" + str(c[1])[:12] for c in CASES])
def test_each_error_class_names_file_key_and_reason(path, value, key, words, tmp_path, capsys):
    data = _set(_data(), path, value)
    with pytest.raises(SceneError) as err:
        parse_scene(data, "mini.toml")
    assert err.value.source == "mini.toml"
    assert err.value.key == key, str(err.value)
    assert words in err.value.reason, str(err.value)
    # the same through the CLI: one line on stderr, exit 2, no traceback
    scene = tmp_path / "mini.toml"
    scene.write_text(BASE)
    override = f"{_cli_path(path, data)}={_toml(value)}" if value is not _DELETE else None
    if override is None:
        scene.write_text(BASE.replace("duration = 1e-10\n", ""))
    argv = ["scene", "check", str(scene)] + (["--set", override] if override else [])
    assert main(argv) == 2
    errtext = capsys.readouterr().err
    assert str(scene) in errtext and key.split("[")[0].split(".")[0] in errtext
    assert "Traceback" not in errtext


def _cli_path(path, data):
    """The --set path: entries of arrays of tables by name where they have one."""
    out, node = [], _data()
    for k in path.split("."):
        if isinstance(node, list):
            entry = node[int(k)]
            out.append(entry.get("name", k))
            node = entry
        else:
            out.append(k)
            node = node.get(k, {}) if isinstance(node, dict) else {}
    return ".".join(out)


def _toml(value):
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list):
        return "[" + ", ".join(map(repr, value)) + "]"
    return repr(value)


def test_dt_above_the_stable_step_is_refused_before_running(tmp_path, capsys):
    """scene.dt above the lattice's stable step: refused at build (it needs the lattice)."""
    scene = tmp_path / "mini.toml"
    scene.write_text(BASE.replace("duration = 1e-10\n", "duration = 1e-10\ndt = 1e-12\n"))
    assert main(["scene", "check", str(scene)]) == 2
    err = capsys.readouterr().err
    assert "scene.dt" in err and "above the stable step" in err and str(scene) in err


def test_unknown_scene_name_suggests_the_closest_shipped_one(capsys):
    assert main(["scene", "check", "tribo-reducd"]) == 2
    assert "did you mean 'tribo-reduced'" in capsys.readouterr().err


def test_overrides_are_validated_and_recorded(tmp_path):
    scene = library.load("tribo-reduced", ["scene.duration=2e-9", "bodies.tip.d=2.5e-9"])
    assert scene.info.duration == 2e-9 and scene.body("tip").d == 2.5e-9
    assert scene.hash() != library.load("tribo-reduced").hash()
    with pytest.raises(SceneError, match="no entry named 'tpi'"):
        library.load("tribo-reduced", ["bodies.tpi.d=2e-9"])
    with pytest.raises(SceneError, match="scene.durration: unknown key; did you mean 'duration'"):
        library.load("tribo-reduced", ["scene.durration=2e-9"])


def test_every_shipped_scene_validates():
    names = library.shipped()
    assert "tribo-reduced" in names
    for name in names:
        library.load(name)


_NUMERIC_KEYS = ["scene.duration", "bodies.0.d", "materials.zro2.K", "boundaries.1.velocity",
                 "bodies.2.shape.height", "bodies.1.pores.0.period", "scene.preload_steps"]


@settings(max_examples=60, deadline=None)
@given(key=st.sampled_from(_NUMERIC_KEYS),
       value=st.one_of(st.text(max_size=5), st.booleans(), st.none().map(lambda _: {}),
                       st.lists(st.text(max_size=2), max_size=4), st.floats(allow_nan=True),
                       st.integers(min_value=-10**20, max_value=-1)))
def test_malformed_values_give_a_scene_error_never_a_crash(key, value):
    """Any malformed value of a numeric key is a SceneError naming that key, or (for the
    few values that happen to be valid) a scene that validates."""
    data = _set(_data(), key, value)
    try:
        parse_scene(data, "mini.toml")
    except SceneError as err:
        assert err.source == "mini.toml"
        head = key.split(".")[0]
        assert err.key.startswith(head), (key, str(err))


def test_interpenetrating_bodies_are_refused(tmp_path, capsys):
    """A tip sunk into the coating without `place`: the two bodies overlap."""
    scene = tmp_path / "mini.toml"
    scene.write_text(BASE.replace('place = { on = "coating", gap = 0.9 }\n', "")
                     .replace("base_center = [9e-9, 7.5e-9, 30e-9]", "base_center = [9e-9, 7.5e-9, 22e-9]"))
    assert main(["scene", "check", str(scene)]) == 2
    err = capsys.readouterr().err
    assert "bodies.tip.shape" in err and "'coating' and 'tip' overlap" in err


def test_scene_show_fills_defaults_and_list_names_the_shipped(tmp_path, capsys):
    """`hybrid scene show --json`: the validated scene with defaults filled in (the mini
    scene gives no dt_factor, packing, rotation: 0.5, sc, explicit); `scene list --json`."""
    import json
    scene = tmp_path / "mini.toml"
    scene.write_text(BASE)
    assert main(["scene", "show", str(scene), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["info"]["dt_factor"] == 0.5 and shown["effects"]["rotation"] == "explicit"
    assert [b["packing"] for b in shown["bodies"]] == ["sc", "sc", "sc"]
    assert shown["bodies"][1]["pores"][0]["count"] == [2, 1, 1]
    assert shown["scene_hash"] == parse_scene(_data(), str(scene)).hash()
    assert main(["scene", "list", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert {"tribo-reduced", "tribo-pores-30", "tribo-pores-60", "tribo-nopores", "impact", "sliding"} <= set(listed)
