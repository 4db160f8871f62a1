"""The hypoelastic step the solver runs: one pass over the cells in SIMD blocks.

Per block of ``B`` cells: gather (edges of the current cell and velocity differences of its
nodes, the stress) into flat structure-of-arrays scratch, one arithmetic loop over the
block (mid-step gradient, Hughes-Winget stress update, forces on the current cell:
the formulas of ``fem.kernels.hypoelastic_step_force``), then the scatter of the nodal
forces. Why it is laid out this way (measured on this project's 2-core VM, min of
repeated runs; design/dolfinx-0.5-notes.md §3 for the context):

* Scratch rows are ``R = B + 8`` doubles apart, not ``B``: with ``B = 64`` rows 8 apart
  sat exactly 4 KiB apart and loads/stores of different rows falsely aliased
  (the two simple passes of the earlier 3-pass kernel cost 10 ns/cell each, 2.5x their
  arithmetic).
* One arithmetic loop, not three passes: LLVM still vectorises it (AVX-512 here) and
  the intermediate rows (gradients, forces of the 3-pass kernel) never go to memory;
  ~9 against ~24 ns/cell of arithmetic.
* Node indices are read as unsigned: numba wraps negative (signed) indices with a
  compare-and-select per access; the gather of 24 node values went 9.3 -> 6.9 ns/cell.
  Flat (1-D) views of all arrays (cells included: another 4-6 % of the step) make the
  addresses ``3 n + k`` shift-adds instead of multiplies by runtime strides.
* The stress increment turned by the half rotation (``midpoint_jaumann``) costs a second
  rotation and a square root per cell; the loop stays vectorised (same vector width),
  fused kernel 57 -> 68 ns/cell (18 000 cells, medians of 7 alternating rounds on a
  2-core machine shared at load ~5: the size of the change is uncertain, its sign not).

Arrays as in fem/kernels.py: ``cells`` (nc, 4) int32 (any integer type), ``x`` (nn, 3)
current positions X + u^{n+1} (m), ``v`` (nn, 3) v^{n+1/2} (m/s), ``sigma`` (nc, 6)
Cauchy stress (Pa, Voigt xx yy zz yz xz xy) updated in place, ``f`` (nn, 3) nodal force
(N), accumulated (not zeroed). All must be C-contiguous float64.
"""
from __future__ import annotations

import numpy as np
from numba import njit

#: fast-math without ``nnan``/``ninf``: with them LLVM may assume no NaN and fold the
#: inverted/non-finite cell test ``not (x > 0)`` into ``x <= 0``, which is false for a
#: NaN (a NaN cell then went unreported). Reassociation (vectorised sums), contraction
#: (FMA), reciprocals, approximate functions and the sign of zero stay allowed.
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
JIT = dict(cache=True, fastmath=set(FASTMATH), nogil=True, error_model="numpy")

#: cells per block (scratch ~ 40 rows of R doubles = 23 KiB: stays in L1)
B = 64
#: row stride of the scratch (doubles); B + 8 keeps rows off 4 KiB multiples
R = B + 8


