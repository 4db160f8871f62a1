"""The contact-pair pass: kernel vs per-pair numpy reference, conservation, smooth entry,
compression only, and collisions of two automata integrated with leapfrog.

Tolerances: kernel (fastmath) and reference differ by reassociation only: rtol 1e-9.
Momentum sums are exact up to round-off of the summed forces (1e-12 of Σ|f|). Collision
energies are integrated with dt = T_contact/400, where leapfrog's energy error is
O((ω dt)²) = (π/400)² ≈ 6e-5 during contact and exactly zero once apart: tolerance 1e-3
(measured: 1e-8 head-on, 1e-5–5e-5 oblique with friction).
"""
import math

import numpy as np
import pytest

from mca.contacts import ContactList, fcc_points
from mca.kernels import kinds as KC
from mca.kernels.contact_pass import contact_force_pass, free_surface_contact_points
from mca.reference_contacts import contact_force_pass_reference

D = 3e-9   # automaton size, m (the seed's tribology scene)


def _ktab(materials):
    """Kind table for FCC automata of size D: materials = [(K, G, rho)] per kind."""
    ktab = np.zeros((len(materials), KC.NCOL))
    a, omega0 = D / 2, D ** 3 / math.sqrt(2)
    for k, (K, G, rho) in enumerate(materials):
        mass = rho * omega0
        radius = (3 * omega0 / (4 * math.pi)) ** (1 / 3)
        ktab[k, [KC.A, KC.C, KC.B, KC.TWO_G, KC.G, KC.K]] = a, 2 * G / a, 2 * G - 3 * K, 2 * G, G, K
        ktab[k, [KC.AREA, KC.MASS, KC.INERTIA]] = D ** 2 / (2 * math.sqrt(2)), mass, 0.4 * mass * radius ** 2
    return ktab


STEEL_ZRO2 = _ktab([(170e9, 79e9, 7800.0), (70e9, 30e9, 5600.0)])


def _run_pass(pos, vel, omg, xi_bar, kind, ktab, mu, cl, hist, dt=1e-13, freeze=False):
    n = len(pos)
    q = np.empty(n)
    free_surface_contact_points(xi_bar, kind, ktab, q)
    out = dict(f=np.zeros((n, 3)), t=np.zeros((n, 3)), diss=np.zeros(n),
               hist=np.zeros((max(cl.count, 1), hist.shape[1])), sigma=np.zeros(max(cl.count, 1)))
    contact_force_pass(pos, vel, omg, q, kind, ktab, mu, cl.ptr, cl.idx, cl.pair, hist,
                       out["hist"], dt, out["f"], out["t"], out["diss"], out["sigma"], freeze)
    return q, out


@pytest.fixture(scope="module")
def pressed_blocks():
    """A steel block pressed 3 % of d into a ZrO2 block, random motion and history."""
    rng = np.random.default_rng(0)
    low = fcc_points(4, D)
    high = low + [0.3 * D, 0.2 * D, low[:, 2].max() + D / math.sqrt(2) - 0.03 * D]
    pos = np.vstack([low, high])
    kind = np.r_[np.zeros(len(low), np.int32), np.ones(len(high), np.int32)]
    members = np.flatnonzero(np.abs(pos[:, 2] - low[:, 2].max() - 0.3 * D) < 1.2 * D)
    cl = ContactList(np.full(len(pos), D), skin=0.1 * D, group=kind, exclude_same_group=True,
                     members=members)
    cl.build(pos)
    vel = rng.normal(0, 5.0, pos.shape)
    omg = rng.normal(0, 1e9, pos.shape)
    xi_bar = rng.normal(0, 1e-3, len(pos))
    hist = np.zeros((cl.count, 5))
    hist[:, :3] = rng.normal(0, 1e8, (cl.count, 3))
    stored = rng.random(cl.count) < 0.5          # pairs already in contact: rest length kept
    hist[stored, 3:] = D / 2 * (1 + rng.normal(0, 0.01, (stored.sum(), 2)))
    mu = np.array([[0.0, 0.4], [0.4, 0.0]])
    return pos, vel, omg, xi_bar, kind, mu, cl, hist


