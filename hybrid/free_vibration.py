"""The dynamic route to a bar's eigenfrequencies: free vibration after an impulse, FFT peaks.

The automata bar (hybrid/mca_modal.py) starts from its reference state with a smooth
velocity field — the impulse — that excites the three families at once: a transverse
velocity v_y ∝ (x/L)² (bending in y), an axial one v_x ∝ x/L and a turning one
ω(x) e_x × (r − r_axis) with ω ∝ x/L (torsion); the clamped layer is held (velocity and
spin prescribed zero), nothing damps. Three records are taken at the free end: the mean
transverse displacement u_y (bending), the mean axial u_x (axial) and the mean twist
(torsion: Σ (r × u)_x / Σ |r|² about the axis). By the section's symmetries each record
sees only its family (the others cancel in the mean); its largest spectral peak
(hybrid.analysis.fourier: FFTW, Hann window) is the family's first mode, reported as the
bin of the maximum, f_k = k/T, and refined by the parabola through the log-amplitudes of
its neighbours (fourier.interpolate_peak).
"""
from __future__ import annotations

import math
import time

import numpy as np

#: impulse amplitude (m/s): 10⁻⁶ of a steel bar's wave speed, deep in the linear range
KICK = 5e-3


def peak_frequency(signal: np.ndarray, dt: float) -> dict:
    """Largest spectral peak of a real record sampled every ``dt`` (s).

    hybrid.analysis.fourier.spectrum (FFTW) with the mean removed, a Hann window and no
    zero-padding, so that its frequencies are the FFT bins k/T; bin 0 is never the peak.
    Returns ``{"bin_hz": f_k, "interpolated_hz": f (fourier.interpolate_peak),
    "resolution_hz": 1/T}``.
    """
    from hybrid.analysis.fourier import interpolate_peak, spectrum

    x = np.asarray(signal, float)
    spec = spectrum(dt * np.arange(len(x)), x, detrend="constant", window="hann", pad=1)
    k = int(np.argmax(spec.amplitude[1:])) + 1
    f = interpolate_peak(spec, k)[0] if k < len(spec.amplitude) - 1 else spec.frequencies_hz[k]
    return {"bin_hz": float(spec.frequencies_hz[k]), "interpolated_hz": float(f),
            "resolution_hz": spec.bin_hz}


def impulse(positions: np.ndarray, axis: int = 0):
    """(v (n, 3) m/s, ω_axis (n,) rad/s) of the impulse on automata at ``positions``."""
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    centre = 0.5 * (lo + hi)
    s = (positions[:, axis] - lo[axis]) / (hi[axis] - lo[axis])
    r = positions - centre
    r[:, axis] = 0.0
    radius = 0.5 * max(np.delete(hi - lo, axis).max(), 1e-300)
    spin = KICK / radius * s
    v = np.cross(spin[:, None] * np.eye(3)[axis], r)
    others = [c for c in range(3) if c != axis]
    v[:, others[0]] += KICK * s ** 2
    v[:, axis] += KICK * s
    return v, spin


def ring_down(system, fixed, duration: float, samples: int = 4096, dt_factor: float = 0.9) -> dict:
    """Free vibration of the bar after the impulse; returns the three tip records.

    Args:
        system: the bar's System at its reference state (mca_modal.build).
        fixed: automata held (the clamped layer).
        duration: simulated time (s); the FFT resolution is 1/duration.
        samples: records per signal (the step count is rounded up to a multiple).
        dt_factor: step over the stable limit.

    Returns:
        ``{"dt": step (s), "sample_dt": s, "steps": n, "bending": (samples,), "axial": ...,
        "torsion": ..., "wall_s": s}`` (displacements in m, twist in rad).
    """
    X = system.reference_positions.copy()
    axis = int(np.argmax(X.max(axis=0) - X.min(axis=0)))
    others = [c for c in range(3) if c != axis]
    dt_stable = system.stable_dt()
    stride = max(1, math.ceil(duration / samples / (dt_factor * dt_stable)))
    dt = duration / (samples * stride)
    system.set_dt(dt)
    explicit = system.physics().kernel.rotation == "explicit"
    v, spin = impulse(X, axis)
    if len(fixed):
        system.prescribe_velocity(fixed, 0.0)
        if explicit:
            system.prescribe_spin(fixed, 0.0)
        v[fixed] = 0.0
        spin[fixed] = 0.0
    system.half_step_velocities[:] = v
    if explicit:
        system.angular_velocities[:] = 0.0
        system.angular_velocities[:, axis] = spin
    tip = np.flatnonzero(X[:, axis] >= X[:, axis].max() - 1e-9 * (X[:, axis].max() - X[:, axis].min()))
    centre = 0.5 * (X.min(axis=0) + X.max(axis=0))
    r = X[tip] - centre
    r[:, axis] = 0.0
    r2 = float((r * r).sum())
    rec = {"bending": np.empty(samples), "axial": np.empty(samples), "torsion": np.empty(samples)}
    t0 = time.perf_counter()
    for k in range(samples):
        system.advance(stride, check=(k % 256 == 255))
        u = system.positions[tip] - X[tip]
        rec["bending"][k] = u[:, others[0]].mean()
        rec["axial"][k] = u[:, axis].mean()
        rec["torsion"][k] = float(np.cross(r, u)[:, axis].sum()) / r2
    system.check_finite()
    return {"dt": dt, "sample_dt": dt * stride, "steps": samples * stride,
            "wall_s": time.perf_counter() - t0, **rec}


def dynamic_frequencies(system, fixed, duration: float, samples: int = 4096) -> dict:
    """``{family: peak_frequency(...)}`` for bending, axial, torsion, plus the run's record."""
    run = ring_down(system, fixed, duration, samples)
    out = {fam: peak_frequency(run[fam], run["sample_dt"]) for fam in ("bending", "axial", "torsion")}
    out["run"] = {k: run[k] for k in ("dt", "sample_dt", "steps", "wall_s")}
    return out
