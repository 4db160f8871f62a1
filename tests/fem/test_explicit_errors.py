"""Refusals and failure reports of the explicit solver, and checkpoint/restore."""
import re

import numpy as np
import pytest
from mpi4py import MPI

from fem import bcs
from fem.errors import InputError, NumericalError
from fem.explicit import STEEL, ExplicitSolver


def _solver(**kw):
    from dolfinx import mesh

    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array([0.2, 0.1, 0.1])], [4, 2, 2])
    ft, ids = bcs.box_facet_tags(msh)
    conds = kw.pop("conditions", [bcs.Fixed("x-min"),
                                  bcs.Traction("x-max", (0, 1e7, 0), bcs.HalfSine(1, 2e-5))])
    return ExplicitSolver(msh, STEEL, conds, ft, ids, **kw)


def test_dt_above_the_stable_limit_is_refused_naming_the_limit():
    s = _solver()
    limit = s.stable_dt()
    with pytest.raises(InputError, match="exceeds the stable limit") as info:
        s.advance(1.01 * limit)
    quoted = float(re.search(r"limit ([0-9.e+-]+) s", str(info.value)).group(1))
    assert quoted == pytest.approx(limit, rel=1e-5)
    s.advance(limit)  # the limit itself is accepted


def test_the_limit_is_sharp():
    """Just above 2/omega_max central differences blow up (detected and reported); just below
    they do not. Shows the SLEPc limit is the real one, not a conservative guess."""
    s = _solver(kinematics="linear", conditions=[bcs.Fixed("x-min")])
    s.v.x.array[:] = np.random.default_rng(0).standard_normal(s.v.x.array.shape) * 1e-3
    s.v.x.array[s.boundary.zero_dofs] = 0.0
    limit = s.stable_dt()
    s.advance(0.99 * limit, 2000)
    s._lam_max /= 1.05 ** 2          # pretend a limit 5 % too large: the step is then unstable
    with pytest.raises(NumericalError, match="step .*(blow-up|non-finite|gradient)"):
        s.advance(1.04 * limit, 20000)


def test_nan_injection_is_reported_with_step_and_place():
    s = _solver(kinematics="hypoelastic")
    dt = 0.5 * s.stable_dt()
    s.advance(dt, 10)
    node = 7
    state = s.state()
    state["v"][3 * node + 1] = np.nan
    s.set_state(state)
    with pytest.raises(NumericalError) as info:
        s.advance(dt, 10)
    msg = str(info.value)
    assert "step 11" in msg and f"node {node}" in msg
    assert "x=" in msg and "likely cause" in msg


def test_non_finite_coupling_force_is_refused():
    s = _solver()
    with pytest.raises(NumericalError, match="non-finite coupling force"):
        s.set_nodal_forces([1, 2], [[0, 0, 0], [np.inf, 0, 0]])


def test_unknown_face_and_bad_input_are_input_errors():
    with pytest.raises(InputError, match="unknown face 'top'.*x-min"):
        _solver(conditions=[bcs.Fixed("top")])
    with pytest.raises(InputError, match="kinematics"):
        _solver(kinematics="plastic")
    with pytest.raises(InputError, match="initial_stress"):
        _solver(kinematics="linear", initial_stress=np.eye(3))
    with pytest.raises(InputError, match="dt"):
        _solver().advance(-1.0)


def test_linear_path_refuses_finite_rotation():
    """A forced small-strain path is monitored: a large motion asks for the hypoelastic one."""
    s = _solver(conditions=[bcs.Velocity("x-min", (0.0, 30.0, 0.0))], check_every=5,
                kinematics="linear")
    with pytest.raises(NumericalError, match="small-strain limit"):
        s.advance(0.9 * s.stable_dt(), 5000)


