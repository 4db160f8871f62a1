"""The frozen ``Physics`` record: which effects a system simulates, and why.

Derived from what the system contains (materials, boundary conditions, loads, options), so
a term the scene does not need is not compiled into the step (architecture.md). Every run
prints this record and writes it to its summary.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .errors import InputError

ROTATION_MODES = ("explicit", "averaged", "none")


@dataclass(frozen=True)
class KernelConfig:
    """The compile-time switches of the step kernels (one compiled step per distinct value)."""

    rotation: str = "explicit"
    shear: bool = True
    bending: bool = True
    viscous_normal: bool = False
    viscous_tangential: bool = False
    damping: bool = False
    constraints: bool = False
    external_force: bool = False
    periodic: bool = False
    external_pressure: float = 0.0
    parallel: bool = True
    contact: bool = False
    weights: bool = False

    _OPTIONAL = ("contact", "weights")

    def key(self) -> tuple:
        """The cache key; ``contact`` and ``weights`` enter only when on, so a configuration
        without them keeps the key (and the compiled step) it had before they existed."""
        fields = [f for f in self.__dataclass_fields__ if f not in self._OPTIONAL]
        key = tuple(getattr(self, f) for f in fields)
        return key + tuple(f for f in self._OPTIONAL if getattr(self, f))


@dataclass(frozen=True)
class Physics:
    """Active effects with a reason each.

    Attributes:
        kernel: the compile-time configuration.
        reasons: effect name -> (on, why).
    """

    kernel: KernelConfig
    reasons: dict = field(default_factory=dict, compare=False)

    def as_dict(self) -> dict:
        """JSON-ready: ``{"rotation": mode, "effects": {effect: {"on": bool, "why": str}}}``."""
        return {"rotation": self.kernel.rotation,
                "effects": {name: {"on": bool(on), "why": why} for name, (on, why) in self.reasons.items()}}

    def describe(self) -> str:
        """Human-readable lines, one per effect."""
        lines = [f"physics: rotation = {self.kernel.rotation} ({self.reasons['rotation'][1]})"]
        for name, (on, why) in self.reasons.items():
            if name != "rotation":
                lines.append(f"  {name:<20} {'on ' if on else 'off'}  {why}")
        return "\n".join(lines)


def derive_physics(materials, *, rotation="explicit", shear=True, bending=None, damping=0.0,
                   damping_compiled=None,
                   constraints=False, external_force=False, periodic=False, parallel=True,
                   central_only=False, contact=None, contact_bodies=1, weights=False) -> Physics:
    """Decide the active effects from the system's contents and the user's choices.

    Args:
        materials: the materials present (mca.materials.Material).
        rotation: 'explicit' | 'averaged' | 'none' (mca-model §4).
        shear: tangential (shear) resistance of linked pairs.
        bending: resistance to relative rotation (default: on with explicit rotation).
        damping: local numerical damping coefficient α ∈ [0, 1) for quasi-static runs.
        constraints: some automata have prescribed velocity components.
        external_force: some automata carry applied forces.
        periodic: the system has periodic axes.
        central_only: switch rotation, shear and bending off (what the bench compares).
        contact: unlinked contacts between bodies: None = decide (on when at least two
            bodies are not one linked group), True/False = forced by the user.
        contact_bodies: how many separately linked bodies (groups) the system has.
        weights: per-automaton mass and per-pair force weights are set (an overlap
            coupling's energy weighting, System.set_weights).

    Fracture (bond breaking) is on when a material has a ``strength``; it is bookkeeping
    outside the compiled step (mca.fracture, driven by System.advance), so it adds no
    kernel switch, but it needs contacts (a broken bond becomes an unlinked pair that can
    still touch): contact is then on unless forced off, which is refused.
    """
    if rotation not in ROTATION_MODES:
        raise InputError(f"rotation: unknown mode {rotation!r}; valid: {', '.join(ROTATION_MODES)}")
    if not (0.0 <= damping < 1.0):
        raise InputError(f"damping: local damping coefficient must be in [0, 1), got {damping}")
    reasons = {}
    if central_only:
        rotation, shear, bending = "none", False, False
    why_rot = {"explicit": "rotation is a degree of freedom (objective, shear slope G, Rayleigh wave)",
               "averaged": "rotation = mean rotation of the surroundings (no rotational DOF)",
               "none": "rotation switched off (shear slope 2G; kept for comparison)"}[rotation]
    if central_only:
        why_rot = "central-only configuration requested"
    reasons["rotation"] = (rotation != "none", why_rot)
    reasons["shear"] = (shear, "tangential resistance of linked pairs (G from the shear angles)" if shear
                        else "switched off by request")
    if bending is None:
        bending = rotation == "explicit" and shear
    if bending and rotation != "explicit":
        raise InputError("bending: resistance to relative rotation needs rotation = explicit")
    if bending and not shear:
        raise InputError("bending: needs the shear law on (it carries the pair history)")
    reasons["bending"] = (bending, "explicit rotation: linked automata resist relative rotation" if bending
                          else ("no rotational DOF" if rotation != "explicit" else "switched off by request"))
    eta_n = any(m.eta_n > 0 for m in materials)
    eta_t = any(m.eta_t > 0 for m in materials) and shear
    reasons["viscous_normal"] = (eta_n, "a material has eta_n > 0" if eta_n else "no material has eta_n")
    reasons["viscous_tangential"] = (eta_t, "a material has eta_t > 0" if eta_t else "no material has eta_t (or shear off)")
    damping_on = damping > 0 if damping_compiled is None else damping_compiled
    reasons["damping"] = (damping_on, f"local damping alpha={damping} (quasi-static loading)" if damping_on
                          else "dynamic run: no numerical damping")
    reasons["constraints"] = (constraints, "automata with prescribed velocity" if constraints else "no driven/fixed automata")
    reasons["external_force"] = (external_force, "applied forces" if external_force else "no applied forces")
    reasons["periodic"] = (periodic, "periodic axes" if periodic else "no periodic axis")
    reasons["weights"] = (bool(weights), "overlap coupling: mass and pair forces weighted" if weights
                          else "no overlap weights")
    strong = [m for m in materials if m.strength is not None]
    if contact is None:
        contact_on = contact_bodies >= 2 or bool(strong)
        why_contact = (f"{contact_bodies} bodies can touch (contact detection and forces compiled)"
                       if contact_bodies >= 2 else
                       "bonds can break: crack faces can touch (contact detection and forces compiled)"
                       if contact_on else
                       "single continuous body: free surfaces cannot meet (no contact detection compiled)")
    else:
        contact_on = bool(contact)
        why_contact = "forced on by request" if contact_on else "switched off by request"
    reasons["contact"] = (contact_on, why_contact)
    if strong and not contact_on:
        raise InputError(f"material {strong[0].name!r} has a strength (bond breaking): broken bonds become "
                         "unlinked contacts, so contact cannot be switched off")
    reasons["fracture"] = ((True, f"material {strong[0].name!r} has strength {strong[0].strength:.3g} Pa "
                                  "(bonds break on the Drucker-Prager / stress-intensity criterion)")
                           if strong else (False, "no material has a strength"))
    cfg = KernelConfig(rotation=rotation, shear=shear, bending=bending, viscous_normal=eta_n,
                       viscous_tangential=eta_t, damping=damping_on, constraints=constraints,
                       external_force=external_force, periodic=periodic, parallel=parallel,
                       contact=contact_on, weights=bool(weights))
    return Physics(cfg, reasons)
