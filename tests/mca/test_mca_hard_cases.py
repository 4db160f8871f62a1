"""Hard cases of the automata that must stay stable (issue 10): each runs with bounded
energy or is refused with a message — never a NaN, never a silent blow-up.

Covered here (MCA only; the FEM and hybrid cases are in tests/fem/test_fem_hard_cases.py and
tests/hybrid/test_hard_cases.py):

1. long-run energy drift of a free block with explicit rotation (10⁵ steps; 10⁶ slow);
2. stiff contrast across a bonded interface (steel/ZrO2 coating, a 100:1 modulus
   contrast) with a pulse crossing it at the stable step itself;
4. the step at 0.95 of the stable limit (runs) — above it set_dt refuses, naming the limit
   (tests/mca/test_stable_step.py::test_step_above_limit_is_refused_with_the_limit; that
   1.05 × the exact limit diverges is test_step_above_the_exact_limit_blows_up_and_the_
   shipped_step_does_not there);
5. a bond-breaking cascade (a pre-stretched notched plate let go: the crack runs);
6. large rigid rotations: a free block spinning three turns about an oblique axis;
9. ν = 0.49 (nearly incompressible lattice).

Already covered elsewhere and not repeated: rigid 90° turns give zero force
(tests/mca/test_invariants.py), a prestressed block turned by 90° keeps its stress
(same file), the stable bound of a two-material group and of pressed contacts above the
dense eigenvalue (tests/mca/test_stable_step.py), the notched bar breaking at its notch
(tests/mca/test_fracture_engine.py), impacts up to 3000 m/s and the refusal above 3570 m/s
(tests/mca/test_kinematic_limit.py, tests/hybrid/test_cli_impact.py).

Energies are built from System.energies() (the elastic energy of the force laws,
mca/diagnostics.py: a function of the state, not the step's bookkeeping) and the stored
velocities: ``conserved_energy`` pairs the half-step velocities on either side of x^n, the
quantity the leapfrog conserves exactly for linear forces, so that what it shows is the
nonlinear terms' and the step's, not the O((ω dt)²) fluctuation of synchronised velocities.
"""
import numpy as np
import pytest
from conftest import D, block
from test_stable_step import exact_lambda

from mca.errors import InputError
from mca.materials import STEEL, ZRO2, Material
from mca.system import Body, System


# ---------------------------------------------------------------- 1. long-run drift
def _vibrating_block(amplitude, factor=0.5):
    """SC steel block of 5³ automata (d = 1 mm), explicit rotation, a smooth shear and
    spin field of ``amplitude`` m/s (strain ≈ amplitude / v_S), no net momentum."""
    s = block("sc", 4, rotation="explicit", parallel=False)
    s.set_dt(factor * s.stable_dt())
    x = s.positions
    L = 4 * D
    s.half_step_velocities[:, 0] = amplitude * np.sin(np.pi * x[:, 1] / L)
    s.half_step_velocities[:, 2] = 0.5 * amplitude * np.sin(np.pi * x[:, 0] / L)
    s.angular_velocities[:, 1] = 50 * amplitude * np.cos(np.pi * x[:, 2] / L)
    s.half_step_velocities[:] -= s.momentum() / s.mass.sum()
    return s


def conserved_energy(s):
    """The leapfrog's conserved energy at the current state: ½ m v^{n−1/2}·v^{n+1/2}
    + ½ J ω^{n−1/2}·ω^{n+1/2} + U(x^n), exactly conserved for linear forces (its
    fluctuation and drift come from the nonlinear terms only; the synchronised-velocity
    energies()["total"] fluctuates 5× more). Takes one step."""
    v0, w0 = s.half_step_velocities.copy(), s.angular_velocities.copy()
    elastic = s.energies()["elastic"]
    s.advance(1)
    kinetic = (0.5 * (s.mass[:, None] * v0 * s.half_step_velocities).sum()
               + 0.5 * (s.inertia[:, None] * w0 * s.angular_velocities).sum())
    return kinetic + elastic


