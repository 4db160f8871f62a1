"""Checkpoints are files (versioned, with the configuration fingerprint) that restore
bit-identically, and ``positions`` stays a live view across steps.

Regressions: the in-memory checkpoint omitted the reference positions, the stable-step
cache, the monitor logs and the last step's forces (a restore re-chunked the contact run);
``positions`` held before an odd number of steps showed the previous state."""
import numpy as np
import pytest

from mca.errors import InputError
from mca.materials import STEEL, Material
from mca.shapes import Box
from mca.system import Body, System

D = 1e-9
ROUGH = Material(K=STEEL.K, G=STEEL.G, rho=STEEL.rho, friction=0.4, name="rough steel")


def _scene(material=ROUGH):
    """Two 4·d FCC cubes closing at 200 m/s and sliding at 100 m/s; bottom layer held,
    its reaction monitored."""
    lower = Body("lower", Box((0, 0, 0), (4 * D, 4 * D, 4 * D)), material, "fcc", D)
    z0 = 4 * 0.7071067811865476 * D + 1.1 * D
    upper = Body("upper", Box((0, 0, z0), (4 * D, 4 * D, z0 + 4 * D)), material, "fcc", D,
                 velocity=(100.0, 0.0, -200.0))
    s = System([lower, upper], parallel=False)
    bottom = np.flatnonzero(s.positions[:, 2] < 1e-3 * D)
    s.prescribe_velocity(bottom, (0, 0, 0))
    s.monitor_reaction("support", bottom)
    s.set_dt(0.3 * s.stable_dt())
    return s


def _state(s):
    e = s.energies()
    return dict(x=s.positions.copy(), v=s.half_step_velocities.copy(), w=s.angular_velocities.copy(),
                h=s.history.copy(), ch=s.contacts.history_all[:s.contacts.count].copy(),
                diss=s.diss.copy(), log=s.reaction_log("support"), ref=s.reference_positions.copy(),
                t=s.t, step=s.step_count, e=np.array([e[k] for k in sorted(e)]))


def test_checkpoint_file_restores_bit_identically(tmp_path):
    """2n steps in one run = n steps, save, restore into a newly built system, n steps: every
    array identical (positions, velocities, spins, pair and contact history, dissipation,
    the monitor's log, energies)."""
    n = 60
    one = _scene()
    one.advance(2 * n)
    assert one.contacts.count > 0 and np.abs(one.contacts.history_all[:, :3]).max() > 0
    first = _scene()
    first.advance(n)
    path = tmp_path / "run.npz"
    first.save_checkpoint(path)
    again = _scene()
    again.load_checkpoint(path)
    again.advance(n)
    a, b = _state(one), _state(again)
    # the log's time stamps are t_start + the chunks' elapsed time, summed from another
    # start after the restore: equal to a few ulp (measured 9.5e-16), not a state difference
    np.testing.assert_allclose(b["log"][:, 0], a["log"][:, 0], rtol=3e-15, atol=0)
    b["log"], a["log"] = b["log"][:, 1:], a["log"][:, 1:]
    assert b.pop("t") == pytest.approx(a.pop("t"), rel=3e-15)   # the same sum (measured 7e-16)
    for key in a:
        np.testing.assert_array_equal(np.asarray(b[key]), np.asarray(a[key]), err_msg=key)
    assert again._dt_limit == one._dt_limit


def test_checkpoint_file_of_another_configuration_is_refused(tmp_path):
    path = tmp_path / "run.npz"
    _scene().save_checkpoint(path)
    other = _scene(Material(K=STEEL.K, G=STEEL.G, rho=STEEL.rho, friction=0.2, name="other"))
    with pytest.raises(InputError, match=r"run\.npz.*'fingerprint'"):
        other.load_checkpoint(path)
    data = dict(np.load(path))
    data["checkpoint_version"] = np.int64(99)
    bad = tmp_path / "v99.npz"
    np.savez(bad, **data)
    with pytest.raises(InputError, match=r"v99\.npz.*'checkpoint_version' is 99"):
        _scene().load_checkpoint(bad)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="junk.npz"):
        _scene().load_checkpoint(junk)


def test_positions_stay_a_live_view_after_an_odd_number_of_steps():
    """Old code: a ``positions`` array held across advance(1) was the previous buffer
    (it differed from the state by the step's displacement)."""
    s = System([Body("b", ((0, 0, 0), (3e-3, 3e-3, 3e-3)), STEEL, "sc", 1e-3, velocity=(1.0, 0, 0))],
               parallel=False)
    s.set_dt(0.5 * s.stable_dt())
    held, vel = s.positions, s.half_step_velocities
    for steps in (1, 2, 3):
        s.advance(steps)
        assert s.positions is held and s.half_step_velocities is vel
    # six drifts of dt·v: round-off of x + dt v at x ~ mm, measured 5.6e-19 m
    np.testing.assert_allclose(held[:, 0] - s.reference_positions[:, 0], 6 * s.dt * 1.0, rtol=0, atol=2e-18)
