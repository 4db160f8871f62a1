"""PNG plots of a spectrum (with its peaks and the expected lines) and of time series.

matplotlib's object API on an Agg canvas: no pyplot state, no display needed. A plot never
replaces an existing file, and a plot that fails leaves no file behind.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from hybrid.analysis.fourier import Spectrum
from mca.errors import InputError

_FREQUENCY_UNITS = ((1e12, "THz"), (1e9, "GHz"), (1e6, "MHz"), (1e3, "kHz"), (1.0, "Hz"))
_TIME_UNITS = ((1.0, "s"), (1e-3, "ms"), (1e-6, "µs"), (1e-9, "ns"), (1e-12, "ps"))


def plot_spectrum(path, spec: Spectrum, peaks: list[dict], expected: dict,
                  harmonics: int = 3, band: tuple[float, float] | None = None, *,
                  noise_floor: float | None = None) -> list[tuple[str, float]]:
    """Write a PNG of the amplitude spectrum (log scale) with its peaks and expected lines.

    Args:
        path: the PNG file to create (must not exist; its folder must).
        spec: the spectrum.
        peaks: peaks of ``find_peaks`` (marked with triangles).
        expected: line name -> fundamental (Hz); harmonics 1 … ``harmonics`` of each are
            drawn as labelled vertical dashed lines ("V/P", "2·V/P", …).
        harmonics: harmonics drawn per expected line (integer ≥ 1).
        band: (f_lo, f_hi) in Hz, the frequency range shown; None: the spectrum's.
        noise_floor: drawn as a horizontal dotted line if given (record unit).

    Returns:
        The (label, frequency_hz) of every expected line drawn (those inside the range).

    Raises:
        InputError: naming path (exists, not .png, no folder), harmonics or band.
    """
    if isinstance(harmonics, bool) or not isinstance(harmonics, int) or harmonics < 1:
        raise InputError(f"harmonics: must be an integer >= 1, got {harmonics!r}")
    f_lo, f_hi = _plot_band(band, spec)
    scale, unit = _unit(max(abs(f_lo), abs(f_hi)), _FREQUENCY_UNITS)
    fig, ax = _figure()
    amplitude = np.maximum(spec.amplitude, spec.amplitude.max() * 1e-12 or 1e-300)
    ax.semilogy(spec.frequencies_hz / scale, amplitude, lw=0.8, color="C0", label="amplitude")
    if peaks:
        ax.plot([p["frequency_hz"] / scale for p in peaks], [p["amplitude"] for p in peaks],
                "v", color="k", ms=5, label=f"peaks ({len(peaks)})")
    if noise_floor is not None and noise_floor > 0:
        ax.axhline(noise_floor, color="0.5", ls=":", lw=1, label="noise floor")
    drawn = []
    for colour, (name, f) in enumerate(expected.items(), start=1):
        for h in range(1, harmonics + 1):
            if f_lo <= h * f <= f_hi:
                label = name if h == 1 else f"{h}·{name}"
                ax.axvline(h * f / scale, color=f"C{colour}", ls="--", lw=0.9)
                ax.text(h * f / scale, 0.98, label, transform=ax.get_xaxis_transform(),
                        rotation=90, ha="right", va="top", fontsize=8, color=f"C{colour}")
                drawn.append((label, h * float(f)))
    ax.set_xlim(f_lo / scale, f_hi / scale)
    ax.set_xlabel(f"frequency ({unit})")
    ax.set_ylabel("amplitude")
    ax.set_title(f"{spec.window} window, bin {spec.bin_hz / scale:.4g} {unit}", fontsize=9)
    ax.legend(loc="upper right", fontsize=8)
    _save(fig, path)
    return drawn


def plot_series(path, t, columns: dict, ylabel: str) -> None:
    """Write a PNG of time series sharing one time axis.

    Args:
        path: the PNG file to create (must not exist; its folder must).
        t: times (s), shape (n,).
        columns: label -> values, each of shape (n,).
        ylabel: the y axis label, with its unit (e.g. "friction force (N)").

    Raises:
        InputError: naming path, t or columns[label].
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise InputError(f"t: must be one-dimensional with at least 2 times, got {t.shape}")
    if not columns:
        raise InputError("columns: no series to plot")
    scale, unit = _unit(float(np.max(np.abs(t))), _TIME_UNITS)
    fig, ax = _figure()
    for label, values in columns.items():
        values = np.asarray(values, dtype=float)
        if values.shape != t.shape:
            raise InputError(f"columns[{label!r}]: shape {values.shape}, t has {t.shape}")
        ax.plot(t / scale, values, lw=0.8, label=str(label))
    ax.set_xlabel(f"time ({unit})")
    ax.set_ylabel(ylabel)
    ax.legend(loc="best", fontsize=8)
    _save(fig, path)


def _figure():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(8, 4.5), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _save(fig, path) -> None:
    """Create ``path`` exclusively and write the figure; remove the file if that fails."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise InputError(f"path: {path} must end in .png")
    if not path.parent.is_dir():
        raise InputError(f"path: the folder of {path} does not exist")
    try:
        handle = open(path, "xb")
    except FileExistsError:
        raise InputError(f"path: {path} exists; a plot never replaces a file") from None
    try:
        with handle, np.errstate(all="ignore"):  # matplotlib's own float handling
            fig.savefig(handle, format="png")
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(path)
        raise


def _plot_band(band, spec: Spectrum) -> tuple[float, float]:
    if band is None:
        return float(spec.frequencies_hz[0]), float(spec.frequencies_hz[-1])
    try:
        f_lo, f_hi = (float(f) for f in band)
    except (TypeError, ValueError):
        raise InputError(f"band: must be a pair (f_lo, f_hi) in Hz, got {band!r}") from None
    if not f_lo < f_hi:
        raise InputError(f"band: f_lo = {f_lo:.6g} Hz must be below f_hi = {f_hi:.6g} Hz")
    return f_lo, f_hi


def _unit(value: float, units) -> tuple[float, str]:
    for scale, name in units:
        if value >= scale:
            return scale, name
    return units[-1]