@njit(**JIT)
def _gather(cf, xf, vf, sf, sign6, G, S, sg, first, nb):
    """Block gather: current edges E_a = x_a - x_0 (rows 0-8), velocity differences
    v_a - v_0 (rows 9-17), stress (S rows 0-5), reference orientation sign (sg)."""
    for j in range(nb):
        c = first + j
        q = np.uint64(4) * np.uint64(c)
        a0 = np.uint64(3) * np.uint64(cf[q])
        a1 = np.uint64(3) * np.uint64(cf[q + np.uint64(1)])
        a2 = np.uint64(3) * np.uint64(cf[q + np.uint64(2)])
        a3 = np.uint64(3) * np.uint64(cf[q + np.uint64(3)])
        x0, y0, z0 = xf[a0], xf[a0 + 1], xf[a0 + 2]
        u0, v0, w0 = vf[a0], vf[a0 + 1], vf[a0 + 2]
        G[j], G[R + j], G[2 * R + j] = xf[a1] - x0, xf[a1 + 1] - y0, xf[a1 + 2] - z0
        G[3 * R + j], G[4 * R + j], G[5 * R + j] = xf[a2] - x0, xf[a2 + 1] - y0, xf[a2 + 2] - z0
        G[6 * R + j], G[7 * R + j], G[8 * R + j] = xf[a3] - x0, xf[a3 + 1] - y0, xf[a3 + 2] - z0
        G[9 * R + j], G[10 * R + j], G[11 * R + j] = vf[a1] - u0, vf[a1 + 1] - v0, vf[a1 + 2] - w0
        G[12 * R + j], G[13 * R + j], G[14 * R + j] = vf[a2] - u0, vf[a2 + 1] - v0, vf[a2 + 2] - w0
        G[15 * R + j], G[16 * R + j], G[17 * R + j] = vf[a3] - u0, vf[a3 + 1] - v0, vf[a3 + 2] - w0
        s = 6 * c
        S[j], S[R + j], S[2 * R + j] = sf[s], sf[s + 1], sf[s + 2]
        S[3 * R + j], S[4 * R + j], S[5 * R + j] = sf[s + 3], sf[s + 4], sf[s + 5]
        sg[j] = sign6[c]


@njit(**JIT)
def _scatter(cf, ff, sf, S, F, first, nb, store_stress):
    """Block scatter: forces on nodes 1..3 (F rows 0-8), node 0 gets minus their sum;
    the updated stress back into sigma (if ``store_stress``)."""
    for j in range(nb):
        c = first + j
        q = np.uint64(4) * np.uint64(c)
        a0 = np.uint64(3) * np.uint64(cf[q])
        a1 = np.uint64(3) * np.uint64(cf[q + np.uint64(1)])
        a2 = np.uint64(3) * np.uint64(cf[q + np.uint64(2)])
        a3 = np.uint64(3) * np.uint64(cf[q + np.uint64(3)])
        f1x, f1y, f1z = F[j], F[R + j], F[2 * R + j]
        f2x, f2y, f2z = F[3 * R + j], F[4 * R + j], F[5 * R + j]
        f3x, f3y, f3z = F[6 * R + j], F[7 * R + j], F[8 * R + j]
        ff[a0] -= f1x + f2x + f3x
        ff[a0 + 1] -= f1y + f2y + f3y
        ff[a0 + 2] -= f1z + f2z + f3z
        ff[a1] += f1x
        ff[a1 + 1] += f1y
        ff[a1 + 2] += f1z
        ff[a2] += f2x
        ff[a2 + 1] += f2y
        ff[a2 + 2] += f2z
        ff[a3] += f3x
        ff[a3 + 1] += f3y
        ff[a3 + 2] += f3z
        if store_stress:
            s = 6 * c
            sf[s], sf[s + 1], sf[s + 2] = S[j], S[R + j], S[2 * R + j]
            sf[s + 3], sf[s + 4], sf[s + 5] = S[3 * R + j], S[4 * R + j], S[5 * R + j]


@njit(inline="always", **JIT)
def _half_rotation(a0, a1, a2):
    """The rotation halfway along the Cayley rotation ``Q = (I - A)^-1 (I + A)`` of the
    skew ``A`` with axial vector ``a``: ``Q_h`` with ``Q_h Q_h = Q`` (9 entries, row-major).

    Q turns by ``theta`` with ``tan(theta/2) = |a|``; with ``g = cos(theta/2) =
    1/sqrt(1 + |a|^2)``, Rodrigues' formula for theta/2 is ``Q_h = I + g A + g^2/(1+g) A^2``
    (``g A`` = sin(theta/2) times the unit axis, ``g^2/(1+g) |a|^2 = 1 - cos(theta/2)``)."""
    g = 1.0 / np.sqrt(1.0 + a0 * a0 + a1 * a1 + a2 * a2)
    g2 = g * g / (1.0 + g)
    return (1.0 - g2 * (a1 * a1 + a2 * a2), -g * a2 + g2 * a0 * a1, g * a1 + g2 * a0 * a2,
            g * a2 + g2 * a0 * a1, 1.0 - g2 * (a0 * a0 + a2 * a2), -g * a0 + g2 * a1 * a2,
            -g * a1 + g2 * a0 * a2, g * a0 + g2 * a1 * a2, 1.0 - g2 * (a0 * a0 + a1 * a1))


