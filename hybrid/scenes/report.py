"""What a finished run writes into its results folder (design/scenes.md): time series and
spectra as CSV (units in the header), PNG plots, ``summary.json`` last (the marker of a
complete result).

Spectra: each ``[[analysis]]`` of a reaction or probe record is taken over the record
without its leading ``skip`` fraction (the run-in), detrended, windowed and zero-padded
(hybrid.analysis.spectrum); peaks above the stated noise floor are matched to the declared
expected lines and their harmonics within one frequency bin (1/T of the analysed record),
and where the analysis names a period line, its period is estimated below the bin
(hybrid.analysis: a least-squares fit of the fundamental and its harmonics).
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from hybrid.results.folder import atomic_write
from hybrid.results.series import write_series

_AXES = {"x": 1, "y": 2, "z": 3}


#: the period fit's polynomial trend degree for each ``detrend`` of an analysis
TREND_ORDER = {"linear": 1, "constant": 0, "none": 0}


def analyse(spec, record: np.ndarray) -> tuple[dict, object, list]:
    """The summary entry of one analysis, its spectrum, and the peaks."""
    from hybrid.analysis import spectrum as sp
    col = _AXES[spec.component] if record.shape[1] == 4 else 3 + _AXES[spec.component]
    start = int(spec.skip * len(record))
    t, y = record[start:, 0], record[start:, col]
    steps = np.diff(t)
    resampled = bool(len(steps) and np.ptp(steps) > 1e-6 * steps.mean())
    if resampled:     # the kinematic step limit varied dt: linear interpolation onto the mean step
        grid = np.linspace(t[0], t[-1], len(t))
        t, y = grid, np.interp(grid, t, y)
    spectrum = sp.spectrum(t, y, detrend=None if spec.detrend == "none" else spec.detrend,
                           window=spec.window, pad=spec.pad, band=spec.band)
    peaks, floor = sp.find_peaks(spectrum)
    expected = {ln.name: ln.frequency_hz for ln in spec.expected}
    matched = sp.match_lines(peaks, expected, harmonics=spec.harmonics, tolerance_bins=1.0,
                             bin_hz=spectrum.bin_hz)
    entry = {"record": spec.record, "component": spec.component, "samples": int(len(t)),
             "duration_s": float(t[-1] - t[0]), "bin_hz": spectrum.bin_hz,
             "resampled_to_uniform_step": resampled,
             "window": spec.window, "detrend": spec.detrend, "pad": spec.pad,
             "band_hz": list(spec.band) if spec.band else None, "noise_floor": floor,
             "peaks": peaks, "expected_lines": matched}
    for ln in spec.expected:
        entry.setdefault("line_amplitudes", {})[ln.name] = _amplitude_at(spectrum, ln.frequency_hz)
    if spec.period_line is not None:
        from mca.errors import InputError
        f_line = expected[spec.period_line]
        entry["period_line"] = spec.period_line
        fundamental = next((m for m in matched if m["name"] == spec.period_line
                            and m["harmonic"] == 1), None)
        if fundamental is None or fundamental["frequency_hz"] is None:
            # a fit finds "a period" in any record: without the line there is none to report
            entry["warning"] = (f"period of {spec.period_line!r} not estimated: the line is not a "
                                f"peak of the spectrum (no pores under the track, or too weak)")
            return entry, spectrum, peaks
        from mca.errors import NumericalError
        # the fit's polynomial trend is the analysis's own detrend (linear: degree 1). A
        # quadratic over three periods trades off with the fundamental: on the default
        # scene's record it locked onto 45.5 nm (P = 30 nm; degree 0 and 1: 30.2, 29.9 nm)
        trend_order = TREND_ORDER[spec.detrend]
        entry["period_trend_order"] = trend_order
        try:
            period, sigma = sp.estimate_period(t, y, spec.period_speed, spec.period_speed / f_line,
                                               harmonics=spec.harmonics, trend_order=trend_order)
        except (InputError, NumericalError) as err:   # a record too short, a fit that left
            entry["warning"] = f"period of {spec.period_line!r} not estimated: {err}"   # the line
        else:
            entry["pore_period_estimate_m"] = period
            entry["pore_period_uncertainty_m"] = sigma
    return entry, spectrum, peaks


def _amplitude_at(spectrum, f: float) -> float:
    """The largest amplitude within half a bin of ``f`` (the line's height, N)."""
    fr, a = spectrum.frequencies_hz, spectrum.amplitude
    near = np.abs(fr - f) <= 0.5 * spectrum.bin_hz
    return float(a[near].max()) if np.any(near) else float("nan")


def write_results(run, records: dict, wall_total: float) -> dict:
    """Write every output of a finished run into ``run.folder``; return the summary."""
    t0 = time.perf_counter()
    folder, scene, system = run.folder, run.scene, run.system
    files = []
    for r in scene.records:
        arr = records[r.name]
        if r.type == "reaction":
            cols = [("t", "s", arr[:, 0])] + [(f"{r.name}_{c}", "N", arr[:, i + 1]) for i, c in enumerate("xyz")]
        elif r.type == "probe":
            cols = [("t", "s", arr[:, 0])] + [(f"{r.name}_u{c}", "m", arr[:, i + 1]) for i, c in enumerate("xyz")] \
                + [(f"{r.name}_v{c}", "m/s", arr[:, i + 4]) for i, c in enumerate("xyz")]
        else:
            continue
        files.append(write_series(folder / f"{r.name}.csv", cols).name)
    energy = records["energy"]
    names = ["t", "kinetic", "elastic", "dissipated", "fracture", "external_work", "balance"]
    units = ["s", "J", "J", "J", "J", "J", "J"]
    files.append(write_series(folder / "energy.csv", [(n, u, energy[:, i]) for i, (n, u) in enumerate(zip(names, units))]).name)
    analyses = {}
    for spec in scene.analyses:
        entry, spectrum, peaks = analyse(spec, records[spec.record])
        analyses[spec.name] = entry
        files.append(write_series(folder / f"{spec.name}.csv",
                                  [("frequency", "Hz", spectrum.frequencies_hz),
                                   ("amplitude", "N", spectrum.amplitude)]).name)
        files.append(_plot_spectrum(folder / f"{spec.name}.png", spec, spectrum, peaks))
    files += _plots(run, records)
    summary = _summary(run, records, analyses, wall_total)
    summary["timing_s"]["write"] = time.perf_counter() - t0
    summary["files"] = sorted(files + ["summary.json"])
    if run.snapshots is not None:
        summary["files"].append(run.snapshots.pvd_path.name)
    if run.continuum_snapshots is not None:
        summary["files"].extend(run.continuum_snapshots.files())
    text = json.dumps(summary, indent=1, default=_json_default)
    atomic_write(folder / "summary.json", lambda tmp: tmp.write_text(text), overwrite=True)
    return summary


def _json_default(obj):
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(type(obj).__name__)


def _plot_spectrum(path, spec, spectrum, peaks) -> str:
    from hybrid.analysis import spectrum as sp
    sp.plot_spectrum(path, spectrum, peaks, {ln.name: ln.frequency_hz for ln in spec.expected},
                     harmonics=spec.harmonics, band=spec.band)
    return Path(path).name


def _plots(run, records) -> list:
    from hybrid.results.plots import plot_sample, plot_series
    out = []
    for r in run.scene.records:
        if r.type == "reaction":
            arr = records[r.name]
            path = run.folder / f"{r.name}.png"
            plot_series(path, arr[:, 0], {f"{c} (N)": arr[:, i + 1] for i, c in enumerate("xyz")},
                        ylabel=f"{r.name}: reaction on {r.boundary} (N)")
            out.append(path.name)
    s, scene = run.system, run.scene
    pores = [p.region() for b in scene.bodies for p in b.pores] or None
    track = None
    for spec, idx in run.built.drives:
        body = s.body_of == run.built.body_index[spec.body]
        low = s.reference_positions[body][np.argmin(s.reference_positions[body, 2])]
        v = np.asarray(spec.velocity, float)
        track = (tuple(low), tuple(low + v * scene.info.duration))
        break
    names = run.built.names
    plot_sample(run.folder / "sample.png", s.reference_positions, s.body_of, names, pores, track)
    out.append("sample.png")
    return out


def _summary(run, records, analyses, wall_total) -> dict:
    s, scene = run.system, run.scene
    energy = records["energy"]
    scale = max(float(np.max(np.abs(energy[:, 1]) + np.abs(energy[:, 2]))), abs(float(energy[-1, 5])), 1e-300)
    stable = s.stable_dt() if run.model is None else run.model.stable_dt()
    record_stats = {}
    for r in scene.records:
        arr = records[r.name]
        if r.type == "reaction" and len(arr):
            record_stats[r.name] = {f"{c}": {"mean_N": float(arr[:, i + 1].mean()),
                                            "std_N": float(arr[:, i + 1].std()),
                                            "min_N": float(arr[:, i + 1].min()),
                                            "max_N": float(arr[:, i + 1].max())}
                                    for i, c in enumerate("xyz")}
            record_stats[r.name]["samples"] = int(len(arr))
        elif r.type == "probe" and len(arr):
            record_stats[r.name] = {"samples": int(len(arr)),
                                    "max_displacement_m": float(np.abs(arr[:, 1:4]).max()),
                                    "max_speed_m_s": float(np.linalg.norm(arr[:, 4:7], axis=1).max())}
        elif r.type == "broken_bonds":
            record_stats[r.name] = {"total": int(s.broken_bonds)}
    summary = {
        "scene": scene.info.name, "description": scene.info.description, "source": scene.source,
        "scene_hash": scene.hash(), "overrides": run.overrides,
        "physics": _physics(run), "threads": run.built.threads,
        "sizes": {"automata": int(s.n), "pairs": int(s.n_pairs),
                  "bodies": {name: int(np.count_nonzero(s.body_of == i))
                             for i, name in enumerate(run.built.names)},
                  **_coupled_sizes(run.model)},
        "time_step": {"dt_s": float(run.dt), "stable_dt_s": float(stable),
                      "dt_factor": float(run.dt / stable), "substeps": 1,
                      "preload_steps": scene.info.preload_steps, "run_steps": int(run.run_step),
                      "summary": s.time_step_summary()},
        "simulated_time_s": float(energy[-1, 0] - energy[0, 0]),
        "timing_s": dict(run.timing, total=wall_total, **_step_split(run.model)),
        "energy": {"start_J": float(energy[0, 1] + energy[0, 2]),
                   "end_kinetic_J": float(energy[-1, 1]), "end_elastic_J": float(energy[-1, 2]),
                   "dissipated_J": float(energy[-1, 3] - energy[0, 3]),
                   "fracture_J": float(energy[-1, 4] - energy[0, 4]),
                   "external_work_J": float(energy[-1, 5]),   # drives (reactions) + applied loads
                   "balance_J": float(energy[-1, 6]),
                   "largest_balance_error_relative": float(np.max(np.abs(energy[:, 6])) / scale),
                   "scale_J": scale},
        "records": record_stats,
        "spectra": analyses,
        "warnings": list(run.warnings),
    }
    for entry in analyses.values():
        if "warning" in entry:
            summary["warnings"].append(entry["warning"])
        if "pore_period_estimate_m" in entry:
            summary["pore_period_estimate_m"] = entry["pore_period_estimate_m"]
            summary["pore_period_uncertainty_m"] = entry["pore_period_uncertainty_m"]
    return summary


def _step_split(model) -> dict:
    """A coupled run's step time by side (s, this process's steps, preload included): the
    automata, the continuum and the coupling (ties, corrections); nothing for automata alone."""
    if model is None:
        return {}
    return {"coupled_step_split": {k: float(v) for k, v in model.step.wall.items()}}


def _coupled_sizes(model) -> dict:
    """FEM cells, dofs, overlap (tied) automata and nodes of an auto body's coupled model."""
    if model is None:
        return {"fem_cells": 0, "fem_dofs": 0, "overlap_automata": 0, "overlap_nodes": 0}
    return {"fem_cells": int(model.solver.n_cells), "fem_dofs": int(3 * model.solver.n_owned_nodes),
            "overlap_automata": int(len(model.weights.tied)),
            "overlap_nodes": int(len(model.overlap_nodes))}


def _physics(run) -> dict:
    """The automata's physics record, and for an auto body how it is coupled and why."""
    out = run.system.physics().as_dict()
    model = run.model
    if model is not None:
        lay = model.layout
        auto = next(b for b in run.scene.bodies if b.model == "auto")
        out["coupling"] = {
            "on": True, "body": auto.name,
            "why": (f"body {auto.name!r} is model 'auto': automata in its top {auto.zone_rows} "
                    f"rows (the sliding surface and its pores), P1 elements beneath, tied through "
                    f"{lay.overlap_rows} overlap rows"),
            "scheme": "bridging domain: alpha-weighted masses and forces, exact velocity ties "
                      "(Lagrange multipliers) every step, one step for both sides",
            "element_size_overlap_m": float(lay.element_size), "element_size_far_m": float(lay.h),
            "max_tie_residual_relative": float(model.step.max_residual),
            "continuum_kinematics": model.solver.kinematics,
            "continuum_kinematics_why": model.solver.kinematics_reason}
        from hybrid.scenes.schema import stack
        below = stack(run.scene.bodies)[1:]
        if below:
            out["coupling"]["why"] += (", and the 'fem' bodies " + ", ".join(
                f"{b.name!r} ({b.material})" for b in below) + " beneath, in one mesh cut at "
                "each material interface")
            out["coupling"]["continuum_bodies"] = [auto.name, *(b.name for b in below)]
    return out
