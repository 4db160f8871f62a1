"""Virtual material lab: load an MCA specimen quasi-statically and measure effective moduli.

DEM users calibrate lattices this way; an MCA lattice should simply give back the material
(mca-model §3–4: C11 = K + 4G/3, C12 = K − 2G/3, C44 = G with rotation, slope 2G without).

Procedure (every test):
1. *Ramp*: every automaton gets the affine velocity v = L (x − x_c) of the test's strain rate
   L (and, with explicit rotation, the continuum spin), and the prescribed set moves with it,
   for ``ramp_steps`` steps, so the incremental (rate) laws accumulate the loading path.
   Tests with free faces prescribe only the loaded components of the grips.
2. *Relax*: velocities are zeroed, the grips held, local damping switched on, until the
   largest force on any free automaton is below ``tolerance`` × (typical bond force), or
   ``max_steps``.
3. *Measure*: stress = mean automaton stress of the interior (automata at least two layers
   from every face); strain = least-squares displacement gradient of the same automata.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mca.errors import InputError
from mca.materials import Material
from mca.packings import get_packing

TESTS = ("uniaxial-strain", "uniaxial-stress", "simple-shear", "hydrostatic")


@dataclass
class LabResult:
    """Outcome of one lab test (SI units)."""

    test: str
    packing: str
    rotation: str
    measured: dict
    expected: dict
    automata: int
    wall_s: float
    steps: int
    residual: float
    physics: dict

    @property
    def relative_error(self) -> dict:
        return {k: (self.measured[k] - self.expected[k]) / self.expected[k] for k in self.expected}

    def as_dict(self) -> dict:
        """The CLI's JSON object."""
        return {"test": self.test, "packing": self.packing, "rotation": self.rotation,
                "measured": self.measured, "expected": self.expected,
                "relative_error": self.relative_error, "automata": self.automata,
                "wall_s": self.wall_s, "steps": self.steps, "residual": self.residual,
                "physics": self.physics}


def packing_3d(name: str, user: str):
    """The packing ``name``; InputError unless it is a 3D one (what ``user`` needs)."""
    pk = get_packing(name)
    if pk.dim != 3:
        raise InputError(f"--packing: {user} needs a 3D packing (sc, fcc, hcp), got {name!r}")
    return pk


def _strain_rate(test: str) -> np.ndarray:
    """Velocity gradient L (1/s per unit strain rate) of each test."""
    L = np.zeros((3, 3))
    if test in ("uniaxial-strain", "uniaxial-stress"):
        L[0, 0] = 1.0
    elif test == "hydrostatic":
        L[:] = np.eye(3) / 3.0
    elif test == "simple-shear":
        L[0, 1] = 1.0  # v_x = γ̇ y
    return L


def _interior(pos, lo, hi, margin):
    return np.all((pos >= lo + margin) & (pos <= hi - margin), axis=1)


def _fit_gradient(X, u):
    """Least-squares H in u = H X + c; X, u (m, 3)."""
    A = np.column_stack([X, np.ones(len(X))])
    coef, *_ = np.linalg.lstsq(A, u, rcond=None)
    return coef[:3].T


