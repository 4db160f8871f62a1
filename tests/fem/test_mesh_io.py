"""gmsh -> dolfinx: face names reach the right facets (areas by ds), volume groups the right
cells, user .msh files are read (gmshio.read_from_msh is broken in 0.5.2), and degenerate
or sliver cells are refused with their count and worst quality."""
import math

import numpy as np
import pytest
from mpi4py import MPI

pytest.importorskip("dolfinx")
pytest.importorskip("gmsh")

from fem.errors import InputError  # noqa: E402
from fem.mesh_io import build_mesh, read_msh  # noqa: E402
from fem.quality import check_mesh_quality, tet_quality  # noqa: E402


def _area(tm, name):
    import ufl
    from dolfinx import fem

    ds = ufl.Measure("ds", domain=tm.mesh, subdomain_data=tm.facet_tags)
    return tm.mesh.comm.allreduce(fem.assemble_scalar(fem.form(1.0 * ds(tm.facet_tag(name)))))


def _interior_area(tm, name):
    import ufl
    from dolfinx import fem

    dS = ufl.Measure("dS", domain=tm.mesh, subdomain_data=tm.facet_tags)
    return tm.mesh.comm.allreduce(fem.assemble_scalar(fem.form(1.0 * dS(tm.facet_tag(name)))))


def _volume(tm, name):
    import ufl
    from dolfinx import fem

    dx = ufl.Measure("dx", domain=tm.mesh, subdomain_data=tm.cell_tags)
    return tm.mesh.comm.allreduce(fem.assemble_scalar(fem.form(1.0 * dx(tm.names[tm.resolve(name, 3)]))))


def _facet_centres(tm, name):
    from dolfinx import mesh

    facets = tm.facets(name)
    return mesh.compute_midpoints(tm.mesh, 2, facets)


def test_box_face_names_map_to_their_facets():
    L = (1.0, 0.1, 0.1)
    tm = build_mesh("box", MPI.COMM_SELF, size=L, h=0.05)
    for i, ax in enumerate("xyz"):
        for end, coord in (("min", 0.0), ("max", L[i])):
            name = f"{ax}-{end}"
            # planar faces: the P1 facet areas sum exactly (round-off) to the face area
            assert _area(tm, name) == pytest.approx(np.prod(L) / L[i], rel=1e-12)
            np.testing.assert_allclose(_facet_centres(tm, name)[:, i], coord, atol=1e-12)
    assert tm.facet_tag("top") == tm.facet_tag("z-max") and tm.facet_tag("bottom") == tm.facet_tag("z-min")
    assert _volume(tm, "solid") == pytest.approx(0.01, rel=1e-12)


def test_cavity_and_overlap_groups_reach_dolfinx():
    cav = ((0.1, 0.04, 0.08), (0.15, 0.085, 0.1))
    tm = build_mesh("box-with-cavity", MPI.COMM_SELF, size=(0.25, 0.125, 0.1), h=0.025, cavity=cav,
                    shell=0.01)
    shell_box = 0.07 * 0.065 * 0.03
    assert _volume(tm, "overlap") == pytest.approx(shell_box - 0.05 * 0.045 * 0.02, rel=1e-12)
    assert _volume(tm, "continuum") == pytest.approx(0.25 * 0.125 * 0.1 - shell_box, rel=1e-12)
    assert _area(tm, "cavity-wall") == pytest.approx(0.05 * 0.045 + 2 * 0.095 * 0.02, rel=1e-12)
    assert _area(tm, "top") == pytest.approx(0.25 * 0.125 - 0.05 * 0.045, rel=1e-12)
    # the shell/continuum interface is interior: dS, not ds
    assert _interior_area(tm, "overlap-boundary") == pytest.approx(0.07 * 0.065 + 2 * 0.135 * 0.03, rel=1e-12)
    assert _area(tm, "overlap-boundary") == 0.0


def test_cylinder_faces_and_curved_area_convergence():
    tm = build_mesh("cylinder", MPI.COMM_SELF, radius=0.05, height=0.2, h=0.01)
    # inscribed polygon of chord h: relative area deficit ~ (h/R)^2 / 6 = 0.7 % for h/R = 0.2
    assert _area(tm, "bottom") == pytest.approx(math.pi * 0.05**2, rel=1e-2)
    assert _area(tm, "z-max") == pytest.approx(math.pi * 0.05**2, rel=1e-2)
    assert _area(tm, "side") == pytest.approx(2 * math.pi * 0.05 * 0.2, rel=1e-2)
    assert np.allclose(_facet_centres(tm, "top")[:, 2], 0.2)


