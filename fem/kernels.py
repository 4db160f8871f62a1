"""numba per-step kernels of the explicit P1 solver, over dolfinx's dofmap and node coordinates.

Unrolled scalar code (design/dolfinx-0.5-notes.md §1, path (c)): in-kernel 3x3 numpy
temporaries cost ~600 ns per point, scalar code ~15-20 ns. Arrays, all float64 unless said:

* ``cells``  (nc, 4) int32: node (dof-block) indices of the owned cells (P1 dofmap).
* ``X``      (nn, 3): reference node coordinates (m).
* ``u, v``   (nn, 3): displacement (m), velocity (m/s); owned + ghost nodes.
* ``sigma``  (nc, 6): Cauchy stress per cell (one quadrature point), Voigt order
  xx, yy, zz, yz, xz, xy (Pa).
* ``f``      (nn, 3): nodal force (N), accumulated (not zeroed) by the scatter kernels.

Stress update (hypoelastic, Jaumann rate, incrementally objective): the velocity gradient
``L = dv/dx`` is taken on the mid-step configuration ``x = X + u^{n+1} - dt/2 v^{n+1/2}``;
for a rigid rotation this makes ``D = sym L`` exactly zero and the Hughes–Winget rotation
``Q = (I - dt/2 W)^-1 (I + dt/2 W)`` exactly the increment of rotation, so the update
rotates stress without changing its invariants (Hughes & Winget 1980, IJNME 15:1862;
Belytschko et al., *Nonlinear FE*, §5.9). The increment ``dt C:D``, measured on the
mid-step configuration, is turned by the second half ``Q_h`` of the rotation (``Q_h Q_h =
Q``) to the end configuration, where the stress of the step's start (turned by Q) and the
forces are: ``sigma <- Q_h (Q_h sigma Q_h^T + dt C:D) Q_h^T``. (``Q sigma Q^T + dt C:D``,
the increment unturned, leaves the stress half a rotation increment behind the material:
first-order co-rotated stress, and under a spin a circulatory stiffness that pumps energy
into the high modes; fem.blocked.midpoint_jaumann.)
"""
from __future__ import annotations

import numpy as np
from numba import njit

from fem import blocked as _blocked

# fast-math without nnan/ninf, so that the NaN-aware cell checks survive (fem.blocked)
JIT = dict(cache=True, fastmath=set(_blocked.FASTMATH), nogil=True, error_model="numpy")


@njit(**JIT)
def _grads(x0, y0, z0, x1, y1, z1, x2, y2, z2, x3, y3, z3):
    """P1 shape-function gradients of one tet (1/m) and its signed ``6 V`` (m^3).

    ``grad phi_1..3`` are the rows of ``J^-1``: cross products of the edge vectors over
    det J; ``grad phi_0 = -(sum of the others)``. Returns
    ``(det, b0x, b0y, b0z, b1x, ..., b3z)`` as scalars so they stay in registers.
    """
    e1x, e1y, e1z = x1 - x0, y1 - y0, z1 - z0
    e2x, e2y, e2z = x2 - x0, y2 - y0, z2 - z0
    e3x, e3y, e3z = x3 - x0, y3 - y0, z3 - z0
    c23x, c23y, c23z = e2y * e3z - e2z * e3y, e2z * e3x - e2x * e3z, e2x * e3y - e2y * e3x
    c31x, c31y, c31z = e3y * e1z - e3z * e1y, e3z * e1x - e3x * e1z, e3x * e1y - e3y * e1x
    c12x, c12y, c12z = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
    det = e1x * c23x + e1y * c23y + e1z * c23z
    inv = 1.0 / det
    b1x, b1y, b1z = c23x * inv, c23y * inv, c23z * inv
    b2x, b2y, b2z = c31x * inv, c31y * inv, c31z * inv
    b3x, b3y, b3z = c12x * inv, c12y * inv, c12z * inv
    return (det, -(b1x + b2x + b3x), -(b1y + b2y + b3y), -(b1z + b2z + b3z),
            b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z)


