"""Kinematic step limit, redo of chunks that outran the contact list, impact-speed validity.

Reproduces: the head-on impact of two equal elastic blocks (1D theory: rebound without
interpenetration, energy conserved) at closing speeds where the elastic step alone let
automata outrun the contact list (issue: 34 unhandled overruns at 2000 m/s, 143 at 3000 m/s,
blocks passing through each other at 20000 m/s with exit 0).
"""
import numpy as np
import pytest

from mca import limits
from mca.errors import InputError, NumericalError
from mca.materials import STEEL
from mca.system import Body, System

D = 1e-3


def _blocks(speed, edge=2, velocity=True):
    """Two SC steel cubes of (edge+1)³ automata, the upper one 0.1 d above, closing at
    ``speed`` (m/s) given as initial body velocities (``velocity``) or set afterwards."""
    e = edge * D
    v = (0, 0, speed / 2) if velocity else (0, 0, 0)
    lower = Body("lower", ((0, 0, 0), (e, e, e)), STEEL, "sc", D, velocity=v)
    upper = Body("upper", ((0, 0, e + 1.1 * D), (e, e, 2 * e + 1.1 * D)), STEEL, "sc", D,
                 velocity=tuple(-c for c in v))
    s = System([lower, upper], rotation="explicit")
    if not velocity:
        up = s.body_of == 1
        s.half_step_velocities[~up, 2] = speed / 2
        s.half_step_velocities[up, 2] = -speed / 2
    s.set_dt(0.25 * s.stable_dt())
    return s


def _run_to_separation(s, max_steps=3000):
    """Advance until the blocks touched and are apart again; returns (E_peak/E0, E_end/E0)."""
    e = s.energies()
    e0 = e["total"] + e["dissipated"]
    peak, touched, steps = e0, False, 0
    while steps < max_steps:
        s.advance(10)
        steps += 10
        e = s.energies()
        peak = max(peak, e["total"] + e["dissipated"])
        touched |= e["elastic_contact"] > 0
        if touched and e["elastic_contact"] == 0:
            break
    return peak / e0, (e["total"] + e["dissipated"]) / e0


def _gap(s):
    """Lowest automaton of the upper block minus highest of the lower (m); < 0: passed."""
    z, up = s.positions[:, 2], s.body_of == 1
    return z[up].min() - z[~up].max()


def test_kinematic_limit_formula_and_composition():
    """The step in use is min(set_dt's step, fraction·(skin/2)/v_max) of the members."""
    s = _blocks(3000.0)
    cl = s.contacts
    v_max = np.linalg.norm(s.half_step_velocities[cl.members], axis=1).max()   # 1500 m/s
    expected = limits.KINEMATIC_FRACTION * (cl.skin / 2) / v_max
    assert s.kinematic_dt() == pytest.approx(expected, rel=1e-12)
    assert s.kinematic_dt() < s.dt                     # 8.3e-9 s < 2.85e-8 s: motion governs
    s.advance(1)
    assert s.dt <= expected                            # lowered before the first step
    assert s.time_step_summary()["governing"] == "kinematic"
    rest = _blocks(1.0)                                # 1 m/s: the elastic step governs
    rest.advance(1)
    assert rest.dt == rest.time_step_summary()["requested_dt"]
    assert rest.time_step_summary()["governing"] == "elastic"


def test_no_contacts_no_kinematic_limit():
    """A single body in free flight: linked laws see relative motion only, no limit."""
    s = System([Body("b", ((0, 0, 0), (2 * D,) * 3), STEEL, "sc", D, velocity=(3000.0, 0, 0))])
    assert s.kinematic_dt() == np.inf


def test_fast_impact_rebounds_without_tunnelling_energy_balanced():
    """3000 m/s (impact strain 0.25): rebound, the blocks end apart on their own sides,
    every overrun redone. Measured: peak E/E0 1.000697, final 1.000581 (edge 2), gap
    +1.08e-3 m, 1 redo; bounds 3x the deviations (they were 5e-3)."""
    s = _blocks(3000.0)
    peak, final = _run_to_separation(s)
    assert _gap(s) > 0.5 * D
    v = s.velocities()[:, 2]
    assert v[s.body_of == 1].mean() > 0 and v[s.body_of == 0].mean() < 0   # moving apart
    assert peak < 1.0021 and abs(final - 1) < 1.75e-3
    assert s.contact_redos == s.contact_skin_overruns


def test_outrun_chunks_are_redone_not_counted(monkeypatch):
    """Without the kinematic limit (fraction patched to 4: the elastic step governs, as the
    old code ran) the list is outrun and every such chunk is redone from the saved state
    with a fresh list; the impact stays sound. Measured: 4 overruns, 4 redos, peak E/E0
    1.000000 (never above the start), final 0.998965; bounds 3x the deviation (the peak's
    was 5e-3, the final unchecked)."""
    monkeypatch.setattr(limits, "KINEMATIC_FRACTION", 4.0)
    s = _blocks(3000.0)
    peak, final = _run_to_separation(s)
    assert s.contact_skin_overruns > 0                  # the situation the redo exists for
    assert s.contact_redos == s.contact_skin_overruns
    assert _gap(s) > 0.5 * D and peak < 1.0 + 3.1e-3 and abs(final - 1) < 3.1e-3


def test_an_outrun_that_cannot_be_redone_stops_with_a_numerical_error(monkeypatch):
    """No redo allowed: the run stops naming the step, the automaton and its speed."""
    monkeypatch.setattr(limits, "KINEMATIC_FRACTION", 4.0)
    monkeypatch.setattr(System, "MAX_CONTACT_REDOS", 0)
    s = _blocks(3000.0)
    with pytest.raises(NumericalError, match=r"step \d+.*automaton #\d+ of body .* speed"):
        _run_to_separation(s)


def test_initial_speeds_outside_the_model_are_refused():
    """Closing speed above 2·MAX_IMPACT_STRAIN·c_P (3570 m/s for steel) refused by System."""
    limit = limits.max_impact_speed(STEEL)
    assert limit == pytest.approx(2 * limits.MAX_IMPACT_STRAIN * STEEL.v_p, rel=1e-12)
    with pytest.raises(InputError, match="velocity of bodies 'lower'/'upper'.*3570 m/s"):
        _blocks(20000.0)
    _blocks(0.99 * limit)                               # accepted


def test_impact_strain_of_two_materials():
    """1D impedance split: ε_a = V Z_b/((Z_a+Z_b) c_a); equal materials V/(2 c_P)."""
    soft = STEEL.__class__(K=STEEL.K / 4, G=STEEL.G / 4, rho=STEEL.rho)
    assert limits.impact_strain(1000.0, STEEL) == pytest.approx(1000 / (2 * STEEL.v_p))
    z_s, z_t = STEEL.rho * STEEL.v_p, soft.rho * soft.v_p
    assert limits.impact_strain(1000.0, soft, STEEL) == pytest.approx(
        1000 * z_s / ((z_s + z_t) * soft.v_p))
    assert limits.max_impact_speed(STEEL, soft) == pytest.approx(
        limits.MAX_IMPACT_STRAIN / limits.impact_strain(1.0, soft, STEEL))
