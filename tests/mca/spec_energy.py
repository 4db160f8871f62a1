"""Stored elastic energy of an MCA body written from design/mca-model.md §2–5 in plain numpy,
independent of the engine's code (mca.diagnostics, mca.reference): positions, rotations and
the linked pairs in, joules out. Used to check energy balances against something other than
the engine's own bookkeeping.

Central part (§2, §3, §5). Automaton i of size a (= d/2), packing N, D, Ω0, S, moduli K, G:
strain of bond direction k ξ_k = (q_k − a)/a, mean strain ξ̄ = Σ_k ξ_k / N over all N
directions, the empty ones at the zero-traction strain ξ_f (−2G(ξ_f − ξ̄) − K D ξ̄ = 0, so
ξ_f = ξ̄ (1 − K D/(2G)) and ξ̄ = Σ_linked ξ / (N − n_f (1 − K D/(2G)))). The energy whose
derivative is the §3 stress, ∂U_i/∂q_k = −S σ_k with σ_k = −2G(ξ_k − ξ̄) − K D ξ̄
(N d S/Ω0 = 2D makes Ω0 D/(N a) = S), is

    U_i = Ω0 D [G (1/N) Σ_k (ξ_k − ξ̄)² + K D ξ̄²/2].

The contact point of a bond of one material sits at q = r/2 (§3: identical automata); for
two materials at the split that equalises the two stresses at ξ̄ = 0,
q_i = (c_i a_i + c_j (r − a_j))/(c_i + c_j), c = 2G/a.

Tangential part (§4), small rotations: the slip of the contact points since the bond was
made s = P_⊥(Δu) − (q_i θ_i + q_j θ_j) × n (Δu the change of x_j − x_i, θ the rotation
vectors, P_⊥ the projection normal to n), the stress τ = −(G_i + G_j) s / r (for equal
automata −(G_i γ_i + G_j γ_j) of §4 integrated), energy S (G_i + G_j) |s|² / (2 r).
Bending/torsion (§4): k_r |θ_j − θ_i|²/2 with the documented factor
k_r = (G_i + G_j) S²/(12 (a_i + a_j)).
"""
import numpy as np


def automaton_table(system):
    """Per-automaton constants (n,) as plain arrays: a, G, K, N, D, Ω0, S (from the bodies'
    materials and packings; nothing from the engine's kind table)."""
    cols = {k: [] for k in ("a", "G", "K", "N", "D", "omega0", "S")}
    for b, body in enumerate(system.bodies):
        from mca.packings import get_packing
        pk = get_packing(body.packing)
        m = body.material
        count = int(np.count_nonzero(system.kind == b))
        for key, val in (("a", body.d / 2), ("G", m.G), ("K", m.K), ("N", pk.coordination),
                         ("D", pk.dim), ("omega0", pk.volume_factor * body.d ** 3),
                         ("S", pk.area_factor * body.d ** 2)):
            cols[key].append(np.full(count, float(val)))
    order = np.argsort(system.kind, kind="stable")
    out = {}
    for key, parts in cols.items():
        arr = np.empty(system.n)
        arr[order] = np.concatenate(parts)
        out[key] = arr
    return out


def _split(r, t, i, j):
    c_i, c_j = 2 * t["G"][i] / t["a"][i], 2 * t["G"][j] / t["a"][j]
    return (c_i * t["a"][i] + c_j * (r - t["a"][j])) / (c_i + c_j)


def central_energy(x, pair_i, pair_j, t):
    """Σ_i U_i (J) at positions ``x`` (n, 3) with the linked pairs (pair_i, pair_j)."""
    d = x[pair_j] - x[pair_i]
    r = np.linalg.norm(d, axis=1)
    q_i = _split(r, t, pair_i, pair_j)
    xi_i = (q_i - t["a"][pair_i]) / t["a"][pair_i]
    xi_j = (r - q_i - t["a"][pair_j]) / t["a"][pair_j]
    n = len(x)
    linked = np.bincount(pair_i, minlength=n) + np.bincount(pair_j, minlength=n)
    s1 = np.bincount(pair_i, xi_i, n) + np.bincount(pair_j, xi_j, n)
    s2 = np.bincount(pair_i, xi_i ** 2, n) + np.bincount(pair_j, xi_j ** 2, n)
    N, G, K, D = t["N"], t["G"], t["K"], t["D"]
    n_f = N - linked
    f = 1.0 - K * D / (2 * G)
    xi_bar = s1 / (N - n_f * f)
    xi_f = f * xi_bar
    var = (s2 + n_f * xi_f ** 2) / N - xi_bar ** 2
    return float((t["omega0"] * D * (G * var + 0.5 * K * D * xi_bar ** 2)).sum())


def shear_and_bending_energy(x, x_ref, theta, pair_i, pair_j, t, bending=True):
    """(tangential, bending) energies (J) of the linked pairs, small rotations ``theta``
    (n, 3) (rad) from the reference positions ``x_ref`` at which every pair was unstrained."""
    d = x[pair_j] - x[pair_i]
    r = np.linalg.norm(d, axis=1)
    n = d / r[:, None]
    du = d - (x_ref[pair_j] - x_ref[pair_i])
    du_t = du - (du * n).sum(axis=1)[:, None] * n
    q_i = _split(r, t, pair_i, pair_j)
    q_j = r - q_i
    slip = du_t - np.cross(q_i[:, None] * theta[pair_i] + q_j[:, None] * theta[pair_j], n)
    g_sum = t["G"][pair_i] + t["G"][pair_j]
    S = np.minimum(t["S"][pair_i], t["S"][pair_j])
    e_t = float((S * g_sum * (slip ** 2).sum(axis=1) / (2 * r)).sum())
    e_b = 0.0
    if bending:
        k_r = g_sum * S * S / (12 * (t["a"][pair_i] + t["a"][pair_j]))
        e_b = float((0.5 * k_r * ((theta[pair_j] - theta[pair_i]) ** 2).sum(axis=1)).sum())
    return e_t, e_b
