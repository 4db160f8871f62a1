"""Demo scenes built on the MCA engine (not part of it): a conical tip approaching a slab,
two sliding blocks, placing one body on another.

Runtime: a few seconds with a warm numba cache (the engine's step compiles once, ~1 min
cold). The tip demo exercises detection only (its bodies are built without contact
forces in the check): the Verlet list (mca.contacts.ContactList) is updated after every
step and checked against a brute-force search of the pairs in contact, r_ij ≤ q_ic + q_jc
with the free-surface contact points q_ic = a_i (1 + ξ̄_i B_i / (2 G_i)) (design/mca-model.md
§5 with P_ext = 0, B = 2G − K·D).

    python -m hybrid.scenes_demo
"""
from __future__ import annotations

import numpy as np

from mca.contacts import ContactList
from mca.kernels import kinds as KC
from mca.materials import STEEL
from mca.reference_contacts import candidate_pairs_reference
from mca.shapes import Box, Cone
from mca.system import Body, System



def free_surface_contact_points(system) -> np.ndarray:
    """(n,) q_ic (m) of every automaton from its current mean strain ξ̄ (system.xi_bar)."""
    k = system.ktab[system.kind]
    return k[:, KC.A] * (1.0 + system.xi_bar * k[:, KC.B] / k[:, KC.TWO_G])


def place_on_top(system, upper, distance: float, iterations: int = 20) -> None:
    """Shift the automata ``upper`` (bool mask, the body above) along z so that the nearest
    pair between them and the rest is exactly ``distance`` (m) apart (the nearest pair may
    be oblique: FCC/HCP layers can be offset or in registry, depending on the layer count).
    Updates the positions and ``reference_positions`` in place; before the first step."""
    pos = system.positions
    d = float(2.0 * system.ktab[:, KC.A].max())
    for _ in range(iterations):
        below = pos[~upper][pos[~upper, 2] >= pos[~upper, 2].max() - 2 * d]
        above = pos[upper][pos[upper, 2] <= pos[upper, 2].min() + 2 * d]
        best, dz = np.inf, 0.0
        for start in range(0, len(above), 256):
            rel = above[start:start + 256, None, :] - below[None, :, :]
            r = np.linalg.norm(rel, axis=2)
            i, j = np.unravel_index(np.argmin(r), r.shape)
            if r[i, j] < best:
                best, dz = r[i, j], rel[i, j, 2]
        if abs(best - distance) <= 1e-12 * distance:
            break
        lateral2 = max(best ** 2 - dz ** 2, 0.0)
        pos[upper, 2] += np.sqrt(max(distance ** 2 - lateral2, 0.0)) - dz
    system.reference_positions[:] = pos


def tip_on_slab(d: float = 1e-9, gap: float = 0.3, speed: float = 50.0) -> System:
    """A 16×16×4 d FCC slab and a cone (base radius 5 d, height 5 d, tip down) moving down
    at ``speed`` m/s; the cone is shifted rigidly so that its closest automaton is
    ``gap``·d farther than contact (r = d) from the slab."""
    slab = Body("slab", Box((0, 0, 0), (16 * d, 16 * d, 4 * d)), STEEL, "fcc", d)
    tip = Cone((8 * d, 8 * d, 10 * d), (0, 0, -1), 5 * d, 5 * d)
    system = System([slab, Body("tip", tip, STEEL, "fcc", d, velocity=(0.0, 0.0, -speed))],
                    contact=False)       # detection only: the bodies move rigidly
    pos, on_tip = system.positions, system.body_of == 1
    lowest = pos[on_tip][np.argmin(pos[on_tip, 2])]
    nearest = np.min(np.linalg.norm(pos[~on_tip] - lowest, axis=1))
    pos[on_tip, 2] -= nearest - (1.0 + gap) * d      # an approximate shift: exact enough
    return system


