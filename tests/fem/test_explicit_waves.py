"""Plane P waves in a steel bar with lateral rollers (uniaxial strain, 1D wave theory).

* Arrival: the 50 %-rise of the far-end velocity, minus the half-sine's own T/6, against
  L / vP (the issue's 1 %). Structured P1 tets at h = L/80 give +0.5 %: the remaining
  error is the lumped-mass/central-difference dispersion of the pulse's onset, which
  decreases with h (measured: +1.9 % at h = L/40, +0.54 % at L/80, +0.42 % at L/100).
* Absorbing end (Lysmer–Kuhlemeyer): the dashpot is exact for plane P and S waves at
  normal incidence, so the reflected energy is only the discretisation's, second order in
  h: measured P 0.30 % at h = L/40, 0.023 % at L/80; S (x, z held on the lateral faces,
  y free: a plane S wave) 0.77 % at L/40, 0.18 % at L/80. Bounds are 3x the L/40 values.
* Fixed end: total reflection, R = -1 for velocity, so the wall feels twice the incident
  stress (reaction peak = 2 p A, within the dispersion of the pulse, 2 %), and no energy
  leaves the bar.
"""
import numpy as np
import pytest
from mpi4py import MPI

from fem import bcs
from fem.studies import bar_conditions, bar_mesh, p_wave_arrival_time, reflection_energy_ratio


def test_p_wave_arrival_within_one_percent():
    r = p_wave_arrival_time(1.0 / 80)
    assert abs(r["error"]) < 0.01
    assert r["reference"] == pytest.approx(1.0 / 6020.2, rel=1e-3)


@pytest.mark.slow
def test_p_wave_arrival_converges_with_h():
    errs = [abs(p_wave_arrival_time(h)["error"]) for h in (1 / 40, 1 / 80, 1 / 160)]
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.005


@pytest.mark.parametrize("wave, measured", [("P", 0.0030), ("S", 0.0077)])
def test_absorbing_end_reflects_only_the_discretisation_error(wave, measured):
    """Normal incidence on the Lysmer–Kuhlemeyer end, h = L/40: reflected/incident energy
    measured 0.30 % (P), 0.77 % (S); bound 3x. The dashpots take exactly the energy that
    left (measured to 2e-16: the linear path conserves its discrete energy exactly)."""
    r = reflection_energy_ratio("absorbing", mesh_size=1.0 / 40, wave=wave)
    assert 0.0 < r["ratio"] < 3.0 * measured
    assert r["absorbed"] == pytest.approx(r["incident"] - r["reflected"], rel=1e-12)


def test_fixed_end_keeps_a_plane_s_wave():
    """The S set-up is a closed system with a fixed end: all the energy stays (round-off),
    so what the absorbing end loses is its dashpots' doing."""
    r = reflection_energy_ratio("fixed", mesh_size=1.0 / 40, wave="S")
    assert r["ratio"] == pytest.approx(1.0, abs=1e-9)     # measured 1 + 4e-16


@pytest.mark.slow
@pytest.mark.parametrize("wave", ["P", "S"])
def test_absorbing_reflection_is_a_discretisation_error(wave):
    """Halving h divides the reflected energy by ~4 or more (measured P 13x, S 4.2x from
    L/40 to L/80): the boundary itself is exact for normal incidence."""
    coarse, fine = (reflection_energy_ratio("absorbing", mesh_size=h, wave=wave)["ratio"]
                    for h in (1.0 / 40, 1.0 / 80))
    assert fine < coarse / 3.0


