"""Reads and writes of an index subset of the per-automaton arrays, without allocation.

An outer loop (the overlap coupling) reads and corrects the state of a fixed subset of
automata every step: these loops write into the caller's buffers and into the state in
place, so a step of the loop allocates nothing.
"""
import numba

from .jit import JIT_FLAGS


@numba.njit(**JIT_FLAGS)
def gather(src, idx, out):
    """out[k, :] = src[idx[k], :] for src (n, c), idx (m,) int, out (m, c)."""
    for k in range(idx.shape[0]):
        i = idx[k]
        for c in range(src.shape[1]):
            out[k, c] = src[i, c]


@numba.njit(**JIT_FLAGS)
def scatter(dst, idx, values):
    """dst[idx[k], :] = values[k, :]."""
    for k in range(idx.shape[0]):
        i = idx[k]
        for c in range(dst.shape[1]):
            dst[i, c] = values[k, c]


@numba.njit(**JIT_FLAGS)
def correct_half_step(x, v, force, mass, idx, dv, dt):
    """Add Δv (m, 3) to the half-step velocities v^{n+1/2} of automata ``idx`` after the
    drift, and move them by dt Δv: the same state as correcting v* before the drift
    (x^{n+1} = x^n + dt (v* + Δv)). ``force`` (n, 3) of the step gets the constraint force
    m̃ Δv/dt (N) so that it holds everything that kicked the automaton over the step.
    ``mass`` (n,) the (weighted) masses (kg)."""
    for k in range(idx.shape[0]):
        i = idx[k]
        f = mass[i] / dt
        for c in range(3):
            v[i, c] += dv[k, c]
            x[i, c] += dt * dv[k, c]
            force[i, c] += f * dv[k, c]


@numba.njit(**JIT_FLAGS)
def correct_spin(w, torque, inertia, idx, dw, dt):
    """Add Δω (m, 3) to ω^{n+1/2} of automata ``idx`` (no position to move); the step's
    torque gets J̃ Δω/dt (N·m). ``inertia`` (n,) the (weighted) moments (kg m²)."""
    for k in range(idx.shape[0]):
        i = idx[k]
        t = inertia[i] / dt
        for c in range(3):
            w[i, c] += dw[k, c]
            torque[i, c] += t * dw[k, c]


@numba.njit(**{**JIT_FLAGS, "fastmath": False})
def synchronised_velocity(v_half, force, inv_mass, bc_mask, bc_vel, idx, half_dt, out):
    """out[k] = v_half[i] + (half_dt F[i]) / m̃_i for i = idx[k] (m/s); prescribed components
    (``bc_mask`` (n, 6), ignored when it is a (1, 6) placeholder) give ``bc_vel``.

    With half_dt = dt_prev/2 and F = F(x^n): v^n from v^{n−1/2}; with half_dt = −dt/2 and
    the last step's force: v^n from v^{n+1/2}. No fast-math: the same rounding as the
    numpy form ``v + 0.5 * dt * F * (1/m)`` of mca.diagnostics.evaluate.
    """
    constrained = bc_mask.shape[0] == v_half.shape[0]
    for k in range(idx.shape[0]):
        i = idx[k]
        for c in range(3):
            u = v_half[i, c] + half_dt * force[i, c] * inv_mass[i]
            if constrained:
                m = bc_mask[i, c]
                u = u * (1.0 - m) + m * bc_vel[i, c]
            out[k, c] = u