def run_demo(steps: int = 120, skin_fraction: float = 0.1, d: float = 1e-9,
             speed: float = 50.0, verbose: bool = True) -> dict:
    """Advance the approach in chunks the Verlet skin allows, check the list after each.

    Returns:
        dict with automata, members, steps, builds, first_contact_step (the end of the
        first chunk with a pair in contact, None if none), pairs_in_contact (at the end),
        missed (pairs in contact absent from the list at a chunk end: must be 0).
    """
    system = tip_on_slab(d=d, speed=speed)
    system.set_dt(0.5 * system.stable_dt())
    coordination = np.array([pk.coordination for pk in system.packings])[system.kind]
    members = np.flatnonzero(system.n_nbr < coordination).astype(np.int32)   # free surfaces
    contacts = ContactList(np.full(system.n, d), skin=skin_fraction * d, nbr=system.nbr,
                           group=system.body_of, exclude_same_group=True, members=members,
                           history_width=3)
    first, missed, touching, done = None, 0, np.zeros((0, 2), int), 0
    contacts.update(system.positions)
    while done < steps:
        # advance as many steps as the skin allows at twice the current top speed
        v_max = 2.0 * np.linalg.norm(system.half_step_velocities[members], axis=1).max()
        chunk = int(contacts.remaining_travel(system.positions) / (v_max * system.dt))
        if chunk < 1:
            contacts.build(system.positions)
            continue
        chunk = min(chunk, steps - done)
        system.advance(chunk)
        done += chunk
        # the list built before the chunk must hold every pair in contact now
        q = free_surface_contact_points(system)
        touching = candidate_pairs_reference(system.positions, q, members=members,
                                             group=system.body_of, exclude_same_group=True)
        listed = set(zip(contacts.pair_i.tolist(), contacts.pair_j.tolist()))
        missed += sum((int(i), int(j)) not in listed for i, j in touching)
        if first is None and len(touching):
            first = done
    report = {"automata": system.n, "members": len(members), "steps": steps,
              "dt_s": system.dt, "builds": contacts.n_builds, "first_contact_step": first,
              "pairs_in_contact": len(touching), "candidates": contacts.count,
              "missed": missed, "build_seconds": contacts.build_seconds}
    if verbose:
        print(", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in report.items()))
    return report


def sliding_blocks(cells: int = 32, d: float = 1e-9, speed: float = 5.0) -> System:
    """Two steel FCC blocks cells·d wide, cells·d/2 thick each, the upper one moving at
    ``speed`` (m/s) along x and placed so that its closest automaton is at r = 0.99 d of the
    lower block (a sliding interface just in contact); ≈ 1.45·cells³ automata."""
    width = cells * d
    lower = Body("lower", Box((0, 0, 0), (width, width, width / 2)), STEEL, "fcc", d)
    upper = Body("upper", Box((0, 0, width / 2 + d), (width, width, width + d)), STEEL, "fcc",
                 d, velocity=(speed, 0.0, 0.0))
    system = System([lower, upper], contact=False)   # the engine step without contacts
    # the nearest cross pair at 0.99 d (the facing FCC layers may be in registry or offset,
    # depending on the layer count: measured, not assumed)
    place_on_top(system, system.body_of == 1, 0.99 * d)
    return system


def benchmark_sliding_split(cells: int = 32, skin_fraction: float = 0.1, steps: int = 20,
                            repeats: int = 10) -> dict:
    """Print and return the cost of contact detection relative to an engine step (50k
    automata for cells = 32): step time, rebuild time, per-step skin check, the steps
    between rebuilds at the drive speed, and the amortised share of detection in a step."""
    import time

    system = sliding_blocks(cells)
    system.set_dt(0.5 * system.stable_dt())
    system.advance(1)                                    # load/compile outside the timing
    start = time.perf_counter()
    system.advance(steps)
    step = (time.perf_counter() - start) / steps
    coordination = np.array([pk.coordination for pk in system.packings])[system.kind]
    members = np.flatnonzero(system.n_nbr < coordination).astype(np.int32)
    cl = ContactList(np.full(system.n, 1e-9), skin=skin_fraction * 1e-9, nbr=system.nbr,
                     group=system.body_of, exclude_same_group=True, members=members,
                     history_width=3)
    cl.build(system.positions)
    start = time.perf_counter()
    for _ in range(repeats):
        cl.build(system.positions)
    rebuild = (time.perf_counter() - start) / repeats
    start = time.perf_counter()
    for _ in range(100):
        cl.needs_rebuild(system.positions)
    check = (time.perf_counter() - start) / 100
    v_max = np.linalg.norm(system.half_step_velocities, axis=1).max()
    between = cl.skin / 2 / (v_max * system.dt)
    share = (check + rebuild / between) / step
    figures = {"automata": system.n, "members": len(members), "pairs": cl.count,
               "step_ms": 1e3 * step, "rebuild_ms": 1e3 * rebuild, "check_ms": 1e3 * check,
               "steps_between_rebuilds": between, "detection_share_of_step": share,
               "share_if_rebuilt_every_step": (check + rebuild) / step}
    print(", ".join(f"{k}={v:.3g}" for k, v in figures.items()))
    return figures


if __name__ == "__main__":
    run_demo()
    benchmark_sliding_split()