def _mid_bar_velocity(far_end, h=1.0 / 40):
    """Mean x-velocity of the nodes at x = L/2 over 0 < t < 1.5 L/vP + T (incident pulse,
    then the reflected one), and the wall reaction history for a fixed end."""
    from fem.explicit import STEEL, ExplicitSolver

    msh = bar_mesh(MPI.COMM_SELF, 1.0, 0.1, h)
    ft, ids = bcs.box_facet_tags(msh)
    s = ExplicitSolver(msh, STEEL, bar_conditions(far_end, 40e-6), ft, ids)
    dt = 0.8 * s.stable_dt()
    mid = s.locate_nodes(lambda x: np.isclose(x[0], 0.5))
    trace = []
    while s.t < 1.5 / STEEL.vP + 40e-6:
        s.advance(dt)
        reaction = s.reaction("x-max")[0] if far_end == "fixed" else 0.0
        trace.append((s.t, s.node_velocities(mid)[:, 0].mean(), reaction))
    trace = np.array(trace)
    split = 1.0 / STEEL.vP + 20e-6          # incident passed x = L/2, reflection not yet back
    incident, reflected = trace[trace[:, 0] < split, 1], trace[trace[:, 0] >= split, 1]
    return incident, reflected, trace


def test_fixed_end_reflects_fully():
    r = reflection_energy_ratio("fixed", mesh_size=1.0 / 40)
    assert r["ratio"] == pytest.approx(1.0, abs=1e-9)   # nothing leaves: conserved to round-off
    incident, reflected, trace = _mid_bar_velocity("fixed")
    # velocity reflection coefficient -1 (the pulse comes back inverted), within the 3 % the
    # extra travel of L changes the dispersive peak
    assert reflected.min() / incident.max() == pytest.approx(-1.0, abs=0.03)
    # the wall carries a compressive reaction peaking near twice the incident p A = 1e4 N
    # (+5 % is the dispersive overshoot of the discrete pulse peak at this h)
    assert trace[:, 2].min() < 0 and -trace[:, 2].min() / 2e4 == pytest.approx(1.0, abs=0.08)


def test_absorbing_end_returns_no_pulse():
    incident, reflected, _ = _mid_bar_velocity("absorbing")
    # measured: the largest velocity after the split is 3.7 % of the incident peak (an
    # energy ratio of 0.3 % is an amplitude of ~5 %: this bound is already 1.35x)
    assert np.abs(reflected).max() < 0.05 * incident.max()


def _point_pulse_energy_left(absorbing, n=12, t_end=150e-6):
    """Lamb-type set-up (design/mca-model.md §8): the seed's 5 us sine dome as a point force
    at the centre of the free top of a steel block 0.1 x 0.1 x 0.05 m; returns the energy
    left in the block at t_end over the energy the force put in."""
    from dolfinx import mesh

    from fem.explicit import STEEL, ExplicitSolver

    L, H = 0.1, 0.05
    msh = mesh.create_box(MPI.COMM_SELF, [np.array([-L / 2, -L / 2, -H]), np.array([L / 2, L / 2, 0])],
                          [n, n, n // 2])
    ft, ids = bcs.box_facet_tags(msh)
    sides = ("x-min", "x-max", "y-min", "y-max", "z-min")
    s = ExplicitSolver(msh, STEEL, [bcs.Absorbing(f) for f in sides] if absorbing else [], ft, ids)
    top = s.locate_nodes(lambda x: (np.abs(x[0]) < 1e-9) & (np.abs(x[1]) < 1e-9)
                         & (np.abs(x[2]) < 1e-9))
    pulse = bcs.sine_dome(1e4, 5e-6)
    dt = 0.8 * s.stable_dt()
    while s.t < t_end:
        s.set_nodal_forces(top, [[0.0, 0.0, -pulse(s.t)]])
        s.advance(dt)
    e = s.energies()
    return (e["kinetic"] + e["stored_elastic"]) / e["external_work"]


def test_absorbing_box_behaves_like_a_half_space():
    """P, S and Rayleigh waves from a surface point pulse leave through the Lysmer–Kuhlemeyer
    faces (oblique incidence included: measured 0.63 % left at n = 12, 0.3 % at n = 20,
    after ~5 S-wave crossings; bound 3x the n = 12 value), while the same block with free
    faces keeps all of it (conservation)."""
    assert _point_pulse_energy_left(True) < 0.019
    assert _point_pulse_energy_left(False) == pytest.approx(1.0, abs=1e-6)
