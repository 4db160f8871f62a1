"""Numerical experiments on the explicit solver that studies and tests call.

``p_wave_arrival_time`` is the quantity of ``hybrid converge --quantity arrival``.
"""
from __future__ import annotations

import math
import time

import numpy as np

from fem.errors import InputError


def bar_mesh(comm, length: float, width: float, mesh_size: float):
    """Structured tetrahedral bar [0, L] x [0, w] x [0, w] (``create_box``), cells ~ h."""
    from dolfinx import mesh

    if not (mesh_size > 0 and length > 0 and width > 0):
        raise InputError(f"bar: length, width and mesh_size must be > 0 "
                         f"(got {length}, {width}, {mesh_size})")
    n = [max(1, round(length / mesh_size)), max(1, round(width / mesh_size)),
         max(1, round(width / mesh_size))]
    return mesh.create_box(comm, [np.zeros(3), np.array([length, width, width])], n)


def representative_size(msh) -> float:
    """Measured element size of a tetrahedral mesh: ``h = (V / N)^(1/3)`` (m), V the mesh
    volume and N the number of cells, both global (collective).

    The representative grid size of grid-convergence studies (Roache 1998; ASME V&V 20):
    it follows what the mesher produced, not the nominal size it was asked for (gmsh's
    cells differ from the target by a mesh-dependent factor).
    """
    from mpi4py import MPI

    from fem import kernels

    n_local = msh.topology.index_map(3).size_local
    cells = msh.geometry.dofmap.array.reshape(-1, 4)[:n_local].astype(np.int32)
    vol = float(np.abs(kernels.signed_volumes6(cells, msh.geometry.x)).sum()) / 6.0
    vol, n = msh.comm.allreduce(np.array([vol, float(n_local)]), op=MPI.SUM)
    return float((vol / n) ** (1.0 / 3.0))


def bar_conditions(far_end: str = "free", pulse_duration: float = 40e-6,
                   traction: float = 1e6, wave: str = "P") -> list:
    """Steel-bar plane-wave set-up: a half-sine traction pulse on x-min, the far end x-max
    ``free``, ``fixed`` or ``absorbing``, and lateral conditions that make the 1D plane wave
    the exact solution.

    ``wave="P"``: lateral rollers (normal component held: uniaxial strain), traction along
    x. ``wave="S"``: x and z held on the four lateral faces, y free everywhere, traction
    along y: u = (0, u_y(x, t), 0) has sigma_yy = sigma_yz = 0, so the free y motion of the
    lateral faces is exact and the pulse is a plane S wave at normal incidence on x-max.
    """
    from fem import bcs

    lateral = ("y-min", "y-max", "z-min", "z-max")
    if wave == "P":
        conds = [bcs.Roller(f) for f in lateral]
        value = (traction, 0.0, 0.0)
    elif wave == "S":
        conds = [bcs.Roller(f, c) for f in lateral for c in (0, 2)]
        value = (0.0, traction, 0.0)
    else:
        raise InputError(f"wave: expected P or S, got {wave!r}")
    conds.append(bcs.Traction("x-min", value, bcs.HalfSine(1.0, pulse_duration)))
    if far_end == "fixed":
        conds.append(bcs.Fixed("x-max"))
    elif far_end == "absorbing":
        conds.append(bcs.Absorbing("x-max"))
    elif far_end != "free":
        raise InputError(f"far_end: expected free, fixed or absorbing, got {far_end!r}")
    return conds


def rise_time(t: np.ndarray, signal: np.ndarray, fraction: float = 0.5) -> float:
    """First time (s) the signal reaches ``fraction`` of its peak, linearly interpolated."""
    peak = float(np.max(signal))
    if not peak > 0.0:
        raise RuntimeError("rise_time: the signal never became positive")
    k = int(np.argmax(signal >= fraction * peak))
    if k == 0:
        return float(t[0])
    s0, s1 = signal[k - 1], signal[k]
    return float(t[k - 1] + (fraction * peak - s0) / (s1 - s0) * (t[k] - t[k - 1]))


