"""Loads that change every step without recompiling, and a compiled configuration fixed by
the first ``advance``.

Reproduced: a force buffer rewritten in place every step is what the step integrates — a
body's centre of mass gains exactly dt Σ_n F_n / M (momentum balance of the leapfrog); the
kernel configuration does not change during the run; switching a load effect on after the
run started is refused with a message naming the remedy; ``release`` keeps the buffers.
"""
import numpy as np
import pytest
from conftest import D

from mca.errors import InputError
from mca.materials import STEEL
from mca.system import Body, System


def _block():
    s = System([Body("b", ((0, 0, 0), (3 * D, 3 * D, 3 * D)), STEEL, "fcc", D)],
               rotation="explicit")
    s.set_dt(0.3 * s.stable_dt())
    return s


def test_force_buffer_updated_in_place_every_step_is_integrated():
    s = _block()
    f_ext = s.external_force            # declared before the run: (n, 3) live buffer
    assert f_ext.shape == (s.n, 3)
    key = s.physics().kernel.key()
    loaded = np.arange(0, s.n, 2)
    impulse = np.zeros(3)
    for n in range(30):
        f_ext[loaded] = (np.sin(0.3 * n), 0.5 * np.cos(0.2 * n), 1.0)   # N per automaton
        impulse += s.dt * f_ext.sum(axis=0)
        s.advance(1)
        assert s.physics().kernel.key() == key
    p = (s.mass[:, None] * s.half_step_velocities).sum(axis=0)
    # the internal forces cancel pairwise: measured 1.0e-15 of the impulse (round-off)
    np.testing.assert_allclose(p, impulse, rtol=0, atol=4e-15 * np.abs(impulse).max())


def test_switching_a_load_on_after_the_first_advance_is_refused():
    s = _block()
    s.advance(1)
    with pytest.raises(InputError, match="declare"):
        s.apply_force([0], (1.0, 0.0, 0.0))
    with pytest.raises(InputError, match="declare"):
        s.prescribe_velocity([0], (0.0, 0.0, 0.0))
    with pytest.raises(InputError, match="declare"):
        s.set_weights(np.ones(s.n), np.ones(s.n_pairs))


def test_declared_loads_start_mid_run_without_recompiling():
    s = _block()
    s.declare_loads(external_force=True, constraints=True)
    key = s.physics().kernel.key()
    s.advance(2)
    s.apply_force([0, 1], (1.0, 0.0, 0.0))
    s.prescribe_velocity([5], (0.0, 0.0, 0.0))
    s.advance(2)
    s.release()
    assert s.physics().kernel.key() == key
    assert s.bc_mask.shape == (s.n, 6) and not s.bc_mask.any()