@njit(inline="always", **JIT)
def _rotate_sym(q00, q01, q02, q10, q11, q12, q20, q21, q22, sxx, syy, szz, syz, sxz, sxy):
    """``Q S Q^T`` of a symmetric S (Voigt xx yy zz yz xz xy in and out)."""
    t00 = q00 * sxx + q01 * sxy + q02 * sxz
    t01 = q00 * sxy + q01 * syy + q02 * syz
    t02 = q00 * sxz + q01 * syz + q02 * szz
    t10 = q10 * sxx + q11 * sxy + q12 * sxz
    t11 = q10 * sxy + q11 * syy + q12 * syz
    t12 = q10 * sxz + q11 * syz + q12 * szz
    t20 = q20 * sxx + q21 * sxy + q22 * sxz
    t21 = q20 * sxy + q21 * syy + q22 * syz
    t22 = q20 * sxz + q21 * syz + q22 * szz
    return (t00 * q00 + t01 * q01 + t02 * q02,
            t10 * q10 + t11 * q11 + t12 * q12,
            t20 * q20 + t21 * q21 + t22 * q22,
            t10 * q20 + t11 * q21 + t12 * q22,
            t00 * q20 + t01 * q21 + t02 * q22,
            t00 * q10 + t01 * q11 + t02 * q12)


@njit(inline="always", **JIT)
def midpoint_jaumann(sxx, syy, szz, syz, sxz, sxy, l00, l01, l02, l10, l11, l12, l20, l21, l22,
                     hw, ldt, m1, m2):
    """Hughes-Winget step of one stress with the increment in the frame it was measured in:
    ``sigma <- Q_h (Q_h sigma Q_h^T + dt C:D) Q_h^T``, ``Q_h Q_h = Q`` the Cayley rotation
    of ``dt/2 W`` (L the mid-step velocity gradient, 1/s; ``hw`` = dt/4, 0 drops the
    rotation; ``ldt, m1, m2`` = lambda dt, mu dt, 2 mu dt in Pa s).

    ``dt C:D`` is the strain increment of the mid-step configuration: turned by the second
    half rotation it lands in the end configuration with the stress of the step's start
    (turned by all of Q), where the forces are taken. Adding it unturned (``Q sigma Q^T +
    dt C:D``) leaves every increment, hence the whole stress, half a rotation increment
    behind the material: under a spin Omega the forces then carry a skew-symmetric
    (circulatory) stiffness of relative size Omega dt / 2 that feeds the high modes of a
    spinning body (energy growth per turn independent of Omega, rising with omega dt) and
    makes the co-rotated stress only first-order accurate."""
    q00, q01, q02, q10, q11, q12, q20, q21, q22 = _half_rotation(
        hw * (l21 - l12), hw * (l02 - l20), hw * (l10 - l01))
    sxx, syy, szz, syz, sxz, sxy = _rotate_sym(q00, q01, q02, q10, q11, q12, q20, q21, q22,
                                               sxx, syy, szz, syz, sxz, sxy)
    dl = ldt * (l00 + l11 + l22)
    return _rotate_sym(q00, q01, q02, q10, q11, q12, q20, q21, q22,
                       sxx + dl + m2 * l00, syy + dl + m2 * l11, szz + dl + m2 * l22,
                       syz + m1 * (l12 + l21), sxz + m1 * (l02 + l20), sxy + m1 * (l01 + l10))


