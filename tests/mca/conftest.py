import numpy as np
import pytest

from mca.materials import STEEL, Material
from mca.system import Body, System

D = 1e-3  # automaton size used by the MCA tests (m)


def block(packing="sc", n=6, rotation="explicit", material=STEEL, **kw):
    """A cube of about n automata per edge."""
    return System([Body("block", ((0, 0, 0), (n * D, n * D, n * D)), material, packing, D)],
                  rotation=rotation, **kw)


def bond_force_scale(system, strain=1e-4):
    """Force of one bond at `strain` (N): what 'zero force' is measured against."""
    m = system.bodies[0].material
    return m.p_wave_modulus * strain * D * D


def random_rotation(rng, angle):
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


SOFT = Material.from_E_nu(70e9, 0.33, 2700.0, name="aluminium")


def project_history_on_previous_axes(system, dt=None):
    """Put the stored tangential stresses of a hand-made mid-run state where the step
    keeps them: in the tangent plane of each pair's axis at t_{n-1}, x_j − x_i − dt Δv
    (mca/kernels/sweep.py carries τ from that plane by an exact rotation written for vectors
    in it). Random τ with a normal part are no state of a run."""
    dt = system.dt if dt is None else dt
    i, j = system.pair_i, system.pair_j
    x, v = system.positions, system.half_step_velocities
    axis = x[j] - x[i] - dt * (v[j] - v[i])
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    tau = system.history[:, :3]
    tau -= np.einsum("pk,pk->p", tau, axis)[:, None] * axis
