"""Hard cases of the explicit continuum that must stay stable (issue 10): each runs with
bounded energy or is refused with a message — never a NaN, never a silent blow-up.

Covered here (the automata's cases are in tests/mca/test_mca_hard_cases.py, the hybrid ones in
tests/hybrid/test_hard_cases.py):

6. large rigid rotations: a prestressed block turned three times about an oblique axis
   (fem.studies.rigid_rotation_errors, whose z-axis 90° and 360° turns are
   tests/fem/test_explicit_objectivity.py), and a free block spinning three and ten turns
   (its energy once grew exponentially with the angle turned: the stress update left
   the stress half a rotation increment behind the forces, fem.blocked.midpoint_jaumann);
8. a nearly flat tetrahedron in the mesh: warned, the stable step (the eigenvalue of
   M⁻¹K, fem/stable.py) accounts for it, a step above it is refused, and the step of the
   mesh without it is caught as an energy blow-up naming the step;
9. ν = 0.49 (nearly incompressible): the stable step follows the P-wave modulus, the run
   conserves energy.

Already covered and not repeated: a step above stable_dt() is refused naming the limit
(tests/fem/test_explicit_errors.py), zero-volume cells are refused and a squashed mesh is
warned (same file), 10⁴-step energy drift (tests/fem/test_explicit_energy.py).
"""
import json
import math
import re

import numpy as np
import pytest
from mpi4py import MPI

from fem.errors import InputError, NumericalError
from fem.explicit import STEEL, ExplicitSolver, Material
from fem.studies import rigid_rotation_errors

OBLIQUE = np.array([1.0, 2.0, 3.0]) / math.sqrt(14.0)


def _box(n=(4, 2, 2), size=(0.02, 0.01, 0.01)):
    from dolfinx import mesh

    return mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array(size)], list(n))


# ---------------------------------------------------------------- 6. rigid rotations
def test_three_turns_about_an_oblique_axis_keep_the_prestress():
    """Kinematic rigid rotation, 3 turns about (1, 2, 3)/√14 in 1080 steps, checked at
    every step: the co-rotated stress and the invariants stay those of σ0. Measured
    maxima: frame 4.0e-12, invariants 1.1e-11 (round-off: the update is exact for rigid
    motion)."""
    r = rigid_rotation_errors(6 * math.pi, 1080, axis=OBLIQUE)
    print(f"3 turns oblique: frame {r['frame_error']:.2e}, invariants {r['invariant_error']:.2e}")
    assert np.allclose(r["R"], np.eye(3), atol=1e-12)
    assert r["frame_error"] < 1.2e-11 and r["invariant_error"] < 3.2e-11


def _angular_momentum(s):
    v = s.v.x.array.reshape(-1, 3)
    x = s.X + s.u.x.array.reshape(-1, 3)
    m = s.m.reshape(-1, 3)[:, 0]
    return np.cross(x - (m[:, None] * x).sum(0) / m.sum(), m[:, None] * v).sum(axis=0)