@njit(inline="always", **JIT)
def _cell_stress(E1x, E1y, E1z, E2x, E2y, E2z, E3x, E3y, E3z, d1x, d1y, d1z, d2x, d2y, d2z,
                 d3x, d3y, d3z, sxx, syy, szz, syz, sxz, sxy, h, hw, ldt, m1, m2):
    """Mid-step gradient and Hughes-Winget update of one cell (inlined into the loops).

    Returns ``(det, sxx, syy, szz, syz, sxz, sxy)``: the mid-step ``6 V`` (signed, m^3) and
    the new stress (Pa). Everything inlined (``midpoint_jaumann`` too): a call that
    LLVM does not inline stops the vectoriser; numba's IR inlining here does not."""
    # mid-step edges e_a = E_a - dt/2 dv_a; grad phi_a = c_a / det
    e1x, e1y, e1z = E1x - h * d1x, E1y - h * d1y, E1z - h * d1z
    e2x, e2y, e2z = E2x - h * d2x, E2y - h * d2y, E2z - h * d2z
    e3x, e3y, e3z = E3x - h * d3x, E3y - h * d3y, E3z - h * d3z
    c1x, c1y, c1z = e2y * e3z - e2z * e3y, e2z * e3x - e2x * e3z, e2x * e3y - e2y * e3x
    c2x, c2y, c2z = e3y * e1z - e3z * e1y, e3z * e1x - e3x * e1z, e3x * e1y - e3y * e1x
    c3x, c3y, c3z = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
    det = e1x * c1x + e1y * c1y + e1z * c1z
    inv = 1.0 / det
    c1x, c1y, c1z = c1x * inv, c1y * inv, c1z * inv
    c2x, c2y, c2z = c2x * inv, c2y * inv, c2z * inv
    c3x, c3y, c3z = c3x * inv, c3y * inv, c3z * inv
    # velocity gradient L = sum_a dv_a (x) grad phi_a
    l00 = d1x * c1x + d2x * c2x + d3x * c3x
    l01 = d1x * c1y + d2x * c2y + d3x * c3y
    l02 = d1x * c1z + d2x * c2z + d3x * c3z
    l10 = d1y * c1x + d2y * c2x + d3y * c3x
    l11 = d1y * c1y + d2y * c2y + d3y * c3y
    l12 = d1y * c1z + d2y * c2z + d3y * c3z
    l20 = d1z * c1x + d2z * c2x + d3z * c3x
    l21 = d1z * c1y + d2z * c2y + d3z * c3y
    l22 = d1z * c1z + d2z * c2z + d3z * c3z
    sxx, syy, szz, syz, sxz, sxy = midpoint_jaumann(sxx, syy, szz, syz, sxz, sxy, l00, l01, l02,
                                                    l10, l11, l12, l20, l21, l22, hw, ldt, m1, m2)
    return det, sxx, syy, szz, syz, sxz, sxy