def p_wave_arrival_time(mesh_size: float, degree: int = 1, length: float = 1.0,
                        width: float = 0.1, pulse_duration: float = 40e-6,
                        dt_factor: float = 0.8, kinematics: str = "auto",
                        material=None, comm=None) -> dict:
    """P-wave arrival at the far end of a steel bar with lateral rollers (uniaxial strain).

    A half-sine traction of ``pulse_duration`` at x = 0 launches a plane P wave; the
    arrival is the 50 %-rise time of the mean x-velocity of the free far end minus the
    pulse's own 50 %-rise time T/6, compared with ``length / vP``.

    Args:
        mesh_size: cell size h (m). degree: element degree (only 1: explicit P1).
        length, width: bar size (m). pulse_duration: T (s). dt_factor: dt / dt_crit.
        kinematics: solver path. material: fem.explicit.Material (default steel).
        comm: MPI communicator (default COMM_WORLD).

    Returns:
        dict: arrival_time, reference (L/vP), error (relative), dofs, cells, dt, steps,
        wall_time (s), mesh_size, measured_size (``representative_size``, m).
    """
    from mpi4py import MPI

    from fem import bcs
    from fem.explicit import STEEL, ExplicitSolver

    if degree != 1:
        raise InputError(f"degree: the explicit solver is P1 only, got {degree}")
    start = time.perf_counter()
    comm = comm or MPI.COMM_WORLD
    material = material or STEEL
    msh = bar_mesh(comm, length, width, mesh_size)
    ft, ids = bcs.box_facet_tags(msh)
    solver = ExplicitSolver(msh, material, bar_conditions("free", pulse_duration), ft, ids,
                            kinematics=kinematics)
    dt = dt_factor * solver.stable_dt()
    far = solver.locate_nodes(lambda x: np.isclose(x[0], length))
    far = far[far < solver.n_owned_nodes]
    n_far = comm.allreduce(len(far), op=MPI.SUM)
    t_end = length / material.vP + 1.5 * pulse_duration
    steps = int(math.ceil(t_end / dt))
    trace = np.empty((steps, 2))
    for k in range(steps):
        solver.advance(dt)
        vx = comm.allreduce(float(solver.node_velocities(far)[:, 0].sum()), op=MPI.SUM) / n_far
        trace[k] = solver.t - 0.5 * dt, vx          # v lives at the half step
    arrival = rise_time(trace[:, 0], trace[:, 1]) - pulse_duration / 6.0
    reference = length / material.vP
    return dict(arrival_time=arrival, reference=reference, error=arrival / reference - 1.0,
                dofs=3 * solver.V.dofmap.index_map.size_global,
                cells=comm.allreduce(solver.n_cells, op=MPI.SUM), dt=dt, steps=steps,
                wall_time=time.perf_counter() - start, mesh_size=mesh_size,
                measured_size=representative_size(msh))


def reflection_energy_ratio(far_end: str = "absorbing", mesh_size: float = 0.0125,
                            length: float = 1.0, width: float = 0.1,
                            pulse_duration: float = 40e-6, dt_factor: float = 0.8,
                            material=None, comm=None, wave: str = "P") -> dict:
    """Energy of the wave reflected by the far end of the bar over the incident energy.

    The incident energy is the bar's energy (kinetic + stored) just after the pulse has been
    applied; the reflected energy is what remains in the bar once the reflected pulse has
    left the far end (t = 1.5 L/c + T, before it returns to x = 0 at 2 L/c), with c = vP
    or vS for ``wave`` "P" or "S" (``bar_conditions``).

    Returns:
        dict: ratio, incident (J), reflected (J), absorbed (dissipated by dashpots, J),
        balance (bookkeeping residual, J), cells, wall_time (s).
    """
    from mpi4py import MPI

    from fem import bcs
    from fem.explicit import STEEL, ExplicitSolver

    start = time.perf_counter()
    comm = comm or MPI.COMM_WORLD
    material = material or STEEL
    msh = bar_mesh(comm, length, width, mesh_size)
    ft, ids = bcs.box_facet_tags(msh)
    solver = ExplicitSolver(msh, material, bar_conditions(far_end, pulse_duration, wave=wave),
                            ft, ids)
    c = material.vP if wave == "P" else material.vS
    dt = dt_factor * solver.stable_dt()
    t_inc = pulse_duration + 2 * dt
    t_ref = 1.5 * length / c + pulse_duration
    if t_ref >= 2.0 * length / c:
        raise InputError("reflection: pulse too long for the bar (reflection would return)")
    solver.advance(dt, int(math.ceil(t_inc / dt)) + 1)
    e = solver.energies()
    incident = e["kinetic"] + e["stored_elastic"]
    solver.advance(dt, int(math.ceil((t_ref - solver.t) / dt)) + 1)
    e = solver.energies()
    reflected = e["kinetic"] + e["stored_elastic"]
    return dict(ratio=reflected / incident, incident=incident, reflected=reflected,
                absorbed=e["dissipated"], balance=e["balance"],
                cells=comm.allreduce(solver.n_cells, op=MPI.SUM),
                wall_time=time.perf_counter() - start)