def free_spin(turns=3, steps_per_turn=2000, factor=0.5):
    """An unstressed cube (1 cm, 3³ × 6 tets) set spinning about the oblique axis, free, on
    the hypoelastic path (large rotation); returns the figures of the run (``drift``: the
    largest |energies()["drift"]| sampled every tenth of a turn, ``mean_drift`` their mean,
    ``per_turn``: the drift at the end of each turn, ``omega_dt``: the angle of a step)."""
    s = ExplicitSolver(_box((3, 3, 3), (0.01, 0.01, 0.01)), STEEL, kinematics="hypoelastic")
    dt = factor * s.stable_dt()
    omega = 2 * math.pi / (steps_per_turn * dt)
    c = s.X.mean(axis=0)
    s.v.x.array[:] = np.cross(omega * OBLIQUE, s.X - c).ravel()
    s.advance(dt, 1)
    L0 = _angular_momentum(s)
    drift, sig = [], []
    for _ in range(turns * 10):
        s.advance(dt, steps_per_turn // 10)
        drift.append(s.energies()["drift"])
        sig.append(np.abs(s.stress()).max())
    a = 0.005                                              # half edge (m)
    centrifugal = STEEL.rho * omega ** 2 * a ** 2          # stress scale (Pa)
    dL = np.linalg.norm(_angular_momentum(s) - L0) / np.linalg.norm(L0)
    return dict(drift=np.abs(drift).max(), per_turn=drift[9::10], mean_drift=np.mean(drift),
                stress_ratio=max(sig) / centrifugal, late_over_early=max(sig[-10:]) / max(sig[:10]),
                dL=dL, omega=omega, omega_dt=omega * dt, turns=omega * s.t / (2 * math.pi))


def test_free_spin_of_three_turns_conserves_energy_and_stays_unstressed():
    """Spinning at Ω (3 turns in 6000 steps at 0.5 dt_crit): the energy is conserved, the
    angular momentum too, and the only stress is the centrifugal one, of order ρΩ²a²
    (a non-objective update would turn the rotation itself into strain, stress ~ E·θ).
    Measured: |drift| 8.0e-6, |ΔL|/L 5.9e-16 (round-off), max |σ| / ρΩ²a² 1.22, largest
    stress of the last turn / of the first 0.95."""
    r = free_spin()
    print(r)
    assert r["turns"] > 2.99
    assert r["drift"] < 2.4e-5
    assert r["dL"] < 1e-14
    assert r["stress_ratio"] < 3.0
    assert r["late_over_early"] < 2.0


@pytest.mark.parametrize("factor", [0.5, 0.9])
def test_free_spin_of_ten_turns_keeps_its_energy(factor):
    """Ten turns of the same spin (2000 steps a turn at 0.5 and 0.9 dt_crit): the energy
    stays bounded, no mode grows, and what drift there is, is the scheme's: the product-form
    kinetic energy v^{n-1/2}·v^{n+1/2} of a rotation is |v|² cos Ωdt, (Ωdt)²/2 = 4.93e-6
    below the start's (unstressed: both half steps equal). Measured max |drift| 7.97e-6
    (0.5), 7.92e-6 (0.9); mean drift / -(Ωdt)²/2 - 1: -0.8 %, +0.1 %.

    Before the stress increment was turned to the end configuration (fem.blocked.
    midpoint_jaumann) the drift at the end of turns 1..10 was 1.2e-6, 8.2e-6, 1.8e-5,
    3.1e-5, 5.8e-5, 1.4e-4, 5.4e-4, 2.9e-3, 1.9e-2, 0.16 (degenerate mode pairs at 283 Ω
    and 232 Ω gaining x12 and x6 in energy per turn, at any Ω for a given dt), and at
    0.9 dt_crit the blow-up check stopped the run after 4-6 turns."""
    r = free_spin(turns=10, factor=factor)
    print(r["per_turn"], r["mean_drift"], -0.5 * r["omega_dt"] ** 2)
    assert r["turns"] > 9.99
    assert r["drift"] < 2.4e-5
    assert abs(r["mean_drift"] / (-0.5 * r["omega_dt"] ** 2) - 1.0) < 0.025
    assert r["late_over_early"] < 2.0     # measured 1.07 (0.5), 1.06 (0.9)


# ---------------------------------------------------------------- 8. a sliver in the mesh
EPS = 0.002    # the flattened cell's apex is moved to EPS of the way from its base's centroid


def _mesh_with_a_flat_cell(eps=EPS):
    """A 3³ × 6 tet box (3 cm), interior nodes jittered by ±15 % of h (seeded: faces in
    general position), then one interior node moved to ``eps`` of the way from the
    centroid of the face opposite it in one of its cells: that cell becomes nearly flat
    (radius ratio ~1e-5), the other cells around the node stay sound (radius ratio > 0.05;
    of all node/cell choices the one that leaves them soundest). Returns (mesh, radius
    ratios of the cells, index of the flat cell)."""
    from fem.quality import tet_quality

    msh = _box((3, 3, 3), (0.03, 0.03, 0.03))
    x = msh.geometry.x
    cells = msh.geometry.dofmap.array.reshape(-1, 4)
    inner = np.flatnonzero(np.all((x > 1e-9) & (x < 0.03 - 1e-9), axis=1))
    x[inner] += 0.15 * 0.01 * np.random.default_rng(1).uniform(-1, 1, (len(inner), 3))
    best = None
    for p in inner:
        star = np.flatnonzero((cells == p).any(axis=1))
        for c in star:
            trial = x.copy()
            trial[p] = (1 - eps) * x[[k for k in cells[c] if k != p]].mean(axis=0) + eps * x[p]
            q = tet_quality(trial[cells])["radius_ratio"]
            worst_other = q[np.setdiff1d(star, [c])].min()
            if best is None or worst_other > best[0]:
                best = (worst_other, p, c, trial[p], q)
    worst_other, p, c, moved, q = best
    assert q[c] < 1e-4 and worst_other > 0.05
    x[p] = moved
    return msh, q, int(c)


def _shake(s, amplitude=0.1):
    """A smooth velocity field (m/s) on every node."""
    X = s.X / 0.03
    v = np.stack([np.sin(np.pi * X[:, 1]), np.sin(np.pi * X[:, 2]), np.sin(np.pi * X[:, 0])], axis=1)
    s.v.x.array[:] = amplitude * v.ravel()


def test_a_nearly_flat_cell_lowers_the_stable_step_and_the_run_respects_it():
    """The flat cell (radius ratio 1.3e-5) is warned, and dt_crit (2/√λ_max(M⁻¹K)) drops
    to 0.208 of the clean mesh's (its apex has a stiffness ∝ 1/altitude against the mass of
    its whole star); at 0.9 of it 3000 steps conserve energy (linear path: the scheme's
    product-form energy, measured 2.7e-11, round-off); 1.05 of it is refused before
    running."""
    clean = ExplicitSolver(_box((3, 3, 3), (0.03, 0.03, 0.03)), STEEL)
    dt_clean = clean.stable_dt()
    msh, ratio, flat = _mesh_with_a_flat_cell()
    with pytest.warns(UserWarning, match="1 sliver cell"):
        s = ExplicitSolver(msh, STEEL)
    dt = s.stable_dt()
    print(f"flat cell radius ratio {ratio[flat]:.3g}; dt_crit {dt:.4g} s = {dt / dt_clean:.3f} "
          f"of the clean mesh's {dt_clean:.4g} s")
    assert dt < 0.3 * dt_clean
    with pytest.raises(InputError, match="exceeds the stable limit"):
        s.advance(1.05 * dt, 1)
    assert s.step == 0                       # refused before anything ran
    _shake(s)
    drift = []
    for _ in range(30):
        s.advance(0.9 * dt, 100)
        drift.append(s.energies()["drift"])
    print(f"max |drift| over 3000 steps {np.abs(drift).max():.2e}")
    assert np.abs(drift).max() < 8e-11


def test_the_step_of_the_clean_mesh_on_the_flat_cell_is_caught_not_silent():
    """Had the flat cell been ignored (the clean mesh's dt_crit used, as an edge-length rule
    would), the run diverges: it stops with a NumericalError naming the step and the
    fastest node (the energy blow-up check) — a vertex of the flat cell — before any NaN.
    Measured: stopped at the first check, step 20, at 3e61 J against 1.6e-3 J supplied."""
    clean = ExplicitSolver(_box((3, 3, 3), (0.03, 0.03, 0.03)), STEEL)
    msh, _, flat = _mesh_with_a_flat_cell()
    corners = msh.geometry.x[msh.geometry.dofmap.array.reshape(-1, 4)[flat]].copy()
    with pytest.warns(UserWarning, match="sliver"):
        s = ExplicitSolver(msh, STEEL)
    clean.stable_dt()
    s._lam_max = clean._lam_max            # λ_max of the clean mesh: a limit blind to the cell
    _shake(s)
    with pytest.raises(NumericalError, match=r"step \d+ .*energy blow-up.*fastest node") as err:
        s.advance(0.9 * s.stable_dt(), 2000)
    print(err.value)
    assert np.isfinite(s.v.x.array).all()
    where = re.search(r"fastest node \d+ at (\[[^]]*\])", str(err.value)).group(1)
    assert np.linalg.norm(corners - np.array(json.loads(where)), axis=1).min() < 1e-6


# ---------------------------------------------------------------- 9. ν = 0.49
NEAR_INCOMPRESSIBLE = Material.from_constants(7800.0, E=210e9, nu=0.49)


def test_nu_049_stable_step_follows_the_p_wave_modulus_and_energy_is_conserved():
    """ν = 0.49 (K/G = 50): λ_max of M⁻¹K grows with the P-wave modulus, so dt_crit falls
    by about v_P(0.49)/v_P(0.3) = 3.566 (measured 3.777: 6 % more, the shear part of the
    top mode); at 0.9 dt_crit the linear path conserves its energy to round-off and the
    hypoelastic one to its O(strain) drift (measured 1.1e-10 / 5.0e-7 over 5000 steps)."""
    msh = _box()
    ref = ExplicitSolver(msh, STEEL).stable_dt()
    out = {}
    for kin in ("linear", "hypoelastic"):
        s = ExplicitSolver(_box(), NEAR_INCOMPRESSIBLE, kinematics=kin)
        dt = s.stable_dt()
        X = s.X
        s.v.x.array[:] = (np.sin(np.pi * X[:, 1:2] / 0.01) * np.sin(np.pi * X[:, 0:1] / 0.02)
                          * np.array([1.0, 0.5, 0.2])).ravel()
        drift = []
        for _ in range(50):
            s.advance(0.9 * dt, 100)
            drift.append(s.energies()["drift"])
        out[kin] = np.abs(drift).max()
    expected = NEAR_INCOMPRESSIBLE.vP / STEEL.vP
    print(f"dt(0.3)/dt(0.49) {ref / dt:.4f} vs vP ratio {expected:.4f}; drift {out}")
    assert ref / dt == pytest.approx(expected, rel=0.1)
    assert out["linear"] < 3.3e-10
    assert out["hypoelastic"] < 1.5e-6