@njit(inline="always", **JIT)
def _store_forces(F, j, E1x, E1y, E1z, E2x, E2y, E2z, E3x, E3y, E3z,
                  sxx, syy, szz, syz, sxz, sxy, sgn, r2k, r4m):
    """Forces of one cell on its nodes 1..3 into F rows 0-8 (N), its current signed 6V
    into row 9; returns its complementary energy * 6 (J). ``V grad phi_a = sign C_a / 6``
    with ``C_a`` the cross products of the current edges."""
    C1x, C1y, C1z = E2y * E3z - E2z * E3y, E2z * E3x - E2x * E3z, E2x * E3y - E2y * E3x
    C2x, C2y, C2z = E3y * E1z - E3z * E1y, E3z * E1x - E3x * E1z, E3x * E1y - E3y * E1x
    C3x, C3y, C3z = E1y * E2z - E1z * E2y, E1z * E2x - E1x * E2z, E1x * E2y - E1y * E2x
    s6 = sgn / 6.0
    vol6 = (E1x * C1x + E1y * C1y + E1z * C1z) * sgn
    p = (sxx + syy + szz) / 3.0
    dxx, dyy, dzz = sxx - p, syy - p, szz - p
    energy = vol6 * (p * p * r2k + r4m * (
        dxx * dxx + dyy * dyy + dzz * dzz + 2.0 * (syz * syz + sxz * sxz + sxy * sxy)))
    sxx, syy, szz, syz, sxz, sxy = s6 * sxx, s6 * syy, s6 * szz, s6 * syz, s6 * sxz, s6 * sxy
    F[j] = sxx * C1x + sxy * C1y + sxz * C1z
    F[R + j] = sxy * C1x + syy * C1y + syz * C1z
    F[2 * R + j] = sxz * C1x + syz * C1y + szz * C1z
    F[3 * R + j] = sxx * C2x + sxy * C2y + sxz * C2z
    F[4 * R + j] = sxy * C2x + syy * C2y + syz * C2z
    F[5 * R + j] = sxz * C2x + syz * C2y + szz * C2z
    F[6 * R + j] = sxx * C3x + sxy * C3y + sxz * C3z
    F[7 * R + j] = sxy * C3x + syy * C3y + syz * C3z
    F[8 * R + j] = sxz * C3x + syz * C3y + szz * C3z
    F[9 * R + j] = vol6
    return energy


@njit(**JIT)
def _block_step(G, S, F, sg, nb, h, hw, ldt, m1, m2, r2k, r4m):
    """The block's arithmetic, one loop: rows of G, S in; S (new stress), F (forces on
    nodes 1..3 rows 0-8, current signed 6V row 9, mid-step det times the reference sign
    row 10) out. Returns the complementary energy * 6 (J)."""
    energy = 0.0
    for j in range(nb):
        E1x, E1y, E1z = G[j], G[R + j], G[2 * R + j]
        E2x, E2y, E2z = G[3 * R + j], G[4 * R + j], G[5 * R + j]
        E3x, E3y, E3z = G[6 * R + j], G[7 * R + j], G[8 * R + j]
        det, sxx, syy, szz, syz, sxz, sxy = _cell_stress(
            E1x, E1y, E1z, E2x, E2y, E2z, E3x, E3y, E3z,
            G[9 * R + j], G[10 * R + j], G[11 * R + j], G[12 * R + j], G[13 * R + j],
            G[14 * R + j], G[15 * R + j], G[16 * R + j], G[17 * R + j],
            S[j], S[R + j], S[2 * R + j], S[3 * R + j], S[4 * R + j], S[5 * R + j],
            h, hw, ldt, m1, m2)
        S[j], S[R + j], S[2 * R + j] = sxx, syy, szz
        S[3 * R + j], S[4 * R + j], S[5 * R + j] = syz, sxz, sxy
        F[10 * R + j] = det * sg[j]
        energy += _store_forces(F, j, E1x, E1y, E1z, E2x, E2y, E2z, E3x, E3y, E3z,
                                sxx, syy, szz, syz, sxz, sxy, sg[j], r2k, r4m)
    return energy