@njit(**JIT)
def _cell_coords(cells, X, u, v, c, gu, gv):
    """Vertex coordinates ``X + gu u + gv v`` of cell c, 12 scalars (m)."""
    n0, n1, n2, n3 = cells[c, 0], cells[c, 1], cells[c, 2], cells[c, 3]
    return (X[n0, 0] + gu * u[n0, 0] + gv * v[n0, 0], X[n0, 1] + gu * u[n0, 1] + gv * v[n0, 1],
            X[n0, 2] + gu * u[n0, 2] + gv * v[n0, 2],
            X[n1, 0] + gu * u[n1, 0] + gv * v[n1, 0], X[n1, 1] + gu * u[n1, 1] + gv * v[n1, 1],
            X[n1, 2] + gu * u[n1, 2] + gv * v[n1, 2],
            X[n2, 0] + gu * u[n2, 0] + gv * v[n2, 0], X[n2, 1] + gu * u[n2, 1] + gv * v[n2, 1],
            X[n2, 2] + gu * u[n2, 2] + gv * v[n2, 2],
            X[n3, 0] + gu * u[n3, 0] + gv * v[n3, 0], X[n3, 1] + gu * u[n3, 1] + gv * v[n3, 1],
            X[n3, 2] + gu * u[n3, 2] + gv * v[n3, 2])


@njit(**JIT)
def _gradient(cells, w, c, b0x, b0y, b0z, b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z):
    """Cell gradient ``G_ij = sum_a w_ai b_aj`` of a nodal field w (nn, 3): 9 scalars."""
    n0, n1, n2, n3 = cells[c, 0], cells[c, 1], cells[c, 2], cells[c, 3]
    return (w[n0, 0] * b0x + w[n1, 0] * b1x + w[n2, 0] * b2x + w[n3, 0] * b3x,
            w[n0, 0] * b0y + w[n1, 0] * b1y + w[n2, 0] * b2y + w[n3, 0] * b3y,
            w[n0, 0] * b0z + w[n1, 0] * b1z + w[n2, 0] * b2z + w[n3, 0] * b3z,
            w[n0, 1] * b0x + w[n1, 1] * b1x + w[n2, 1] * b2x + w[n3, 1] * b3x,
            w[n0, 1] * b0y + w[n1, 1] * b1y + w[n2, 1] * b2y + w[n3, 1] * b3y,
            w[n0, 1] * b0z + w[n1, 1] * b1z + w[n2, 1] * b2z + w[n3, 1] * b3z,
            w[n0, 2] * b0x + w[n1, 2] * b1x + w[n2, 2] * b2x + w[n3, 2] * b3x,
            w[n0, 2] * b0y + w[n1, 2] * b1y + w[n2, 2] * b2y + w[n3, 2] * b3y,
            w[n0, 2] * b0z + w[n1, 2] * b1z + w[n2, 2] * b2z + w[n3, 2] * b3z)


@njit(**JIT)
def signed_volumes6(cells, X):
    """Signed ``6 V`` of every cell in the reference configuration, shape (nc,) (m^3)."""
    nc = cells.shape[0]
    out = np.empty(nc)
    for c in range(nc):
        out[c] = _grads(*_cell_coords(cells, X, X, X, c, 0.0, 0.0))[0]
    return out


@njit(**JIT)
def objective_stress_update(sxx, syy, szz, syz, sxz, sxy, l00, l01, l02, l10, l11, l12, l20, l21,
                            l22, h, dt, lmbda, mu, jaumann):
    """One hypoelastic stress increment (Pa) from the velocity gradient l (1/s) over dt.

    With ``jaumann`` the stress is turned by the Cayley transform Q of dt/2 W (Hughes–Winget,
    exactly orthogonal) and the increment dt C:D (λ, μ in Pa) by the second half of it:
    ``Q_h (Q_h σ Q_h^T + dt C:D) Q_h^T`` (fem.blocked.midpoint_jaumann, which says why);
    ``h`` = dt/2. Returns the six components (xx, yy, zz, yz, xz, xy).
    """
    return _blocked.midpoint_jaumann(sxx, syy, szz, syz, sxz, sxy, l00, l01, l02, l10, l11, l12,
                                     l20, l21, l22, 0.5 * h if jaumann else 0.0, lmbda * dt,
                                     mu * dt, 2.0 * mu * dt)


