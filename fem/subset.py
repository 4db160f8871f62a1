"""numba kernels for the coupling hooks of the explicit solver: node-subset reads and writes
into caller buffers (no allocation), velocity corrections booked as impulses.

Arrays: ``nodes`` (k,) integer local node indices; flat dof arrays ``v``, ``v_old``,
``m``, ``inv_m``, ``f_ext`` of length 3 nn (dof 3 n + i is component i of node n);
``out`` / ``values`` / ``impulses`` (k, 3) float64.
"""
from __future__ import annotations

from numba import njit

JIT = dict(cache=True, nogil=True, error_model="numpy")


@njit(**JIT)
def gather(a, nodes, out):
    """``out[k, i] = a[3 nodes[k] + i]`` (any flat nodal field)."""
    for k in range(nodes.shape[0]):
        d = 3 * nodes[k]
        out[k, 0], out[k, 1], out[k, 2] = a[d], a[d + 1], a[d + 2]


@njit(**JIT)
def gather_synchronised(v, v_old, theta, nodes, out):
    """Integer-level velocity ``v_old + theta (v - v_old)`` of ``nodes`` into out (m/s)."""
    for k in range(nodes.shape[0]):
        d = 3 * nodes[k]
        for i in range(3):
            out[k, i] = v_old[d + i] + theta * (v[d + i] - v_old[d + i])


@njit(**JIT)
def apply_impulses(v, f_ext, inv_m, nodes, impulses, force_per_impulse):
    """``v += J / m`` on the nodes' dofs, and book ``J * force_per_impulse`` (1/s) into the
    external force of the step, so that the step's velocity equation and work bookkeeping
    see the impulse as a force (repeated nodes add up)."""
    for k in range(nodes.shape[0]):
        d = 3 * nodes[k]
        for i in range(3):
            v[d + i] += impulses[k, i] * inv_m[d + i]
            f_ext[d + i] += impulses[k, i] * force_per_impulse


@njit(**JIT)
def set_velocities(v, f_ext, m, nodes, values, force_per_impulse, n_owned_nodes):
    """``v = values`` on the nodes (owned ones only; -> ghosts are refreshed by the caller),
    booking the impulse ``m (values - v)`` like ``apply_impulses``."""
    for k in range(nodes.shape[0]):
        n = nodes[k]
        if n >= n_owned_nodes:
            continue
        d = 3 * n
        for i in range(3):
            f_ext[d + i] += m[d + i] * (values[k, i] - v[d + i]) * force_per_impulse
            v[d + i] = values[k, i]


@njit(**JIT)
def apply_impulse_field(v, f_ext, inv_m, J, force_per_impulse):
    """Whole-field form of ``apply_impulses`` (flat J, N s, zeroed afterwards)."""
    for d in range(v.shape[0]):
        if J[d] != 0.0:
            v[d] += J[d] * inv_m[d]
            f_ext[d] += J[d] * force_per_impulse
            J[d] = 0.0


@njit(**JIT)
def scatter_add(a, nodes, values):
    """``a[3 nodes[k] + i] += values[k, i]`` (flat nodal field, repeated nodes add up)."""
    for k in range(nodes.shape[0]):
        d = 3 * nodes[k]
        a[d] += values[k, 0]
        a[d + 1] += values[k, 1]
        a[d + 2] += values[k, 2]


@njit(**JIT)
def add_and_clear(target, source):
    """``target += source; source = 0`` (flat)."""
    for d in range(target.shape[0]):
        target[d] += source[d]
        source[d] = 0.0


@njit(**JIT)
def correct_velocities(v, f_ext, m, nodes, dv, force_per_impulse, n_owned_nodes):
    """``v += dv`` on the owned nodes among ``nodes``, booking the impulse ``m dv`` like
    ``apply_impulses`` (ghost nodes are skipped: the caller refreshes them)."""
    for k in range(nodes.shape[0]):
        n = nodes[k]
        if n >= n_owned_nodes:
            continue
        d = 3 * n
        for i in range(3):
            v[d + i] += dv[k, i]
            f_ext[d + i] += m[d + i] * dv[k, i] * force_per_impulse