@njit(**JIT)
def _block_step_cells(G, S, F, sg, nb, h, hw, dt):
    """``_block_step`` with each cell's own material (several materials): G rows 18-21 the
    block's λ, μ (Pa), 1/(2 (λ + 2μ/3)), 1/(4 μ) (1/Pa) per cell, from the table of
    ``cell_lame`` (``_gather_lame``; in G, not in an array of their own, so that the
    loop's arrays are the one-material loop's: it compiles as that one does, 257 against
    254 packed AVX-512 operations). Returns the complementary energy * 6 (J)."""
    energy = 0.0
    for j in range(nb):
        E1x, E1y, E1z = G[j], G[R + j], G[2 * R + j]
        E2x, E2y, E2z = G[3 * R + j], G[4 * R + j], G[5 * R + j]
        E3x, E3y, E3z = G[6 * R + j], G[7 * R + j], G[8 * R + j]
        m1 = G[19 * R + j] * dt
        det, sxx, syy, szz, syz, sxz, sxy = _cell_stress(
            E1x, E1y, E1z, E2x, E2y, E2z, E3x, E3y, E3z,
            G[9 * R + j], G[10 * R + j], G[11 * R + j], G[12 * R + j], G[13 * R + j],
            G[14 * R + j], G[15 * R + j], G[16 * R + j], G[17 * R + j],
            S[j], S[R + j], S[2 * R + j], S[3 * R + j], S[4 * R + j], S[5 * R + j],
            h, hw, G[18 * R + j] * dt, m1, 2.0 * m1)
        S[j], S[R + j], S[2 * R + j] = sxx, syy, szz
        S[3 * R + j], S[4 * R + j], S[5 * R + j] = syz, sxz, sxy
        F[10 * R + j] = det * sg[j]
        energy += _store_forces(F, j, E1x, E1y, E1z, E2x, E2y, E2z, E3x, E3y, E3z,
                                sxx, syy, szz, syz, sxz, sxy, sg[j], G[20 * R + j],
                                G[21 * R + j])
    return energy


@njit(**JIT)
def _gather_lame(lame, G, first, nb):
    """The block's cells' constants (``cell_lame``'s table rows by the cells' material
    index) into G rows 18-21."""
    table, index = lame
    for j in range(nb):
        m = np.uint64(index[first + j])
        G[18 * R + j] = table[m, 0]
        G[19 * R + j] = table[m, 1]
        G[20 * R + j] = table[m, 2]
        G[21 * R + j] = table[m, 3]


def cell_lame(lame, index) -> tuple:
    """The several-material step's constants: (table (n_materials, 4) of λ, μ (Pa),
    1/(2 (λ + 2μ/3)) and 1/(4 μ) (1/Pa) from ``lame`` (n_materials, 2) Lamé constants;
    each cell's row ``index`` (nc,) as uint32): one index read per cell, the table
    stays in L1."""
    lame = np.asarray(lame, float).reshape(-1, 2)
    lm, mu = lame[:, 0], lame[:, 1]
    table = np.ascontiguousarray(np.stack([lm, mu, 1.0 / (2.0 * (lm + 2.0 * mu / 3.0)),
                                           1.0 / (4.0 * mu)], axis=1))
    index = np.ascontiguousarray(index, dtype=np.uint32)
    if index.size and int(index.max()) >= len(table):
        raise ValueError("cell_lame: a cell's index beyond the table")
    return table, index


@njit(**JIT)
def _block_stress_only(G, S, F, sg, nb, h, hw, ldt, m1, m2):
    """Benchmark split: the gradient + stress part of ``_block_step`` alone (F rows 0-9
    zero / one)."""
    for j in range(nb):
        det, sxx, syy, szz, syz, sxz, sxy = _cell_stress(
            G[j], G[R + j], G[2 * R + j], G[3 * R + j], G[4 * R + j], G[5 * R + j],
            G[6 * R + j], G[7 * R + j], G[8 * R + j],
            G[9 * R + j], G[10 * R + j], G[11 * R + j], G[12 * R + j], G[13 * R + j],
            G[14 * R + j], G[15 * R + j], G[16 * R + j], G[17 * R + j],
            S[j], S[R + j], S[2 * R + j], S[3 * R + j], S[4 * R + j], S[5 * R + j],
            h, hw, ldt, m1, m2)
        S[j], S[R + j], S[2 * R + j] = sxx, syy, szz
        S[3 * R + j], S[4 * R + j], S[5 * R + j] = syz, sxz, sxy
        F[10 * R + j] = det * sg[j]
        F[9 * R + j] = 1.0


