"""Virtual sliding test: a block under a normal load slides steadily over a flat body.

Scene (every choice stated; SI units):

- Two bodies of the same packing and material: a substrate of automaton size d and a slider
  (block) of size d_s = ``slider_ratio``·d, default √(2/3) ≈ 0.8165 — no ratio of small
  integers, so the interface is *incommensurate* in x and in y. MCA contacts are spheres
  (r_ij <= q_ic + q_jc): with equal sizes in registry every slider automaton falls into the
  substrate's pockets at once and the block interlocks with the lattice (measured before:
  the block cannot slide a period without lifting by ~0.3 d). With incommensurate lattices
  the bottom automata sample all phases of the substrate corrugation, the block rides near
  the hill tops and the contact normals stay within a few degrees of z: the interface is
  flat on the body scale, its roughness is a zero-mean signal.
- Normal load: a force −P·A_nom shared equally by the slider's top layer (A_nom = the
  slider's footprint), z free (not a fixed gap). The top layer is driven along x at
  ``speed`` (default 5 m/s, the seed's counterbody speed; ≈ 1.6e-3 v_S of steel: quasi-static),
  y held. The substrate's bottom layer is fixed.
- Phases: preload (local damping 0.7, the top at rest, relaxed to rest), run-in over
  ``run_in`` substrate periods, then the measured window of ``periods`` whole periods of
  top travel, without local damping. The period is that of the substrate's top layer along
  x (d for SC and HCP, √2·d for FCC's (001) face): over whole periods the conservative
  force of each slider automaton on the corrugation averages out exactly.
- Vibration: the sliding excites lattice vibrations that a finite block cannot radiate away;
  undamped they accumulate, the slider chatters and contacts intermittently stick (measured
  for μ = 0.5, SC: ratio 0.483, fluctuation 0.32). Local (Cundall) damping would remove them
  but drags every moving automaton (α|F| against v): it biased the *drive* force by up to
  +0.11·F_n at μ = 0. The scene therefore gives both bodies a bulk (pair) viscosity, which
  acts on relative motion only: η_n = η_t = 2ζM/ω_max with ζ = ``viscous_ratio`` (0.1) at
  the highest lattice frequency ω_max (M = K + 4G/3), unless the material has its own η.
  Drive and interface forces then agree (μ = 0.1: 0.1004 and 0.1004, SC, rotation none).
  The dissipated energy compared with the friction work is the contact law's alone.
- Rotation: the engine's modes all work; with explicit/averaged rotation the interface
  automata turn until their linked neighbours carry the friction torque, then slip.
- Measured every step: the interface force (the sum of the forces on all slider automata
  minus the applied load: linked forces cancel inside the slider, so this is the contact
  force across the interface) and the drive force (the x-force the drive must exert on the
  top layer — what a tribometer's holder measures, F(t) of the tribospectroscopy run).
  Friction/normal ratio = mean F_t / mean F_n over the window (per period too: steadiness);
  roughness fluctuation = std F_t / mean F_n; friction work W = ∫ F_t dx of the interface
  (mean x of the slider's bottom layer) vs the dissipated energy of the contact law.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from mca.errors import InputError
from mca.lattice import fill
from mca.materials import Material
from mca.packings import get_packing
from mca.selection import select_face
from mca.system import Body, System

SLIDER_RATIO = math.sqrt(2.0 / 3.0)   # slider automaton size / substrate automaton size


@dataclass
class SlidingResult:
    """Outcome of one steady sliding run (forces in N, energies in J, lengths in m)."""

    friction: float
    packing: str
    rotation: str
    normal_stress: float
    automata: int
    steps: int
    dt: float
    ratio: float                 # mean F_t / mean F_n over the window
    ratio_per_period: list       # the same for each substrate period of travel
    drive_ratio: float           # mean drive force / mean F_n
    fluctuation: float           # std F_t / mean F_n (lattice roughness + vibration)
    normal_force: float          # mean F_n
    normal_force_applied: float  # P·A_nom
    mean_tangential_over_normal: float  # = ratio (0 when μ = 0), kept for the μ = 0 check
    dissipated: float            # contact-law dissipation over the window
    friction_work: float         # ∫ F_t dx_interface over the window
    energy_ratio: float          # dissipated / friction work (nan when no work)
    sliding_distance: float      # interface travel over the window
    period: float                # the substrate surface's period along x
    periods: int
    speed: float
    slider_ratio: float
    viscosity: float             # η_n = η_t of the bodies, Pa·s·m
    contact: dict
    physics: dict
    wall_s: float
    substrate: dict = None       # the substrate's model and sizes

    series: np.ndarray = None    # (steps, 5) [t, F_t, F_n, drive R_x, interface x] per step

    def as_dict(self) -> dict:
        """The CLI's JSON object (without the per-step series)."""
        return {k: v for k, v in self.__dict__.items() if k != "series"}

    def write_series(self, path) -> None:
        """Write the per-step series as CSV (SI units); refuses to overwrite a file."""
        from pathlib import Path
        path = Path(path)
        if path.exists():
            raise InputError(f"--output: {path} exists; not overwritten (remove it or choose "
                             f"another name)")
        header = "t_s,friction_force_N,normal_force_N,drive_force_N,interface_x_m"
        np.savetxt(path, self.series, delimiter=",", header=header, comments="")


