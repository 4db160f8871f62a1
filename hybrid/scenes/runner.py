"""Running a scene: preload, the driven run in chunks, records, checkpoints and resume.

Phases:

1. **preload** (``scene.preload_steps``): local damping ``preload_damping``, drives at rest,
   so that a counterbody placed pressed into its sample relaxes; then everything is
   stopped (velocities zeroed, the pair history committed).
2. **run** (``scene.duration``): drives at their velocities (a driven body with
   ``start_moving`` starts rigidly at the drive's velocity, so the run does not begin with
   a shock), no damping. The run advances in chunks of ``scene.chunk_steps`` steps; after
   each chunk it records the energies, checks the energy balance, writes a snapshot when
   one is due, updates the progress bar and looks for an interrupt; every
   ``checkpoint_every`` chunks (and on Ctrl-C) it writes a checkpoint.

Resume: the checkpoint holds the system state (System.save_checkpoint, fingerprinted), the
phase, the step and every record; the resumed run continues on the same chunk boundaries,
so its final state and records are bit-identical to an uninterrupted run's.

Energy balance (independent of the engine's own sums): the drives' work W is booked from
the recorded reactions, W = Σ_n R_n · v_drive · dt (the reaction is the force the drive
exerts, step n → n+1 moves the driven set by v·dt), plus the applied loads' work
F·(x − x_start), and compared with the change of E_kin + E_elastic + dissipated +
fracture from the engine's energy evaluation.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import time
from pathlib import Path

import numpy as np

from hybrid.scenes.build import build, drive_velocity
from mca.errors import NumericalError

CHECKPOINT = "checkpoint"
ENERGY_COLUMNS = [("t", "s"), ("kinetic", "J"), ("elastic", "J"), ("dissipated", "J"),
                  ("fracture", "J"), ("external_work", "J"), ("balance", "J")]
BALANCE_LIMIT = 0.5     # |balance| above this fraction of the energy scale: numerical failure
#: the energy scale's floor: the kinetic energy of the automata moving together at this
#: speed (m/s). A scene at rest (no drive, nothing touching) has energies of round-off
#: size, whose balance is round-off too; an instability passes the floor within steps.
BALANCE_FLOOR_SPEED = 1e-3


class Interrupted(Exception):
    """Ctrl-C: the run stopped at a chunk boundary and left a checkpoint."""

    def __init__(self, step: int, folder: Path):
        super().__init__(f"interrupted at step {step}; checkpoint written to {folder / CHECKPOINT}; "
                         f"continue with `hybrid run ... --out {folder} --resume`")
        self.step, self.folder = step, folder


class SceneRun:
    """One run of a validated scene into ``folder`` (see the module docstring)."""

    def __init__(self, scene, folder: Path, *, progress: bool = False, overrides=()):
        self.scene, self.folder, self.progress = scene, Path(folder), progress
        self.overrides = list(overrides)
        self.timing = {}
        t0 = time.perf_counter()
        self.built = build(scene)
        self.timing["build"] = time.perf_counter() - t0
        self.system = self.built.system
        self.model = self.built.model          # the coupled model of an auto body, or None
        self.dt = self.system.dt if self.model is None else self.model.step.dt
        self.n_steps = int(round(scene.info.duration / self.dt))
        self.phase = "preload" if scene.info.preload_steps else "run"
        self.run_step = 0                      # steps of the run phase done
        self.energy_rows: list = []
        self.probe_rows: dict = {r.name: [] for r in scene.records if r.type == "probe"}
        self.snapshots = None
        self.continuum_snapshots = None        # the auto body's continuum (XDMF per snapshot)
        self.next_snapshot = 0.0
        self.e_start = None
        # J: the energy scale's floor (BALANCE_FLOOR_SPEED)
        self._balance_floor = 0.5 * float(np.sum(self.system.mass)) * BALANCE_FLOOR_SPEED ** 2
        self.t_start = 0.0
        self.x_start = None
        self._work = {}                        # drive -> (rows booked, work J)
        self.warnings = list(self.built.warnings)
        self._stop = False

    # ------------------------------------------------------------------ phases
    def execute(self) -> dict:
        """Run to the end (or to an interrupt: :class:`Interrupted`); return the raw records."""
        old = signal.signal(signal.SIGINT, self._on_interrupt)
        try:
            if self.phase == "preload":
                t0 = time.perf_counter()
                self._preload()
                self.timing["preload"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            self._run()
            self.timing["run"] = self.timing.get("run", 0.0) + time.perf_counter() - t0
        finally:
            signal.signal(signal.SIGINT, old)
        return self.records()

    def _on_interrupt(self, signum, frame) -> None:
        self._stop = True

    def _preload(self) -> None:
        info = self.scene.info
        self._set_damping(info.preload_damping)
        self._advance(info.preload_steps)
        self._set_damping(0.0)
        self._stop_motion()
        self._start_run()

    def _advance(self, k: int) -> None:
        if self.model is None:
            self.system.advance(k)
        else:                    # the last step samples the energies (product form, t_n)
            self.model.advance(k, sample=True)

    def _set_damping(self, c: float) -> None:
        """Local damping ``c`` of the automata; the continuum of an auto body gets mass
        damping critical for its thickness mode (hybrid.scenes.build) while c > 0."""
        self.system.set_damping(c, compiled=True)
        if self.model is not None:
            self.model.solver.set_mass_damping(self.built.preload_mass_damping if c > 0 else 0.0)

    def _stop_motion(self) -> None:
        self.system.stop()
        if self.model is not None:
            st = self.model.solver.state()
            st["v"][:] = 0.0
            st["v_old"][:] = 0.0
            self.model.solver.set_state(st)

    def _start_run(self) -> None:
        """Drives at their velocities, monitors on, the energy scale at the start."""
        s = self.system
        for spec, idx in self.built.drives:
            comps = tuple("xyz".index(c) for c in spec.components)
            v = drive_velocity(spec, 0.0)
            s.prescribe_velocity(idx, v, components=comps, set_current=True)
            if spec.start_moving:
                body = np.flatnonzero(s.body_of == self.built.body_index[spec.body])
                s.set_half_step_velocities(body, np.tile(v, (len(body), 1)))
            s.monitor_reaction(f"drive:{spec.name}", idx)
        for r in self.scene.records:
            if r.type == "reaction" and not any(b.name == r.boundary for b, _ in self.built.drives):
                s.monitor_reaction(f"record:{r.name}", self.built.faces[r.boundary])
        self.phase = "run"
        self.t_start = self._time()
        self.x_start = s.positions.copy()      # the applied loads' work is F·(x − x_start)
        self._record_energy(current=True)

    def _time(self) -> float:
        return float(self.system.t)

    def _run(self) -> None:
        s, info = self.system, self.scene.info
        if self.phase != "run":
            return
        if not self.energy_rows:
            self._start_run()
        pulsed = [(b, idx) for b, idx in self.built.drives if b.pulse is not None]
        bar = self._bar()
        chunks_done = 0
        try:
            while True:
                remaining = info.duration - (self._time() - self.t_start)
                if remaining < 0.5 * self.dt:
                    break
                k = min(info.chunk_steps, max(1, int(np.ceil(remaining / self.dt - 0.5))))
                if pulsed:
                    self._advance_pulsed(k, pulsed)
                else:
                    self._advance(k)
                self.run_step += k
                self._after_chunk()
                chunks_done += 1
                if bar is not None:
                    bar.update(k)
                    bar.set_postfix_str(f"t = {(self._time() - self.t_start) * 1e9:.3f} ns")
                if self._stop:
                    self.save_checkpoint()
                    raise Interrupted(s.step_count, self.folder)
                if chunks_done % info.checkpoint_every == 0:
                    self.save_checkpoint()
        finally:
            if bar is not None:
                bar.close()

    def _advance_pulsed(self, k: int, pulsed) -> None:
        s = self.system
        for _ in range(k):
            t = self._time() - self.t_start
            for spec, idx in pulsed:
                comps = tuple("xyz".index(c) for c in spec.components)
                s.prescribe_velocity(idx, drive_velocity(spec, t), components=comps, set_current=False)
            self._advance(1)

    def _bar(self):
        """tqdm on a terminal (steps, steps/s, ETA, simulated time); a plain line about every
        10 % elsewhere (a log file); nothing when ``progress`` is False (--json)."""
        if not self.progress:
            return None
        import sys
        if sys.stderr.isatty():
            from tqdm import tqdm
            return tqdm(total=self.n_steps, initial=self.run_step, unit="step",
                        dynamic_ncols=True, desc=self.scene.info.name, file=sys.stderr)
        return _LogProgress(self.scene.info.name, self.n_steps, self.run_step)

    # ------------------------------------------------------------------ records
    def _after_chunk(self) -> None:
        self._record_energy()
        for r in self.scene.records:
            if r.type == "probe" and self.run_step % r.interval == 0:
                k = self.built.probes[r.name]
                s = self.system
                self.probe_rows[r.name].append(
                    [self._time(), *(s.positions[k] - s.reference_positions[k]),
                     *s.half_step_velocities[k]])
        self._snapshot_if_due()

    def drive_work(self) -> float:
        """W (J) of every velocity drive so far: Σ_n R_n · v_n · dt_n (see the module),
        booked incrementally from the rows the reaction monitors added since the last call."""
        for spec, _ in self.built.drives:
            done, work = self._work.get(spec.name, (0, 0.0))
            log = self.system.reaction_log(f"drive:{spec.name}", start=done)
            if len(log) == 0:
                continue
            t = log[:, 0] - self.t_start
            if spec.pulse is None:
                v = np.broadcast_to(drive_velocity(spec, 0.0), (len(t), 3))
            else:
                v = np.array([drive_velocity(spec, ti) for ti in t])
            mask = np.zeros(3)
            mask[[("xyz".index(c)) for c in spec.components]] = 1.0
            dts = np.diff(np.append(log[:, 0], self._time()))   # the step each row began
            work += float(np.sum((log[:, 1:] * v * mask).sum(axis=1) * dts))
            self._work[spec.name] = (done + len(log), work)
        return sum(w for _, w in self._work.values())

    def load_work(self) -> float:
        """W (J) of the applied forces (pressure boundaries) since the run began: constant
        forces, so exactly Σ_i f_i · (x_i − x_i(start))."""
        s = self.system
        if s.f_ext.shape[0] != s.n or self.x_start is None:
            return 0.0
        return float(np.sum(s.f_ext * (s.positions - self.x_start)))

    def energies(self, current: bool = False) -> dict:
        """kinetic, elastic, dissipated, fracture, total (J): the automata's, plus for an
        auto body the continuum's, each weighted by its side of the overlap (alpha, 1 - alpha)
        and sampled at the start t_n of the chunk's last step in the coupled model's product
        form (hybrid.coupling.sides); dashpots and damping of the continuum count as
        dissipated. Not booked: what the ties take out of the lattice-scale motion the
        continuum cannot follow (the velocity projection at the ties); measured balance of
        coupled scene runs, in units of the drives' work: −0.03 % on the small auto scene of
        the tests, −0.9 % on tribo-reduced-deep-auto (its all-automata twin +0.9 %). (The
        −4.4 % and −8.2 % once measured there and read as that loss were a fixed bottom
        holding the overlap's lowest automata against the ties, fixed since.)"""
        if self.model is None:
            return self.system.energies()
        from mca.errors import InputError
        st = self.model.step
        try:
            if current:
                raise InputError("")
            d, c = st.discrete.energies(), st.continuum.energies()
        except InputError:
            # the state as it is (the start of the run: a drive just set a body moving, the
            # preload just stopped everything): automata now, continuum at its last level
            f = self.model.solver
            e = dict(self.system.energies())
            v = f.state()["v"]
            e["kinetic"] += 0.5 * float(np.sum(f.m * v * v))
            if f.step:
                fe = f.energies()
                e["elastic"] += fe["stored_elastic"]
                e["dissipated"] += fe["dissipated"]
            e["total"] = e["kinetic"] + e["elastic"]
            return e
        e = dict(d)
        e["kinetic"] = d["kinetic"] + c["kinetic"]
        e["elastic"] = d["elastic"] + c["stored_elastic"]
        e["dissipated"] = d["dissipated"] + c["dissipated"]
        e["total"] = e["kinetic"] + e["elastic"]
        return e

    def _record_energy(self, current: bool = False) -> None:
        e = self.energies(current)
        total = e["total"] + e["dissipated"] + e["fracture"]
        w = self.drive_work() + self.load_work()
        if self.e_start is None:
            self.e_start = total
        balance = total - self.e_start - w
        self.energy_rows.append([self._time(), e["kinetic"], e["elastic"], e["dissipated"],
                                 e["fracture"], w, balance])
        scale = max(abs(w), max(abs(r[1]) + abs(r[2]) for r in self.energy_rows),
                    self._balance_floor)
        if not np.isfinite(balance) or abs(balance) > BALANCE_LIMIT * scale:
            raise NumericalError(
                f"scene {self.scene.info.name!r}: energy balance broken at step "
                f"{self.system.step_count} (t = {self._time():.4g} s): E − E0 − W = {balance:.3g} J "
                f"against an energy scale of {scale:.3g} J; likely cause: a time step too "
                f"large for the contacts (dt = {self.dt:.3g} s; lower scene.dt_factor) or a "
                "drive faster than the model's range")

    def _snapshot_if_due(self) -> None:
        interval = self.scene.info.snapshot_interval
        if interval <= 0:
            return
        t = self._time() - self.t_start
        if t + 0.5 * self.dt < self.next_snapshot:
            return
        from hybrid.results.snapshots import SnapshotSeries
        if self.snapshots is None:
            self.snapshots = SnapshotSeries(self.folder, "automata")
        s = self.system
        data = {"velocity": s.half_step_velocities.copy(), "body_id": s.body_of.astype(np.int32),
                "stress": s.stress(), "displacement": s.positions - s.reference_positions,
                "broken_bonds": _broken_per_automaton(s)}
        if s.physics().kernel.rotation == "explicit":
            data["spin"] = s.angular_velocities.copy()
        self.snapshots.write(s.positions, data, t)
        if self.model is not None:
            from hybrid.results.snapshots import ContinuumSnapshots
            if self.continuum_snapshots is None:
                self.continuum_snapshots = ContinuumSnapshots(self.folder, "continuum")
            self.continuum_snapshots.write(self.model.solver, t)
        self.next_snapshot += interval

    def records(self) -> dict:
        """Every record as arrays: reaction logs (t, R_x, R_y, R_z), energies, probes."""
        out = {"energy": np.array(self.energy_rows)}
        drives = {b.name for b, _ in self.built.drives}
        for r in self.scene.records:
            if r.type == "reaction":
                key = f"drive:{r.boundary}" if r.boundary in drives else f"record:{r.name}"
                log = self.system.reaction_log(key)
                log = log.copy()
                log[:, 0] -= self.t_start
                out[r.name] = log[::r.interval]
            elif r.type == "probe":
                arr = np.array(self.probe_rows[r.name]).reshape(-1, 7)
                if len(arr):
                    arr[:, 0] -= self.t_start
                out[r.name] = arr
            elif r.type == "broken_bonds":
                out[r.name] = self.system.broken_bonds_log()
        return out

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self) -> None:
        """Write the checkpoint folder atomically (a new folder, then renamed over the old)."""
        new = self.folder / (CHECKPOINT + ".new")
        if new.exists():
            shutil.rmtree(new)
        new.mkdir()
        self.system.save_checkpoint(new / "system.npz")
        coupled = None
        if self.model is not None:
            from fem.state_io import save_state
            save_state(self.model.solver, new / "continuum.npz")
            st = self.model.step
            coupled = {"t": st.t, "step_count": st.step_count, "dt": st.dt,
                       "max_residual": st.max_residual}
        state = {"phase": self.phase, "run_step": self.run_step, "t_start": self.t_start,
                 "e_start": self.e_start, "work": self._work, "next_snapshot": self.next_snapshot,
                 "timing": self.timing, "warnings": self.warnings, "scene_hash": self.scene.hash(),
                 "snapshot_times": None if self.snapshots is None else self.snapshots.times,
                 "continuum_snapshot_times": None if self.continuum_snapshots is None
                 else self.continuum_snapshots.times,
                 "coupled": coupled}
        np.savez(new / "records.npz", energy=np.array(self.energy_rows).reshape(-1, 7),
                 x_start=np.zeros((0, 3)) if self.x_start is None else self.x_start,
                 **{f"probe:{k}": np.array(v).reshape(-1, 7) for k, v in self.probe_rows.items()})
        (new / "run.json").write_text(json.dumps(state))
        final = self.folder / CHECKPOINT
        old = self.folder / (CHECKPOINT + ".old")
        if final.exists():
            os.replace(final, old)
        os.replace(new, final)
        if old.exists():
            shutil.rmtree(old)

    def load_checkpoint(self) -> None:
        from hybrid.scenes.reader import SceneError
        folder = self.folder / CHECKPOINT
        if not (folder / "run.json").is_file():
            raise SceneError(str(self.folder), "--resume", f"no checkpoint in {folder}")
        state = json.loads((folder / "run.json").read_text())
        if state["scene_hash"] != self.scene.hash():
            raise SceneError(str(self.folder), "--resume", "the checkpoint belongs to another scene "
                             "(scene hash differs: the file or the --set overrides changed)")
        self.system.load_checkpoint(folder / "system.npz")
        self.dt = self.system.dt
        if self.model is not None:
            from fem.state_io import load_state
            if not state.get("coupled"):
                raise SceneError(str(self.folder), "--resume", "the checkpoint holds no coupled "
                                 "state (written by a run without an auto body)")
            load_state(self.model.solver, folder / "continuum.npz")
            st, c = self.model.step, state["coupled"]
            st.t, st.step_count, st.dt, st.max_residual = (c["t"], int(c["step_count"]), c["dt"],
                                                           c["max_residual"])
            self.dt = st.dt
        with np.load(folder / "records.npz") as rec:
            self.energy_rows = rec["energy"].tolist()
            self.x_start = rec["x_start"] if len(rec["x_start"]) else None
            for k in self.probe_rows:
                self.probe_rows[k] = rec[f"probe:{k}"].tolist()
        self.phase, self.run_step = state["phase"], int(state["run_step"])
        self.t_start, self.e_start = state["t_start"], state["e_start"]
        self.next_snapshot = state["next_snapshot"]
        self._work = {k: (int(n), float(w)) for k, (n, w) in state["work"].items()}
        self.timing = {f"{k}_before_resume": v for k, v in state["timing"].items()}
        self.warnings = state["warnings"]
        if state["snapshot_times"] is not None:
            from hybrid.results.snapshots import SnapshotSeries
            self.snapshots = SnapshotSeries.from_state(
                self.folder, "automata", {"times": np.array(state["snapshot_times"])})
        if state.get("continuum_snapshot_times") is not None:
            from hybrid.results.snapshots import ContinuumSnapshots
            self.continuum_snapshots = ContinuumSnapshots.from_state(
                self.folder, "continuum", {"times": np.array(state["continuum_snapshot_times"])})