@njit(**JIT)
def _block_force_only(G, S, F, sg, nb, r2k, r4m):
    """Benchmark split: the force part of ``_block_step`` alone, on the stress as it is."""
    energy = 0.0
    for j in range(nb):
        energy += _store_forces(F, j, G[j], G[R + j], G[2 * R + j], G[3 * R + j],
                                G[4 * R + j], G[5 * R + j], G[6 * R + j], G[7 * R + j],
                                G[8 * R + j], S[j], S[R + j], S[2 * R + j], S[3 * R + j],
                                S[4 * R + j], S[5 * R + j], sg[j], r2k, r4m)
        F[10 * R + j] = 1.0
    return energy


@njit(**JIT)
def step_constants(dt, lmbda, mu, jaumann):
    """The block arithmetic's scalars: (dt/2, dt/4 or 0 without the Jaumann rotation, λ dt,
    μ dt, 2 μ dt, 1/(2 (λ + 2μ/3)), 1/(4 μ))."""
    h = 0.5 * dt
    hw = 0.5 * h if jaumann else 0.0
    return (h, hw, lmbda * dt, mu * dt, 2.0 * mu * dt, 1.0 / (2.0 * (lmbda + 2.0 * mu / 3.0)),
            1.0 / (4.0 * mu))


@njit(**JIT)
def hypoelastic_step_force_blocked(cells, x, v, dt, lmbda, mu, sign6, sigma, f, jaumann,
                                   parts=3, lame=None):
    """``kernels.hypoelastic_step_force`` in SIMD blocks (same arguments and results to
    round-off; tested): stress sigma^n -> sigma^{n+1} in place, ``f += f_int``.

    ``lame`` (several materials): ``cell_lame``'s (table, index), used instead of
    ``lmbda``, ``mu`` (the full step only, ``parts`` = 3); None (default) compiles the
    one-material step alone.

    ``parts`` (benchmark split only): 1 = gather + gradient + stress update + scatter (no
    forces), 2 = gather + forces on the stress as it is + scatter (sigma unchanged),
    0 = gather + scatter alone (no arithmetic: the memory part; every cell reads as bad).

    Returns:
        (index of the first inverted/degenerate cell or -1, complementary elastic energy
        ``sum V sigma:C^-1:sigma / 2`` of the new stress on the current cells (J)).
    """
    nc = cells.shape[0]
    cf, xf, vf = cells.reshape(-1), x.reshape(-1), v.reshape(-1)
    sf, ff = sigma.reshape(-1), f.reshape(-1)
    h, hw, ldt, m1, m2, r2k, r4m = step_constants(dt, lmbda, mu, jaumann)
    G = np.empty(22 * R)      # rows 18-21: the several-material path's constants
    S = np.empty(6 * R)
    F = np.zeros(11 * R)
    sg = np.empty(R)
    energy = 0.0
    bad = -1
    for first in range(0, nc, B):
        nb = min(B, nc - first)
        _gather(cf, xf, vf, sf, sign6, G, S, sg, first, nb)
        if lame is not None:
            _gather_lame(lame, G, first, nb)
            energy += _block_step_cells(G, S, F, sg, nb, h, hw, dt)
        elif parts == 3:
            energy += _block_step(G, S, F, sg, nb, h, hw, ldt, m1, m2, r2k, r4m)
        elif parts == 1:
            _block_stress_only(G, S, F, sg, nb, h, hw, ldt, m1, m2)
        elif parts == 2:
            energy += _block_force_only(G, S, F, sg, nb, r2k, r4m)
        if bad < 0:
            for j in range(nb):
                if not (F[10 * R + j] > 0.0 and F[9 * R + j] > 0.0):
                    bad = first + j
                    break
        _scatter(cf, ff, sf, S, F, first, nb, (parts & 1) != 0)
    return bad, energy / 6.0
