"""Amplitude spectrum of a uniformly sampled record (detrend, window, zero-padding, band).

The spectrum is single-sided and scaled to *amplitude*: a sine A·sin(2πft + φ) whose
frequency f falls on a frequency of the spectrum shows as a value A, whatever the window
(the window's coherent gain Σw/n is divided out). Off that frequency the value is lower by
the window's scalloping loss (at most 15 % for Hann without padding, 1 % with the
default padding of 4); ``find_peaks`` interpolates it away.

Resolution and spacing are different things: two lines closer than about one *bin* 1/T
(T = n·dt, the record's duration; two bins with Hann) cannot be told apart, however finely
the spectrum is sampled; zero-padding to ``pad``·n samples only samples the same curve more
finely (``spacing_hz`` = 1/(n_fft·dt)), which makes the peak interpolation accurate.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from hybrid.analysis.record import check_record
from mca.errors import InputError

#: window name -> scipy.signal.get_window name (periodic, "DFT-even" windows). Hann is the
#: default; "flattop" gives amplitudes to 1e-3 anywhere between frequencies but places
#: peaks only to ±0.3 bin (its kernel peaks off centre), "rect" has the finest resolution
#: and the strongest leakage
WINDOWS = {"rect": "boxcar", "hann": "hann", "hamming": "hamming",
           "blackman": "blackman", "blackmanharris": "blackmanharris",
           "flattop": "flattop"}
DETRENDS = ("linear", "constant", None)
#: samples of the window whose kernel stands for every longer one, and kernel points per bin
KERNEL_SAMPLES = 512
KERNEL_PAD = 64
#: the longest padded transform (points): 2**25 take 0.8 GB with their buffers
MAX_FFT = 2**25


@dataclass(frozen=True)
class Spectrum:
    """A single-sided amplitude spectrum.

    Attributes:
        frequencies_hz: frequencies (Hz), shape (m,), increasing, spaced ``spacing_hz``,
            restricted to ``band`` if one was given.
        amplitude: amplitude at each frequency (unit of the record), shape (m,).
        bin_hz: the resolution 1/T of the record (Hz), T = n_samples·dt.
        spacing_hz: the spacing of ``frequencies_hz`` (Hz), 1/(n_fft·dt) ≤ bin_hz.
        window: the window's name (a key of ``WINDOWS``).
        detrend: "linear", "constant" or None.
        n_samples: samples in the record.
        duration_s: T = n_samples·dt (s).
        enbw_bins: the window's equivalent noise bandwidth n·Σw²/(Σw)² in bins (1 for
            rect, 1.5 for Hann): white noise of standard deviation σ gives an RMS amplitude
            2σ·sqrt(enbw_bins/n_samples) at every frequency.
        band: the (f_lo, f_hi) band in Hz, or None for 0 to the Nyquist frequency.
    """

    frequencies_hz: np.ndarray
    amplitude: np.ndarray
    bin_hz: float
    spacing_hz: float
    window: str
    detrend: str | None
    n_samples: int
    duration_s: float
    enbw_bins: float
    band: tuple[float, float] | None


def spectrum(t, y, *, detrend: str | None = "linear", window: str = "hann", pad: int = 4,
             band: tuple[float, float] | None = None) -> Spectrum:
    """The amplitude spectrum of a record.

    Args:
        t: sample times (s), shape (n,), strictly increasing, uniform, n ≥ 8.
        y: sample values, shape (n,), finite.
        detrend: remove a least-squares "linear" trend, the mean ("constant"), or nothing
            (None) before windowing.
        window: a key of ``WINDOWS`` ("hann", "rect", "hamming", "blackman",
            "blackmanharris", "flattop").
        pad: zero-padding factor: the windowed record is padded to the next power of two
            ≥ pad·n samples (integer ≥ 1, at most ``MAX_FFT`` points).
        band: (f_lo, f_hi) in Hz with 0 ≤ f_lo < f_hi ≤ the Nyquist frequency 1/(2·dt):
            keep only these frequencies; None keeps 0 … Nyquist.

    Returns:
        The ``Spectrum``.

    Raises:
        InputError: naming the argument (t, y, detrend, window, pad, band) and the reason.
    """
    y, dt = check_record(t, y)
    n = y.size
    if detrend not in DETRENDS:
        raise InputError(f"detrend: must be one of {DETRENDS}, got {detrend!r}")
    if window not in WINDOWS:
        raise InputError(f"window: must be one of {sorted(WINDOWS)}, got {window!r}")
    if isinstance(pad, bool) or not isinstance(pad, (int, np.integer)) or pad < 1:
        raise InputError(f"pad: must be an integer >= 1, got {pad!r}")
    band = _check_band(band, 0.5 / dt)
    if detrend is not None:
        from scipy.signal import detrend as remove_trend
        y = remove_trend(y, type=detrend)
    w = window_samples(window, n)
    n_fft = 1 << int(np.ceil(np.log2(pad * n)))
    if n_fft > MAX_FFT:
        raise InputError(f"pad: {pad} × {n} samples needs a transform of {n_fft} points, "
                         f"above the limit {MAX_FFT}: lower pad")
    amplitude = np.abs(rfft(y * w, n_fft)) * (2.0 / w.sum())
    amplitude[0] *= 0.5  # DC and Nyquist have no negative-frequency twin
    amplitude[-1] *= 0.5
    frequencies = np.arange(amplitude.size) / (n_fft * dt)
    if band is not None:
        keep = (frequencies >= band[0]) & (frequencies <= band[1])
        if np.count_nonzero(keep) < 3:
            raise InputError(f"band: {band} Hz holds fewer than 3 frequencies of the "
                             f"spectrum (spacing {1 / (n_fft * dt):.6g} Hz)")
        frequencies, amplitude = frequencies[keep], amplitude[keep]
    return Spectrum(frequencies_hz=frequencies, amplitude=amplitude, bin_hz=1.0 / (n * dt),
                    spacing_hz=1.0 / (n_fft * dt), window=window, detrend=detrend,
                    n_samples=n, duration_s=n * dt,
                    enbw_bins=float(n * np.sum(w * w) / w.sum() ** 2), band=band)


def interpolate_peak(spec: Spectrum, i: int) -> tuple[float, float]:
    """Frequency (Hz) and amplitude of a line whose local maximum is the spectrum's value i.

    The frequency is the vertex of the parabola through the logarithms of the values i−1, i,
    i+1 (Gaussian interpolation, within half a spacing of frequency i); the amplitude is the
    value i divided by the window's kernel |W(δ)|/W(0) at the distance δ between the two
    (the scalloping loss), 0 < i < m − 1.
    """
    tiny = np.finfo(float).tiny
    lo, mid, hi = np.log(np.maximum(spec.amplitude[i - 1:i + 2], tiny))
    curvature = lo - 2.0 * mid + hi
    shift = 0.5 * (lo - hi) / curvature if curvature < 0 else 0.0
    kernel = window_kernel(spec.window, min(spec.n_samples, KERNEL_SAMPLES))
    loss = np.interp(abs(shift) * spec.spacing_hz / spec.bin_hz * KERNEL_PAD,
                     np.arange(kernel.size), kernel)
    f = spec.frequencies_hz[i] + shift * spec.spacing_hz
    return float(f), float(spec.amplitude[i] / loss)


@lru_cache(maxsize=16)
def window_kernel(window: str, n: int) -> np.ndarray:
    """|W(δ)|/W(0) of the window of n samples, δ = 0 … n/2 bins at ``KERNEL_PAD`` per bin.

    Its shape in bins hardly depends on n beyond a few hundred samples (``KERNEL_SAMPLES``)
    up to about n/4 bins; beyond, the kernel of n samples feels its own periodicity (n bins).
    """
    w = window_samples(window, n)
    return np.abs(np.fft.rfft(w, n * KERNEL_PAD)) / w.sum()


def window_samples(window: str, n: int) -> np.ndarray:
    """The periodic window ``window`` (a key of ``WINDOWS``) of n samples, shape (n,)."""
    from scipy.signal import get_window
    return get_window(WINDOWS[window], n, fftbins=True)


def rfft(x: np.ndarray, n_fft: int) -> np.ndarray:
    """The real-input DFT of x zero-padded to n_fft samples, shape (n_fft//2 + 1,) (FFTW)."""
    plan = _rfft_plan(n_fft) if n_fft <= _CACHED_FFT else _rfft_plan.__wrapped__(n_fft)
    plan.input_array[: x.size] = x
    plan.input_array[x.size:] = 0.0
    return plan().copy()  # the plan owns and reuses its output array


_CACHED_FFT = 2**22  # plans up to this size are kept: each holds its buffers (64 MB)


@lru_cache(maxsize=3)
def _rfft_plan(n_fft: int):
    import pyfftw
    import pyfftw.builders
    buffer = pyfftw.empty_aligned(n_fft, dtype="float64")
    return pyfftw.builders.rfft(buffer, planner_effort="FFTW_ESTIMATE", threads=1)


def _check_band(band, nyquist_hz: float) -> tuple[float, float] | None:
    if band is None:
        return None
    try:
        f_lo, f_hi = (float(f) for f in band)
    except (TypeError, ValueError):
        raise InputError(f"band: must be a pair (f_lo, f_hi) in Hz, got {band!r}") from None
    if not (0.0 <= f_lo < f_hi <= nyquist_hz):
        raise InputError(f"band: ({f_lo:.6g}, {f_hi:.6g}) Hz must satisfy 0 <= f_lo < f_hi "
                         f"<= the Nyquist frequency {nyquist_hz:.6g} Hz")
    return f_lo, f_hi