def _broken_per_automaton(system) -> np.ndarray:
    """(n,) number of broken bonds of each automaton."""
    counts = np.zeros(system.n, np.int32)
    pairs = system.broken_pairs
    if len(pairs):
        np.add.at(counts, pairs[:, 1], 1)
        np.add.at(counts, pairs[:, 2], 1)
    return counts


class _LogProgress:
    """tqdm's update/set_postfix_str/close for a log: one line per tenth of the run."""

    def __init__(self, name: str, total: int, done: int):
        self.name, self.total, self.done = name, max(total, 1), done
        self.t0, self.start, self.postfix = time.perf_counter(), done, ""
        self.next = (10 * done // self.total + 1) * self.total / 10

    def update(self, k: int) -> None:
        self.done += k
        if self.done >= self.next:
            import sys
            rate = (self.done - self.start) / max(time.perf_counter() - self.t0, 1e-9)
            eta = (self.total - self.done) / max(rate, 1e-9)
            print(f"{self.name}: {100 * self.done / self.total:3.0f} % ({self.done}/{self.total} steps, "
                  f"{rate:.0f} steps/s, ETA {eta:.0f} s, {self.postfix})", file=sys.stderr, flush=True)
            self.next = (10 * self.done // self.total + 1) * self.total / 10

    def set_postfix_str(self, text: str) -> None:
        self.postfix = text

    def close(self) -> None:
        pass
