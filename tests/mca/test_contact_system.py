"""Contacts compiled into the System step (KernelConfig.contact): two steel FCC blocks.

Impact (frictionless, explicit rotation, dt = dt_stable/4): total energy (kinetic + elastic,
contact springs included, + dissipated) must never exceed the initial by more than 0.5 %
(issue 3), momentum conserved to round-off. Measured with this set-up: peak excess 0.06 %
at 100 m/s and 0.21 % at 500 m/s.
Slow approach at 1 m/s: the first contact stress is at most c_eff·V·dt (the overlap of one
step: no jump at entry), no pair ever pulls, and once the blocks rebounded apart the
momentum of each block is constant (no force left between them).
"""
import numpy as np
import pytest

from mca.materials import STEEL
from mca.kernels import kinds as KC
from mca.materials import Material
from mca.shapes import Box
from mca.system import Body, System

D = 1e-9
EDGE = 6


def _blocks(speed, gap=0.1, material=STEEL, shift=(0.0, 0.0), side_speed=0.0, **kw):
    """Two EDGE·d steel cubes, facing layers in registry (1 + gap)·d apart, closing at
    ``speed`` m/s (and sliding past each other at ``side_speed`` along x)."""
    lower = Body("lower", Box((0, 0, 0), (EDGE * D, EDGE * D, EDGE * D)), material, "fcc", D,
                 velocity=(side_speed / 2, 0, speed / 2))
    probe = System([lower], parallel=False)
    z0 = probe.positions[:, 2].max() + (1 + gap) * D
    x0, y0 = shift[0] * D, shift[1] * D
    upper = Body("upper", Box((x0, y0, z0), (x0 + EDGE * D, y0 + EDGE * D, z0 + EDGE * D)),
                 material, "fcc", D, velocity=(-side_speed / 2, 0, -speed / 2))
    return System([lower, upper], **kw)


def _total(e):
    return e["total"] + e["dissipated"]


# energy created at the peak, measured: 4.4e-4 (100 m/s), 1.9e-3 (500 m/s); bounds ~3x
@pytest.mark.parametrize("speed, created", [(100.0, 1.4e-3), (500.0, 5e-3)])
def test_head_on_impact_no_energy_created_momentum_conserved(speed, created):
    system = _blocks(speed)
    assert system.physics().kernel.contact
    system.set_dt(0.25 * system.stable_dt())
    start = _total(system.energies())
    p0 = system.momentum()
    p_scale = 0.5 * system.mass.sum() * speed / 2        # |p| of one block
    peak, touched, apart = start, False, 0
    for _ in range(150):
        system.advance(10)
        e = system.energies()
        peak = max(peak, _total(e))
        assert np.isfinite(system.positions).all() and np.isfinite(_total(e))
        in_contact = e["elastic_contact"] > 0
        touched |= in_contact
        apart = apart + 1 if touched and not in_contact else 0
        if apart >= 10:
            break
    assert touched and apart >= 10, "the blocks must meet and separate"
    assert system.contact_skin_overruns == 0       # the Verlet list was never outrun
    assert peak <= (1.0 + created) * start
    np.testing.assert_allclose(system.momentum(), p0, rtol=0, atol=1e-12 * p_scale)
    upper = system.body_of == 1
    assert system.velocities()[upper, 2].mean() > 0          # they rebound


def test_slow_approach_smooth_entry_and_no_attraction_after_separation():
    speed = 1.0
    system = _blocks(speed, gap=0.002)
    system.set_dt(0.5 * system.stable_dt())
    c_eff = system.ktab[0, KC.C] / 2                         # two equal kinds
    bound = c_eff * speed * system.dt * 1.01                 # overlap of one step, V·dt
    upper = system.body_of == 1
    m_upper = system.mass[upper][:, None]
    first, apart, p_sep = None, 0, None
    for step in range(3000):
        system.advance(1)
        snap = system.evaluate()
        sigma = snap.contact_sigma
        assert (sigma >= 0).all()
        # the contacts push the upper block up, never pull it down
        assert snap.contact_force[upper, 2].sum() >= 0.0
        if first is None and (sigma > 0).any():
            first = step
            assert sigma.max() <= bound, (sigma.max(), bound)
        if first is not None and not (sigma > 0).any():
            apart += 1
            assert not snap.contact_force.any()              # exactly no force when apart
            p = (m_upper * snap.velocity[upper]).sum(axis=0)
            if p_sep is None:
                p_sep = p
            if apart >= 50:
                break
        else:
            apart, p_sep = 0, None
    assert first is not None and apart >= 50
    assert p[2] > 0                                          # moving away
    np.testing.assert_allclose(p, p_sep, rtol=0, atol=1e-10 * np.abs(p_sep).max())


