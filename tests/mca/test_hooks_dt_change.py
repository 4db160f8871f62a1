"""A step size changed between ``advance`` calls (what substepping in a coupled run does).

The variable-step leapfrog kicks v^{n−1/2} → v^{n+1/2} over (dt_old + dt_new)/2, advances the
pair history over the *old* interval [t_{n−1}, t_n], and synchronises v^n with dt_old/2.
Reproduced: the analytic harmonic oscillator of two automata (relative coordinate
u(t) = u0 sin ωt (started from the rest shape: the shear law is incremental), ω² = 2k/m with the pair stiffness k measured by a finite difference of the
force, independent of the integrator), axially (central law) and transversely (the shear
law's history); a run that changes the step stays second order (error ratio ≈ 4 when both
steps halve), and the energy stays bounded when the step alternates.
"""
import numpy as np
import pytest
from conftest import D

from mca.materials import STEEL
from mca.system import Body, System

U0 = 1e-7 * D   # amplitude (m): small, so the lattice's geometric non-linearity is ~1e-7


def _pair(mode):
    """Two automata on x; 'axial' (central only) or 'transverse' (shear, no rotation)."""
    kw = dict(central_only=True) if mode == "axial" else dict(rotation="none")
    s = System([Body("pair", ((0, 0, 0), (1.5 * D, 0.5 * D, 0.5 * D)), STEEL, "sc", D)], **kw)
    assert s.n == 2 and s.n_pairs == 1
    return s


def _limit(s):
    """2/ω for a pair stiffness 2 M_p S/r, above the axial and the transverse one (s)."""
    return 2.0 / np.sqrt(4.0 * STEEL.p_wave_modulus * D / s.mass[0])


def _axial_stiffness(s):
    """k = −dF_b/du (N/m) by a central difference of the evaluated force (no step)."""
    x0 = s.positions.copy()
    h = 1e-9 * D
    f = []
    for sign in (1.0, -1.0):
        s.positions[1, 0] = x0[1, 0] + sign * h
        f.append(s.evaluate().force[1, 0])
    s.positions[:] = x0
    return -(f[0] - f[1]) / (2 * h)


def _run(mode, dt1, n1, dt2, n2, omega, axis):
    """u and u̇ at the end of n1 steps of dt1 then n2 of dt2, started on u0 sin ωt."""
    s = _pair(mode)
    s.set_dt(dt1)
    # the stored velocity is v^{−1/2} = u̇(−dt1/2) of the analytic motion
    vhalf = U0 * omega * np.cos(0.5 * omega * dt1)
    s.half_step_velocities[0, axis] = -0.5 * vhalf
    s.half_step_velocities[1, axis] = 0.5 * vhalf
    s.advance(n1)
    s.set_dt(dt2)
    s.advance(n2)
    x0 = 0.0 if axis != 0 else D
    u = s.positions[1, axis] - s.positions[0, axis] - x0
    v = s.velocities()
    return u, v[1, axis] - v[0, axis], s.t


@pytest.mark.parametrize("mode,axis", [("axial", 0), ("transverse", 1)])
def test_two_step_sizes_follow_the_analytic_oscillator_to_second_order(mode, axis):
    s = _pair(mode)
    # transverse: the tangential spring k_t = (G_a + G_b) S / r on the slip (mca-model §4)
    k = _axial_stiffness(s) if axis == 0 else 2.0 * STEEL.G * D * D / D
    omega = np.sqrt(2.0 * k / s.mass[0])
    period = 2 * np.pi / omega
    errs = []
    for level in (1, 2):
        dt1, dt2 = period / 40 / level, period / 40 / level * 0.55
        n1, n2 = 13 * level, 31 * level
        u, ud, t = _run(mode, dt1, n1, dt2, n2, omega, axis)
        exact_u, exact_ud = U0 * np.sin(omega * t), U0 * omega * np.cos(omega * t)
        errs.append(np.hypot(u - exact_u, (ud - exact_ud) / omega) / U0)
    ratio = errs[0] / errs[1]
    # measured: errors 2.10e-3 -> 5.25e-4 (ratio 3.997) axially and transversely; before
    # the fix (first kick over dt2, history over dt2, v^n with dt2/2) 2.99e-2 -> 1.53e-2
    # (ratio 1.95) axially and 5.28e-2 -> 2.90e-2 (1.82) transversely: first order
    assert 3.7 < ratio < 4.3, (errs, ratio)


def _energy_fluctuation(alternate, n_changes=400):
    """max |E/E0 − 1| of the transverse pair over 400 × 3 steps of 0.2 × the limit, the step
    alternating with 0.45 × that every 3 steps when ``alternate``."""
    s = _pair("transverse")
    dt = 0.2 * _limit(s)
    s.set_dt(dt)
    s.half_step_velocities[1] = (0.3, 1.0, 0.0)
    s.half_step_velocities[0] = (-0.3, -1.0, 0.0)
    s.advance(1)
    e0 = s.energies()["total"]
    dev = []
    for k in range(n_changes):
        s.set_dt(dt if (k % 2 == 0 or not alternate) else 0.45 * dt)
        s.advance(3)
        dev.append(s.energies()["total"] / e0 - 1.0)
    return np.abs(dev).max()


def test_energy_stays_bounded_when_the_step_alternates():
    """The leapfrog's energy oscillates with an amplitude ∝ dt²; alternating between dt and
    0.45 dt must not do worse than dt throughout."""
    const, alternating = _energy_fluctuation(False), _energy_fluctuation(True)
    # measured: constant 0.0112, alternating 0.0092 (ratio 0.82); before the fix the
    # alternating run reached 0.049 (4.4x the constant-step one)
    assert alternating < 1.0 * const, (alternating, const)