def test_unknown_face_name_is_refused_with_a_suggestion():
    tm = build_mesh("box", MPI.COMM_SELF, size=(1, 0.1, 0.1), h=0.05)
    with pytest.raises(InputError, match=r"unknown face name 'x-mn'.*did you mean 'x-min'"):
        tm.facets("x-mn")


def test_user_msh_roundtrip(tmp_path):
    path = str(tmp_path / "bar.msh")
    built = build_mesh("box", MPI.COMM_SELF, size=(0.5, 0.1, 0.1), h=0.05, msh_path=path)
    back = read_msh(path, MPI.COMM_SELF)
    assert back.mesh.topology.index_map(3).size_global == built.mesh.topology.index_map(3).size_global
    assert back.names == built.names
    assert _area(back, "x-max") == pytest.approx(0.01, rel=1e-12)
    assert back.facet_tag("top") == back.facet_tag("z-max")     # builder aliases survive the file


def test_missing_or_empty_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_msh(str(tmp_path / "nope.msh"), MPI.COMM_SELF)
    bad = tmp_path / "garbage.msh"
    bad.write_text("this is not a mesh\n")
    with pytest.raises(InputError):
        read_msh(str(bad), MPI.COMM_SELF)


def _sliver_msh(path, eps):
    """Two tetrahedra: a right-angle corner tet and a sliver (square with a diagonal lifted by eps)."""
    nodes = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1),
             (2, 0, 0), (3, 1, 0), (3, 0, eps), (2, 1, eps)]
    lines = ["$MeshFormat", "2.2 0 8", "$EndMeshFormat", "$PhysicalNames", "1", '3 1 "solid"',
             "$EndPhysicalNames", "$Nodes", str(len(nodes))]
    lines += [f"{i + 1} {x} {y} {z}" for i, (x, y, z) in enumerate(nodes)]
    lines += ["$EndNodes", "$Elements", "2", "1 4 2 1 1 1 2 3 4", "2 4 2 1 2 5 6 7 8", "$EndElements"]
    path.write_text("\n".join(lines) + "\n")


def test_tet_quality_of_regular_and_sliver_tets():
    regular = np.array([[[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]], float)
    q = tet_quality(regular)
    assert q["radius_ratio"][0] == pytest.approx(1.0, rel=1e-12)
    # altitude of the regular tet of edge a: a sqrt(2/3)
    assert q["min_altitude"][0] == pytest.approx(2 * math.sqrt(2) * math.sqrt(2 / 3), rel=1e-12)
    sliver = np.array([[[0, 0, 0], [1, 1, 0], [1, 0, 1e-3], [0, 1, 1e-3]]], float)
    assert tet_quality(sliver)["radius_ratio"][0] < 1e-2
    flat = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]], float)
    assert tet_quality(flat)["radius_ratio"][0] == 0.0


def test_sliver_in_a_user_mesh_is_reported(tmp_path):
    path = tmp_path / "sliver.msh"
    _sliver_msh(path, 1e-3)
    with pytest.raises(InputError, match=r"1 of 2 cells are degenerate or slivers.*worst [0-9.e-]+"):
        read_msh(str(path), MPI.COMM_SELF)
    tm = read_msh(str(path), MPI.COMM_SELF, check_quality=False)
    assert tm.quality.bad_cells == 1 and tm.quality.min_radius_ratio < 1e-2
    _sliver_msh(path, 0.7)   # a fat enough second tet passes
    assert read_msh(str(path), MPI.COMM_SELF).quality.bad_cells == 0


def test_gmsh_meshes_are_well_above_the_sliver_threshold():
    tm = build_mesh("box", MPI.COMM_SELF, size=(1, 0.1, 0.1), h=0.02)
    rep = check_mesh_quality(tm.mesh)
    assert rep.min_radius_ratio > 0.1 and rep.bad_cells == 0


