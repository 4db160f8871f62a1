"""Virtual impact test: two equal blocks collide head-on; energy and momentum balance.

The two bodies are the same cube of automata; the upper one is translated so that its
nearest automaton is ``(1 + gap)·d`` from the lower body, and the two move towards each
other at ±V/2 (centre-of-mass frame). Contacts between the bodies are compiled into the
step (mca.physics: "2 bodies can touch"). The run continues until the blocks have
separated (no pair in contact for ``apart_checks`` consecutive checks) or ``max_steps``.

Refused before anything is built (InputError): a closing speed outside the elastic
model's range (mca.limits.check_impact_speed: the 1D impact strain V/(2 c_P) above
mca.limits.MAX_IMPACT_STRAIN), and blocks that would not fit in memory (``size``).

The step is the smaller of ``dt_factor`` × the elastic stable step and the kinematic limit
of the contact members' speed (mca.system.System.kinematic_dt); ``time_step`` says which
governed. Chunks that outran the contact list are redone (``contact['redos']``); the
``interface_gap`` (lowest automaton of the upper block minus highest of the lower, m) is
positive after a rebound and negative if the blocks passed through each other.

Reported (SI): the peak and final total energy E = kinetic + elastic (contact springs
included) + dissipated, relative to the initial; the momentum error |p − p0| relative to
the momentum of one block; the rebound ratio (upper block's mean velocity after / before).
When the material has a strength (bond breaking on, mca.physics), also the number of broken
bonds and the first step at which bonds broke (``broken_bonds`` / ``first_break_step``;
None without a strength). The elastic energy of a bond that breaks leaves E with it; the
system books it as fracture energy, so the peak and final *balance* E + fracture relative to
the initial close the account (``fracture_rel``, ``peak_balance_rel``, ``final_balance_rel``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mca.contact_demo import place_on_top
from mca.errors import InputError
from mca.limits import check_block_memory, check_impact_speed
from mca.materials import Material
from hybrid.lab import packing_3d
from mca.system import Body, System


@dataclass
class ImpactResult:
    """Outcome of one impact run."""

    speed: float
    packing: str
    automata: int
    steps: int
    dt: float
    peak_total_rel: float
    final_total_rel: float
    fracture_rel: float          # energy released by broken bonds / initial
    peak_balance_rel: float      # max of (E + fracture) / initial
    final_balance_rel: float     # (E + fracture) / initial at the end
    momentum_error: float
    rebound_ratio: float
    separated: bool
    contact: dict
    wall_s: float
    physics: dict
    time_step: dict | None = None
    interface_gap: float | None = None
    memory_estimate: dict | None = None
    broken_bonds: int | None = None
    first_break_step: int | None = None

    def as_dict(self) -> dict:
        """The CLI's JSON object."""
        return dict(self.__dict__)


def run_impact(speed: float, material: Material, packing: str = "fcc", size: int = 6,
               d: float = 1e-9, gap: float = 0.1, dt_factor: float = 0.25,
               rotation: str = "explicit", max_steps: int = 20000, check_every: int = 10,
               apart_checks: int = 10) -> ImpactResult:
    """Run the head-on impact of two ``size``·d cubes closing at ``speed`` m/s."""
    if not speed > 0:
        raise InputError(f"--speed: closing speed must be > 0 m/s, got {speed}")
    pk = packing_3d(packing, "the impact")
    if size < 2:
        raise InputError(f"--size: at least 2 automata per edge, got {size}")
    if not (0 < dt_factor <= 1):
        raise InputError(f"--dt-factor: must be in (0, 1], got {dt_factor}")
    check_impact_speed(speed, material, key="--speed")
    t0 = time.perf_counter()
    box = ((0.0, 0.0, 0.0), (size * d, size * d, size * d))
    memory = check_block_memory(box, pk, d, "--size", blocks=2)
    system = System([Body("lower", box, material, packing, d, velocity=(0, 0, speed / 2)),
                     Body("upper", box, material, packing, d, velocity=(0, 0, -speed / 2))],
                    rotation=rotation)
    pos, up = system.positions, system.body_of == 1
    pos[up, 2] += pos[:, 2].max() - pos[:, 2].min() + d
    place_on_top(system, up, (1.0 + gap) * d)
    system.set_dt(dt_factor * system.stable_dt())
    mass = system.mass
    start = system.energies()
    e0 = start["total"] + start["dissipated"]
    p0 = system.momentum()
    p_block = 0.5 * mass.sum() * speed / 2
    v_before = system.velocities()[up, 2].mean()
    peak, peak_balance, touched, apart, steps = e0, e0, False, 0, 0
    while steps < max_steps:
        system.advance(check_every)
        steps += check_every
        e = system.energies()
        peak = max(peak, e["total"] + e["dissipated"])
        peak_balance = max(peak_balance, e["total"] + e["dissipated"] + e["fracture"])
        in_contact = e["elastic_contact"] > 0
        touched |= in_contact
        apart = apart + 1 if touched and not in_contact else 0
        if apart >= apart_checks:
            break
    final = e["total"] + e["dissipated"]
    p_err = float(np.linalg.norm(system.momentum() - p0) / p_block)
    v_after = system.velocities()[up, 2].mean()
    z = system.positions[:, 2]
    gap_end = float(z[up].min() - z[~up].max())
    fracture = system.physics().reasons["fracture"][0]
    broken = system.broken_pairs
    return ImpactResult(speed=float(speed), packing=pk.name, automata=system.n, steps=steps,
                        dt=system.dt, peak_total_rel=float(peak / e0),
                        final_total_rel=float(final / e0), momentum_error=p_err,
                        fracture_rel=float(e["fracture"] / e0),
                        peak_balance_rel=float(peak_balance / e0),
                        final_balance_rel=float((final + e["fracture"]) / e0),
                        rebound_ratio=float(-v_after / v_before), separated=apart >= apart_checks,
                        contact=dict(system.contacts.stats(), skin_overruns=system.contact_skin_overruns,
                                     redos=system.contact_redos),
                        wall_s=time.perf_counter() - t0, physics=system.physics().as_dict(),
                        time_step=system.time_step_summary(), interface_gap=gap_end,
                        memory_estimate=memory,
                        broken_bonds=int(system.broken_bonds) if fracture else None,
                        first_break_step=(int(broken[0, 0]) if fracture and len(broken) else None))