#: a general (all components non-zero) pre-stress for the objectivity study (Pa)
PRESTRESS = np.array([[120e6, 30e6, -10e6], [30e6, -50e6, 20e6], [-10e6, 20e6, 80e6]])


def rigid_rotation_errors(total_angle: float, n_steps: int, objective: bool = True,
                          updated_geometry: bool = True, sigma0=PRESTRESS,
                          axis=(0.0, 0.0, 1.0)) -> dict:
    """Rotate a pre-stressed block rigidly about ``axis`` (any direction, normalised here;
    default z) by ``total_angle`` (rad, several turns allowed) in ``n_steps``.

    Every node is moved kinematically (``kinematic_step``) on the exact rotation
    ``x = R(theta_k) X``; the stress must come out as ``R sigma0 R^T``.

    Returns:
        dict, maxima over every step of the rotation: ``frame_error`` =
        max |R^T sigma R - sigma0| / max |sigma0| (co-rotated components),
        ``invariant_error`` = max relative change of I1, J2, J3; and the final rotation
        matrix ``R`` (3, 3).
    """
    from mpi4py import MPI

    from dolfinx import mesh

    from fem.explicit import STEEL, ExplicitSolver

    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array([0.02, 0.01, 0.01])], [4, 2, 2])
    solver = ExplicitSolver(msh, STEEL, kinematics="hypoelastic", initial_stress=sigma0,
                            objective=objective, updated_geometry=updated_geometry)
    X = solver.X - solver.X.mean(axis=0)
    scale = np.abs(sigma0).max()
    inv0 = _invariants(np.asarray(sigma0)[None])
    frame_err = inv_err = 0.0
    for k in range(1, n_steps + 1):
        R = _rotation(axis, total_angle * k / n_steps)
        solver.kinematic_step((X @ R.T - X).ravel(), 1e-6)
        S = solver.stress()
        body = np.einsum("ji,kjl,lm->kim", R, S, R)
        inv = _invariants(S)
        frame_err = max(frame_err, float(np.abs(body - sigma0).max() / scale))
        inv_err = max(inv_err, np.abs(inv[0] - inv0[0]).max() / scale,
                      np.abs(inv[1] / inv0[1] - 1).max(), np.abs(inv[2] / inv0[2] - 1).max())
    return dict(frame_error=frame_err, invariant_error=float(inv_err), R=R)


def rotating_stretch_errors(n_steps: int, total_angle: float = math.pi / 2,
                            strain: float = 2e-3, axis=(1.0, 2.0, 3.0),
                            direction=(1.0, 1.0, 2.0)) -> float:
    """Stretch an unstressed block along ``direction`` while turning it about ``axis``:
    ``x = R(theta_k) (I + e_k n n) X`` with theta_k and e_k growing linearly to
    ``total_angle`` (rad) and ``strain`` over ``n_steps`` kinematic steps.

    The spin is rigid (W = dR/dt R^T, the stretch rate ``R n n R^T de/(1+e)`` is
    symmetric), so the Jaumann rate integrates to ``sigma = R C:(ln(1+e) n n) R^T``
    (logarithmic strain): the analytic value the update is checked against.

    Returns:
        max over the steps and cells of |R^T sigma R - C:(ln(1+e) n n)| / max of the
        latter (co-rotated stress error, dimensionless).
    """
    from mpi4py import MPI

    from dolfinx import mesh

    from fem.explicit import STEEL, ExplicitSolver

    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array([0.02, 0.01, 0.01])], [4, 2, 2])
    solver = ExplicitSolver(msh, STEEL, kinematics="hypoelastic")
    X = solver.X - solver.X.mean(axis=0)
    n = np.asarray(direction, float) / np.linalg.norm(direction)
    N = np.outer(n, n)
    worst = 0.0
    for k in range(1, n_steps + 1):
        R = _rotation(axis, total_angle * k / n_steps)
        e = strain * k / n_steps
        solver.kinematic_step((X @ (R @ (np.eye(3) + e * N)).T - X).ravel(), 1e-6)
        h = math.log1p(e)
        exact = solver.lmbda * h * np.eye(3) + 2.0 * solver.mu * h * N
        body = np.einsum("ji,kjl,lm->kim", R, solver.stress(), R)
        worst = max(worst, float(np.abs(body - exact).max() / np.abs(exact).max()))
    return worst


