"""Mode labels of the automata's modes with the rule of the FEM modal analysis.

The classification (kinetic-energy shares of the displacement components and of the
rotation about the bar axis, thresholds, ordinals, degenerate bending pairs turned to the
section axes) is fem.modal's (``mode_name``, ``number_labels``, ``degenerate_pairs``,
``is_bending_pair``: pure functions, importable without dolfinx); what differs is only how
the shares are computed: here on the automata's translations with their diagonal masses
(M-weighted, like the FEM's consistent mass), the rotational DOF of explicit rotation
left out as the FEM has none.
"""
from __future__ import annotations

import numpy as np


def lattice_bar_axis(positions: np.ndarray):
    """(axis index, centre (3,)) if the automata's bounding box is a bar (one side at least
    twice the others), else None."""
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    ext = hi - lo
    axis = int(np.argmax(ext))
    if ext[axis] < 2.0 * np.delete(ext, axis).max():
        return None
    return axis, 0.5 * (lo + hi)


def _tangent(positions, axis, centre) -> np.ndarray:
    """(n, 3) unit tangent of a rotation about the bar axis (zero on the axis)."""
    r = positions - centre
    r[:, axis] = 0.0
    tang = np.cross(np.eye(3)[axis], r)
    norm = np.linalg.norm(tang, axis=1)
    return np.divide(tang, norm[:, None], out=np.zeros_like(tang), where=norm[:, None] > 0)


def shares(u: np.ndarray, mass: np.ndarray, tang: np.ndarray) -> dict:
    """M-weighted shares of the field u (n, 3) in x, y, z and in rotation about the bar axis."""
    comp = np.einsum("i,ij->j", mass, u * u)
    total = comp.sum()
    out = {"xyz"[c]: float(comp[c] / total) for c in range(3)}
    t = np.einsum("ij,ij->i", u, tang)
    out["rotation"] = float(np.dot(mass, t * t) / total)
    return out


def _align_pair(model, vecs, disp, mass, transverse):
    """Two near-degenerate bending modes recombined into pure bending along each transverse
    axis: (P_t u_a, M P_t u_b) c = μ (u_a, M u_b) c (translations, t the first transverse
    axis); returned by ascending Rayleigh quotient φᵀKφ/φᵀMφ of the full DOF vectors."""
    from scipy.linalg import eigh

    t = transverse[0]
    A = np.array([[np.dot(mass, disp[a][:, t] * disp[b][:, t]) for b in range(2)] for a in range(2)])
    B = np.array([[np.einsum("i,ij->", mass, disp[a] * disp[b]) for b in range(2)] for a in range(2)])
    _, coef = eigh(0.5 * (A + A.T), 0.5 * (B + B.T))
    out = []
    for k in range(2):
        phi = coef[0, k] * vecs[:, 0] + coef[1, k] * vecs[:, 1]
        out.append((float(phi @ (model.K @ phi)) / float(phi @ (model.M * phi)), phi))
    out.sort(key=lambda item: item[0])
    return np.column_stack([phi for _, phi in out])


def label_lattice_modes(model, freqs, vectors, positions, rigid: bool = False):
    """Labels like fem.modal.label_modes for modes of a :class:`mca.linear.LinearModel`.

    Args:
        model: the linearised lattice; freqs: (k,) Hz ascending; vectors: (ndof, k).
        positions: (n, 3) reference positions of all automata (m).
        rigid: the body is free (modes below 10⁻³ of the highest are ``rigid``).

    Returns:
        (labels, shares (list of dicts), vectors (ndof, k) with bending pairs aligned);
        labels all '' when the body is not a bar.
    """
    from fem.modal import degenerate_pairs, is_bending_pair, mode_name, number_labels

    geo = lattice_bar_axis(positions)
    vectors = np.array(vectors, float, copy=True)
    if geo is None:
        return [""] * len(freqs), [], vectors
    axis, centre = geo
    tang = _tangent(positions, axis, centre)
    mass = np.zeros(model.n_automata)
    tr = model.component < 3
    mass[model.automaton[tr]] = model.M[tr]
    transverse = [c for c in range(3) if c != axis]
    fmax = max(freqs) if len(freqs) else 0.0
    is_rigid = [rigid and f < 1e-3 * max(fmax, 1e-30) for f in freqs]
    for i in degenerate_pairs(list(freqs), is_rigid):
        disp = model.displacements(vectors[:, i:i + 2])
        if is_bending_pair([shares(u, mass, tang) for u in disp], axis):
            vectors[:, i:i + 2] = _align_pair(model, vectors[:, i:i + 2], disp, mass, transverse)
    sh = [shares(u, mass, tang) for u in model.displacements(vectors)]
    labels = number_labels([mode_name(s, axis, r) for s, r in zip(sh, is_rigid)])
    return labels, sh, vectors
