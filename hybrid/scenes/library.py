"""Finding, reading and overriding scenes: shipped scenes by name (package data
``hybrid/scenes/*.toml``), user scenes by path, ``--set section.key=value`` overrides."""
from __future__ import annotations

import copy
import difflib
import tomllib
from importlib import resources
from pathlib import Path

from hybrid.scenes.reader import SceneError
from hybrid.scenes.schema import Scene, parse_scene

DEFAULT = "tribo-reduced"      # the embedded default of `hybrid run`


def shipped() -> dict:
    """name -> description of every scene shipped with the package."""
    out = {}
    for entry in sorted(resources.files("hybrid.scenes").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text())
            out[entry.name[:-5]] = data.get("scene", {}).get("description", "")
    return out


def read_text(scene: str) -> tuple[str, str]:
    """(text, source label) of a scene given as a file path or a shipped name."""
    path = Path(scene)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise SceneError(str(path), "", "no such scene file")
        return path.read_text(), str(path)
    entry = resources.files("hybrid.scenes").joinpath(f"{scene}.toml")
    if not entry.is_file():
        names = list(shipped())
        close = difflib.get_close_matches(scene, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else f"; shipped scenes: {', '.join(names)}"
        raise SceneError(scene, "", f"neither a scene file nor a shipped scene{hint}")
    return entry.read_text(), f"{scene} (shipped)"


def load(scene: str | None = None, overrides=()) -> Scene:
    """Read, override and validate a scene (``None``: the embedded default)."""
    text, source = read_text(scene or DEFAULT)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneError(source, "", f"not valid TOML: {err}") from None
    data = apply_overrides(data, overrides, source)
    return parse_scene(data, source)


def apply_overrides(data: dict, overrides, source: str) -> dict:
    """A copy of ``data`` with each ``path=value`` of ``overrides`` set. The path is dotted;
    an array of tables is indexed by an entry's ``name`` (``bodies.tip.d=2e-9``) or by its
    position (``bodies.0.d``). The value is read as a TOML value (a bare word is a string)."""
    data = copy.deepcopy(data)
    for text in overrides:
        if "=" not in text:
            raise SceneError(source, "--set", f"expected section.key=value, got {text!r}")
        path, value = (s.strip() for s in text.split("=", 1))
        try:
            value = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            value = value
        keys = path.split(".")
        node = data
        for i, key in enumerate(keys[:-1]):
            node = _child(node, key, ".".join(keys[:i + 1]), source)
        last = keys[-1]
        if isinstance(node, list):
            raise SceneError(source, f"--set {path}", "the path ends at an array of tables; name an entry and a key")
        node[last] = value  # a new key is validated like the file (unknown keys refused)
    return data


def _child(node, key: str, where: str, source: str):
    if isinstance(node, list):
        for entry in node:
            if isinstance(entry, dict) and entry.get("name") == key:
                return entry
        if key.isdigit() and int(key) < len(node):
            return node[int(key)]
        names = [e.get("name", str(i)) for i, e in enumerate(node) if isinstance(e, dict)]
        raise SceneError(source, f"--set {where}", f"no entry named {key!r} (have: {', '.join(names)})")
    if not isinstance(node, dict):
        raise SceneError(source, f"--set {where}", "not a table")
    if key not in node:
        close = difflib.get_close_matches(key, list(node), n=1)
        if close:
            raise SceneError(source, f"--set {where}", f"no such table; did you mean {close[0]!r}?")
        node[key] = {}      # a table the scene left to its defaults (validated like the file)
    return node[key]
