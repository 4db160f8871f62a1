"""Tier 1/2: integration of one automaton (leapfrog kick + drift) and the end of its pass 2.

Module-level functions with the effect flags as arguments (the callers pass compile-time
constants; LLVM folds them), so the compiled passes reference them as globals and numba's
on-disk cache can key the passes.
"""
import numba

from . import kinds as KC
from .jit import JIT_FLAGS


@numba.njit(**JIT_FLAGS)
def kick(i, fx, fy, fz, raw_x, raw_y, raw_z, v, v_out, inv_m, bc_mask, bc_vel, col, damping, dt,
         DAMPING, CONSTRAINTS):
    """v_out[i] = v[i] + dt F / m for a translational (col 0) or rotational (col 3) triple.

    Local non-viscous damping (Cundall, −α |F| sign(v) per component) and prescribed
    components (``bc_mask[i, col:col+3]``) apply; ``raw`` is the undamped load, used for the
    damping power (W), which is returned. DAMPING and CONSTRAINTS are compile-time
    constants of the caller (folded by LLVM).
    """
    vx = v[i, 0]
    vy = v[i, 1]
    vz = v[i, 2]
    power = 0.0
    if DAMPING:
        fx -= damping * abs(fx) * (1.0 if vx > 0 else (-1.0 if vx < 0 else 0.0))
        fy -= damping * abs(fy) * (1.0 if vy > 0 else (-1.0 if vy < 0 else 0.0))
        fz -= damping * abs(fz) * (1.0 if vz > 0 else (-1.0 if vz < 0 else 0.0))
        power = damping * (abs(raw_x * vx) + abs(raw_y * vy) + abs(raw_z * vz))
    vx += dt * fx * inv_m
    vy += dt * fy * inv_m
    vz += dt * fz * inv_m
    if CONSTRAINTS:
        mx = bc_mask[i, col]
        my = bc_mask[i, col + 1]
        mz = bc_mask[i, col + 2]
        vx = vx * (1.0 - mx) + mx * bc_vel[i, col]
        vy = vy * (1.0 - my) + my * bc_vel[i, col + 1]
        vz = vz * (1.0 - mz) + mz * bc_vel[i, col + 2]
    v_out[i, 0] = vx
    v_out[i, 1] = vy
    v_out[i, 2] = vz
    return power


@numba.njit(**JIT_FLAGS)
def kick_drift(i, fx, fy, fz, pos, vel, pos_out, vel_out, force, inv_mass, bc_mask, bc_vel,
               damping, dt_kick, dt, DAMPING, CONSTRAINTS):
    """Translational kick over ``dt_kick`` + drift over ``dt`` of automaton i (s); returns
    the damping power (W). ``dt_kick`` = (dt_{n−1/2} + dt_{n+1/2})/2: the step before t_n
    and the one after may differ (a step size changed between runs); else dt_kick = dt."""
    power = kick(i, fx, fy, fz, force[i, 0], force[i, 1], force[i, 2], vel, vel_out, inv_mass,
                 bc_mask, bc_vel, 0, damping, dt_kick, DAMPING, CONSTRAINTS)
    pos_out[i, 0] = pos[i, 0] + dt * vel_out[i, 0]
    pos_out[i, 1] = pos[i, 1] + dt * vel_out[i, 1]
    pos_out[i, 2] = pos[i, 2] + dt * vel_out[i, 2]
    return power


@numba.njit(**JIT_FLAGS)
def finish(i, fx, fy, fz, tx, ty, tz, dsum, pos, vel, omg, pos_out, vel_out, omg_out, force,
           torque, kind, ktab, bc_mask, bc_vel, f_ext, w_aut, damping, diss, dt_kick, dt,
           f_contact, t_contact, diss_contact, INTEGRATE, USE_OMEGA, ROT_EXPLICIT, ROT_AVERAGED,
           DISSIPATION, DAMPING, CONSTRAINTS, EXTERNAL, CONTACT, WEIGHTS):
    """Automaton i's pair sums (force fx.. N, torque tx.. N·m, dissipation rate dsum W) are
    complete: add applied and contact loads, write ``force``/``torque``, kick + drift into
    the ``*_out`` arrays (may be the inputs: in place) and add the step's dissipated energy
    to ``diss`` (J). With averaged rotation the kick is pass 3's (only outputs here).
    Without INTEGRATE (a force evaluation): outputs only, ``diss`` gets the rate (W).
    The kick spans ``dt_kick``, the drift ``dt`` (s; see :func:`kick_drift`). WEIGHTS:
    ``w_aut[i, 0]`` = 1/w_i scales 1/m and 1/J (overlap weight of the mass, m̃ = w m)."""
    ki = kind[i]
    if EXTERNAL:
        fx += f_ext[i, 0]
        fy += f_ext[i, 1]
        fz += f_ext[i, 2]
    if CONTACT:
        fx += f_contact[i, 0]
        fy += f_contact[i, 1]
        fz += f_contact[i, 2]
        tx += t_contact[i, 0]
        ty += t_contact[i, 1]
        tz += t_contact[i, 2]
    force[i, 0] = fx
    force[i, 1] = fy
    force[i, 2] = fz
    if USE_OMEGA:
        torque[i, 0] = tx
        torque[i, 1] = ty
        torque[i, 2] = tz
    if not INTEGRATE:
        if DISSIPATION:
            diss[i] = dsum
        return
    inv_w = w_aut[i, 0] if WEIGHTS else 1.0
    if not ROT_AVERAGED:
        dsum += kick_drift(i, fx, fy, fz, pos, vel, pos_out, vel_out, force,
                           ktab[ki, KC.INV_MASS] * inv_w, bc_mask, bc_vel, damping, dt_kick, dt,
                           DAMPING, CONSTRAINTS)
    if ROT_EXPLICIT:
        dsum += kick(i, tx, ty, tz, torque[i, 0], torque[i, 1], torque[i, 2], omg, omg_out,
                     ktab[ki, KC.INV_INERTIA] * inv_w, bc_mask, bc_vel, 3, damping, dt_kick,
                     DAMPING, CONSTRAINTS)
    if DISSIPATION:
        diss[i] += dt_kick * dsum
    if CONTACT:
        diss[i] += diss_contact[i]
