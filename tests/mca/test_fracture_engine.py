"""Bond breaking in the System step (issue 3 acceptance): a notched steel bar in tension.

Set-up: SC bar 30 × 8 × 3 automata (d = 1 nm, steel K = 170 GPa, G = 79 GPa), a side notch
one column wide and 4 rows deep cut at x = 15 d with mca.shapes.Difference (tip between
rows y = 3 d and y = 4 d), the two end layers of each side driven at ∓V = 1 m/s along x,
explicit rotation, dt = dt_stable/2, strength σ_s = 1 GPa, bonds checked every
System.FRACTURE_EVERY = 10 steps.

Measured with this set-up (with the earlier power-iteration dt_stable, ~1.17× the present
rigorous bound's, so the step numbers now come ~17 % later): the first 4 bonds break at step 410, all at 0.5 d from the notch
tip (the x-bonds of the ligament's first row); 40 bonds (the whole ligament) broken by step
490; the reaction on the pulled end before fracture peaks at 8.5 nN, and over the last third
of the run it averages −0.7 % of that peak (the separated halves ring about zero), while the
bar without strength carries 64 nN at the end of the same pull; the largest speed is
23 m/s, against the bound 3V + 2σ_s/(ρ v_P) = 46 m/s. A strength of 1e15 Pa gives results
bit-identical to no strength. Runs in ~2 s once compiled.

Speed check: a bond that breaks at the strength releases at most σ_s; a plane release wave
of stress σ gives particles the speed σ/(ρ v_P) (impedance ρ v_P), so with superposition
of two such waves (a crack face releasing both of its sides' fronts) and the grips' own V
(plus margin for the ringing between them), no automaton may exceed 3V + 2σ_s/(ρ v_P).
An automaton launched by a force error or energy created at breaking would be far faster
(km/s).
"""
import numpy as np
import pytest

from mca.materials import Material
from mca.shapes import Box, Difference
from mca.system import Body, System

D = 1e-9
LX, LY, LZ = 30, 8, 3
V = 1.0
STRENGTH = 1e9
CHECKS = 300                       # × 10 steps
NOTCH_TIP = np.array([15.0, 3.5]) * D   # (x, y) between the notch bottom and the ligament


def _bar(strength):
    mat = Material(K=170e9, G=79e9, rho=7800.0, name="steel", strength=strength)
    box = Box((0, 0, 0), (LX * D, LY * D, LZ * D))
    notch = Box((14.6 * D, -D, -D), (15.4 * D, 3.2 * D, (LZ + 1) * D))
    system = System([Body("bar", Difference(box, notch), mat, "sc", D)], parallel=False)
    x = system.positions[:, 0]
    left = np.flatnonzero(x <= x.min() + 1.01 * D)
    right = np.flatnonzero(x >= x.max() - 1.01 * D)
    system.prescribe_velocity(left, (-V, 0, 0))
    system.prescribe_velocity(right, (V, 0, 0))
    system.set_dt(0.5 * system.stable_dt())
    return system, right


def _pull(system, right, checks=CHECKS):
    loads, vmax = [], []
    for _ in range(checks):
        system.advance(10)
        loads.append(-system.reaction(right)[0])          # tension on the pulled end, N
        v = system.velocities()
        vmax.append(np.sqrt((v * v).sum(axis=1)).max())
    return np.array(loads), np.array(vmax)


@pytest.fixture(scope="module")
def notched():
    system, right = _bar(STRENGTH)
    n0 = system.n_pairs
    loads, vmax = _pull(system, right)
    return system, loads, vmax, n0


def test_physics_record_names_the_strength():
    system, _ = _bar(STRENGTH)
    on, why = system.physics().reasons["fracture"]
    assert on and "'steel'" in why and "1e+09 Pa" in why
    assert system.physics().kernel.contact        # crack faces can touch
    plain, _ = _bar(None)
    assert plain.physics().reasons["fracture"][0] is False
    assert plain._fracture is None and len(plain.broken_bonds_log) == 0