def sliding_scene(material: Material, packing: str = "sc", d: float = 1e-9,
                  slider_ratio: float = SLIDER_RATIO, length: int = 14, width: int = 10,
                  slider_layers: int = 3, substrate_height: float = 3.0, travel: float = 5.0,
                  rotation: str = "explicit", parallel: bool = False):
    """Build the two bodies.

    Args:
        length, width: slider size in slider automata along x and y.
        slider_layers: slider thickness in slider automaton sizes.
        substrate_height: substrate thickness in d.
        travel: top travel the substrate must carry beyond the slider, in d.

    Returns:
        (system, slider mask, slider top indices, slider bottom indices, substrate bottom
        indices, nominal area m²).
    """
    pk = get_packing(packing)
    ds = slider_ratio * d
    lx, ly = length * ds, width * ds
    margin = d
    sub_region = ((0.0, 0.0, 0.0), (lx + travel * d + 2 * margin, ly + 2 * margin,
                                     substrate_height * d))
    top_z = fill(sub_region, pk, d)[:, 2].max()
    z0 = top_z + 0.5 * (d + ds) + 0.02 * d      # a small gap: the preload closes it
    slider_region = ((margin, margin, z0), (margin + lx, margin + ly,
                                            z0 + (slider_layers - 1) * ds))
    system = System([Body("substrate", sub_region, material, pk.name, d),
                     Body("slider", slider_region, material, pk.name, ds)],
                    rotation=rotation, parallel=parallel)
    pos = system.positions
    sl = system.body_of == 1
    top = select_face(pos, "top", ds, among=sl)
    bottom = select_face(pos, "bottom", ds, among=sl)
    base = select_face(pos, "bottom", d, among=~sl)
    foot = pos[sl][:, :2]
    area = float(np.prod(foot.max(axis=0) - foot.min(axis=0) + ds))
    return system, sl, top, bottom, base, area


