"""The coupling hooks under ``mpirun -n 2`` (tests/fem/mpi_hooks.py): on nodes shared by
both ranks impulses from every copy add up, velocity corrections count once (owner's),
per-step forces are summed into owners, ghosts stay copies of their owners, and the
weighted mass totals (nodal and quadrature-sampled weight) are exact."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent


@pytest.mark.mpi
def test_hooks_on_two_ranks(tmp_path):
    if shutil.which("mpirun") is None:
        pytest.skip("mpirun not available")
    out = tmp_path / "hooks.json"
    env = dict(os.environ, OMPI_MCA_rmaps_base_oversubscribe="1")
    subprocess.run(["mpirun", "--allow-run-as-root", "-n", "2", sys.executable,
                    str(HERE / "mpi_hooks.py"), str(out)], check=True, env=env,
                   cwd=HERE.parent.parent, timeout=240)
    r = json.loads(out.read_text())
    assert r["ranks"] == 2
    # measured: 2.6e-16 and 7.9e-16 relative; momentum errors 1.4e-16 .. 5.3e-16; balance 0
    assert r["mass"] == pytest.approx(r["mass_exact"], rel=2e-15)
    assert r["mass_quadrature"] == pytest.approx(r["mass_quadrature_exact"], rel=3e-15)
    assert r["ghost_mass_consistent"]
    assert r["plane_local_min"] > 0 and r["plane_ghosts"] > 0   # the plane is shared
    for key in ("impulse", "correction", "step_force"):
        assert r[f"{key}_momentum_error"] < 2e-15, key
    assert r["ghosts_after_impulse"] and r["ghosts_after_correction"] and r["ghosts_after_steps"]
    assert abs(r["balance"]) < 1e-14
