"""The split step an outer loop drives (force → kick → [correction on a subset] → drift):
``advance(1)`` then ``correct_half_step_velocities`` (v^{n+1/2} += Δv, x^{n+1} += dt Δv),
and the subset getters that write into the caller's buffers.

Reproduced:
- a correction after the drift is the correction of v* before the drift: one step equals
  the numpy reference forces + kick + Δv + drift, and the *next* step (its pair history
  advanced from the corrected state) equals the reference again;
- without corrections, steps driven one by one equal one fused multi-step run bit for bit;
- v^n from the step's own force (incl. the constraint force m̃Δv/dt) is the mean of the
  half-step velocities around t_n (the leapfrog's synchronised velocity);
- a coupling step of reads and corrections allocates nothing.
"""
import tracemalloc

import numpy as np
from conftest import D, SOFT, project_history_on_previous_axes

from mca import reference
from mca.materials import STEEL
from mca.participant import SubsetParticipant
from mca.system import Body, System


def _composite(nx=4, ny=3):
    return System([Body("a", ((0, 0, 0), (nx * D, ny * D, 2 * D)), STEEL, "fcc", D, group="g"),
                   Body("b", ((0, 0, 2.5 * D), (nx * D, ny * D, 4 * D)), SOFT, "fcc", D,
                        group="g")], rotation="explicit")


def _start(s, seed=7):
    rng = np.random.default_rng(seed)
    n = s.n
    s.positions[:] += 1e-3 * D * rng.standard_normal((n, 3))
    s.half_step_velocities[:] = rng.standard_normal((n, 3))
    s.angular_velocities[:] = rng.standard_normal((n, 3)) / D
    s.history[:, :3] = 1e6 * rng.standard_normal((s.n_pairs, 3))
    s.history[:, 3:] = 1e-3 * rng.standard_normal((s.n_pairs, 3))
    s._history_current = False
    s.set_dt(0.3 * s.stable_dt())
    project_history_on_previous_axes(s)


def _close(a, b, scale):
    # round-off bound of test_fused_step: sums of ~12 terms (random history ~100x larger
    # than the sum) added in a different order under fastmath
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-8 * max(np.abs(scale).max(), 1e-300))


def test_correction_after_the_drift_is_the_correction_before_it():
    s = _composite()
    _start(s)
    dt = s.dt
    idx = np.arange(5, 40, 3, dtype=np.int64)
    dv = np.random.default_rng(1).standard_normal((len(idx), 3))
    x, v, w, h = (a.copy() for a in (s.positions, s.half_step_velocities,
                                     s.angular_velocities, s.history))
    m, J = s.mass[:, None], s.inertia[:, None]
    for step in range(2):
        f, t, h_ref = reference.forces(s, x, v, w, h, dt)
        v = v + dt * f / m            # kick → v*
        w = w + dt * t / J
        if step == 0:
            v[idx] += dv              # the correction of v*, before the drift
        x = x + dt * v                # drift
        s.advance(1)
        if step == 0:
            s.correct_half_step_velocities(idx, dv)
        _close(s.half_step_velocities, v, v)
        _close(s.positions - x, 0.0, dt * v)
        _close(s.angular_velocities, w, w)
        _close(s.history[:, :3], h_ref[:, :3], h_ref[:, :3])
        _close(s.history[:, 3:], h_ref[:, 3:], h_ref[:, 3:])
        h = h_ref


def test_steps_driven_one_by_one_equal_the_fused_run_bit_for_bit():
    runs = []
    for one_by_one in (False, True):
        s = _composite()
        _start(s)
        idx = np.arange(0, s.n, 2, dtype=np.int64)
        zero = np.zeros((len(idx), 3))
        if one_by_one:
            for _ in range(5):
                s.advance(1)
                s.correct_half_step_velocities(idx, zero)
        else:
            s.advance(5)
        runs.append([s.positions.copy(), s.half_step_velocities.copy(),
                     s.angular_velocities.copy(), s.history.copy()])
    for a, b in zip(*runs):
        assert np.array_equal(a, b)