@njit(**JIT)
def stress_update_jaumann(cells, X, u, v, dt, lmbda, mu, sign6, sigma, jaumann, updated):
    """Advance the cell stresses one step with the Jaumann rate (Hughes–Winget rotation).

    Args:
        cells, X, u, v, sigma: see module docstring; ``u`` is u^{n+1}, ``v`` is v^{n+1/2};
            ``sigma`` (nc, 6) is updated in place from sigma^n to sigma^{n+1} (Pa).
        dt: time step (s). lmbda, mu: Lamé constants (Pa).
        sign6: (nc,) sign of the reference ``6 V``; a sign change means an inverted cell.
        jaumann: False drops the rotation (a deliberately non-objective update, for tests).
        updated: True = gradients on the mid-step configuration (updated Lagrangian);
            False = on the reference configuration (small-displacement geometry).

    Returns:
        index of the first inverted/degenerate cell, or -1.
    """
    nc = cells.shape[0]
    h = 0.5 * dt
    gu = 1.0 if updated else 0.0
    bad = -1
    for c in range(nc):
        (det, b0x, b0y, b0z, b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z) = _grads(
            *_cell_coords(cells, X, u, v, c, gu, -h * gu))
        if not det * sign6[c] > 0.0 and bad < 0:
            bad = c
        l00, l01, l02, l10, l11, l12, l20, l21, l22 = _gradient(
            cells, v, c, b0x, b0y, b0z, b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z)
        sigma[c, 0], sigma[c, 1], sigma[c, 2], sigma[c, 3], sigma[c, 4], sigma[c, 5] = \
            objective_stress_update(sigma[c, 0], sigma[c, 1], sigma[c, 2], sigma[c, 3], sigma[c, 4],
                                    sigma[c, 5], l00, l01, l02, l10, l11, l12, l20, l21, l22, h, dt,
                                    lmbda, mu, jaumann)
    return bad


@njit(**JIT)
def internal_force(cells, X, u, sigma, f, updated, lmbda, mu):
    """Scatter ``f_a += V sigma grad phi_a`` of every cell (N), on the current configuration.

    Args:
        u: displacement u^{n+1} (m) placing the nodes (ignored if ``updated`` is False).
        sigma: (nc, 6) Cauchy stress (Pa). f: (nn, 3), accumulated in place (N).
        updated: True = current configuration X + u; False = reference configuration.
        lmbda, mu: Lamé constants (Pa), for the returned energy.

    Returns:
        the complementary elastic energy ``sum V sigma:C^-1:sigma / 2`` (J); for small
        strains the strain energy, the state function the stress work is checked against.
    """
    nc = cells.shape[0]
    gu = 1.0 if updated else 0.0
    r2k = 1.0 / (2.0 * (lmbda + 2.0 * mu / 3.0))
    r4m = 1.0 / (4.0 * mu)
    energy = 0.0
    for c in range(nc):
        (det, b0x, b0y, b0z, b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z) = _grads(
            *_cell_coords(cells, X, u, u, c, gu, 0.0))
        vol = abs(det) / 6.0
        sxx, syy, szz = sigma[c, 0], sigma[c, 1], sigma[c, 2]
        syz, sxz, sxy = sigma[c, 3], sigma[c, 4], sigma[c, 5]
        p = (sxx + syy + szz) / 3.0
        energy += vol * (p * p * r2k + r4m * ((sxx - p) ** 2 + (syy - p) ** 2 + (szz - p) ** 2
                                               + 2.0 * (syz * syz + sxz * sxz + sxy * sxy)))
        sxx, syy, szz, syz, sxz, sxy = vol * sxx, vol * syy, vol * szz, vol * syz, vol * sxz, vol * sxy
        n = cells[c, 0]
        f[n, 0] += sxx * b0x + sxy * b0y + sxz * b0z
        f[n, 1] += sxy * b0x + syy * b0y + syz * b0z
        f[n, 2] += sxz * b0x + syz * b0y + szz * b0z
        n = cells[c, 1]
        f[n, 0] += sxx * b1x + sxy * b1y + sxz * b1z
        f[n, 1] += sxy * b1x + syy * b1y + syz * b1z
        f[n, 2] += sxz * b1x + syz * b1y + szz * b1z
        n = cells[c, 2]
        f[n, 0] += sxx * b2x + sxy * b2y + sxz * b2z
        f[n, 1] += sxy * b2x + syy * b2y + syz * b2z
        f[n, 2] += sxz * b2x + syz * b2y + szz * b2z
        n = cells[c, 3]
        f[n, 0] += sxx * b3x + sxy * b3y + sxz * b3z
        f[n, 1] += sxy * b3x + syy * b3y + syz * b3z
        f[n, 2] += sxz * b3x + syz * b3y + szz * b3z
    return energy


