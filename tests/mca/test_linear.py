"""The lattice linearised about its reference state (mca/linear.py) and its eigenmodes
(mca/modal.py).

Reference of the stiffness: central finite differences of the step's own force kernels
through the System's public path — a state restored with positions X + εe, velocities εe/h
(and spins, explicit rotation) over the last interval h from zero pair history, evaluated
by ``System.evaluate()`` (the incremental shear and bending laws integrate the rates of that
interval, which at linear order is the integrated law of any path) — column by column for
every DOF of a corner, an edge, a face and an interior automaton of a small block (free
surfaces all round: the many-body term couples neighbours two bonds apart, and the
free-direction strains of §5 enter the mean strains).
"""
import numpy as np
import pytest
from conftest import D, SOFT, block

from mca.errors import InputError
from mca.linear import full_stiffness, linearize
from mca.materials import STEEL
from mca.modal import eigenmodes
from mca.system import Body, System

#: displacement and rotation steps of the differences (m, rad): truncation O(ε²/d²) and
#: round-off O(10⁻¹⁶ d/ε) both far below the bound
EPS_U = 1e-6 * D
EPS_THETA = 1e-6


def fd_columns(system, dofs, nd):
    """(nd·n, len(dofs)) −∂(force, torque)/∂x by central differences of System.evaluate()."""
    X = system.reference_positions.copy()
    h = 0.5 * system.stable_dt()
    system.set_dt(h)
    start = system.checkpoint()
    cols = []
    for dof in dofs:
        i, c = divmod(int(dof), nd)
        eps = EPS_U if c < 3 else EPS_THETA
        out = []
        for sign in (1.0, -1.0):
            u, theta = np.zeros_like(X), np.zeros_like(X)
            (u if c < 3 else theta)[i, c % 3] = sign * eps
            system.restore(dict(start, positions=X + u, velocities_half=u / h,
                                omega_half=theta / h, history=np.zeros_like(start["history"]),
                                history_current=False))
            snap = system.evaluate()
            out.append((np.hstack([snap.force, snap.torque]) if nd == 6 else snap.force).ravel())
        cols.append(-(out[0] - out[1]) / (2.0 * eps))
    system.restore(start)
    return np.array(cols).T


def probe_automata(system):
    """A corner, an edge, a face and the most interior automaton of a box block."""
    X = system.reference_positions
    lo, hi = X.min(axis=0), X.max(axis=0)
    mid = 0.5 * (lo + hi)
    targets = [lo, np.array([mid[0], lo[1], lo[2]]), np.array([mid[0], mid[1], lo[2]]), mid]
    return sorted({int(np.argmin(np.linalg.norm(X - t, axis=1))) for t in targets})


def two_material_group(rotation):
    """Steel under aluminium, bonded across the interface (rest offset 0.05 d)."""
    return System([Body("a", ((0, 0, 0), (3 * D, 3 * D, 2 * D)), STEEL, "sc", D, group="g"),
                   Body("b", ((0, 0, 3.05 * D), (3 * D, 3 * D, 4.05 * D)), SOFT, "sc", D,
                        group="g", origin=(0, 0, 3.05 * D))],
                  rotation=rotation, parallel=False, interface_tolerance=0.1)


def mixed_packing_group(rotation):
    """SC steel under FCC aluminium of size d/√2: interface bonds with their own areas and
    weights (lattice.interface_bonds)."""
    z0 = 2 * D + 1.05 * 0.5 * (D + D / np.sqrt(2))
    return System([Body("a", ((0, 0, 0), (2 * D, 2 * D, 2 * D)), STEEL, "sc", D, group="g"),
                   Body("b", ((0, 0, z0), (2 * D, 2 * D, z0 + 1.5 * D)), SOFT, "fcc",
                        D / np.sqrt(2), group="g", origin=(0, 0, z0))],
                  rotation=rotation, parallel=False)


@pytest.mark.parametrize("packing, rotation", [
    ("sc", "explicit"), ("sc", "none"), ("fcc", "explicit"), ("fcc", "none"),
    ("sc", "averaged"), ("fcc", "averaged"), ("group", "explicit"), ("mixed", "explicit")])
