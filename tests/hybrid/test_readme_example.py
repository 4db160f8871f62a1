"""The README's Python example runs (on a smaller block and fewer steps)."""
import re
from pathlib import Path


def test_readme_python_example_runs():
    src = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", src, re.S).group(1)
    code = code.replace("(20e-3, 20e-3, 20e-3)", "(6e-3, 6e-3, 6e-3)").replace("s.advance(1000)", "s.advance(10)")
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    s = scope["s"]
    assert s.step_count == 10 and abs(s.reaction(scope["top"])[0]) > 0  # the drive is resisted


def test_readme_coupled_example_runs():
    """The coupled-model example: energy of both sides conserved over its (shortened) run."""
    src = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    code = re.findall(r"```python\n(.*?)```", src, re.S)[1]
    code = code.replace("model.advance(200)", "model.advance(1)\ne0 = model.energies()\nmodel.advance(20)")
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    e0, e = scope["e0"], scope["model"].energies()
    assert e0["total"] > 0 and abs(e["total"] / e0["total"] - 1) < 2e-8   # measured 6.6e-9