def test_friction_torques_oblique_impact_explicit_rotation():
    """Oblique impact with μ = 0.5: friction dissipates (> 0), spins the automata, and the
    contact torques keep the angular momentum (the force acts at the contact point):
    angular momentum and momentum conserved to round-off; no energy created."""
    rough = Material(K=STEEL.K, G=STEEL.G, rho=STEEL.rho, friction=0.5, name="rough steel")
    system = _blocks(100.0, material=rough, side_speed=200.0, shift=(0.0, 0.0))
    np.testing.assert_array_equal(system.mu_table, 0.5)
    system.set_dt(0.25 * system.stable_dt())
    start = _total(system.energies())
    p0, L0 = system.momentum(), system.angular_momentum()
    L_scale = np.linalg.norm(system.positions, axis=1).max() * system.mass.sum() * 100.0
    peak = start
    for _ in range(60):
        system.advance(10)
        e = system.energies()
        peak = max(peak, _total(e))
    assert e["dissipated"] > 0
    assert peak <= (1.0 + 1e-12) * start    # measured: never above the start (friction from entry)
    np.testing.assert_allclose(system.momentum(), p0, rtol=0,
                               atol=1e-12 * system.mass.sum() * 100.0)
    np.testing.assert_allclose(system.angular_momentum(), L0, rtol=0, atol=1e-10 * L_scale)


def test_single_body_compiles_no_contacts():
    lone = System([Body("block", Box((0, 0, 0), (4 * D, 4 * D, 4 * D)), STEEL, "fcc", D,
                        velocity=(3.0, 0, 0))])
    phys = lone.physics()
    assert not phys.kernel.contact and not phys.reasons["contact"][0]
    assert "single continuous body" in phys.reasons["contact"][1]
    key = phys.kernel.key()
    assert len(key) == 10 and "contact" not in key           # 11 before external_pressure went
    assert not lone.kernels().contact
    lone.set_dt(0.5 * lone.stable_dt())
    lone.advance(20)
    assert lone.contacts is None and lone._contacts is None  # nothing allocated
    # forcing contacts on a single body changes nothing (no pair between bodies)
    forced = System([Body("block", Box((0, 0, 0), (4 * D, 4 * D, 4 * D)), STEEL, "fcc", D,
                          velocity=(3.0, 0, 0))], contact=True)
    assert forced.physics().kernel.contact
    assert forced.physics().reasons["contact"][1] == "forced on by request"
    forced.set_dt(lone.dt)
    forced.advance(20)
    np.testing.assert_array_equal(forced.positions, lone.positions)
    assert forced.contacts.count == 0


def test_checkpoint_restores_contact_list_and_history():
    rough = Material(K=STEEL.K, G=STEEL.G, rho=STEEL.rho, friction=0.3, name="rough steel")
    system = _blocks(100.0, material=rough, side_speed=100.0)
    system.set_dt(0.25 * system.stable_dt())
    for _ in range(40):                      # contact after 40 steps (measured); bounded
        if system.energies()["elastic_contact"] > 0:
            break
        system.advance(5)
    assert system.energies()["elastic_contact"] > 0
    system.advance(3)
    state = system.checkpoint()
    assert np.abs(state["contact_history"][:, :3]).max() > 0    # friction springs loaded
    system.advance(40)
    reference = system.positions.copy()
    system.restore(state)
    system.advance(40)
    np.testing.assert_array_equal(system.positions, reference)


@pytest.mark.parametrize("cells", [8, 9])
def test_sliding_blocks_nearest_cross_pair_is_as_placed(cells):
    """hybrid.scenes_demo.sliding_blocks puts the nearest cross pair at 0.99 d whatever the
    parity of the facing FCC layers (it used to assume offset layers: 0.707 d overlap)."""
    from hybrid.scenes_demo import sliding_blocks
    s = sliding_blocks(cells)
    up = s.body_of == 1
    p = s.positions
    nearest = min(np.linalg.norm(p[~up] - x, axis=1).min() for x in p[up])
    assert nearest == pytest.approx(0.99 * D, rel=1e-9)
