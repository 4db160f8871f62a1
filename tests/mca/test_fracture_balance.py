"""Energy balance of bond breaking against the pair laws' stored energy computed independently
(tests/mca/spec_energy.py, from design/mca-model.md §2–5; not the engine's bookkeeping).

Set-up: a free SC steel bar 20 × 6 × 3 automata (d = 1 nm, strength 1 GPa) with a side notch
one column wide and 3 rows deep at mid-length, its halves given ±15 m/s along x (no
constraint, no damping, no viscosity): the ligament is cut in four checks (16 bonds, steps
20–50 at dt = dt_stable/2) and the halves fly apart ringing. Every step, from positions,
half-step velocities and the rotations integrated from them:

    B^n = E_kin(v̄^n) + U_spec(x^n, θ^n; bonds in force) + Σ_breaks ΔU_spec,

with v̄^n the mean of v^{n−1/2} and v^{n+1/2} (from the drifts (x^{n+1} − x^n)/dt; ω
likewise from the spins), U_spec the central,
tangential and bending energy of the bonds, and ΔU_spec the stored energy of the bonds that
broke, U_spec(old bonds) − U_spec(new bonds) at the positions of the break. B must stay at
its initial value (all kinetic) to the leapfrog's O(dt²) fluctuation, and the engine's booked
fracture energy must equal Σ ΔU_spec.

Before the break was integrated across (System._kick_across_the_break) the new forces acted
over the whole kick at the break: the crack faces gained kinetic energy, booked as if
released (measured on that code with this test: B^{n+1} − B^{n−1} = 4.3e-3 … 4.9e-3 of E0 at
the last three breaks, max |B/E0 − 1| = 1.66e-2, Σ ΔU_spec / fracture energy = 1.092).
"""
import numpy as np
import spec_energy as spec

from mca.materials import Material
from mca.shapes import Box, Difference
from mca.system import Body, System

D = 1e-9
LX, LY, LZ = 20, 6, 3
V = 15.0            # m/s, each half
STEPS = 300


def _bar():
    mat = Material(K=170e9, G=79e9, rho=7800.0, name="steel", strength=1e9)
    xm = LX / 2
    box = Box((0, 0, 0), (LX * D, LY * D, LZ * D))
    notch = Box(((xm - 0.4) * D, -D, -D), ((xm + 0.4) * D, (LY / 2 - 0.8) * D, (LZ + 1) * D))
    s = System([Body("bar", Difference(box, notch), mat, "sc", D)], parallel=False)
    s.half_step_velocities[:, 0] = np.where(s.positions[:, 0] < xm * D, -V, V)
    s.set_dt(0.5 * s.stable_dt())
    return s


def _balance(s, steps=STEPS):
    """(B^n/E0 − 1 per step but the break instants, B^{n+1} − B^{n−1} over each break
    instant t_n (/E0), Σ ΔU_spec (J))."""
    table = spec.automaton_table(s)
    x_ref = s.reference_positions.copy()
    theta = np.zeros((s.n, 3))
    m, J = s.mass[:, None], s.inertia[:, None]
    e0 = 0.5 * float((m * s.half_step_velocities ** 2).sum())

    def stored(pi, pj, x, th):
        e_t, e_b = spec.shear_and_bending_energy(x, x_ref, th, pi, pj, table)
        return spec.central_energy(x, pi, pj, table) + e_t + e_b

    released, balance, instants = 0.0, [], []
    v_minus = s.half_step_velocities.copy()
    for _ in range(steps):
        x, th = s.positions.copy(), theta.copy()
        pi, pj = s.pair_i.copy(), s.pair_j.copy()
        w_minus = s.angular_velocities.copy()
        s.advance(1)
        # v^{n+1/2} from the drift it made (the stored one may carry the correction of a
        # break at t_{n+1}, which belongs to the next kick)
        v = (s.positions - x) / s.dt
        w = s.angular_velocities
        kinetic = 0.5 * float((m * (0.5 * (v_minus + v)) ** 2).sum()
                              + (J * (0.5 * (w_minus + w)) ** 2).sum())
        balance.append((kinetic + stored(pi, pj, x, th) + released) / e0 - 1.0)
        v_minus = v
        theta += s.dt * w
        if s.n_pairs < len(pi):    # bonds broke at the end of this step, at x^{n+1}, θ^{n+1}
            instants.append(len(balance))
            x = s.positions
            released += stored(pi, pj, x, theta) - stored(s.pair_i, s.pair_j, x, theta)
    # the reference holds only without contact springs: the crack faces opened
    assert s.energies()["elastic_contact"] == 0.0
    balance = np.array(balance)
    # at the break instant t_n itself the mean of the half steps is not v^n (the kick there
    # is half old, half new forces): B is compared from t_{n−1} to t_{n+1}
    jumps = np.array([balance[k + 1] - balance[k - 1] for k in instants])
    return np.delete(balance, instants), jumps, released