def run_sliding(friction: float, material: Material, normal_stress: float = 20e6,
                packing: str = "sc", d: float = 1e-9, speed: float = 5.0,
                dt_factor: float = 0.5, rotation: str = "explicit", periods: int = 3,
                run_in: float = 1.0, slider_ratio: float = SLIDER_RATIO,
                preload_steps: int = 1500, viscous_ratio: float = 0.1,
                parallel: bool = False, substrate: str = "mca", depth: int | None = None,
                zone_depth: int = 3, overlap_rows: int = 4,
                h_far: float = 2.0) -> SlidingResult:
    """Steady sliding of a block on a flat body (see the module docstring).

    ``substrate``: ``"mca"`` — automata only, a substrate of ``substrate_height`` 3 d, or of
    ``depth`` automaton rows when given; ``"hybrid"`` — a substrate of ``depth`` rows
    (default 12) that is discrete only in its top ``zone_depth`` rows and an overlap of
    ``overlap_rows`` below them, continuum (elements graded from d to ``h_far`` d) beneath
    (``hybrid.coupling.sliding``). The two ``depth`` variants have the same lattice where
    both have automata, so their ratios compare the far field's model alone.
    """
    if friction < 0:
        raise InputError(f"--friction: μ must be >= 0, got {friction}")
    if not normal_stress > 0:
        raise InputError(f"--normal-stress: must be > 0 Pa, got {normal_stress}")
    if not speed > 0:
        raise InputError(f"--speed: the sliding speed must be > 0 m/s, got {speed}")
    if periods < 1:
        raise InputError(f"periods: at least one substrate period, got {periods}")
    t0 = time.perf_counter()
    pk = get_packing(packing)
    mat = replace(material, friction=float(friction))

    if substrate not in ("mca", "hybrid"):
        raise InputError(f"--substrate: expected 'mca' or 'hybrid', got {substrate!r}")
    travel = 1.5 * (run_in + periods + 1.0)

    def build(m, eta_ratio=0.0):
        if substrate == "mca" and depth is None:
            return MCARig(*sliding_scene(m, pk.name, d, slider_ratio, rotation=rotation,
                                         parallel=parallel, travel=travel))
        from hybrid.coupling.sliding import deep_substrate_rig

        return deep_substrate_rig(m, pk.name, d, slider_ratio, rotation=rotation,
                                  parallel=parallel, travel=travel, hybrid=substrate == "hybrid",
                                  depth=12 if depth is None else int(depth),
                                  zone_depth=zone_depth, overlap_rows=overlap_rows,
                                  h_far=h_far, viscosity_over_modulus=eta_ratio)

    rig = build(mat)
    system = rig.system
    if mat.eta_n == 0 and mat.eta_t == 0 and viscous_ratio > 0:
        omega_max = 2.0 / system.stable_dt()
        eta = 2.0 * viscous_ratio * (mat.K + 4.0 * mat.G / 3.0) / omega_max
        mat = replace(mat, eta_n=eta, eta_t=eta)
        rig = build(mat, eta / (mat.K + 4.0 * mat.G / 3.0))
        system = rig.system
    sl, top, bottom, base, area = rig.slider_mask, rig.top, rig.bottom, rig.base, rig.area
    rig.set_dt(dt_factor * rig.stable_dt())
    dt = rig.dt
    slider = np.flatnonzero(sl)
    if len(base):
        system.prescribe_velocity(base, (0.0, 0.0, 0.0))
    system.prescribe_velocity(top, (0.0, 0.0, 0.0), components=(0, 1))
    f_n = system.apply_pressure(top, normal_stress, "+z", area=area)
    rig.set_preload_damping(True)                   # preload, relaxed at rest
    rig.advance(preload_steps)
    rig.set_preload_damping(False)
    rig.stop()
    system.prescribe_velocity(top, (speed, 0.0, 0.0), components=(0, 1), set_current=False)
    period = surface_period(system.reference_positions[rig.surface], d)
    rig.advance(int(round(run_in * period / (speed * dt))))
    per_period = int(round(period / (speed * dt)))
    rec = np.empty((periods * per_period + 1, 3))   # F_t, F_n, interface x
    rec[0] = _sample(system, slider, top, bottom)
    system.monitor_reaction("drive", top)
    dissipated = 0.0
    for k in range(1, len(rec)):
        rig.advance(1)
        rec[k] = _sample(system, slider, top, bottom)
        dissipated += system.contact_dissipation_last_step()
    ft, fn, x = rec[1:, 0], rec[1:, 1], rec[:, 2]
    log = system.reaction_log("drive")               # [t_n, R_x, R_y, R_z] of the drive
    drive = log[:, 1]
    fn_mean = fn.mean()
    if not fn_mean > 0:
        raise RuntimeError("sliding: the slider lost contact with the substrate "
                           f"(mean normal force {fn_mean:.3g} N)")
    ratio = float(ft.mean() / fn_mean)
    per = [float(ft[i * per_period:(i + 1) * per_period].mean()
                 / fn[i * per_period:(i + 1) * per_period].mean()) for i in range(periods)]
    f_mid = 0.5 * (rec[1:, 0] + rec[:-1, 0])          # work over each step's dx
    work = float(np.sum(f_mid * np.diff(x)))
    return SlidingResult(
        friction=float(friction), packing=pk.name, rotation=rotation,
        normal_stress=float(normal_stress), automata=system.n, steps=rig.step_count, dt=dt,
        ratio=ratio, ratio_per_period=per, drive_ratio=float(drive.mean() / fn_mean),
        fluctuation=float(ft.std() / fn_mean), normal_force=float(fn_mean),
        normal_force_applied=float(f_n), mean_tangential_over_normal=ratio,
        dissipated=float(dissipated), friction_work=work,
        energy_ratio=float(dissipated / work) if abs(work) > 0 else float("nan"),
        sliding_distance=float(x[-1] - x[0]), period=float(period), periods=int(periods),
        speed=float(speed),
        slider_ratio=float(slider_ratio), viscosity=float(mat.eta_n),
        contact=dict(system.contacts.stats(), skin_overruns=system.contact_skin_overruns),
        physics=system.physics().as_dict(), wall_s=time.perf_counter() - t0,
        substrate=rig.description(),
        series=np.column_stack([log[:, 0], ft, fn, drive, x[1:]]))