@pytest.mark.mpi
def test_two_ranks_see_the_same_groups():
    """Rank 0 meshes with gmsh, both ranks hold part of the mesh, measures are global."""
    import os
    import subprocess
    import sys

    from mpirun_util import mpirun_json

    script = os.path.join(os.path.dirname(__file__), "mpi_mesh_check.py")
    run = subprocess.run(["mpirun", "--allow-run-as-root", "-n", "2", sys.executable, script],
                         capture_output=True, text=True, timeout=300,
                         env=dict(os.environ, OMPI_MCA_rmaps_base_oversubscribe="1"))
    assert run.returncode == 0, run.stderr[-2000:]
    out = mpirun_json(run.stdout)
    assert min(out["local_cells"]) > 0 and sum(out["local_cells"]) == out["quality_cells"]
    assert out["x-min"] == pytest.approx(0.125 * 0.1, rel=1e-12)
    assert out["top"] == pytest.approx(0.25 * 0.125 - 0.05 * 0.045, rel=1e-12)
    assert out["cavity-wall"] == pytest.approx(0.05 * 0.045 + 2 * 0.095 * 0.02, rel=1e-12)
    shell_box = 0.07 * 0.065 * 0.03
    assert out["overlap"] == pytest.approx(shell_box - 0.05 * 0.045 * 0.02, rel=1e-12)
    assert out["mass"] == pytest.approx(7800 * (0.25 * 0.125 * 0.1 - 0.05 * 0.045 * 0.02), rel=1e-12)


def test_a_nanometre_box_with_cavity_is_built_in_scaled_units():
    """A 22 nm block with its cavity open on five faces (the sliding rig's zone) fails in
    OpenCASCADE in metres (fixed 1e-7 confusion tolerance); built in scaled units, its
    volume groups have the analytic volumes in m³ (overlap: the slab under the cavity)."""
    import numpy as np

    from fem.mesh_io import build_mesh, length_scale

    d = 1e-9
    L = (21.9 * d, 11.2 * d, 12 * d)
    shape = dict(size=L, h=2 * d, cavity=((0.0, 0.0, 9 * d), L), shell=4 * d, h_fine=d,
                 grading=8 * d)
    assert length_scale(shape) == pytest.approx(1e-8) and length_scale({"size": (1, 1, 1)}) == 1.0
    m = build_mesh("box-with-cavity", **shape)
    x = m.mesh.geometry.x
    cells = m.mesh.geometry.dofmap.array.reshape(-1, 4)

    def volume(group):
        P = x[cells[m.cells(group)]]
        return float(np.sum(np.abs(np.linalg.det(P[:, 1:] - P[:, :1])) / 6.0))

    assert volume("overlap") == pytest.approx(21.9 * 11.2 * 4 * d ** 3, rel=1e-9)
    assert volume("continuum") == pytest.approx(21.9 * 11.2 * 5 * d ** 3, rel=1e-9)
    assert x.max(axis=0) == pytest.approx([L[0], L[1], 9 * d], rel=1e-12)


def test_the_msh_file_of_a_scaled_build_is_in_metres(tmp_path):
    from fem.mesh_io import build_mesh, read_msh

    path = str(tmp_path / "nano.msh")
    m = build_mesh("box", size=(5e-9, 4e-9, 3e-9), h=1e-9, msh_path=path)
    r = read_msh(path)
    assert r.mesh.geometry.x.max(axis=0) == pytest.approx([5e-9, 4e-9, 3e-9], rel=1e-12)
    assert r.mesh.topology.index_map(3).size_local == m.mesh.topology.index_map(3).size_local


def test_layers_cut_the_mesh_at_material_interfaces():
    """``layers``: no cell crosses the planes (every cell's vertices on one side, to
    round-off), the volume groups keep their analytic volumes, and the cut planes are
    triangulated (vertices on them); a height outside the box is refused."""
    import numpy as np

    from fem.errors import InputError
    from fem.mesh_io import build_mesh

    d = 1e-9
    L = (30 * d, 15 * d, 30 * d)
    shape = dict(size=L, h=6 * d, cavity=((0.0, 0.0, 21 * d), L), shell=6 * d, h_fine=3 * d)
    m = build_mesh("box-with-cavity", layers=(12 * d, 5 * d), **shape)
    x = m.mesh.geometry.x
    cells = m.mesh.geometry.dofmap.array.reshape(-1, 4)
    z = x[cells][:, :, 2]
    for plane in (12 * d, 5 * d):
        below, above = np.all(z <= plane + 1e-6 * d, axis=1), np.all(z >= plane - 1e-6 * d, axis=1)
        assert np.all(below | above), plane
        assert np.any(np.abs(x[:, 2] - plane) < 1e-6 * d)

    def volume(group):
        P = x[cells[m.cells(group)]]
        return float(np.sum(np.abs(np.linalg.det(P[:, 1:] - P[:, :1])) / 6.0))

    assert volume("overlap") == pytest.approx(30 * 15 * 6 * d ** 3, rel=1e-9)
    assert volume("continuum") == pytest.approx(30 * 15 * 15 * d ** 3, rel=1e-9)
    with pytest.raises(InputError, match="layers"):
        build_mesh("box-with-cavity", layers=(30 * d,), **shape)
