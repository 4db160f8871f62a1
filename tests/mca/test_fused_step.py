"""The step's pass 2 (mca/kernels/sweep.py: each pair evaluated once, its force summed into
both automata, every automaton integrated in place as soon as complete; automata cut into
blocks, one per thread, with the block-boundary automata finished afterwards):

- one step equals the numpy reference forces (mca/reference.py) followed by a leapfrog kick
  and drift, for every rotation mode, a two-material body and viscosity;
- the result does not depend on the number of blocks beyond round-off, with every compiled
  effect (damping, prescribed velocities and spins, applied forces, periodicity), over odd
  and even step counts (the in-place buffer logic both ways).
"""
import numpy as np
import pytest
from conftest import D, SOFT, project_history_on_previous_axes

from mca import reference
from mca.materials import STEEL, Material
from mca.system import Body, System

# several numba threads: make test runs these apart from its parallel workers
pytestmark = pytest.mark.threads

VISCOUS = Material(K=STEEL.K, G=STEEL.G, rho=STEEL.rho, name="viscous", eta_n=50.0, eta_t=30.0)


def _composite(rotation, material=STEEL, **kw):
    return System([Body("a", ((0, 0, 0), (5 * D, 4 * D, 2 * D)), material, "fcc", D, group="g"),
                   Body("b", ((0, 0, 2.5 * D), (5 * D, 4 * D, 4 * D)), SOFT, "fcc", D, group="g")],
                  rotation=rotation, **kw)


def _start(s, seed=7):
    rng = np.random.default_rng(seed)
    n = s.n
    s.positions[:] += 1e-3 * D * rng.standard_normal((n, 3))
    s.half_step_velocities[:] = rng.standard_normal((n, 3))
    s.angular_velocities[:] = rng.standard_normal((n, 3)) / D
    s.history[:, :3] = 1e6 * rng.standard_normal((s.n_pairs, 3))
    s.history[:, 3:] = 1e-3 * rng.standard_normal((s.n_pairs, 3))
    s._history_current = False   # a mid-run state: the history is at t_{n-1}
    s.set_dt(0.3 * s.stable_dt())
    project_history_on_previous_axes(s)


def _blocks(s, n_blocks):
    """Cut the system's sweep into ``n_blocks`` blocks (the layout the steps then use)."""
    lay = s.kernels().layout_for(s.n, s.pair_i, s.pair_j, n_blocks)
    assert lay.n_blocks == n_blocks and (n_blocks == 1) == (lay.n_cross == 0)
    return lay


def _close(a, b, scale):
    # round-off bound as in test_kernels_vs_reference: per-automaton sums of up to 12 terms
    # (random history ~100x larger than the sum) added in a different order under fastmath
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-8 * max(np.abs(scale).max(), 1e-300))


@pytest.mark.parametrize("rotation", ["explicit", "averaged", "none"])
@pytest.mark.parametrize("material", [STEEL, VISCOUS], ids=["elastic", "viscous"])
def test_one_step_is_reference_forces_plus_leapfrog(rotation, material):
    s = _composite(rotation, material)
    assert np.count_nonzero(s.kind[s.pair_i] != s.kind[s.pair_j]) > 0   # interface bonds (20)
    _start(s)
    _blocks(s, 3)
    x, v, w, h = (a.copy() for a in (s.positions, s.half_step_velocities,
                                     s.angular_velocities, s.history))
    f, t, h_ref = reference.forces(s, x, v, w, h, s.dt)
    s.advance(1)
    dv = s.dt * f / s.mass[:, None]
    _close(s.half_step_velocities - v, dv, dv)
    _close(s.positions - x, s.dt * (v + dv), s.dt * (v + dv))
    _close(s.force, f, f)
    if rotation == "explicit":
        dw = s.dt * t / s.inertia[:, None]
        _close(s.angular_velocities - w, dw, dw)
        _close(s.history[:, 3:], h_ref[:, 3:], h_ref[:, 3:])
    _close(s.history[:, :3], h_ref[:, :3], h_ref[:, :3])


def _state(s):
    return [s.positions.copy(), s.half_step_velocities.copy(), s.angular_velocities.copy(),
            s.history[:, :3].copy(), s.history[:, 3:].copy(), s.force.copy(), s.diss.copy()]


@pytest.mark.parametrize("case", ["explicit", "averaged", "none", "viscous",
                                  "damped+constrained+loaded", "central-only", "periodic"])
def test_result_does_not_depend_on_the_block_cut(case):
    def make():
        if case == "periodic":
            return System([Body("p", ((0, 0, 0), (4 * D, 4 * D, 4 * D)), STEEL, "fcc", D)],
                          rotation="explicit", periodic=(4 * D, 4 * D, 0.0))
        if case == "central-only":
            return _composite("none", central_only=True)
        if case in ("explicit", "averaged", "none"):
            return _composite(case)
        return _composite("explicit", VISCOUS if case == "viscous" else STEEL)

    runs = []
    for n_blocks in (1, 5):
        s = make()
        _start(s)
        if case.startswith("damped"):
            s.set_damping(0.05)
            s.prescribe_velocity(np.arange(10), (0.1, 0.0, 0.0))
            s.prescribe_spin(np.arange(10, 15), (0.0, 0.0, 3.0))
            s.apply_force(np.arange(20, 40), (1.0, -2.0, 3.0))
        lay = _blocks(s, n_blocks)
        start = _state(s)
        out = []
        for steps in (3, 4):
            s.advance(steps)
            out.append(_state(s))
        assert np.all(lay.acc == 0.0), "the accumulators must be zero between steps"
        runs.append((start, out))
    (start, one), (_, five) = runs
    for a_step, b_step in zip(one, five):
        for k, (a, b) in enumerate(zip(a_step, b_step)):
            change = a - start[k] if k < 3 else a      # positions/velocities: their change
            _close(b - (start[k] if k < 3 else 0.0), change, change)


def test_an_automaton_owning_more_pairs_than_a_sweep_chunk_is_refused():
    """The chunked sweep (kernels/sweep.py) gathers an automaton's owned pairs into one chunk
    of at most CHUNK columns: a pair list that gives one automaton more (no packing does: 12
    neighbours at most) is refused when its layout is built, naming the automaton, instead
    of writing past the chunk's rows."""
    from mca.kernels.sweep import CHUNK, sweep_layout

    n = CHUNK + 3
    pair_j = np.arange(1, CHUNK + 2)                  # automaton 0 owns CHUNK + 1 pairs
    with pytest.raises(ValueError, match=f"automaton 0 owns {CHUNK + 1} pairs"):
        sweep_layout(n, np.zeros(CHUNK + 1, np.int64), pair_j, 1, 7)
    lay = sweep_layout(n, np.zeros(CHUNK, np.int64), pair_j[:CHUNK], 1, 7)   # CHUNK: accepted
    assert lay.chunk_buf.shape[0] == 1 and lay.own_ptr[1] == CHUNK