def test_auto_path_switches_to_hypoelastic_when_strains_grow():
    """Same motion under "auto": the run continues on the hypoelastic path from the first
    check, stress carried over; it then follows the always-hypoelastic run to within the
    small-strain error of the few linear steps (1 %)."""
    conds = [bcs.Fixed("x-max"), bcs.Velocity("x-min", (0.0, 30.0, 0.0))]
    s = _solver(conditions=conds, check_every=5)
    ref = _solver(conditions=conds, kinematics="hypoelastic")
    assert s.kinematics == "linear"
    dt = 0.9 * s.stable_dt()
    s.advance(dt, 300)                    # finite rotation: would fail on the linear path
    ref.advance(dt, 300)
    assert s.kinematics == "hypoelastic" and "switched from linear" in s.kinematics_reason
    assert np.abs(s.u.x.array - ref.u.x.array).max() < 1e-2 * np.abs(ref.u.x.array).max()


def test_automatic_path_choice():
    assert _solver().kinematics == "linear"
    assert _solver(initial_stress=np.eye(3) * 1e6).kinematics == "hypoelastic"
    assert _solver(large_rotations=True).kinematics == "hypoelastic"


def test_checkpoint_restore_is_bit_identical():
    s = _solver(kinematics="hypoelastic", rayleigh=(1e3, 1e-8))
    dt = 0.8 * s.stable_dt()
    s.advance(dt, 15)
    saved = s.state()
    s.advance(dt, 25)
    first = (s.u.x.array.copy(), s.sigma.copy(), s.energies())
    s.set_state(saved)
    assert s.step == 15
    s.advance(dt, 25)
    assert np.array_equal(first[0], s.u.x.array) and np.array_equal(first[1], s.sigma)
    assert first[2] == s.energies()


def test_coupling_verbs_positions_forces_reaction():
    """External nodal forces do work and reach the support as a reaction (statics limit)."""
    s = _solver(conditions=[bcs.Fixed("x-min")], rayleigh=(3e4, 0.0))
    tip = s.locate_nodes(lambda x: np.isclose(x[0], 0.2))
    force = np.zeros((len(tip), 3))
    force[:, 1] = 100.0
    s.set_nodal_forces(tip, force)
    s.advance(0.9 * s.stable_dt(), 3000)    # heavily damped: settles to static equilibrium
    R = s.reaction("x-min")
    assert R == pytest.approx([0.0, -100.0 * len(tip), 0.0], abs=1e-3 * 100 * len(tip))
    assert np.all(s.node_positions(tip)[:, 1] > 0.0)
    assert s.energies()["external_work"] > 0.0


def test_degenerate_and_sliver_cells_are_reported():
    """A box squashed flat: zero-volume cells are refused, strongly flattened ones warned."""
    from dolfinx import mesh

    def squashed(factor):
        msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.ones(3)], [2, 2, 2])
        msh.geometry.x[:, 2] *= factor
        return msh

    with pytest.raises(InputError, match="degenerate cell"):
        ExplicitSolver(squashed(1e-14), STEEL)
    with pytest.warns(UserWarning, match="sliver"):
        s = ExplicitSolver(squashed(1e-3), STEEL)
    assert s.quality["n_slivers"] == s.quality["n_cells"]
    assert ExplicitSolver(squashed(1.0), STEEL).quality["n_slivers"] == 0


def test_stable_dt_on_the_deformed_mesh():
    """Uniform scaling x = s X (mass conserved, moduli unchanged): K scales as s, M stays,
    so lambda_max scales as s and dt_crit as 1/sqrt(s) exactly."""
    s = _solver(kinematics="hypoelastic", conditions=[])
    dt0 = s.stable_dt()
    assert s.stable_dt(current_geometry=True) == pytest.approx(dt0, rel=1e-6)
    for scale in (0.5, 2.0):
        state = s.state()
        u = (scale - 1.0) * s.X
        state["u"], state["x"] = u.ravel(), s.X + u
        s.set_state(state)
        assert s.stable_dt(current_geometry=True) / dt0 == pytest.approx(scale ** -0.5, rel=1e-5)


