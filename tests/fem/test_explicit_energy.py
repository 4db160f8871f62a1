"""Energy conservation of the explicit scheme (JAX-MD-style drift test) and the balance.

Without damping, central differences conserve ``v^{n-1/2} M v^{n+1/2}/2 + u K u/2`` exactly
on the linear path; on the hypoelastic path the stored (complementary) energy is a state
function only to O(strain), so a small drift is physical. The issue's limit is 0.1 % over
10^4 steps (hypoelastic, strains ~2e-4); measured 9.8e-5 (2.5e-4 before the stress
increment was turned to the end configuration, fem.blocked.midpoint_jaumann), hence the
3e-4 bound; the linear path must hold it to round-off.
"""
import numpy as np
import pytest
from mpi4py import MPI

from fem import bcs
from fem.explicit import STEEL, ExplicitSolver
from fem.studies import energy_drift


@pytest.mark.parametrize("kinematics, limit", [("hypoelastic", 3e-4), ("linear", 1e-10)])
def test_energy_drift_over_1e4_steps(kinematics, limit):
    r = energy_drift(kinematics, steps=10_000)
    assert r["steps"] == 10_000
    assert r["max_abs_drift"] < limit
    assert abs(r["balance"]) < 1e-12 * r["initial"]


def test_energy_balance_with_damping_dashpots_and_drive():
    """Bookkeeping identity with every force type: kinetic + works = initial, to round-off;
    and damping removes energy (dissipated > 0)."""
    from dolfinx import mesh

    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.full(3, 0.1)], [4, 4, 4])
    ft, ids = bcs.box_facet_tags(msh)
    conds = [bcs.Fixed("z-min"), bcs.Absorbing("x-max"), bcs.Roller("y-min"),
             bcs.Velocity("z-max", 0.5, component=0, pulse=bcs.HalfSine(1.0, 20e-6)),
             bcs.Pressure("x-min", 1e6, bcs.HalfSine(1.0, 10e-6))]
    s = ExplicitSolver(msh, STEEL, conds, ft, ids, kinematics="hypoelastic",
                       rayleigh=(2e3, 2e-8))
    s.advance(0.9 * s.stable_dt(), 400)
    e = s.energies()
    assert e["dissipated"] > 0.0 and e["external_work"] > 0.0
    assert abs(e["balance"]) < 1e-10 * e["external_work"]
    # physical: what is left is what went in minus what was dissipated, up to O(strain)
    left = e["kinetic"] + e["stored_elastic"]
    assert left == pytest.approx(e["external_work"] - e["dissipated"], rel=1e-2)


def test_changing_the_step_keeps_the_energy_bounded():
    """Variable steps (e.g. a coupling partner's): v advances by the mean of the old and new
    step. Changing dt every 100 steps within [0.3, 0.6] dt_crit keeps the energy within 2 %
    (measured 0.5 %; advancing v by the new step alone grows it by O(1) in the same test on
    a 1-dof oscillator). Frequent changes near the limit are unstable in any variant."""
    from dolfinx import mesh

    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.full(3, 0.1)], [4, 4, 4])
    ft, ids = bcs.box_facet_tags(msh)
    s = ExplicitSolver(msh, STEEL, [bcs.Fixed("z-min")], ft, ids, kinematics="linear")
    X = s.X
    s.v.x.array[:] = (np.sin(np.pi * X[:, 1:2] / 0.1) * np.sin(0.5 * np.pi * X[:, 2:] / 0.1)
                      * np.array([1.0, 0.5, 0.2])).ravel()
    dc, rng = s.stable_dt(), np.random.default_rng(0)
    drift = []
    for _ in range(50):
        s.advance(dc * rng.uniform(0.3, 0.6), 100)
        drift.append(s.energies()["drift"])
    assert np.max(np.abs(drift)) < 0.02
