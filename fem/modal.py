"""Modal analysis: K x = ω² M x with SLEPc shift-and-invert (MUMPS Cholesky), P1/P2.

Dirichlet rows carry 1 on the diagonal of K and 0 on M, so their eigenvalues are infinite
and never reach the shift-and-invert spectrum (1 on both would give spurious λ = 1 modes,
design/dolfinx-0.5-notes.md §1). Without fixed faces the shift is slightly negative and the
six rigid-body modes come out near 0 Hz (label ``rigid``).

Mode labels, for a bar (one bounding-box side at least twice the others): the M-weighted
share of the kinetic energy in each displacement component and in the rotation about the
bar axis gives ``bending-<dir>-k``, ``torsion-k``, ``axial-k``; degenerate bending pairs
(square sections) are first rotated within their 2-D eigenspace to align with the section
axes, so that the labels and the written shapes do not depend on how the solver happened to
mix them.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from fem.errors import InputError, NumericalError

#: energy share above which a mode is called after one motion
LABEL_SHARE = 0.75
#: relative frequency gap below which two modes are treated as one degenerate pair
PAIR_GAP = 2e-3


@dataclass
class ModalResult:
    """Result of :func:`modal_analysis` (frequencies ascending)."""

    frequencies_hz: list[float]
    labels: list[str]
    dofs: int
    cells: int
    degree: int
    relative_errors: list[float]
    wall_s: dict[str, float] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    shares: list[dict[str, float]] = field(default_factory=list)
    #: (nev, n, 3) mode shapes at ``sample_points`` (the labelled, aligned modes), if asked
    sampled: np.ndarray | None = None


def _assemble(V, K_mod, G_mod, rho, bcs):
    from dolfinx import fem
    from dolfinx.fem import petsc as fpetsc

    from fem.forms import mass_form, stiffness_form

    K = fpetsc.assemble_matrix(fem.form(stiffness_form(V, K_mod, G_mod)), bcs=bcs, diagonal=1.0)
    K.assemble()
    M = fpetsc.assemble_matrix(fem.form(mass_form(V, rho)), bcs=bcs, diagonal=0.0)
    M.assemble()
    return K, M


def _solve(K, M, nev: int, shift: float, tol: float):
    from slepc4py import SLEPc

    eps = SLEPc.EPS().create(K.getComm())
    eps.setOperators(K, M)
    eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
    eps.setDimensions(nev=nev, ncv=max(2 * nev, nev + 15))
    eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
    eps.setTarget(shift)
    st = eps.getST()
    st.setType(SLEPc.ST.Type.SINVERT)
    st.setShift(shift)
    ksp = st.getKSP()
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("cholesky")
    pc.setFactorSolverType("mumps")
    eps.setTolerances(tol, 200)
    eps.solve()
    return eps


def _free_shift(K, M) -> float:
    """A small negative shift making K - σM definite when nothing is fixed (rad²/s²)."""
    from petsc4py import PETSc

    return -1e-8 * K.norm(PETSc.NormType.INFINITY) / M.norm(PETSc.NormType.INFINITY)


def modal_analysis(tmesh, K: float, G: float, rho: float, fixed=("x-min",), degree: int = 2,
                   nev: int = 10, output_dir: str | None = None, tol: float = 1e-10,
                   rollers=None, sample_points=None) -> ModalResult:
    """Lowest ``nev`` eigenfrequencies and mode shapes of a linear elastic body (collective).

    Args:
        tmesh: fem.mesh_io.TaggedMesh.
        K, G: bulk and shear modulus (Pa); rho: density (kg/m^3).
        fixed: face names clamped (u = 0); empty -> free body (rigid modes near 0 Hz).
        degree: Lagrange degree (1 or 2; P2 for accuracy, P1 locks in bending).
        nev: number of modes.
        output_dir: write ``modes.xdmf`` (P1 shapes, max |u| = 1, "time" = mode index) there
            (a path ending in ``.xdmf`` is used as the file name).
        tol: SLEPc relative tolerance.
        rollers: optional ``{face name: components}`` (0, 1, 2 = x, y, z) held at zero on
            that face (a roller or sliding support); with no ``fixed`` face the body keeps
            rigid motions along the free components (negative shift, label ``rigid``).
        sample_points: optional (n, 3) points (m): the modes' values there (fem.sample) are
            returned as ``sampled``.

    Returns:
        ModalResult.

    Raises:
        InputError: unknown face name, bad degree or nev. NumericalError: not converged.
    """
    from dolfinx import fem
    from petsc4py import PETSc

    if degree not in (1, 2):
        raise InputError(f"degree: must be 1 or 2, got {degree!r}")
    if int(nev) < 1:
        raise InputError(f"modes: must be >= 1, got {nev!r}")
    msh = tmesh.mesh
    wall = {}
    t0 = time.perf_counter()
    facets = np.unique(np.concatenate([tmesh.facets(name) for name in fixed] or [np.empty(0, np.int32)]))
    V = fem.VectorFunctionSpace(msh, ("Lagrange", degree))
    bcs = []
    if fixed:
        dofs = fem.locate_dofs_topological(V, msh.topology.dim - 1, facets.astype(np.int32))
        bcs = [fem.dirichletbc(np.zeros(3, dtype=PETSc.ScalarType), dofs, V)]
    for name, comps in (rollers or {}).items():
        rfacets = tmesh.facets(name).astype(np.int32)
        for c in comps:
            sub = V.sub(int(c))
            rdofs = fem.locate_dofs_topological(sub, msh.topology.dim - 1, rfacets)
            bcs.append(fem.dirichletbc(PETSc.ScalarType(0.0), rdofs, sub))
    Kmat, Mmat = _assemble(V, K, G, rho, bcs)
    shift = 0.0 if fixed else _free_shift(Kmat, Mmat)
    wall["assemble"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    eps = _solve(Kmat, Mmat, int(nev), shift, tol)
    wall["solve"] = time.perf_counter() - t0
    nconv = eps.getConverged()
    if nconv < nev:
        raise NumericalError(f"modal: SLEPc converged {nconv} of {nev} modes (shift {shift:g}); "
                             "try fewer modes or a finer tolerance")
    t0 = time.perf_counter()
    lams, modes, errors = _eigenpairs(eps, Kmat, V, nconv)
    wall["eigenvectors"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    order = np.argsort(lams)[:nev]
    lams = [lams[i] for i in order]
    modes = [modes[i] for i in order]
    errors = [errors[i] for i in order]
    freqs = [math.sqrt(max(lam, 0.0)) / (2.0 * math.pi) for lam in lams]
    labels, shares, modes = label_modes(V, Mmat, Kmat, freqs, modes, rigid=not fixed)
    wall["label"] = time.perf_counter() - t0
    sampled = None
    if sample_points is not None:
        from fem.sample import PointSampler

        sampler = PointSampler(msh, sample_points)
        sampled = np.stack([sampler.values(u) for u in modes])
    files = []
    if output_dir:
        t0 = time.perf_counter()
        files = write_modes(V, modes, freqs, labels, output_dir)
        wall["output"] = time.perf_counter() - t0
    eps.destroy()
    Kmat.destroy()
    Mmat.destroy()
    imap = V.dofmap.index_map
    return ModalResult(
        frequencies_hz=freqs, labels=labels, dofs=imap.size_global * V.dofmap.index_map_bs,
        cells=msh.topology.index_map(3).size_global, degree=degree, relative_errors=errors,
        wall_s=wall, files=files, shares=shares, sampled=sampled)


def _eigenpairs(eps, Kmat, V, nconv):
    """All converged (λ, mode Function, relative error); modes with ghosts updated."""
    from dolfinx import fem

    lams, modes, errors = [], [], []
    vr, vi = Kmat.createVecs()
    n_owned = V.dofmap.index_map.size_local * V.dofmap.index_map_bs
    for i in range(nconv):
        lam = eps.getEigenpair(i, vr, vi).real
        u = fem.Function(V)
        u.x.array[:n_owned] = vr.array_r
        u.x.scatter_forward()
        lams.append(lam)
        modes.append(u)
        errors.append(float(eps.computeError(i)))
    return lams, modes, errors


def bar_axis(msh):
    """(axis index, section centre (3,)) if the mesh bounding box is a bar, else None."""
    from mpi4py import MPI

    x = msh.geometry.x
    lo, hi = np.empty(3), np.empty(3)
    # buffer Allreduce: the pickle-based allreduce cannot take min() of numpy arrays
    msh.comm.Allreduce(x.min(axis=0) if len(x) else np.full(3, np.inf), lo, op=MPI.MIN)
    msh.comm.Allreduce(x.max(axis=0) if len(x) else np.full(3, -np.inf), hi, op=MPI.MAX)
    ext = hi - lo
    axis = int(np.argmax(ext))
    others = np.delete(ext, axis)
    if ext[axis] < 2.0 * others.max():
        return None
    return axis, 0.5 * (lo + hi)


def _mass_inner(Mmat, a, b) -> float:
    """a^T M b for two dolfinx Functions (collective)."""
    y = Mmat.createVecLeft()
    Mmat.mult(b.vector, y)
    return y.dot(a.vector)


def _owned(u) -> np.ndarray:
    """Owned dofs of a vector Function as an (n_nodes, 3) view."""
    imap = u.function_space.dofmap.index_map
    return u.x.array[: imap.size_local * 3].reshape(-1, 3)


def _component_products(Mmat, u, v) -> np.ndarray:
    """(P_c u)^T M (P_c v) for c = x, y, z, shape (3,) (collective).

    The mass form rho u.w couples only equal components, so M P_c = P_c M and one matvec
    gives all three.
    """
    from mpi4py import MPI

    Mv = Mmat.createVecLeft()
    Mmat.mult(v.vector, Mv)
    local = np.einsum("ij,ij->j", _owned(u), Mv.array_r.reshape(-1, 3))
    out = np.empty(3)
    u.function_space.mesh.comm.Allreduce(local, out, op=MPI.SUM)
    return out


def _tangent(V, axis, centre) -> np.ndarray:
    """Unit tangent of a rotation about the bar axis at each node, shape (n_nodes, 3)."""
    r = V.tabulate_dof_coordinates() - centre
    r[:, axis] = 0.0
    tang = np.cross(np.eye(3)[axis], r)
    norm = np.linalg.norm(tang, axis=1)
    return np.divide(tang, norm[:, None], out=np.zeros_like(tang), where=norm[:, None] > 0)


def _shares(V, Mmat, u, tang) -> dict[str, float]:
    """M-weighted kinetic-energy shares of u in x, y, z and in rotation about the bar axis."""
    from dolfinx import fem

    comp = _component_products(Mmat, u, u)
    total = comp.sum()
    sh = {"xyz"[c]: float(comp[c] / total) for c in range(3)}
    arr = u.x.array.reshape(-1, 3)
    rot = fem.Function(V)
    rot.x.array.reshape(-1, 3)[:] = np.einsum("ij,ij->i", arr, tang)[:, None] * tang
    sh["rotation"] = _mass_inner(Mmat, rot, rot) / total
    return sh


def _align_pair(V, Mmat, Kmat, pair, transverse):
    """Rotate two near-degenerate modes to pure bending along each transverse axis.

    Solves the 2x2 problem (P_t u_a, M P_t u_b) c = μ (u_a, M u_b) c for the transverse
    component t; returns the two recombined Functions ordered by Rayleigh quotient.
    """
    from dolfinx import fem
    from scipy.linalg import eigh

    c0 = transverse[0]
    prods = [[_component_products(Mmat, pair[a], pair[b]) for b in range(2)] for a in range(2)]
    A = np.array([[prods[a][b][c0] for b in range(2)] for a in range(2)])
    B = np.array([[prods[a][b].sum() for b in range(2)] for a in range(2)])
    Kb = np.array([[_mass_inner(Kmat, pair[a], pair[b]) for b in range(2)] for a in range(2)])
    _, coef = eigh(0.5 * (A + A.T), 0.5 * (B + B.T))
    out = []
    for k in range(2):
        w = fem.Function(V)
        w.x.array[:] = coef[0, k] * pair[0].x.array + coef[1, k] * pair[1].x.array
        c = coef[:, k]
        out.append((c @ Kb @ c / (c @ B @ c), w))
    out.sort(key=lambda t: t[0])
    return [w for _, w in out]


def mode_name(sh, axis, rigid_mode: bool) -> str:
    """Name of one mode from its kinetic-energy shares ``sh`` (dict x, y, z, rotation about the
    bar axis, summing to 1 over x, y, z): ``torsion``, ``axial``, ``bending-<dir>``,
    ``bending`` (transverse, no single direction), ``mixed`` or ``rigid``.

    Pure (numpy-free) so that other discretisations (the automata, hybrid/lattice_modes.py)
    classify their modes with the same rule."""
    if rigid_mode:
        return "rigid"
    names = "xyz"
    if sh["rotation"] > LABEL_SHARE:
        return "torsion"
    if sh[names[axis]] > LABEL_SHARE:
        return "axial"
    for c in range(3):
        if c != axis and sh[names[c]] > LABEL_SHARE:
            return f"bending-{names[c]}"
    if 1.0 - sh[names[axis]] > LABEL_SHARE:
        return "bending"
    return "mixed"


def number_labels(names) -> list[str]:
    """Ordinals per family, by ascending frequency: ``bending-y`` -> ``bending-y-1``, ...;
    ``mixed``, ``rigid`` and ``bending`` (of no single direction: a split, mixed pair on a
    coarse mesh; mode_keys still orders it in its family) stay without one."""
    counts: dict[str, int] = {}
    labels = []
    for base in names:
        counts[base] = counts.get(base, 0) + 1
        labels.append(f"{base}-{counts[base]}" if base not in ("mixed", "rigid", "bending") else base)
    return labels


def degenerate_pairs(freqs, is_rigid):
    """Start indices i of the pairs (i, i+1) closer than PAIR_GAP in frequency (not rigid),
    scanned left to right, a mode belonging to one pair at most."""
    out, i = [], 0
    while i + 1 < len(freqs):
        gap = abs(freqs[i + 1] - freqs[i]) / max(freqs[i + 1], 1e-300)
        if gap < PAIR_GAP and not is_rigid[i]:
            out.append(i)
            i += 2
        else:
            i += 1
    return out


def is_bending_pair(shares, axis) -> bool:
    """Both modes of a pair transverse (axial share below 1 − LABEL_SHARE) and not torsion."""
    return all(1.0 - s["xyz"[axis]] > LABEL_SHARE and s["rotation"] < LABEL_SHARE for s in shares)


def label_modes(V, Mmat, Kmat, freqs, modes, rigid=False):
    """Labels (``bending-y-1``, ``torsion-1``, ``axial-1``, ``bending`` if of no single direction,
    ``mixed``, ``rigid``), energy shares (dicts x, y, z, rotation) and (re-aligned) modes.

    Returns ``([""]*n, [], modes)`` when the body is not a bar.
    """
    geo = bar_axis(V.mesh)
    if geo is None:
        return [""] * len(modes), [], modes
    axis, centre = geo
    tang = _tangent(V, axis, centre)
    transverse = [c for c in range(3) if c != axis]
    fmax = max(freqs) if freqs else 0.0
    is_rigid = [rigid and f < 1e-3 * max(fmax, 1e-30) for f in freqs]
    modes = list(modes)
    for i in degenerate_pairs(freqs, is_rigid):
        if is_bending_pair([_shares(V, Mmat, modes[j], tang) for j in (i, i + 1)], axis):
            modes[i], modes[i + 1] = _align_pair(V, Mmat, Kmat, modes[i:i + 2], transverse)
    shares = [_shares(V, Mmat, u, tang) for u in modes]
    labels = number_labels([mode_name(sh, axis, rig) for sh, rig in zip(shares, is_rigid)])
    return labels, shares, modes


def write_modes(V, modes, freqs, labels, output_dir: str) -> list[str]:
    """Write mode shapes to ``output_dir/modes.xdmf`` (or to ``output_dir`` if it ends in .xdmf).

    P1 shapes (P2 interpolated), scaled to max |u| = 1, "time" = mode index (0-based).
    """
    import os

    from dolfinx import fem, io
    from mpi4py import MPI

    msh = V.mesh
    path = output_dir if output_dir.endswith(".xdmf") else os.path.join(output_dir, "modes.xdmf")
    if msh.comm.rank == 0:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    msh.comm.barrier()
    V1 = V if V.ufl_element().degree() == 1 else fem.VectorFunctionSpace(msh, ("Lagrange", 1))
    out = fem.Function(V1, name="mode")
    with io.XDMFFile(msh.comm, path, "w") as xdmf:
        xdmf.write_mesh(msh)
        for k, u in enumerate(modes):
            out.interpolate(u)
            amp = np.linalg.norm(out.x.array.reshape(-1, 3), axis=1)
            amax = msh.comm.allreduce(float(amp.max()) if len(amp) else 0.0, op=MPI.MAX)
            out.x.array[:] /= amax if amax > 0 else 1.0
            xdmf.write_function(out, float(k))
    return [path, path[:-5] + ".h5"]


def family(label: str) -> str:
    """Motion family of a label: ``bending-y-2`` -> ``bending``, ``torsion-1`` -> ``torsion``."""
    return label.split("-", 1)[0] if label else ""


def mode_keys(labels) -> list[str]:
    """Mesh-independent keys ``<family>#<ordinal>`` (e.g. ``bending#3``), by ascending frequency.

    Bending directions are dropped: on coarse meshes a degenerate pair is split and mixed, so
    only the order within the family identifies a mode across meshes. Unlabelled modes get
    ``mode#<index>``.
    """
    counts: dict[str, int] = {}
    keys = []
    for i, lab in enumerate(labels):
        fam = family(lab)
        if fam in ("", "mixed"):
            keys.append(f"mode#{i + 1}")
            continue
        counts[fam] = counts.get(fam, 0) + 1
        keys.append(f"{fam}#{counts[fam]}")
    return keys


def reference_by_key(refs: dict) -> dict[str, tuple[float, str]]:
    """Analytic cantilever references (fem.analytic.cantilever_references) keyed like mode_keys.

    Bending: Timoshenko values of both directions sorted ascending; torsion: Saint-Venant;
    axial: rod. Returns ``{key: (frequency_hz, source)}``.
    """
    bending = sorted(v["timoshenko"] for k, v in refs.items() if k.startswith("bending-"))
    out = {f"bending#{i + 1}": (f, "timoshenko") for i, f in enumerate(bending)}
    if "torsion-1" in refs:
        out["torsion#1"] = (refs["torsion-1"]["saint_venant"], "saint-venant")
    out["axial#1"] = (refs["axial-1"]["rod"], "rod")
    return out