@njit(**JIT)
def small_strain_stress(cells, X, u, lmbda, mu, sigma):
    """Hooke stress of the small strain sym(grad_X u) per cell, into sigma (nc, 6) (Pa)."""
    nc = cells.shape[0]
    for c in range(nc):
        (det, b0x, b0y, b0z, b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z) = _grads(
            *_cell_coords(cells, X, X, X, c, 0.0, 0.0))
        g00, g01, g02, g10, g11, g12, g20, g21, g22 = _gradient(
            cells, u, c, b0x, b0y, b0z, b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z)
        tr = lmbda * (g00 + g11 + g22)
        sigma[c, 0] = tr + 2.0 * mu * g00
        sigma[c, 1] = tr + 2.0 * mu * g11
        sigma[c, 2] = tr + 2.0 * mu * g22
        sigma[c, 3] = mu * (g12 + g21)
        sigma[c, 4] = mu * (g02 + g20)
        sigma[c, 5] = mu * (g01 + g10)


@njit(**JIT)
def viscous_stress(cells, X, u, v, beta, lmbda, mu, sigma_visc, updated):
    """Stiffness-proportional damping stress ``beta C:D`` per cell, D on X + u (Pa, (nc, 6))."""
    nc = cells.shape[0]
    gu = 1.0 if updated else 0.0
    for c in range(nc):
        (det, b0x, b0y, b0z, b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z) = _grads(
            *_cell_coords(cells, X, u, u, c, gu, 0.0))
        g00, g01, g02, g10, g11, g12, g20, g21, g22 = _gradient(
            cells, v, c, b0x, b0y, b0z, b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z)
        tr = beta * lmbda * (g00 + g11 + g22)
        sigma_visc[c, 0] = tr + 2.0 * beta * mu * g00
        sigma_visc[c, 1] = tr + 2.0 * beta * mu * g11
        sigma_visc[c, 2] = tr + 2.0 * beta * mu * g22
        sigma_visc[c, 3] = beta * mu * (g12 + g21)
        sigma_visc[c, 4] = beta * mu * (g02 + g20)
        sigma_visc[c, 5] = beta * mu * (g01 + g10)


@njit(**JIT)
def max_displacement_gradient(cells, X, u):
    """Largest |du_i/dX_j| over the cells (dimensionless): the linear path's validity check."""
    nc = cells.shape[0]
    worst = 0.0
    for c in range(nc):
        (det, b0x, b0y, b0z, b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z) = _grads(
            *_cell_coords(cells, X, X, X, c, 0.0, 0.0))
        g = _gradient(cells, u, c, b0x, b0y, b0z, b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z)
        for k in range(9):
            if abs(g[k]) > worst:
                worst = abs(g[k])
    return worst


@njit(**JIT)
def velocity_update(v, v_old, f_int, f_ext, f_visc, inv_m, dt, c_old, c_new):
    """Central-difference velocity step on all local dofs (flat arrays, length 3 nn).

    ``v^{n+1/2} = (c_old v^{n-1/2} + dt (f_ext - f_int - f_visc)/m) * c_new`` with
    ``c_old = 1 - alpha dt/2``, ``c_new = 1/(1 + alpha dt/2)``: mass-proportional damping
    taken at the mid value ``(v^{n-1/2} + v^{n+1/2})/2`` (implicit, no stability penalty).
    ``v_old`` receives v^{n-1/2}.
    """
    v_old[:] = v
    # one store stream per loop: few enough runtime alias checks for LLVM to vectorise
    for i in range(v.shape[0]):
        v[i] = (c_old * v_old[i] + dt * (f_ext[i] - f_int[i] - f_visc[i]) * inv_m[i]) * c_new