def _auto_switching_solver():
    """Auto path that leaves the linear path at its first check (step 5): a 30 m/s shear
    velocity on x-min gives displacement gradients ~v/vS = 1e-2 > 1e-3."""
    conds = [bcs.Fixed("x-max"), bcs.Velocity("x-min", (0.0, 30.0, 0.0))]
    return _solver(conditions=conds, check_every=5, rayleigh=(1e3, 1e-8))


def _snapshot(s):
    return (s.u.x.array.copy(), s.v.x.array.copy(), s.sigma.copy(), s._f_int.x.array.copy(),
            s.kinematics, s.energies())


def _assert_identical(a, b):
    for x, y in zip(a[:4], b[:4]):
        assert np.array_equal(x, y)
    assert a[4] == b[4] and a[5] == b[5]


def test_restore_across_the_automatic_path_switch_is_bit_identical():
    """Regression (issue 7, item 6): the checkpoint did not hold the path, so a state saved
    on the linear path and restored after the switch was continued on the hypoelastic path
    with the zero stress of the linear state: |f_int| = 0 right after the restore against
    |K u| = 3.3e6 N, and the rerun's u ended 3.8 % (of max |u|) off the uninterrupted run
    (old code; now 0 and bit-identical)."""
    dt = 0.8 * _auto_switching_solver().stable_dt()
    a = _auto_switching_solver()               # uninterrupted
    a.advance(dt, 40)
    assert a.kinematics == "hypoelastic" and "step 5" in a.kinematics_reason
    want = _snapshot(a)

    b = _auto_switching_solver()
    b.advance(dt, 3)
    early = b.state()                         # linear path, before the switch
    b.advance(dt, 17)
    late = b.state()                          # hypoelastic, after the switch
    b.advance(dt, 20)
    b.set_state(early)
    assert b.kinematics == "linear"
    k_u = b.stiffness().createVecLeft()
    b.stiffness().mult(b.u.vector, k_u)
    assert np.array_equal(b._f_int.x.array, k_u.array)   # f_int = K u on the restored path
    b.advance(dt, 37)
    _assert_identical(_snapshot(b), want)

    c = _auto_switching_solver()              # a fresh solver continues the late state
    c.set_state(late)
    assert c.kinematics == "hypoelastic"
    c.advance(dt, 20)
    _assert_identical(_snapshot(c), want)
    # the integer-level velocity the coupling reads is restored as well
    nodes = np.arange(c.n_nodes)
    v_a, v_c = np.empty((c.n_nodes, 3)), np.empty((c.n_nodes, 3))
    t_a = a.get_synchronised_velocities(nodes, v_a)
    fresh = _auto_switching_solver()
    fresh.set_state(c.state())
    assert fresh.get_synchronised_velocities(nodes, v_c) == t_a and np.array_equal(v_a, v_c)


def test_restore_refuses_a_state_of_the_other_forced_path():
    lin = _solver(kinematics="linear")
    hyp = _solver(kinematics="hypoelastic")
    lin.advance(0.5 * lin.stable_dt(), 2)
    with pytest.raises(InputError, match="set_state: a linear-path state"):
        hyp.set_state(lin.state())


def test_nodal_force_input_is_checked():
    s = _solver()
    with pytest.raises(InputError, match="ghosts: expected"):
        s.add_nodal_forces([1], [[0.0, 1.0, 0.0]], ghosts="owner")
    with pytest.raises(InputError, match=r"nodes: indices must lie in \[0, "):
        s.set_nodal_forces([s.n_nodes], [[0.0, 1.0, 0.0]])
    s.set_nodal_forces([1, 1], [[0.0, 1.0, 0.0], [0.0, 2.0, 0.0]])   # repeated: summed
    s.add_nodal_forces([1], [[0.0, 0.5, 0.0]], ghosts="sum")
    assert s._user_force.reshape(-1, 3)[1].tolist() == [0.0, 3.5, 0.0]
