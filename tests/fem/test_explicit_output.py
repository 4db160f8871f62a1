"""XDMF time series of the explicit solver, and the ``hybrid bench fem`` command (smoke)."""
import json
import re

import numpy as np
import pytest
from mpi4py import MPI

from fem import bcs
from fem.explicit import STEEL, ExplicitSolver


def test_xdmf_series_every_n_steps(tmp_path):
    from dolfinx import mesh

    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array([0.2, 0.1, 0.1])], [4, 2, 2])
    ft, ids = bcs.box_facet_tags(msh)
    s = ExplicitSolver(msh, STEEL, [bcs.Fixed("x-min"), bcs.Velocity("x-max", (0.1, 0, 0))],
                       ft, ids, kinematics="hypoelastic")
    path = tmp_path / "run.xdmf"
    s.open_output(path, every=5)
    s.advance(0.5 * s.stable_dt(), 20)
    s.close_output()
    text = path.read_text()
    times = {name: [float(t) for t in re.findall(r'<Time Value="([^"]+)"', block)]
             for name, block in re.findall(
                 r'<Grid Name="(\w+)" GridType="Collection"(.*?)</Grid>\s*</Grid>\s*(?=<Grid|</Domain)',
                 text, flags=re.S)}
    dt = s._dt_last
    u_times = [5 * k * dt for k in range(5)]      # t = 0 and steps 5, 10, 15, 20
    assert times["displacement"] == pytest.approx(u_times, rel=1e-12, abs=0)
    assert times["stress"] == times["displacement"]
    assert times["displacement"][-1] == s.t
    # regression (issue 7, item 9): the half-step velocity was stamped with the integer
    # time t (old code: velocity times == displacement times, dt/2 = 1.37e-6 s late); it
    # belongs to t - dt/2
    assert times["velocity"] == pytest.approx([0.0] + [t - 0.5 * dt for t in u_times[1:]],
                                              rel=1e-12, abs=0)
    for name in ("displacement", "velocity", "stress"):
        assert f'Name="{name}"' in text
    assert (tmp_path / "run.h5").stat().st_size > 0


def test_bench_fem_command_prints_the_table(capsys):
    from hybrid.cli import main

    assert main(["bench", "fem", "--cells", "600", "--steps", "3", "--mesh", "structured",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(out["paths"]) == {"linear", "hypoelastic"}
    for part in ("step", "fused kernel", "gradient+stress", "internal force", "vector updates"):
        assert out["paths"]["hypoelastic"][part]["ns_per_cell"] > 0
    assert out["paths"]["linear"]["K u"]["ns_per_cell"] > 0