class MCARig:
    """The sliding scene's stepping verbs for automata only (``run_sliding``'s rig)."""

    def __init__(self, system, slider_mask, top, bottom, base, area):
        self.system, self.slider_mask, self.top, self.bottom = system, slider_mask, top, bottom
        self.base, self.surface, self.area = base, base, area

    def stable_dt(self) -> float:
        return self.system.stable_dt()

    def set_dt(self, dt: float) -> None:
        self.system.set_dt(dt)

    @property
    def dt(self) -> float:
        return self.system.dt

    @property
    def step_count(self) -> int:
        return self.system.step_count

    def advance(self, n: int) -> None:
        self.system.advance(n)

    def set_preload_damping(self, on: bool) -> None:
        self.system.set_damping(0.7 if on else 0.0, compiled=True)

    def stop(self) -> None:
        self.system.stop()

    def description(self) -> dict:
        return {"model": "mca", "automata": int(self.system.n)}


def surface_period(layer, d):
    """Lattice period (m) along x of a layer of automata (one z level): the smallest
    positive x-spacing within a row of equal y. ``layer``: (n, 3) centres."""
    tol = 1e-6 * d
    row = layer[np.abs(layer[:, 1] - layer[0, 1]) < tol]
    row = row[np.abs(row[:, 2] - row[0, 2]) < tol]
    gaps = np.diff(np.sort(row[:, 0]))
    gaps = gaps[gaps > tol]
    if len(gaps) == 0:
        raise InputError("sliding: the substrate's surface has no period along x "
                         "(too narrow for the packing)")
    return float(gaps.min())


def _sample(system, slider, top, bottom):
    """(F_t, F_n across the interface on the slider (N), interface x (m)).

    ``system.force`` holds the total force of the last step, applied forces included; the
    linked forces inside the slider cancel, so the sum over the slider minus the applied
    load is the contact force across the interface. F_t = −F_x (friction opposes +x
    sliding). (The drive force is the System's reaction monitor on the top layer.)
    """
    f = system.reaction(slider) - system.f_ext[slider].sum(axis=0)
    return (-f[0], f[2], system.positions[bottom, 0].mean())