def test_step_start_velocity_is_the_mean_of_the_half_steps():
    s = _composite()
    _start(s)
    idx = np.arange(3, 30, 2, dtype=np.int64)
    dv = 0.1 * np.random.default_rng(2).standard_normal((len(idx), 3))
    before = s.half_step_velocities.copy()
    s.advance(1)
    s.correct_half_step_velocities(idx, dv)
    out = np.empty((len(idx), 3))
    s.get_step_start_velocities(idx, out)
    mean = 0.5 * (before[idx] + s.half_step_velocities[idx])
    _close(out, mean, mean)
    got = np.empty((len(idx), 3))
    s.get_half_step_velocities(idx, got)
    assert np.array_equal(got, s.half_step_velocities[idx])
    s.get_positions(idx, got)
    assert np.array_equal(got, s.positions[idx])


def test_synchronised_velocities_of_a_subset_match_evaluate():
    s = _composite()
    _start(s)
    s.advance(2)
    idx = np.arange(1, s.n, 4, dtype=np.int64)
    out = np.empty((len(idx), 3))
    s.velocities(idx, out)
    ref = s.evaluate().velocity[idx]
    _close(out, ref, ref)


def test_a_coupling_step_allocates_nothing():
    s = _composite(12, 8)
    _start(s)
    idx = np.arange(0, s.n, 3, dtype=np.int64)
    v_star = np.empty((len(idx), 3))
    x_sub = np.empty((len(idx), 3))
    dv = np.zeros((len(idx), 3))
    out = np.empty((len(idx), 3))

    def hooks():
        s.get_half_step_velocities(idx, v_star)
        s.get_positions(idx, x_sub)
        np.multiply(v_star, -1e-3, out=dv)
        s.correct_half_step_velocities(idx, dv)
        s.get_step_start_velocities(idx, out)

    def peak_bytes(fn):
        tracemalloc.start()
        base = tracemalloc.get_traced_memory()[0]
        for _ in range(10):
            fn()
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return peak - base

    for _ in range(3):             # compile and warm the caches
        s.advance(1)
        hooks()
    advance, subset_hooks = peak_bytes(lambda: s.advance(1)), peak_bytes(hooks)
    array = 24 * len(idx)          # one (m, 3) float64 array of the subset
    # measured: the hooks' peak 384 bytes (the calls' Python objects), advance(1)'s 6249,
    # against 4896 for an (m, 3) array of the subset and 14688 for an (n, 3) one
    assert subset_hooks < array / 4, subset_hooks
    assert advance < 24 * s.n, advance


def test_participant_clamp_by_corrections_equals_a_prescribed_clamp():
    """A coupled loop that cancels the subset's trial velocity every step (dv = −v*) holds
    it like a prescribed zero velocity: the same motion of the rest to round-off."""
    runs = []
    for by_corrections in (False, True):
        s = _composite()
        _start(s)
        s.declare_loads(external_force=True, constraints=True)    # one configuration
        clamp = np.flatnonzero(s.reference_positions[:, 0] < 0.6 * D)
        if by_corrections:
            side = SubsetParticipant(s, clamp)
            v_star = np.empty((len(clamp), 3))
            s.half_step_velocities[clamp] = 0.0
            s.angular_velocities[clamp] = 0.0
        else:
            s.prescribe_velocity(clamp, 0.0)
            s.prescribe_spin(clamp, 0.0)
        for _ in range(20):
            if by_corrections:
                side.kick(s.dt)
                side.overlap_velocity(v_star)
                side.correct_overlap_velocity(-v_star)
                s.correct_half_step_spins(clamp, -s.angular_velocities[clamp])
                side.drift(s.dt)
            else:
                s.advance(1)
        runs.append((s.positions.copy(), s.half_step_velocities.copy(), clamp))
    (x0, v0, clamp), (x1, v1, _) = runs
    _close(v1, v0, v0)
    _close(x1 - x0, 0.0, s.dt * v0)
    assert np.abs(v1[clamp]).max() == 0.0