def run_test(test: str, material: Material, packing: str = "sc", rotation: str = "explicit",
             size: int = 8, strain: float = 1e-4, d: float = 1e-3, ramp_steps: int = 200,
             max_steps: int = 20000, tolerance: float = 1e-5, damping: float = 0.7,
             dt_factor: float = 0.5) -> LabResult:
    """Run one virtual test and compare the measured moduli with the material's.

    Args:
        test: one of TESTS.
        material: the material.
        packing: 'sc', 'fcc' or 'hcp'.
        rotation: 'explicit', 'averaged' or 'none'.
        size: specimen edge in automaton sizes (≥ 6: the interior needs two layers margin).
        strain: final strain magnitude (−), small (linear response).
        d: automaton size (m).
        ramp_steps: steps of the affine ramp.
        max_steps: cap on relaxation steps.
        tolerance: relaxation stop, max interior force / (M·strain·S).
        damping: local damping during relaxation.
        dt_factor: fraction of the stable step.
    """
    if test not in TESTS:
        raise InputError(f"test: unknown lab test {test!r}; valid: {', '.join(TESTS)}")
    pk = packing_3d(packing, "the lab")
    if size < 6:
        raise InputError(f"--size: at least 6 automata per edge are needed (two-layer margins), got {size}")
    if not (0 < strain < 0.01):
        raise InputError(f"strain: must be in (0, 0.01) for a linear response, got {strain}")
    t0 = time.perf_counter()
    edge = size * d
    lo, hi = np.zeros(3), np.full(3, edge)
    if test == "uniaxial-stress":
        # a bar three times as long as wide: the grips' end effect (Saint-Venant) decays
        # over about one width, the middle third is measured
        hi[0] = 3 * edge
    from mca.system import Body, System   # numba loads here, not when the CLI parses options
    system = System([Body("specimen", (lo, hi), material, packing, d)], rotation=rotation)
    X = system.positions.copy()
    lo, hi = X.min(axis=0), X.max(axis=0)
    center = 0.5 * (lo + hi)
    layer = d * (1.0 if packing == "sc" else 0.75)
    grips, comps = _grips(test, X, lo, hi, layer)
    L = _strain_rate(test)
    dt = dt_factor * system.stable_dt()
    system.set_dt(dt)
    rate = strain / (ramp_steps * dt)
    v_affine = rate * (X - center) @ L.T
    # ramp: all automata follow the affine motion (grips prescribed, interior released for
    # tests with free faces so that the lateral contraction develops)
    free_faces = test == "uniaxial-stress"
    system.prescribe_velocity(grips, v_affine[grips], components=comps)
    if not free_faces:
        system.prescribe_velocity(np.arange(system.n), v_affine)
    system.half_step_velocities[:] = v_affine
    if rotation == "explicit":
        spin = 0.5 * rate * np.array([L[2, 1] - L[1, 2], L[0, 2] - L[2, 0], L[1, 0] - L[0, 1]])
        system.angular_velocities[:] = spin
        if not free_faces:
            # the shell turns with the continuum spin: its free-face automata would otherwise
            # rotate under their unbalanced torques and disturb the interior
            system.prescribe_spin(grips, spin)
    system.set_damping(damping if free_faces else 0.0, compiled=True)
    system.advance(ramp_steps)
    # relax: grips held, interior free, local damping
    system.release()
    system.stop()
    system.prescribe_velocity(grips, 0.0, components=comps)
    if rotation == "explicit" and not free_faces:
        system.prescribe_spin(grips, 0.0)
    system.set_damping(damping)
    inner = _interior(X, lo, hi, 2.0 * layer)
    if test == "uniaxial-stress":
        inner &= np.abs(X[:, 0] - center[0]) <= (hi[0] - lo[0]) / 6.0 + 1e-12
    if inner.sum() < 8:
        raise InputError(f"--size: specimen too small, only {inner.sum()} interior automata")
    bond_force = material.p_wave_modulus * strain * pk.area(d)
    free = np.ones(system.n, bool)
    free[grips] = False
    residual, steps = np.inf, ramp_steps
    while steps < ramp_steps + max_steps:
        system.advance(100)
        steps += 100
        # over every free automaton: a uniform but unbalanced stress leaves the interior
        # force-free, the imbalance sits on the free faces
        residual = float(np.abs(system.evaluate().force[free]).max() / bond_force)
        if residual < tolerance:
            break
    sigma = system.stress()[inner].mean(axis=0)
    H = _fit_gradient(X[inner], system.positions[inner] - X[inner])
    measured, expected = _moduli(test, sigma, H, material, rotation)
    return LabResult(test, pk.name, rotation, measured, expected, system.n,
                     time.perf_counter() - t0, steps, residual, system.physics().as_dict())


def _grips(test, X, lo, hi, layer):
    """Prescribed set and its components: a two-layer shell, or the x-end layers (x only)."""
    if test == "uniaxial-stress":
        ends = (X[:, 0] <= lo[0] + 0.5 * layer) | (X[:, 0] >= hi[0] - 0.5 * layer)
        return np.where(ends)[0], (0,)
    shell = ~_interior(X, lo, hi, 1.5 * layer)
    return np.where(shell)[0], (0, 1, 2)


def _moduli(test, sigma, H, material, rotation):
    eps = 0.5 * (H + H.T)
    if test == "uniaxial-strain":
        return ({"p_wave_modulus": sigma[0, 0] / eps[0, 0]},
                {"p_wave_modulus": material.p_wave_modulus})
    if test == "uniaxial-stress":
        lateral = 0.5 * (eps[1, 1] + eps[2, 2])
        return ({"young_modulus": sigma[0, 0] / eps[0, 0], "poisson_ratio": -lateral / eps[0, 0]},
                {"young_modulus": material.E, "poisson_ratio": material.nu})
    if test == "hydrostatic":
        return ({"bulk_modulus": np.trace(sigma) / 3.0 / np.trace(eps)},
                {"bulk_modulus": material.K})
    # simple shear: traction on the y-planes in x over the engineering shear du_x/dy
    slope = sigma[1, 0] / H[0, 1]
    return ({"shear_slope": slope}, {"shear_slope": material.G * (2.0 if rotation == "none" else 1.0)})