def noise_energy_deviation(s, rng, samples, every):
    """max |E/E0 − 1| (E: conserved_energy) of ``s`` started from 1e-3 m/s (and 1e-3/d
    rad/s) noise, sampled ``samples`` times every ``every`` steps at its current dt."""
    s.half_step_velocities[:] = 1e-3 * rng.standard_normal((s.n, 3))
    s.angular_velocities[:] = 1e-3 * rng.standard_normal((s.n, 3)) / D
    e0 = conserved_energy(s)
    dev = []
    for _ in range(samples):
        s.advance(every - 1)
        dev.append(conserved_energy(s) / e0 - 1.0)
    return float(np.abs(dev).max())


def energy_drift(steps, amplitude=5.0, every=50, factor=0.5):
    """(drift, slope per step, spread) of E/E0 − 1 (E: conserved_energy) sampled every
    ``every`` steps: the drift is the least-squares slope times ``steps`` (the bounded
    fluctuation, ``spread`` its standard deviation, averages out of it; a secular growth
    does not)."""
    s = _vibrating_block(amplitude, factor)
    s.advance(every)
    e0 = conserved_energy(s)
    rel = []
    for _ in range(steps // every):
        s.advance(every - 1)
        rel.append(conserved_energy(s) / e0 - 1.0)
    rel = np.array(rel)
    assert np.isfinite(rel).all()
    t = every * np.arange(1, len(rel) + 1)
    slope = np.polyfit(t, rel, 1)[0]
    return slope * steps, slope, rel.std()


def test_energy_drift_over_1e5_steps_with_explicit_rotation():
    """Regression of two defects of the linked pairs' tangential law, each a secular
    growth of this block's energy (5 m/s, strain ≈ 5/v_S = 1.6e-3) over 10⁵ steps:
    the histories carried by a projection, a twist and the increment in that order (not
    time-reversible): +8.9e-3, accelerating (2.7e-2 in 2·10⁵; at 1 m/s +2.6e-2 in 10⁶, +41 %
    in 4·10⁶); carried reversibly but without the normal pull of the spring (its energy
    |τ|² S r / (2 (G_a + G_b)) depends on r at a fixed angle; the lattice vibration pumped
    it): +8.2e-4. Now: drift −8.9e-5, spread 3.3e-5."""
    drift, slope, spread = energy_drift(100_000)
    print(f"drift over 1e5 steps {drift:.2e} (slope {slope:.2e}/step), spread {spread:.2e}")
    assert abs(drift) < 2.7e-4
    assert spread < 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("amplitude, bound", [(1.0, 9e-4), (5.0, 0.02)])
def test_energy_drift_over_1e6_steps_with_explicit_rotation(amplitude, bound):
    """10⁶ steps at dt_stable/2. Measured drift: 1 m/s 3.1e-4 (slope 3.1e-10/step), 5 m/s
    6.6e-3 (spread 2.0e-3), growing faster than the steps (5 m/s: 8.9e-5 in 10⁵). With its
    normal pull the linked pairs' law conserves energy in continuous time; what is left is
    the step's, and it falls steeply with dt (next test). (Without the pull: 2.9e-4 and
    1.5e-2.)"""
    drift, slope, spread = energy_drift(1_000_000, amplitude)
    print(f"{amplitude} m/s: drift over 1e6 steps {drift:.2e} (slope {slope:.2e}/step), "
          f"spread {spread:.2e}")
    assert abs(drift) < bound


@pytest.mark.slow
def test_long_run_drift_is_a_step_error():
    """The same physical time (3·10⁵ steps of dt_stable/2) at half the step: the drift
    falls from 8.2e-4 to 8.7e-5 (×9.4, about dt^3.2) — a step error, not an energy
    source of the model. Bound: at least ×5."""
    coarse = energy_drift(300_000, every=50, factor=0.5)[0]
    fine = energy_drift(600_000, every=100, factor=0.25)[0]
    print(f"drift at dt_stable/2 {coarse:.2e}, at dt_stable/4 {fine:.2e}")
    assert abs(coarse) > 5 * abs(fine)


# ---------------------------------------------------------------- 2. stiff contrast
SOFT_100 = Material(K=STEEL.K / 100, G=STEEL.G / 100, rho=STEEL.rho, name="steel/100")
GAP = 1.05      # first coating layer 1.05 d above the substrate's top (interface bonds ≠ d)


def _coated(coating, n_sub=8, n_coat=8, width=3, parallel=False):
    """SC steel substrate under an SC coating of ``coating``, one linked group (Body.group):
    (width+1)² columns, n_sub + 1 and n_coat layers; the interface bonds have rest length
    1.05 d (lattice.interface_bonds)."""
    z0 = (n_sub + GAP) * D
    w = width * D
    sub = Body("substrate", ((0, 0, 0), (w, w, n_sub * D)), STEEL, "sc", D, group="g")
    coat = Body("coating", ((0, 0, z0), (w, w, z0 + (n_coat - 1) * D)), coating, "sc", D,
                group="g", origin=(0, 0, z0))
    return System([sub, coat], rotation="explicit", parallel=parallel)


def _pulse_up(s, amplitude=1.0, width=1.5 * D):
    """A compressional packet in the substrate, v_z = A exp(−((z − z_c)/w)²) centred 3 d
    below the interface, moving up (its half travelling down reflects off the free bottom
    and follows): it crosses the interface into the coating."""
    z = s.positions[:, 2]
    sub_top = z[s.kind == 0].max()
    zc = sub_top - 3 * D
    s.half_step_velocities[:, 2] = amplitude * np.exp(-((z - zc) / width) ** 2) * (s.kind == 0)
    s.half_step_velocities[:] -= s.momentum() / s.mass.sum()


def pulse_across_interface(coating, steps=3000, every=20):
    """(max |E/E0 − 1| with E = conserved_energy, largest share of E0 that the coating's
    kinetic energy reached, dt / stable_dt) of a pulse crossing the bonded interface at the
    stable step itself."""
    s = _coated(coating)
    assert s.n_interface_bonds == 16
    s.set_dt(s.stable_dt())
    _pulse_up(s)
    s.advance(every)
    e0 = conserved_energy(s)
    coat = s.kind == 1
    dev, share = [], []
    for _ in range(steps // every):
        s.advance(every - 1)
        dev.append(conserved_energy(s) / e0 - 1.0)
        v = s.velocities()
        share.append(0.5 * (s.mass[coat, None] * v[coat] ** 2).sum() / e0)
    return np.abs(dev).max(), max(share), s.dt / s.stable_dt()


@pytest.mark.parametrize("coating, bound, crossed", [(ZRO2, 3e-5, 0.25), (SOFT_100, 3e-5, 0.08)])
def test_pulse_across_a_bonded_stiff_contrast_at_the_stable_step(coating, bound, crossed):
    """Steel/ZrO2 (E 206/79 GPa) and steel/(steel/100) bonded by Body(group=...), dt =
    stable_dt() exactly (the rigorous bound of mca/stable.py, interface bonds included): a
    1 m/s packet crosses the interface and the leapfrog's conserved energy stays put.
    Measured max |ΔE/E0| over 3000 steps: ZrO2 1.3e-5, 100:1 9.9e-6; the coating's kinetic
    energy reached 0.56 / 0.18 of E0 (the packet got across; the bounds below are half)."""
    dev, share, factor = pulse_across_interface(coating)
    print(f"{coating.name}: max |dE/E0| {dev:.2e}, coating kinetic share up to {share:.3f}")
    assert factor == 1.0
    assert dev < bound
    assert share > crossed


def test_stable_bound_of_a_100_to_1_group_is_above_its_eigenvalue():
    """The bound the step comes from is rigorous for the 100:1 group too: above the dense
    eigenvalue of the step's linearisation (tests/mca/test_stable_step.py's reference).
    Measured bound/λ_max 1.4868."""
    s = _coated(SOFT_100, n_sub=2, n_coat=3, width=2)
    lam = exact_lambda(s)
    s.stable_dt()
    ratio = s.stable_bound.lam / lam
    print(f"100:1 group: bound / lambda_max {ratio:.4f}")
    assert 1.0 <= ratio < 1.53


# ---------------------------------------------------------------- 4. 0.95 of the limit
def test_step_at_095_of_the_stable_limit_runs_with_bounded_energy(rng):
    """0.95 × stable_dt() from white noise in translation and rotation (every mode
    excited, the top ones included), 20000 steps: the leapfrog's conserved energy
    (conserved_energy) stays put — an unstable mode would grow exponentially (measured max
    |ΔE/E0| 4.7e-8, bounded, no growth); 1.05 × is refused by set_dt naming the largest
    stable step."""
    s = block("fcc", 3, parallel=False)
    limit = s.stable_dt()
    with pytest.raises(InputError, match=f"largest stable step is {limit:.6g} s"):
        s.set_dt(1.05 * limit)
    s.set_dt(0.95 * limit)
    dev = noise_energy_deviation(s, rng, samples=100, every=200)
    print(f"0.95 dt_stable: max |dE/E0| {dev:.2e}")
    assert dev < 1.5e-7


# ---------------------------------------------------------------- 5. bond-breaking cascade
STRENGTH = 1e9
NM = 1e-9


def crack_cascade(load=0.9, steps=1500, every=10):
    """A notched SC plate of 25 × 9 × 4 automata (d = 1 nm) of a brittle steel (strength
    σ_s = 1 GPa), stretched along x to the uniaxial-strain stress ``load``·σ_s and let go
    at rest (no external work): the notch tip breaks first, the crack runs across the
    ligament and the released waves break more bonds elsewhere. Returns (max |(E +
    dissipated + fracture)/E0 − 1|, largest speed over the run, the system)."""
    from mca.shapes import Box, Difference

    mat = Material(K=STEEL.K, G=STEEL.G, rho=STEEL.rho, name="brittle", strength=STRENGTH)
    box = Box((0, 0, 0), (24 * NM, 8 * NM, 3 * NM))
    notch = Box((11.6 * NM, -NM, -NM), (12.4 * NM, 3.2 * NM, 4 * NM))
    s = System([Body("plate", Difference(box, notch), mat, "sc", NM)], rotation="explicit",
               parallel=False)
    x = s.positions
    c = x[:, 0].mean()
    x[:, 0] = c + (x[:, 0] - c) * (1 + load * STRENGTH / mat.p_wave_modulus)
    s.set_dt(0.5 * s.stable_dt())
    e = s.energies()
    e0 = e["total"]
    dev, vmax = [], 0.0
    for _ in range(steps // every):
        s.advance(every)
        e = s.energies()
        dev.append((e["total"] + e["dissipated"] + e["fracture"]) / e0 - 1.0)
        vmax = max(vmax, np.linalg.norm(s.velocities(), axis=1).max())
    assert np.isfinite(dev).all()
    return np.abs(dev).max(), vmax, s


def test_bond_breaking_cascade_balances_energy_and_nothing_flies_off():
    """The plate loses 158 of its 2279 bonds over 23 checks (steps 10 to 1080), 0.36 of E0
    going into fracture; the balance kinetic + elastic + dissipated + fracture stays within
    1 % of E0 (measured 4.7e-3: the energy a bond held when it broke leaves as fracture
    energy, none is created), and no automaton gets much faster than a free face releasing
    the strength in one dimension, 2σ_s/(ρ v_P) = 43 m/s: measured 48 m/s (1.11×: the
    crack tip focuses the release in 3D), bound 1.5× — energy created at a break would
    launch automata at km/s."""
    dev, vmax, s = crack_cascade()
    log = s.broken_bonds_log
    active = log[log[:, 2] > 0]
    release = 2 * STRENGTH / (STEEL.rho * STEEL.v_p)
    print(f"broken {s.broken_bonds} bonds in {len(active)} checks (steps {active[0, 0]:.0f}-"
          f"{active[-1, 0]:.0f}), fracture {s.fracture_energy / (s.energies()['total'] + s.fracture_energy):.3f} "
          f"of E, balance {dev:.2e}, vmax {vmax:.3g} m/s vs {release:.3g}")
    assert s.broken_bonds > 100 and len(active) > 10
    assert dev < 0.01
    assert vmax < 1.5 * release


# ---------------------------------------------------------------- 6. large rigid rotation
OBLIQUE = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)


def _rotation(axis, angle):
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def free_spin(turns=3, steps_per_turn=10_000, samples_per_turn=10):
    """An unstressed SC steel cube of 5³ automata (explicit rotation) spinning freely
    about the oblique axis (1, 2, 3)/√14: v = Ω × (x − c), every automaton's ω = Ω, one
    turn in ``steps_per_turn`` steps of dt_stable/2. Returns the figures of the run."""
    s = block("sc", 4, rotation="explicit", parallel=False)
    s.set_dt(0.5 * s.stable_dt())
    omega = 2 * np.pi / (steps_per_turn * s.dt)
    c = s.positions.mean(axis=0)
    x0 = s.positions - c
    s.half_step_velocities[:] = np.cross(omega * OBLIQUE, x0)
    s.angular_velocities[:] = omega * OBLIQUE
    e0 = s.energies()["total"]
    L0 = s.angular_momentum()
    a = 2 * D                                          # half edge (m)
    centrifugal = STEEL.rho * omega ** 2 * a ** 2      # stress scale of the spin (Pa)
    dev, sig, off = [], [], []
    for k in range(turns * samples_per_turn):
        s.advance(steps_per_turn // samples_per_turn)
        dev.append(s.energies()["total"] / e0 - 1.0)
        sig.append(np.abs(s.stress()).max() / centrifugal)
        rigid = x0 @ _rotation(OBLIQUE, omega * s.t).T     # where a rigid body would be
        off.append(np.abs(s.positions - s.positions.mean(axis=0) - rigid).max() / a)
    dL = np.linalg.norm(s.angular_momentum() - L0) / np.linalg.norm(L0)
    return dict(energy=np.abs(dev).max(), stress=max(sig), late_stress=max(sig[-samples_per_turn:]),
                early_stress=max(sig[:samples_per_turn]), off_rigid=max(off), dL=dL,
                turns=omega * s.t / (2 * np.pi), centrifugal=centrifugal)


def test_three_free_turns_about_an_oblique_axis():
    """Three turns in 30000 steps (Ω = 2π/(10⁴ dt)): the only stress is the centrifugal
    one, of order ρΩ²a² (measured max |σ|/ρΩ²a² 1.64; the last turn's 1.40 against the
    first's 1.60 — it does not grow with the angle turned: the stored tangential and
    bending histories follow the rotation), the body stays on the rigid motion to 7.5e-4
    of its half edge, energy within 8.7e-8 and angular momentum within 7e-16 (round-off)."""
    r = free_spin()
    print(r)
    assert r["turns"] > 2.99
    assert r["stress"] < 3.0
    assert r["late_stress"] < 1.5 * r["early_stress"]
    assert r["off_rigid"] < 2e-3
    assert r["energy"] < 2.5e-7
    assert r["dL"] < 1e-14


# ---------------------------------------------------------------- 9. ν = 0.49
NEAR_INCOMPRESSIBLE = Material.from_E_nu(200e9, 0.49, 7800.0, name="nu=0.49")


@pytest.mark.parametrize("packing, ratio_max", [("sc", 1.18), ("fcc", 4.6)])
def test_nu_049_lattice_is_stable_with_its_derived_step(packing, ratio_max, rng):
    """ν = 0.49 (K/G = 50, B = 2G − 3K = −148 G): the linearised lattice is still positive
    semi-definite (smallest eigenvalue a rigid-body zero, measured ≥ −1.4e-16 of the
    largest), the stable bound is above the dense eigenvalue (measured bound/λ_max: sc
    1.143, fcc 4.463 — safe but loose for FCC: its step is 0.47 of the exact limit), and
    white noise at the derived step keeps the leapfrog's conserved energy (measured max
    |ΔE/E0|: sc 9.1e-8, fcc 7.0e-8)."""
    from test_stable_step import fd_matrix

    s = block(packing, 3, material=NEAR_INCOMPRESSIBLE, parallel=False)
    A = fd_matrix(s)
    eig = np.linalg.eigvalsh(0.5 * (A + A.T))
    s.stable_dt()
    ratio = s.stable_bound.lam / eig.max()
    print(f"{packing} nu=0.49: lambda min/max {eig.min() / eig.max():.2e}, bound/lambda_max {ratio:.4f}")
    assert eig.min() > -1e-12 * eig.max()
    assert 1.0 <= ratio < ratio_max
    s.set_dt(s.stable_dt())
    dev = noise_energy_deviation(s, rng, samples=30, every=100)
    print(f"{packing} nu=0.49 at dt_stable: max |dE/E0| {dev:.2e}")
    assert dev < 2.7e-7