@pytest.mark.parametrize("freeze", [False, True])
def test_pass_matches_reference(pressed_blocks, freeze):
    pos, vel, omg, xi_bar, kind, mu, cl, hist = pressed_blocks
    q, out = _run_pass(pos, vel, omg, xi_bar, kind, STEEL_ZRO2, mu, cl, hist, freeze=freeze)
    f, t, diss, hist_out, sigma = contact_force_pass_reference(
        pos, vel, omg, q, kind, STEEL_ZRO2, mu, cl.pair_i, cl.pair_j, hist, 1e-13, freeze)
    in_contact = np.count_nonzero(sigma > 0)
    assert 20 < in_contact < cl.count          # some pairs touch, some are only candidates
    for got, ref in ((out["f"], f), (out["t"], t), (out["diss"], diss),
                     (out["hist"], hist_out), (out["sigma"], sigma)):
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_momentum_and_angular_momentum_balance(pressed_blocks):
    pos, vel, omg, xi_bar, kind, mu, cl, hist = pressed_blocks
    _, out = _run_pass(pos, vel, omg, xi_bar, kind, STEEL_ZRO2, mu, cl, hist)
    f, t = out["f"], out["t"]
    scale = np.abs(f).sum()
    assert np.abs(f.sum(axis=0)).max() <= 1e-12 * scale
    moment = np.cross(pos, f).sum(axis=0) + t.sum(axis=0)
    assert np.abs(moment).max() <= 1e-12 * scale * np.abs(pos).max()


def test_compression_only_and_released_history(pressed_blocks):
    pos, vel, omg, xi_bar, kind, mu, cl, hist = pressed_blocks
    q, out = _run_pass(pos, vel, omg, xi_bar, kind, STEEL_ZRO2, mu, cl, hist)
    r = np.linalg.norm(pos[cl.pair_j] - pos[cl.pair_i], axis=1)
    apart = r >= q[cl.pair_i] + q[cl.pair_j]
    assert np.all(out["sigma"] >= 0.0) and np.all(out["sigma"][apart] == 0.0)
    assert np.all(out["hist"][apart] == 0.0)
    assert np.all(out["diss"] >= 0.0)


def _two(offset, velocity, kinds=(0, 0)):
    """Two automata: i at the origin, j at ``offset`` (m) moving with ``velocity`` (m/s)."""
    pos = np.array([[0.0, 0.0, 0.0], offset], float)
    vel = np.array([[0.0, 0.0, 0.0], velocity], float)
    cl = ContactList(np.full(2, D), skin=0.5 * D, group=np.array([0, 1]), exclude_same_group=True)
    cl.build(pos)
    return pos, vel, np.array(kinds, np.int32), cl


def test_smooth_entry_force_grows_linearly_from_zero():
    """|F| = S c_eff (q_a + q_b − r) with c_eff = c_a c_b/(c_a + c_b): no jump at r = q_a + q_b."""
    mu = np.zeros((2, 2))
    for r_over_d, expected_on in ((1.0 + 1e-12, False), (1.0, False), (1.0 - 1e-9, True),
                                  (0.99, True)):
        pos, vel, kind, cl = _two([r_over_d * D, 0, 0], [0, 0, 0], kinds=(0, 1))
        q, out = _run_pass(pos, vel, np.zeros((2, 3)), np.zeros(2), kind, STEEL_ZRO2, mu, cl,
                           np.zeros((1, 5)))
        c_a, c_b = STEEL_ZRO2[0, KC.C], STEEL_ZRO2[1, KC.C]
        expected = STEEL_ZRO2[0, KC.AREA] * c_a * c_b / (c_a + c_b) * max(0.0, D - r_over_d * D)
        assert (out["sigma"][0] > 0) == expected_on
        assert out["f"][1, 0] == pytest.approx(expected, rel=1e-6, abs=1e-30)
        assert out["f"][1, 0] >= 0.0            # repulsive or nothing, never attractive


