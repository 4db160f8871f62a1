"""Limits of an MCA run that are not the elastic stable step: motion per step, the range of
impact speeds the elastic laws mean something for, and the memory a system would need.

Kinematic time-step limit. The contact list (mca.contacts) is sound while no member moved
more than skin/2 since its build; the run loop bounds its chunks by that travel. If one step
alone carries an automaton a sizeable part of skin/2 the list is outrun within a step or two
(and at speeds where v·dt ≈ d, contacts are stepped over: tunnelling). So wherever
contacts can form, the step is also bounded by

    v_max · dt ≤ KINEMATIC_FRACTION · skin/2,

with v_max the largest member speed (m/s). It is min'ed with the elastic stable step.

Impact validity. The elastic laws of design/mca-model.md §3 are linear in the strain ξ of
a pair (small strain): nothing stiffens as ξ → −1, where two neighbours' centres meet, and
the energy the laws conserve to second order in the step is no longer conserved once the
pairs are compressed by a sizeable fraction of d. In the 1D elastic impact of two bodies
closing at V, the strain behind the front is ε_a = Δv_a / c_a with the particle-velocity
jump Δv_a = V·Z_b/(Z_a + Z_b) (Z = ρ c_P, c_P = sqrt((K + 4G/3)/ρ)); for equal bodies
ε = V/(2 c_P). A closing speed that drives ε beyond MAX_IMPACT_STRAIN is outside what the
model represents and is refused before the run (see the measured figures there).

Memory. A system of n automata needs about peak_bytes_per_automaton(packing)·n bytes while
it is built and its stable step found; the count follows from the region volume and the packing's
effective volume Ω0 (one automaton per Ω0). Requests that cannot fit in the memory this
process may use are refused before anything is allocated.
"""
from __future__ import annotations

import os
import resource
from math import sqrt

from .errors import InputError

#: a contact member moves at most this fraction of skin/2 per step (so a chunk between
#: contact-list checks holds at least 1/(2·fraction) = 2 steps, the travel bound doubled)
KINEMATIC_FRACTION = 0.25

#: largest 1D impact strain ε = Δv / c_P the elastic laws are run at (equal bodies: closing
#: speed ≤ 2·0.3·c_P, 3570 m/s for steel). Measured: head-on impact of two 8³ SC steel
#: blocks (hybrid lab impact --speed V --json, step at the kinematic limit, no unhandled
#: overrun), energy (peak E/E0 − 1) 0.16 % at ε = 0.25 (3000 m/s), 0.24 % at 0.29 (3500),
#: 0.59 % at 0.34 (4000), 1.4 % at 0.38 (4500), 2.3 % at 0.42 (5000): the laws stop
#: conserving energy to 0.5 % between ε = 0.29 and 0.34
MAX_IMPACT_STRAIN = 0.3

#: peak bytes per automaton while a system is built, its stable step found and the first
#: steps run: PEAK_BYTES_FIXED + PEAK_BYTES_PER_NEIGHBOUR × N (coordination). Measured with
#: tracemalloc (compiled kernels warm, steel, rotation explicit, one or two cubes): SC (N = 6)
#: 1961-2008 B at 2.2k-31k automata, FCC (N = 12) 3058-3202 B at 2.5k-39k automata
PEAK_BYTES_FIXED = 800.0
PEAK_BYTES_PER_NEIGHBOUR = 200.0


def peak_bytes_per_automaton(packing) -> float:
    """Estimated peak bytes per automaton of a system of ``packing`` (see the constants)."""
    return PEAK_BYTES_FIXED + PEAK_BYTES_PER_NEIGHBOUR * packing.coordination


# ---------------------------------------------------------------------- time step
def kinematic_dt(v_max: float, skin_travel: float, fraction: float | None = None) -> float:
    """Largest step (s) with which an automaton at speed ``v_max`` (m/s) moves at most
    ``fraction`` (default KINEMATIC_FRACTION) · ``skin_travel`` (m, the skin/2 of the contact
    list) per step; inf at rest."""
    if not v_max > 0:
        return float("inf")
    return (KINEMATIC_FRACTION if fraction is None else fraction) * skin_travel / v_max


# ---------------------------------------------------------------------- impact validity
def impact_strain(speed: float, material_a, material_b=None) -> float:
    """Strain (−) behind the front in body a of the 1D elastic impact at closing speed
    ``speed`` (m/s) with body b (default: the same material): ε_a = V Z_b / ((Z_a+Z_b) c_a)."""
    material_b = material_a if material_b is None else material_b
    z_a = material_a.rho * material_a.v_p
    z_b = material_b.rho * material_b.v_p
    return abs(speed) * z_b / ((z_a + z_b) * material_a.v_p)


def max_impact_speed(material_a, material_b=None, strain: float = MAX_IMPACT_STRAIN) -> float:
    """Largest closing speed (m/s) at which neither body exceeds the impact strain ``strain``."""
    material_b = material_a if material_b is None else material_b
    return min(strain / impact_strain(1.0, material_a, material_b),
               strain / impact_strain(1.0, material_b, material_a))


