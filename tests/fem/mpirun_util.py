"""Helpers for tests that start mpirun children."""
import json
import re


def mpirun_json(stdout):
    """The last JSON document (one line or indented) in an mpirun child's stdout. gmsh's logger
    can put terminal escapes (ESC[0m) into the stream, glued to a rank's output: they are
    stripped first."""
    text = re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", stdout)
    decoder, found, pos = json.JSONDecoder(), None, 0
    for m in re.finditer(r"(?m)^\s*[\[{]", text):
        if m.start() < pos:
            continue                     # inside the document already decoded
        start = m.end() - 1
        try:
            found, end = decoder.raw_decode(text, start)
        except json.JSONDecodeError:
            continue
        pos = end
    if found is None:
        raise AssertionError(f"no JSON document in the child's stdout: {stdout[-2000:]!r}")
    return found


def run_mpirun(args, timeout, n=2, cwd=None):
    """Run ``mpirun -n n python *args`` and return the CompletedProcess; fail the calling test
    (never hang) when it has not finished after ``timeout`` seconds: the whole process group
    (mpirun and the ranks it started) is then killed, and an AssertionError says so (a
    deadlock shows up as this timeout)."""
    import os
    import signal
    import subprocess
    import sys

    env = dict(os.environ, OMPI_MCA_rmaps_base_oversubscribe="1")
    cmd = ["mpirun", "--allow-run-as-root", "-n", str(n), sys.executable, *map(str, args)]
    proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGTERM)      # mpirun forwards it to its ranks
        try:
            proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
        raise AssertionError(f"mpirun {args} did not finish within {timeout} s (deadlock?)")
    if proc.returncode:
        raise AssertionError(f"mpirun {args} failed ({proc.returncode}): {err[-3000:]}")
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)