@njit(**JIT)
def displacement_update_and_power(u, x, v, v_old, f_int, f_ext, f_visc, m, dt_old, dt, alpha,
                                  n_owned):
    """``u += dt v``, ``x += dt v`` (positions) on all local dofs; energy sums over the owned
    dofs (flat arrays).

    Returns ``(kinetic, works (6,), sum v^2)`` over owned dofs, ``vbar = (v_old + v)/2``:
        kinetic ``sum m v_old v / 2`` (J) — the kinetic energy at level n that central
        differences conserve exactly together with ``u K u / 2``;
        works: the two half-step parts ``dt_old/2 v_old.f`` and ``dt/2 v.f`` of the power of
        f_int, f_ext and damping ``f_visc + alpha m vbar`` (J), for the trapezoidal works;
        ``sum v^2``: a NaN/overflow sentinel.
    """
    # two loops: a read-only reduction with scalar accumulators, then the position update.
    # (One loop storing into u, x while summing into w[k] did not vectorise: array-element
    # accumulators, and more runtime alias checks than LLVM emits; 3.7 -> ~1 ns/dof.)
    ke = vv = w0 = w1 = w2 = w3 = w4 = w5 = 0.0
    ho, h = 0.5 * dt_old, 0.5 * dt
    for i in range(n_owned):
        vi = v[i]
        vo = v_old[i]
        fd = f_visc[i] + alpha * m[i] * 0.5 * (vo + vi)
        ke += 0.5 * m[i] * vo * vi
        w0 += ho * vo * f_int[i]
        w1 += h * vi * f_int[i]
        w2 += ho * vo * f_ext[i]
        w3 += h * vi * f_ext[i]
        w4 += ho * vo * fd
        w5 += h * vi * fd
        vv += vi * vi
    for i in range(u.shape[0]):
        u[i] += dt * v[i]
        x[i] += dt * v[i]
    w = np.empty(6)
    w[0], w[1], w[2], w[3], w[4], w[5] = w0, w1, w2, w3, w4, w5
    return ke, w, vv