def check_impact_speed(speed: float, material_a, material_b=None, key: str = "speed") -> float:
    """Refuse (InputError naming ``key``) a closing speed (m/s) outside the model's range;
    returns the largest accepted speed."""
    limit = max_impact_speed(material_a, material_b)
    if not abs(speed) <= limit:      # also refuses nan
        material_b = material_a if material_b is None else material_b
        strain = max(impact_strain(speed, material_a, material_b),
                     impact_strain(speed, material_b, material_a))
        raise InputError(
            f"{key}: closing speed {speed:g} m/s is outside the elastic MCA model's range: the "
            f"impact strain V·Z_b/((Z_a+Z_b)·c_P) would be {strain:.3g} > {MAX_IMPACT_STRAIN} "
            f"(beyond it the linear small-strain laws no longer conserve energy to 0.5 %; P-wave speed "
            f"{min(material_a.v_p, material_b.v_p):.0f} m/s); the largest accepted closing speed "
            f"for these materials is {limit:.0f} m/s")
    return limit


def check_body_speeds(bodies, can_touch) -> None:
    """Refuse initial velocities of bodies that can touch (``can_touch(a, b)``) whose closing
    speed |v_a − v_b| is outside the model's range (see :func:`check_impact_speed`)."""
    for a in range(len(bodies)):
        for b in range(a + 1, len(bodies)):
            if not can_touch(a, b):
                continue
            rel = [bodies[a].velocity[c] - bodies[b].velocity[c] for c in range(3)]
            speed = sqrt(sum(r * r for r in rel))
            check_impact_speed(speed, bodies[a].material, bodies[b].material,
                               key=f"velocity of bodies {bodies[a].name!r}/{bodies[b].name!r}")


# ---------------------------------------------------------------------- memory
def available_memory() -> tuple[float, str]:
    """(bytes this process may still allocate, where that figure comes from): the smaller of
    MemAvailable (/proc/meminfo; else the free physical pages) and the address-space limit
    (RLIMIT_AS) minus what the process already maps."""
    avail, source = None, "MemAvailable"
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = float(line.split()[1]) * 1024.0
                    break
    except OSError:
        pass
    if avail is None:
        avail = float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        source = "free physical memory"
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        left = soft - _mapped_bytes()
        if left < avail:
            avail, source = max(left, 0.0), "address-space limit (RLIMIT_AS) left"
    return avail, source


def _mapped_bytes() -> float:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmSize:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return 0.0


def format_bytes(n: float) -> str:
    """``1.5e9`` -> ``'1.40 GiB'``."""
    for unit, scale in (("TiB", 2.0**40), ("GiB", 2.0**30), ("MiB", 2.0**20), ("KiB", 2.0**10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} B"


def check_memory(need: float, what: str, knob: str) -> dict:
    """Refuse (InputError) a request needing ``need`` bytes when the process may not have
    them; ``what`` says what was estimated, ``knob`` what to change. Returns the estimate as
    a dict for a summary (need_bytes, available_bytes, available_source)."""
    avail, source = available_memory()
    if need > avail:
        raise InputError(f"{knob}: {what} would need about {format_bytes(need)} of memory, but "
                         f"only {format_bytes(avail)} is available ({source}); reduce {knob}")
    return {"need_bytes": float(need), "available_bytes": float(avail), "available_source": source}


def estimate_automata(region, packing, d: float) -> float:
    """Number of automata (upper estimate) of ``packing`` with size ``d`` (m) filling
    ``region`` (``(lo, hi)`` box or a shape with ``bounds()``): the bounding box grown by d
    on every axis, divided by the effective volume Ω0 (one automaton per Ω0)."""
    lo, hi = region.bounds() if hasattr(region, "bounds") else region
    volume = 1.0
    for axis in range(3):
        extent = float(hi[axis]) - float(lo[axis])
        volume *= max(extent, 0.0) + d if axis < packing.dim else d
    return volume / packing.volume(d)


def system_memory(bodies) -> dict:
    """Estimated automata and peak bytes of a System of ``bodies`` (mca.system.Body)."""
    from .packings import get_packing
    count = need = 0.0
    for b in bodies:
        pk = get_packing(b.packing)
        n = estimate_automata(b.region, pk, b.d)
        count += n
        need += n * peak_bytes_per_automaton(pk)
    return {"automata": count, "bytes": need}


def check_system_memory(bodies, knob: str = "the bodies' size or the automaton size d") -> dict:
    """Refuse (InputError) bodies whose system would not fit in memory; returns the estimate
    (automata, need_bytes, available_bytes, available_source)."""
    est = system_memory(bodies)
    out = check_memory(est["bytes"], f"{est['automata']:.3g} automata", knob)
    return {"automata": est["automata"], **out}


def check_block_memory(region, packing, d: float, knob: str, blocks: int = 1) -> dict:
    """Refuse (InputError naming ``knob``) ``blocks`` copies of ``region`` filled with
    ``packing`` at size ``d`` (m) that cannot fit in memory; returns the estimate
    (automata, need_bytes, available_bytes, available_source)."""
    automata = blocks * estimate_automata(region, packing, d)
    what = (f"{blocks} blocks of {automata / blocks:.3g} automata" if blocks > 1
            else f"{automata:.3g} automata")
    need = automata * peak_bytes_per_automaton(packing)
    return {"automata": automata, **check_memory(need, what, knob)}