def test_notched_bar_breaks_at_the_notch_load_drops_no_flyaway(notched):
    system, loads, vmax, n0 = notched
    assert system.broken_bonds >= 20                         # the ligament (5 × 4 rows) is cut
    log = system.broken_bonds_log
    assert np.all(log[:, 0] % system.FRACTURE_EVERY == 0)
    assert log[-1, 3] == system.broken_bonds == n0 - system.n_pairs
    np.testing.assert_array_equal(np.cumsum(log[:, 2]), log[:, 3])
    # fracture starts at the notch: the first bonds broken lie within 1.5 d of its tip
    pairs = system.broken_pairs
    first = pairs[pairs[:, 0] == pairs[0, 0]]
    mid = 0.5 * (system.reference_positions[first[:, 1]] + system.reference_positions[first[:, 2]])
    assert np.hypot(*(mid[:, :2] - NOTCH_TIP).T).max() <= 1.5 * D
    # the bar is in two pieces: no linked pair crosses the plane x = 14.5 d or none
    # crosses x = 15.5 d (the ligament column x = 15 d stays with one side or neither)
    ref = system.reference_positions
    xa, xb = ref[system.pair_i, 0], ref[system.pair_j, 0]
    lo, hi = np.minimum(xa, xb), np.maximum(xa, xb)
    assert (not np.any((lo < 14.5 * D) & (hi > 14.5 * D))
            or not np.any((lo < 15.5 * D) & (hi > 15.5 * D)))
    # the load drops: before fracture it peaks at P; over the last third of the run (the
    # halves ring about zero) its mean is below 5 % of P
    first_check = int(pairs[0, 0]) // 10
    peak = loads[:first_check].max()
    assert peak > 0
    tail = loads[2 * len(loads) // 3:]
    assert abs(tail.mean()) < 0.05 * peak
    # no automaton flies off (see the module docstring for the bound)
    mat = system.bodies[0].material
    bound = 3 * V + 2 * STRENGTH / (mat.rho * np.sqrt((mat.K + 4 * mat.G / 3) / mat.rho))
    assert vmax.max() < bound
    assert system.contact_skin_overruns == 0


def test_bar_without_strength_never_breaks_and_keeps_loading(notched):
    system, right = _bar(None)
    n_pairs = system.n_pairs
    loads, _ = _pull(system, right)
    assert system.n_pairs == n_pairs and system.broken_bonds == 0
    broken_system, broken_loads, _, _ = notched
    first_check = int(broken_system.broken_pairs[0, 0]) // 10
    peak = broken_loads[:first_check].max()
    # the unbreakable bar carries well above the fracture peak at the end of the same pull
    assert loads[-20:].mean() > 2 * peak


def test_unreachable_strength_is_identical_to_no_strength():
    a, ra = _bar(None)
    b, rb = _bar(1e15)
    b.set_dt(a.dt)
    _pull(a, ra, 60)
    _pull(b, rb, 60)
    assert b.broken_bonds == 0 and len(b.broken_bonds_log) == 60
    # bit for bit: the checks only read the state, and the (empty) contact list adds zeros
    np.testing.assert_array_equal(b.positions, a.positions)
    np.testing.assert_array_equal(b.velocities(), a.velocities())


def test_checkpoint_restore_carries_the_broken_topology():
    system, right = _bar(STRENGTH)
    for _ in range(100):                     # to the first breaks (step ~480 at dt_stable/2)
        _pull(system, right, 1)
        if system.broken_bonds:
            break
    assert 0 < system.broken_bonds < 40      # past the first breaks, ligament not yet cut
    state = system.checkpoint()
    again, _ = _bar(STRENGTH)
    again.restore(state)
    assert again.n_pairs == system.n_pairs and again.broken_bonds == system.broken_bonds
    assert again.fracture_energy == system.fracture_energy > 0
    np.testing.assert_array_equal(again.broken_bonds_log, system.broken_bonds_log)
    np.testing.assert_array_equal(again.broken_pairs, system.broken_pairs)
    system.advance(100)
    again.advance(100)
    assert again.broken_bonds == system.broken_bonds
    np.testing.assert_allclose(again.positions, system.positions, rtol=0, atol=1e-12 * D)
