"""Split step for a coupling loop: kick -> [velocity correction] -> drift, subset getters,
impulses, per-step forces and the integer-level velocity.

* kick + drift without correction is bit-identical to advance (loads, dashpots, imposed
  velocities, damping, weight all on);
* an impulse J on a free body changes its momentum by exactly J (internal forces sum to
  zero), and its work is booked: the energy balance stays at round-off;
* per-step forces through ``step_forces()`` equal the same forces held with
  ``set_nodal_forces`` (bit-identical);
* a uniform body force m a gives v(t) = a (t + dt_0/2) at the half levels; the synchronised
  velocity is a (t_n + dt_0/2) at the integer level, also when dt changes (the plain mean
  of the two half steps is not).
"""
import numpy as np
import pytest
from mpi4py import MPI

from fem import bcs
from fem.errors import InputError
from fem.explicit import STEEL, ExplicitSolver

L = 0.1


@pytest.fixture(scope="module")
def box():
    from dolfinx import mesh

    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array([L, 0.06, 0.05])], [4, 3, 3])
    ft, ids = bcs.box_facet_tags(msh)
    return msh, ft, ids


def _loaded(box, weight=None):
    msh, ft, ids = box
    conds = [bcs.Fixed("z-min"), bcs.Absorbing("x-max"),
             bcs.Velocity("z-max", 0.5, component=0, pulse=bcs.HalfSine(1.0, 20e-6)),
             bcs.Pressure("x-min", 1e6, bcs.HalfSine(1.0, 10e-6))]
    return ExplicitSolver(msh, STEEL, conds, ft, ids, kinematics="hypoelastic",
                          rayleigh=(2e3, 2e-8), weight=weight)


def test_split_step_is_bit_identical_to_advance(box):
    a, b = _loaded(box, weight=lambda x: 0.3 + 0.5 * x[0] / L), _loaded(box, weight=lambda x: 0.3 + 0.5 * x[0] / L)
    dt = 0.8 * a.stable_dt()
    a.advance(dt, 60)
    for _ in range(60):
        b.kick(dt)
        b.drift(dt)
    assert np.array_equal(a.u.x.array, b.u.x.array)
    assert np.array_equal(a.v.x.array, b.v.x.array)
    assert np.array_equal(a.sigma, b.sigma)
    assert a.energies() == b.energies()
    assert np.abs(a.u.x.array).max() > 0


def test_split_step_misuse_is_refused(box):
    s = ExplicitSolver(box[0], STEEL)
    dt = 0.5 * s.stable_dt()
    with pytest.raises(InputError, match="drift: no open split step"):
        s.drift()
    with pytest.raises(InputError, match="only between kick"):
        s.apply_impulses(np.array([0]), np.zeros((1, 3)))
    s.kick(dt)
    with pytest.raises(InputError, match="kick: the previous split step"):
        s.kick(dt)
    with pytest.raises(InputError, match="advance: a split step is open"):
        s.advance(dt)
    with pytest.raises(InputError, match="differs"):
        s.drift(0.5 * dt)
    s.drift(dt)


def test_impulse_changes_momentum_by_itself_and_is_booked(box):
    s = ExplicitSolver(box[0], STEEL, kinematics="hypoelastic",
                       weight=lambda x: 0.2 + 0.6 * x[0] / L)
    dt = 0.8 * s.stable_dt()
    nodes = np.array([3, 17, 3], dtype=np.int32)            # a repeated node adds up
    J = np.array([[1e-3, 0.0, -2e-3], [0.0, 5e-4, 0.0], [1e-3, 0.0, 0.0]])
    out = np.empty((3, 3))
    s.kick(dt)
    s.get_velocities(nodes, out)
    before = out.copy()
    s.apply_impulses(nodes, J)
    s.get_velocities(nodes, out)
    m = np.empty(3)
    s.get_masses(nodes, m)
    assert np.allclose(out[1] - before[1], J[1] / m[1], rtol=1e-14, atol=0)
    assert np.allclose(out[0] - before[0], (J[0] + J[2]) / m[0], rtol=1e-14, atol=0)
    s.drift()
    s.advance(dt, 50)
    momentum = (s.m * s.v.x.array).reshape(-1, 3).sum(axis=0)
    assert np.abs(momentum - J.sum(axis=0)).max() < 2e-15 * np.abs(J).sum()   # 3.9e-16
    e = s.energies()
    assert e["external_work"] > 0.0
    assert abs(e["balance"]) < 1e-14 * e["external_work"]                    # 6.4e-16
    # physical: what is left is what the impulse put in (no loads, no damping); off by
    # the hypoelastic stored energy's O(strain) (measured 5.9e-7)
    assert e["kinetic"] + e["stored_elastic"] == pytest.approx(e["external_work"], rel=2e-6)


def test_correct_and_set_velocities_on_a_subset(box):
    s = ExplicitSolver(box[0], STEEL, kinematics="hypoelastic")
    dt = 0.8 * s.stable_dt()
    s.v.x.array[:] = np.random.default_rng(0).standard_normal(s.v.x.array.shape) * 1e-2
    nodes = np.array([0, 5, 9], dtype=np.int32)
    out = np.empty((3, 3))
    s.kick(dt)
    s.get_velocities(nodes, out)
    trial = out.copy()
    dv = np.arange(9.0).reshape(3, 3) * 1e-3
    s.correct_velocities(nodes, dv)
    s.get_velocities(nodes, out)
    assert np.array_equal(out, trial + dv)
    target = np.full((3, 3), 0.25)
    s.set_velocities(nodes, target)
    s.get_velocities(nodes, out)
    assert np.array_equal(out, target)
    s.drift()
    s.advance(dt, 10)
    assert abs(s.energies()["balance"]) < 1e-12 * s.energies()["external_work"]