def test_stiffness_matches_finite_differences_of_the_force_kernels(packing, rotation):
    system = {"group": two_material_group, "mixed": mixed_packing_group}.get(
        packing, lambda rot: block(packing, 3, rotation=rot, parallel=False))(rotation)
    K, _, nd = full_stiffness(system)
    assert nd == (6 if rotation == "explicit" else 3)
    probes = probe_automata(system)
    dofs = np.ravel(nd * np.array(probes)[:, None] + np.arange(nd))
    ref = fd_columns(system, dofs, nd)
    got = K[:, dofs].toarray()
    # relative to the largest entry of each column (its own scale: N/m, N/rad or N·m/m)
    err = np.abs(got - ref).max(axis=0) / np.abs(ref).max(axis=0)
    # acceptance 1e-6; measured 5.6e-11 … 8.7e-11 over the seven cases (round-off of the
    # differences: ~1e-16 d/ε)
    assert err.max() < 2.6e-10, f"{packing} {rotation}: worst column {err.max():.2e}"
    # the two-hop reach of the many-body law is in the columns, not only the bonds
    i, col = probes[-1], ref[:, -nd].reshape(system.n, nd)     # u_x of the interior one
    reached = np.flatnonzero(np.abs(col).max(axis=1) > 1e-9 * np.abs(col).max())
    assert len(np.setdiff1d(reached, np.r_[i, system.nbr[i, :system.n_nbr[i]]])) > 0


@pytest.mark.parametrize("rotation", ["explicit", "none", "averaged"])
def test_stiffness_is_symmetric(rotation):
    """The laws are assembled as the step evaluates them, not from an energy: symmetry is a
    result (measured max |K − Kᵀ|/max |K| 2.1e-17 … 6.8e-17, round-off)."""
    model = linearize(block("fcc", 3, rotation=rotation, parallel=False))
    assert model.asymmetry < 2e-16


@pytest.mark.parametrize("rotation, rigid", [("explicit", 6), ("averaged", 6), ("none", 3)])
def test_free_block_has_the_rigid_modes_the_laws_allow(rotation, rigid):
    """Rigid translation and rotation cost nothing with explicit and averaged rotation
    (mca-model §7); without rotation the shear law resists a rigid rotation of the pair axes,
    leaving the 3 translations only. Measured: rigid ≤ 7.4e-7 (explicit), 8.3e-8 (averaged),
    6.6e-9 (none) of the first elastic mode."""
    system = System([Body("b", ((0, 0, 0), (5 * D, 3 * D, 3 * D)), STEEL, "sc", D)],
                    rotation=rotation, parallel=False)
    modes = eigenmodes(linearize(system), rigid + 2)
    f = modes.frequencies_hz
    assert np.all(f[:rigid] < 2.2e-6 * f[rigid])


@pytest.mark.parametrize("packing, rotation", [("sc", "explicit"), ("fcc", "none")])
def test_shift_invert_modes_match_a_dense_eigensolve(packing, rotation):
    """The sparse shift-and-invert Lanczos against LAPACK on the dense pencil (a clamped
    bar: its x-min layer fixed)."""
    from scipy.linalg import eigh

    from mca.selection import select_face

    system = System([Body("bar", ((0, 0, 0), (8 * D, 2 * D, 2 * D)), STEEL, packing, D)],
                    rotation=rotation, parallel=False)
    model = linearize(system, fixed=select_face(system.reference_positions, "x-min", D))
    modes = eigenmodes(model, 6)
    dense = np.sqrt(eigh(model.K.toarray(), np.diag(model.M), eigvals_only=True)[:6]) / (2 * np.pi)
    assert modes.frequencies_hz == pytest.approx(dense, rel=1.2e-11)   # measured ≤ 3.8e-12
    assert modes.residuals.max() < 6e-15                             # measured ≤ 1.9e-15
    assert modes.shift == 0.0


def test_fixed_and_prescribed_dofs_are_removed():
    system = block("sc", 3, parallel=False)
    full = linearize(system)
    system.prescribe_velocity([5], 0.0, components=(1,))
    model = linearize(system, fixed=[0, 1])
    assert model.ndof == full.ndof - 2 * 6 - 1
    assert not np.any(np.isin(model.automaton, [0, 1]))
    assert not np.any((model.automaton == 5) & (model.component == 1))
    with pytest.raises(InputError, match="fixed"):
        linearize(system, fixed=[system.n])


def test_refuses_contacts():
    with pytest.raises(InputError, match="contacts"):
        linearize(block("sc", 3, parallel=False, contact=True))