def _collide(offset, velocity, mu_value, steps_per_period=400, freeze=False):
    """Leapfrog two steel automata through a collision; returns energies (J) and dissipation."""
    ktab = _ktab([(170e9, 79e9, 7800.0)])
    pos, vel, kind, cl = _two(offset, velocity, kinds=(0, 0))
    mass, inertia = ktab[0, KC.MASS], ktab[0, KC.INERTIA]
    k_contact = ktab[0, KC.AREA] * ktab[0, KC.C] / 2
    dt = math.pi * math.sqrt(mass / 2 / k_contact) / steps_per_period
    mu = np.full((1, 1), mu_value)
    omg, hist = np.zeros((2, 3)), np.zeros((1, 5))

    def energy():
        return 0.5 * mass * (vel ** 2).sum() + 0.5 * inertia * (omg ** 2).sum()

    start, dissipated, touched = energy(), 0.0, False
    for _ in range(40 * steps_per_period):
        _, out = _run_pass(pos, vel, omg, np.zeros(2), kind, ktab, mu, cl, hist, dt, freeze)
        hist = out["hist"]
        touched |= out["sigma"][0] > 0
        dissipated += out["diss"].sum()
        vel += dt * out["f"] / mass
        omg += dt * out["t"] / inertia
        pos += dt * vel
        if touched and out["sigma"][0] == 0.0 and not hist.any():
            break
    assert touched and out["sigma"][0] == 0.0, "the pair must have met and separated"
    return start, energy(), dissipated, vel


def test_elastic_head_on_collision_conserves_energy():
    start, end, dissipated, vel = _collide([1.001 * D, 0, 0], [-20.0, 0, 0], 0.0)
    assert dissipated == 0.0
    assert end == pytest.approx(start, rel=1e-3)
    np.testing.assert_allclose(vel[1, 0] - vel[0, 0], 20.0, rtol=1e-3)   # relative rebound


@pytest.mark.parametrize("mu_value", [0.1, 0.5])
@pytest.mark.parametrize("freeze", [False, True])
def test_oblique_collision_with_friction_closes_the_energy_balance(mu_value, freeze):
    """Kinetic + rotational energy lost = energy dissipated by friction (and released
    springs) within the integrator's O((ω dt)²); friction must dissipate something."""
    start, end, dissipated, _ = _collide([0.9 * D, 0.5 * D, 0], [-20.0, 0.0, 0.0], mu_value,
                                         freeze=freeze)
    assert dissipated > 1e-3 * start
    assert end + dissipated == pytest.approx(start, rel=1e-3)
    assert end < start


def test_serial_twin_is_serial_and_bit_identical(pressed_blocks):
    """A system built with parallel=False runs the serial twins of the contact passes (a
    parallel region per step cost 20 ms on a loaded machine for a 3615-automaton scene with
    4 contacts, against 0.2 ms serial); each automaton's gather is the same code, so the
    twins agree to the last bit."""
    from mca.kernels import contact_pass as cp
    assert cp.contact_force_pass.targetoptions.get("parallel") is True
    assert not cp.contact_force_pass_serial.targetoptions.get("parallel")
    assert not cp.free_surface_contact_points_serial.targetoptions.get("parallel")
    pos, vel, omg, xi_bar, kind, mu, cl, hist = pressed_blocks
    q, out = _run_pass(pos, vel, omg, xi_bar, kind, STEEL_ZRO2, mu, cl, hist, freeze=True)
    q2 = np.empty(len(pos))
    cp.free_surface_contact_points_serial(xi_bar, kind, STEEL_ZRO2, q2)
    o = dict(f=np.zeros_like(out["f"]), t=np.zeros_like(out["t"]), diss=np.zeros_like(out["diss"]),
             hist=np.zeros_like(out["hist"]), sigma=np.zeros_like(out["sigma"]))
    cp.contact_force_pass_serial(pos, vel, omg, q2, kind, STEEL_ZRO2, mu, cl.ptr, cl.idx, cl.pair,
                                 hist, o["hist"], 1e-13, o["f"], o["t"], o["diss"], o["sigma"], True)
    assert np.array_equal(q, q2)
    for key in out:
        assert np.array_equal(out[key], o[key]), key