@njit(**JIT)
def hypoelastic_step_force(cells, x, v, dt, lmbda, mu, sign6, sigma, f, jaumann):
    """Fused per-cell pass: Jaumann stress update (as ``stress_update_jaumann``, updated
    geometry) then ``internal_force`` on the current configuration, one gather per cell.

    Division-free where possible: with the edge cross products ``c_a`` (a = 1..3),
    ``det L = sum_a (v_a - v_0) (x) c_a`` and ``V grad phi_a = sign(det) c_a / 6``.

    Args:
        x: (nn, 3) current node positions X + u^{n+1} (m); v: (nn, 3) v^{n+1/2} (m/s).
        Others as in ``stress_update_jaumann`` / ``internal_force``; f is accumulated.

    Returns:
        (index of the first inverted cell or -1, complementary elastic energy (J)).
    """
    nc = cells.shape[0]
    h = 0.5 * dt
    r2k = 1.0 / (2.0 * (lmbda + 2.0 * mu / 3.0))
    r4m = 1.0 / (4.0 * mu)
    energy = 0.0
    bad = -1
    for c in range(nc):
        n0, n1, n2, n3 = cells[c, 0], cells[c, 1], cells[c, 2], cells[c, 3]
        x0, y0, z0 = x[n0, 0], x[n0, 1], x[n0, 2]
        u0, v0, w0 = v[n0, 0], v[n0, 1], v[n0, 2]
        # current edges E_a = x_a - x_0 and velocity differences dv_a = v_a - v_0
        E1x, E1y, E1z = x[n1, 0] - x0, x[n1, 1] - y0, x[n1, 2] - z0
        E2x, E2y, E2z = x[n2, 0] - x0, x[n2, 1] - y0, x[n2, 2] - z0
        E3x, E3y, E3z = x[n3, 0] - x0, x[n3, 1] - y0, x[n3, 2] - z0
        d1x, d1y, d1z = v[n1, 0] - u0, v[n1, 1] - v0, v[n1, 2] - w0
        d2x, d2y, d2z = v[n2, 0] - u0, v[n2, 1] - v0, v[n2, 2] - w0
        d3x, d3y, d3z = v[n3, 0] - u0, v[n3, 1] - v0, v[n3, 2] - w0
        # mid-step edges e_a = E_a - dt/2 dv_a
        e1x, e1y, e1z = E1x - h * d1x, E1y - h * d1y, E1z - h * d1z
        e2x, e2y, e2z = E2x - h * d2x, E2y - h * d2y, E2z - h * d2z
        e3x, e3y, e3z = E3x - h * d3x, E3y - h * d3y, E3z - h * d3z
        c1x, c1y, c1z = e2y * e3z - e2z * e3y, e2z * e3x - e2x * e3z, e2x * e3y - e2y * e3x
        c2x, c2y, c2z = e3y * e1z - e3z * e1y, e3z * e1x - e3x * e1z, e3x * e1y - e3y * e1x
        c3x, c3y, c3z = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
        det = e1x * c1x + e1y * c1y + e1z * c1z
        if not det * sign6[c] > 0.0 and bad < 0:
            bad = c
        inv = 1.0 / det
        l00 = (d1x * c1x + d2x * c2x + d3x * c3x) * inv
        l01 = (d1x * c1y + d2x * c2y + d3x * c3y) * inv
        l02 = (d1x * c1z + d2x * c2z + d3x * c3z) * inv
        l10 = (d1y * c1x + d2y * c2x + d3y * c3x) * inv
        l11 = (d1y * c1y + d2y * c2y + d3y * c3y) * inv
        l12 = (d1y * c1z + d2y * c2z + d3y * c3z) * inv
        l20 = (d1z * c1x + d2z * c2x + d3z * c3x) * inv
        l21 = (d1z * c1y + d2z * c2y + d3z * c3y) * inv
        l22 = (d1z * c1z + d2z * c2z + d3z * c3z) * inv
        sxx, syy, szz, syz, sxz, sxy = objective_stress_update(
            sigma[c, 0], sigma[c, 1], sigma[c, 2], sigma[c, 3], sigma[c, 4], sigma[c, 5],
            l00, l01, l02, l10, l11, l12, l20, l21, l22, h, dt, lmbda, mu, jaumann)
        sigma[c, 0], sigma[c, 1], sigma[c, 2] = sxx, syy, szz
        sigma[c, 3], sigma[c, 4], sigma[c, 5] = syz, sxz, sxy
        # forces on the current configuration: V grad phi_a = sign(det) C_a / 6
        C1x, C1y, C1z = E2y * E3z - E2z * E3y, E2z * E3x - E2x * E3z, E2x * E3y - E2y * E3x
        C2x, C2y, C2z = E3y * E1z - E3z * E1y, E3z * E1x - E3x * E1z, E3x * E1y - E3y * E1x
        C3x, C3y, C3z = E1y * E2z - E1z * E2y, E1z * E2x - E1x * E2z, E1x * E2y - E1y * E2x
        vol6 = E1x * C1x + E1y * C1y + E1z * C1z
        s6 = 1.0 / 6.0 if vol6 > 0.0 else -1.0 / 6.0
        p = (sxx + syy + szz) / 3.0
        energy += abs(vol6) * (p * p * r2k + r4m * (
            (sxx - p) ** 2 + (syy - p) ** 2 + (szz - p) ** 2
            + 2.0 * (syz * syz + sxz * sxz + sxy * sxy)))
        sxx, syy, szz, syz, sxz, sxy = s6 * sxx, s6 * syy, s6 * szz, s6 * syz, s6 * sxz, s6 * sxy
        f1x = sxx * C1x + sxy * C1y + sxz * C1z
        f1y = sxy * C1x + syy * C1y + syz * C1z
        f1z = sxz * C1x + syz * C1y + szz * C1z
        f2x = sxx * C2x + sxy * C2y + sxz * C2z
        f2y = sxy * C2x + syy * C2y + syz * C2z
        f2z = sxz * C2x + syz * C2y + szz * C2z
        f3x = sxx * C3x + sxy * C3y + sxz * C3z
        f3y = sxy * C3x + syy * C3y + syz * C3z
        f3z = sxz * C3x + syz * C3y + szz * C3z
        f[n0, 0] -= f1x + f2x + f3x
        f[n0, 1] -= f1y + f2y + f3y
        f[n0, 2] -= f1z + f2z + f3z
        f[n1, 0] += f1x
        f[n1, 1] += f1y
        f[n1, 2] += f1z
        f[n2, 0] += f2x
        f[n2, 1] += f2y
        f[n2, 2] += f2z
        f[n3, 0] += f3x
        f[n3, 1] += f3y
        f[n3, 2] += f3z
    return bad, energy / 6.0