def test_inverse_masses_vanish_on_prescribed_dofs(box):
    msh, ft, ids = box
    s = ExplicitSolver(msh, STEEL, [bcs.Fixed("z-min")], ft, ids)
    fixed = s.nodes_on("z-min")[:4]
    free = np.setdiff1d(np.arange(len(s.X)), s.nodes_on("z-min"))[:4].astype(np.int32)
    out = np.empty((4, 3))
    assert not s.get_inverse_masses(fixed, out).any()
    m = np.empty(4)
    s.get_masses(free, m)
    assert np.allclose(s.get_inverse_masses(free, out), 1.0 / m[:, None], rtol=1e-15)


def test_step_forces_equal_held_forces(box):
    msh, ft, ids = box
    a = ExplicitSolver(msh, STEEL, kinematics="hypoelastic")
    b = ExplicitSolver(msh, STEEL, kinematics="hypoelastic")
    dt = 0.8 * a.stable_dt()
    nodes = np.array([2, 11], dtype=np.int32)
    buf = b.step_forces()
    for k in range(20):
        f = np.array([[1e3 * k, 0.0, 5.0], [0.0, -2e2, 1e2 * np.sin(k)]])
        a.set_nodal_forces(nodes, f)
        a.advance(dt, 1)
        buf[nodes] += f
        b.kick(dt)
        b.drift()
        assert not buf.any()                       # consumed by the step
    assert np.array_equal(a.u.x.array, b.u.x.array)
    assert a.energies() == b.energies()


def test_synchronised_velocity_of_a_uniform_acceleration(box):
    """Nodal force m_I a on every node: rigid uniform acceleration (f_int = 0). The half-step
    velocities are a (t + dt_0/2) exactly; the synchronised one a (t_n + dt_0/2), with dt
    changing between steps."""
    s = ExplicitSolver(box[0], STEEL, kinematics="linear")
    a = np.array([3.0, -1.0, 2.0])                         # m/s^2
    nodes = np.arange(len(s.X), dtype=np.int32)
    out = np.empty((len(nodes), 3))
    buf = s.step_forces()
    dc = s.stable_dt()
    dts = [0.5 * dc, 0.5 * dc, 0.8 * dc, 0.3 * dc, 0.6 * dc]
    errs, mean_errs = [], []
    for dt in dts:
        buf[:] = s.m.reshape(-1, 3) * a
        s.kick(dt)
        t_n = s.get_synchronised_velocities(nodes, out)
        exact = a * (t_n + 0.5 * dts[0])
        errs.append(np.abs(out - exact).max() / np.abs(exact).max())
        mean = 0.5 * (s._v_old + s.v.x.array).reshape(-1, 3)
        mean_errs.append(np.abs(mean - exact).max() / np.abs(exact).max())
        s.drift()
        s.get_velocities(nodes, out)
        half = a * (s.t - 0.5 * dt + 0.5 * dts[0])
        assert np.abs(out - half).max() < 1e-12 * np.abs(half).max()
    assert max(errs) < 2e-15                       # measured 4.7e-16
    assert max(mean_errs) > 1e-2                   # plain mean off when dt changes: 0.061


def test_mass_damping_switched_at_run_time_decays_a_rigid_translation_as_exp():
    """``set_mass_damping``: a free body translating rigidly feels only C = alpha M, so
    v(t) = v0 exp(-alpha t) (m v' = -alpha m v); off again, v stays constant."""
    from dolfinx import mesh
    from mpi4py import MPI

    from fem import bcs
    from fem.errors import InputError
    from fem.explicit import STEEL, ExplicitSolver

    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array([0.2, 0.1, 0.1])], [4, 2, 2])
    ft, ids = bcs.box_facet_tags(msh)
    s = ExplicitSolver(msh, STEEL, [], ft, ids)
    st = s.state()
    st["v"] = np.tile([1.0, 0.0, 0.0], len(s.X))
    st["v_old"] = st["v"].copy()
    s.set_state(st)
    dt = 0.5 * s.stable_dt()
    alpha = 0.05 / dt                       # alpha dt = 0.05
    s.set_mass_damping(alpha)
    n = 40
    for _ in range(n):
        s.advance(dt)
    v = s.state()["v"].reshape(-1, 3)
    expected = np.exp(-alpha * n * dt)      # 0.1353
    # measured -4.2e-4 relative (the trapezoid's (alpha dt)^3/12 per step, 40 steps)
    assert np.allclose(v[:, 0], expected, rtol=1.2e-3, atol=0)
    assert np.abs(v[:, 1:]).max() < 1e-12
    s.set_mass_damping(0.0)
    for _ in range(10):
        s.advance(dt)
    assert np.allclose(s.state()["v"].reshape(-1, 3)[:, 0], v[:, 0], rtol=1e-12)
    with pytest.raises(InputError, match="alpha"):
        s.set_mass_damping(-1.0)