def test_fracture_energy_is_the_broken_bonds_stored_energy():
    s = _bar()
    balance, jumps, released = _balance(s)
    e0 = 0.5 * V * V * s.mass.sum()
    print(f"{s.broken_bonds} bonds broken in {len(jumps)} checks; max |B/E0 - 1| = "
          f"{np.abs(balance).max():.2e}, jumps at the breaks {np.round(jumps, 6)}, released "
          f"(spec) / booked = {released / s.fracture_energy:.4f}, released / E0 = {released / e0:.4f}")
    assert s.broken_bonds == 16 and len(jumps) == 4
    # the ligament's release is a real share of the energy (measured 0.167 of E0)
    assert released > 0.1 * e0
    # B: measured max 3.5e-3 over the 300 steps (1.2e-3 before the first break: the
    # leapfrog's exchange of kinetic and elastic energy at dt_stable/2)
    assert np.abs(balance).max() < 1e-2
    # across a break B moves like over any two steps: measured |B^{n+1} − B^{n−1}| ≤ 2.4e-4
    assert np.abs(jumps).max() < 7.5e-4
    # booked against the spec's stored energy: measured 0.9909 (the reference's shear and
    # bending parts are small-rotation formulas; those are 2 % of the release)
    assert abs(released / s.fracture_energy - 1.0) < 0.025


def test_spec_energy_is_the_potential_of_the_central_force(rng):
    """The reference's central energy against the engine's central force (rotation and
    shear off): −∂U_spec/∂x by central differences on a randomly strained notched bar,
    free faces and the notch included. Measured max error 1.3e-10 of the largest force
    (round-off of the differences)."""
    mat = Material(K=170e9, G=79e9, rho=7800.0, name="steel")
    box = Box((0, 0, 0), (6 * D, 4 * D, 3 * D))
    notch = Box((2.6 * D, -D, -D), (3.4 * D, 1.2 * D, 4 * D))
    s = System([Body("bar", Difference(box, notch), mat, "sc", D)], rotation="none",
               shear=False, parallel=False)
    s.positions[:] += 1e-3 * D * rng.standard_normal((s.n, 3))
    force = s.evaluate().force
    table = spec.automaton_table(s)
    x0 = s.positions.copy()
    h = 1e-6 * D
    worst = 0.0
    for i in rng.choice(s.n, 12, replace=False):
        for k in range(3):
            xp, xm = x0.copy(), x0.copy()
            xp[i, k] += h
            xm[i, k] -= h
            grad = (spec.central_energy(xp, s.pair_i, s.pair_j, table)
                    - spec.central_energy(xm, s.pair_i, s.pair_j, table)) / (2 * h)
            worst = max(worst, abs(-grad - force[i, k]))
    print(f"max |F + dU/dx| / max |F| = {worst / np.abs(force).max():.2e}")
    assert worst < 4e-10 * np.abs(force).max()
