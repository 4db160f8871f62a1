"""Boundary data of fem.bcs: lumped facet areas, outward normals, dashpots, constraints."""
import numpy as np
import pytest
from mpi4py import MPI

from fem import bcs
from fem.errors import InputError
from fem.explicit import STEEL, ExplicitSolver


@pytest.fixture(scope="module")
def box():
    from dolfinx import mesh

    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array([0.3, 0.2, 0.1])], [6, 4, 2])
    return (msh, *bcs.box_facet_tags(msh))


def test_face_areas_and_outward_normals(box):
    msh, ft, ids = box
    s = ExplicitSolver(msh, STEEL, [bcs.Fixed(f) for f in ids], ft, ids)
    sizes = np.array([0.3, 0.2, 0.1])
    for name, geo in s.boundary.faces.items():
        axis, side = "xyz".index(name[0]), (1.0 if name.endswith("max") else -1.0)
        area = np.prod(np.delete(sizes, axis))
        assert geo.area.sum() == pytest.approx(area, rel=1e-12)   # sum of A/3 over vertices
        expected = np.zeros(3)
        expected[axis] = side * area
        assert geo.normal_area.sum(axis=0) == pytest.approx(expected, abs=1e-14)


def test_dashpot_coefficients_are_lysmer_kuhlemeyer(box):
    """Sum over a face's nodes of C = rho A [vS I + (vP - vS) n n^T]."""
    msh, ft, ids = box
    s = ExplicitSolver(msh, STEEL, [bcs.Absorbing("x-max")], ft, ids)
    C = s.boundary.dashpot_c.sum(axis=0)
    rho, A = STEEL.rho, 0.2 * 0.1
    assert C == pytest.approx(np.diag([rho * STEEL.vP * A, rho * STEEL.vS * A,
                                       rho * STEEL.vS * A]), rel=1e-12, abs=1e-6)


def test_roller_picks_the_normal_component_and_velocity_pulse(box):
    msh, ft, ids = box
    pulse = bcs.sine_dome(2.0)
    s = ExplicitSolver(msh, STEEL, [bcs.Roller("y-min"),
                                    bcs.Velocity("x-max", 1.5, component=2, pulse=pulse)], ft, ids)
    zero = s.boundary.zero_dofs
    assert np.all(zero % 3 == 1) and len(zero) == len(s.boundary.faces["y-min"].nodes)
    dt = 0.5 * s.stable_dt()
    s.advance(dt)
    dofs = s.boundary.velocity[0][0]
    assert np.allclose(s.v.x.array[dofs], 1.5 * pulse(0.5 * dt))
    assert pulse(2.5e-6) == pytest.approx(2.0) and pulse(6e-6) == 0.0


def test_pressure_pushes_inward(box):
    msh, ft, ids = box
    s = ExplicitSolver(msh, STEEL, [bcs.Pressure("z-max", 1e6)], ft, ids)
    s.advance(0.5 * s.stable_dt())
    fz = s._f_ext.x.array.reshape(-1, 3)[:, 2].sum()
    assert fz == pytest.approx(-1e6 * 0.3 * 0.2, rel=1e-12)


def test_roller_on_a_non_axis_face_needs_a_component(box):
    msh, ft, ids = box
    with pytest.raises(InputError, match="unknown face"):
        ExplicitSolver(msh, STEEL, [bcs.Roller("nowhere")], ft, ids)
    with pytest.raises(InputError, match="component must be"):
        ExplicitSolver(msh, STEEL, [bcs.Roller("x-min", component=3)], ft, ids)


def test_velocity_given_as_a_field_over_the_face(box):
    """``Velocity(value=callable)``: the imposed velocity of each face node is the field at
    its position (here the affine shear drive v_x = 3 (y - 0.05) m/s, and a 3-vector field),
    times the pulse; a wrong shape is refused naming the face."""
    msh, ft, ids = box
    s = ExplicitSolver(msh, STEEL, [
        bcs.Velocity("x-max", lambda X: 3.0 * (X[:, 1] - 0.05), component=0),
        bcs.Velocity("x-min", lambda X: np.column_stack([X[:, 2], -X[:, 2], 0 * X[:, 2]]))],
        ft, ids)
    s.advance(0.5 * s.stable_dt())
    v = s.v.x.array.reshape(-1, 3)
    right = s.boundary.faces["x-max"].nodes
    left = s.boundary.faces["x-min"].nodes
    assert np.allclose(v[right, 0], 3.0 * (s.X[right, 1] - 0.05), rtol=0, atol=1e-14)
    assert np.ptp(v[right, 0]) == pytest.approx(0.6)          # y spans 0..0.2
    assert np.allclose(v[left], np.column_stack([s.X[left, 2], -s.X[left, 2], 0 * left]),
                       rtol=0, atol=1e-14)
    with pytest.raises(InputError, match="'x-max'.*shape"):
        ExplicitSolver(msh, STEEL, [bcs.Velocity("x-max", lambda X: X, component=0)], ft, ids)