def _rotation(axis, theta):
    """Rotation matrix by ``theta`` (rad) about ``axis`` (Rodrigues)."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * K @ K


def _invariants(S):
    """(I1, J2, J3) per cell of (nc, 3, 3) stresses (Pa, Pa^2, Pa^3)."""
    I1 = np.trace(S, axis1=1, axis2=2)
    dev = S - I1[:, None, None] / 3.0 * np.eye(3)
    return I1, 0.5 * np.einsum("kij,kij->k", dev, dev), np.linalg.det(dev)


def energy_drift(kinematics: str = "hypoelastic", steps: int = 10_000, amplitude: float = 1.0,
                 cells_per_side: int = 4) -> dict:
    """Undamped energy drift of a clamped steel cube (0.1 m) set vibrating by a smooth
    velocity field of ``amplitude`` m/s, dt = 0.9 dt_crit.

    Returns:
        dict: max_abs_drift (relative to the initial energy over all reports every 100
        steps), final_drift, balance (bookkeeping residual, J), initial (J), steps, cells.
    """
    from mpi4py import MPI

    from dolfinx import mesh

    from fem import bcs
    from fem.explicit import STEEL, ExplicitSolver

    n = cells_per_side
    msh = mesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.full(3, 0.1)], [n, n, n])
    ft, ids = bcs.box_facet_tags(msh)
    s = ExplicitSolver(msh, STEEL, [bcs.Fixed("z-min")], ft, ids, kinematics=kinematics)
    X = s.X
    v = np.stack([np.sin(np.pi * X[:, 1] / 0.1), np.cos(np.pi * X[:, 0] / 0.1),
                  np.sin(np.pi * X[:, 0] / 0.1)], axis=1) * np.sin(0.5 * np.pi * X[:, 2:] / 0.1)
    s.v.x.array[:] = amplitude * v.ravel()
    dt = 0.9 * s.stable_dt()
    drift = []
    for _ in range(max(1, steps // 100)):
        s.advance(dt, 100)
        drift.append(s.energies()["drift"])
    e = s.energies()
    return dict(max_abs_drift=float(np.max(np.abs(drift))), final_drift=float(drift[-1]),
                balance=e["balance"], initial=e["initial"], steps=s.step, cells=s.n_cells)


def _print_figures() -> None:
    """``python -m fem.studies``: the validation figures of the explicit solver (~30 s)."""
    for h in (1 / 40, 1 / 80, 1 / 100):
        r = p_wave_arrival_time(h)
        print(f"P-wave arrival h=L/{round(1 / h)}: {1e6 * r['arrival_time']:.2f} us vs L/vP "
              f"{1e6 * r['reference']:.2f} us, error {100 * r['error']:+.2f} %, {r['cells']} cells, "
              f"{r['wall_time']:.1f} s")
    for end in ("absorbing", "fixed"):
        for h in (1 / 40, 1 / 80):
            r = reflection_energy_ratio(end, h)
            print(f"reflection {end:9s} h=L/{round(1 / h)}: reflected/incident energy "
                  f"{r['ratio']:.6f} ({100 * r['ratio']:.4f} %)")
    for angle, n in ((math.pi / 2, 200), (2 * math.pi, 360)):
        for kw in ({}, {"objective": False}, {"updated_geometry": False}):
            r = rigid_rotation_errors(angle, n, **kw)
            name = ",".join(f"{k}={v}" for k, v in kw.items()) or "objective"
            print(f"rigid rotation {math.degrees(angle):.0f} deg in {n} steps [{name}]: "
                  f"invariants {r['invariant_error']:.2e}, co-rotated stress {r['frame_error']:.2e}")
    for n in (50, 100, 200):
        print(f"rotating stretch 90 deg, 0.2 % in {n} steps: co-rotated stress error "
              f"{rotating_stretch_errors(n):.3e} (second order: /4 per halved step)")
    for kin in ("hypoelastic", "linear"):
        r = energy_drift(kin)
        print(f"energy drift {kin} over {r['steps']} steps ({r['cells']} cells): max "
              f"{100 * r['max_abs_drift']:.2e} %, balance residual {r['balance']:.1e} J")


if __name__ == "__main__":
    _print_figures()