@njit(**JIT)
def dashpot_velocities(nodes, A, Bm, v, v_old, f_int, f_ext, f_visc, dt):
    """Implicit Lysmer–Kuhlemeyer dashpot update of the absorbing nodes (flat v, in place).

    ``v = A (Bm v_old + dt (f_ext - f_int - f_visc))`` per node, with A, Bm (k, 3, 3) from
    ``M (v - v_old)/dt = F - C (v + v_old)/2`` (mass damping folded in by the caller).
    """
    for k in range(nodes.shape[0]):
        d = 3 * nodes[k]
        r0 = dt * (f_ext[d] - f_int[d] - f_visc[d])
        r1 = dt * (f_ext[d + 1] - f_int[d + 1] - f_visc[d + 1])
        r2 = dt * (f_ext[d + 2] - f_int[d + 2] - f_visc[d + 2])
        w0, w1, w2 = v_old[d], v_old[d + 1], v_old[d + 2]
        b0 = Bm[k, 0, 0] * w0 + Bm[k, 0, 1] * w1 + Bm[k, 0, 2] * w2 + r0
        b1 = Bm[k, 1, 0] * w0 + Bm[k, 1, 1] * w1 + Bm[k, 1, 2] * w2 + r1
        b2 = Bm[k, 2, 0] * w0 + Bm[k, 2, 1] * w1 + Bm[k, 2, 2] * w2 + r2
        v[d] = A[k, 0, 0] * b0 + A[k, 0, 1] * b1 + A[k, 0, 2] * b2
        v[d + 1] = A[k, 1, 0] * b0 + A[k, 1, 1] * b1 + A[k, 1, 2] * b2
        v[d + 2] = A[k, 2, 0] * b0 + A[k, 2, 1] * b1 + A[k, 2, 2] * b2


@njit(**JIT)
def constraint_works(dash_nodes, C, presc, v, v_old, f_int, f_ext, f_visc, m, alpha, dt_v,
                     dt_old, dt, n_owned, f_dash, reaction):
    """Dashpot forces and reactions of imposed velocities at level n, with their work halves.

    Args:
        dash_nodes (k,), C (k, 3, 3): dashpot nodes and coefficients (N s/m).
        presc (p,) int64: dofs with imposed velocity (zero or prescribed).
        v, v_old: v^{n+1/2} (after the constraints), v^{n-1/2}; flat (m/s).
        m: flat lumped mass (kg); alpha: mass damping (1/s); dt_v: velocity step, dt_old,
        dt: previous and new step (s); n_owned: owned flat dofs (works are summed there).
        f_dash, reaction: flat outputs (N): ``C vbar`` on dashpot dofs; on imposed dofs the
        force the constraint applies, ``m (v - v_old)/dt_v - F + alpha m vbar + f_dash``.

    Returns:
        (4,) J: external a/b halves (reactions), damping a/b halves (dashpots), where
        ``a = dt_old/2 v_old.f`` and ``b = dt/2 v.f``.
    """
    out = np.zeros(4)
    ho, h = 0.5 * dt_old, 0.5 * dt
    for k in range(dash_nodes.shape[0]):
        d = 3 * dash_nodes[k]
        m0 = 0.5 * (v[d] + v_old[d])
        m1 = 0.5 * (v[d + 1] + v_old[d + 1])
        m2 = 0.5 * (v[d + 2] + v_old[d + 2])
        for i in range(3):
            fd = C[k, i, 0] * m0 + C[k, i, 1] * m1 + C[k, i, 2] * m2
            f_dash[d + i] = fd
            if d + i < n_owned:
                out[2] += ho * v_old[d + i] * fd
                out[3] += h * v[d + i] * fd
    for q in range(presc.shape[0]):
        i = presc[q]
        r = (m[i] * (v[i] - v_old[i]) / dt_v - (f_ext[i] - f_int[i] - f_visc[i])
             + alpha * m[i] * 0.5 * (v[i] + v_old[i]) + f_dash[i])
        reaction[i] = r
        if i < n_owned:
            out[0] += ho * v_old[i] * r
            out[1] += h * v[i] * r
    return out


# The SIMD-blocked form of hypoelastic_step_force that the solver runs lives in fem/blocked.py
# (with the measurements behind its layout); exported here next to the kernels it matches.
B = _blocked.B
hypoelastic_step_force_blocked = _blocked.hypoelastic_step_force_blocked
