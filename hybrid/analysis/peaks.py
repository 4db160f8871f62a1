"""Peaks of an amplitude spectrum above a stated noise floor, and their match to expected lines.

Noise floor. White Gaussian noise gives, at every frequency of the spectrum, an amplitude
that is Rayleigh-distributed: its median is sqrt(ln 2) times its RMS value. The floor is
the RMS noise amplitude estimated as ``median(amplitude)/sqrt(ln 2)`` over the spectrum's
frequencies (its band): robust while lines and their leakage occupy a minority of them.
For noise of standard deviation σ it is 2σ·sqrt(enbw_bins/n) (``Spectrum.enbw_bins``).
A peak must exceed ``floor_factor`` × floor: for white noise a given frequency exceeds
k × floor with probability exp(−k²); the continuous maximum between frequencies does so
more often (measured with a Hann window: 2 noise peaks in 100 spectra of 10⁴ bins at
k = 4, none at the default k = 5).

Resolution and leakage. Two lines closer than the window's resolution (the full width at
half height of its kernel: 2.0 bins 1/T for Hann, 1.2 for rect) are not told apart: a
candidate that close to a stronger peak (or to 0 Hz) is merged into it. A strong line
leaks through the window's side lobes (Hann: −31 dB at 2.4 bins, rect: −13 dB), which
show as local maxima. The leakage L at a candidate is bounded by the sum, over the
stronger peaks already kept (and the record's residual mean at 0 Hz), of their amplitude
times the window's side-lobe envelope at the distance from them and from their
negative-frequency images, less half the resolution (a peak may hold lines anywhere within
it). A candidate is kept only if it exceeds floor_factor × floor + ``LEAKAGE_MARGIN`` × L.
Limits: an unresolved pair of lines can show as one peak up to a bin away from both, with
a side lobe kept as a second peak; with a floor below ~1e-4 of the lines (near noise-free
records), the low-frequency lobes of the line that detrending removed show up near 0 Hz.

Interpolation (``fourier.interpolate_peak``). The frequency of a peak is the vertex of
the parabola through the logarithms of the three spectrum values around the local maximum
(Gaussian interpolation), its amplitude the maximum's value corrected by the window's
kernel at the distance between the two.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from hybrid.analysis.fourier import (KERNEL_PAD, KERNEL_SAMPLES, Spectrum, interpolate_peak,
                                      window_kernel)
from mca.errors import InputError

#: a kept peak exceeds the noise threshold plus this many times the side-lobe leakage bound
LEAKAGE_MARGIN = 4.0


def noise_floor(spec: Spectrum) -> float:
    """The RMS noise amplitude of a spectrum, median(amplitude)/sqrt(ln 2) (record unit)."""
    return float(np.median(spec.amplitude) / math.sqrt(math.log(2.0)))


def find_peaks(spec: Spectrum, *, floor_factor: float = 5.0,
               max_peaks: int = 20) -> tuple[list[dict], float]:
    """The peaks of a spectrum above ``floor_factor`` times its noise floor.

    Args:
        spec: the spectrum (``spectrum``).
        floor_factor: a peak must exceed this multiple of the noise floor (> 0).
        max_peaks: keep at most this many peaks, the strongest (integer ≥ 1).

    Returns:
        ``(peaks, floor)``: the peaks in order of increasing frequency, each
        ``{"frequency_hz", "amplitude", "snr"}`` (interpolated frequency in Hz, amplitude
        in the record's unit, amplitude/floor), and the noise floor (record unit).

    Raises:
        InputError: naming floor_factor or max_peaks.
    """
    from scipy.signal import find_peaks as local_maxima
    if not (isinstance(floor_factor, (int, float)) and math.isfinite(floor_factor)
            and floor_factor > 0):
        raise InputError(f"floor_factor: must be a finite number > 0, got {floor_factor!r}")
    if isinstance(max_peaks, bool) or not isinstance(max_peaks, int) or max_peaks < 1:
        raise InputError(f"max_peaks: must be an integer >= 1, got {max_peaks!r}")
    floor = noise_floor(spec)
    a = spec.amplitude
    per_bin = max(1, int(round(spec.bin_hz / spec.spacing_hz)))
    index, _ = local_maxima(a, height=floor_factor * floor, distance=per_bin)
    candidates = sorted((interpolate_peak(spec, int(i)) for i in index), key=lambda p: -p[1])
    envelope = _side_lobe_envelope(spec.window, min(spec.n_samples, KERNEL_SAMPLES))
    # the record's mean left after detrending is a line at 0 Hz (its own image)
    dc = [(0.0, float(a[0]))] if spec.frequencies_hz[0] == 0 else []
    resolution = _resolution_bins(spec.window, min(spec.n_samples, KERNEL_SAMPLES)) * spec.bin_hz
    kept: list[tuple[float, float]] = []
    for f, amp in candidates:
        if any(abs(f - g) < resolution for g, _ in dc + kept):
            continue
        # a line at g leaks to f from +g and from its negative-frequency image −g; a peak
        # may hold lines anywhere within half the resolution of its maximum
        leak = sum(b * (_envelope_at(envelope, (abs(f - g) - 0.5 * resolution) / spec.bin_hz)
                        + _envelope_at(envelope, (f + g - 0.5 * resolution) / spec.bin_hz))
                   for g, b in dc + kept)
        if amp > floor_factor * floor + LEAKAGE_MARGIN * leak:
            kept.append((f, amp))
        if len(kept) == max_peaks:
            break
    peaks = [{"frequency_hz": f, "amplitude": amp,
              "snr": amp / floor if floor > 0 else math.inf} for f, amp in sorted(kept)]
    return peaks, floor


def match_lines(peaks: list[dict], expected: dict, *, harmonics: int = 3,
                tolerance_bins: float = 1.0, bin_hz: float) -> list[dict]:
    """Match expected lines and their harmonics to the nearest peak.

    Args:
        peaks: peaks as returned by ``find_peaks``.
        expected: line name -> fundamental frequency (Hz, > 0), e.g. {"V/d": V/d}.
        harmonics: the harmonics 1 … harmonics of every line are sought (integer ≥ 1).
        tolerance_bins: a peak matches if it lies within this many bins of h·f (> 0).
        bin_hz: the spectrum's resolution 1/T (Hz, ``Spectrum.bin_hz``).

    Returns:
        One entry per line and harmonic, in the order of ``expected`` then harmonic:
        ``{"name", "harmonic", "expected_hz", "frequency_hz", "amplitude", "snr",
        "offset_bins"}`` with offset_bins = (peak − expected)/bin_hz. A line with no peak
        within the tolerance is reported with frequency_hz, amplitude, snr and offset_bins
        None. One peak may match several lines (e.g. 10·V/P and V/d when P = 10 d).

    Raises:
        InputError: naming expected[name], harmonics, tolerance_bins or bin_hz.
    """
    if isinstance(harmonics, bool) or not isinstance(harmonics, int) or harmonics < 1:
        raise InputError(f"harmonics: must be an integer >= 1, got {harmonics!r}")
    for key, value in (("tolerance_bins", tolerance_bins), ("bin_hz", bin_hz)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise InputError(f"{key}: must be a finite number > 0, got {value!r}")
    found = np.array([p["frequency_hz"] for p in peaks], dtype=float)
    rows = []
    for name, f in expected.items():
        if not (isinstance(f, (int, float)) and math.isfinite(f) and f > 0):
            raise InputError(f"expected[{name!r}]: frequency must be a finite number > 0 Hz, "
                             f"got {f!r}")
        for h in range(1, harmonics + 1):
            rows.append(_match(peaks, found, name, h, h * float(f), tolerance_bins, bin_hz))
    return rows


def _match(peaks, found, name, h, f_expected, tolerance_bins, bin_hz) -> dict:
    row = {"name": name, "harmonic": h, "expected_hz": f_expected, "frequency_hz": None,
           "amplitude": None, "snr": None, "offset_bins": None}
    if found.size:
        i = int(np.argmin(np.abs(found - f_expected)))
        offset = (found[i] - f_expected) / bin_hz
        if abs(offset) <= tolerance_bins:
            row.update(frequency_hz=peaks[i]["frequency_hz"], amplitude=peaks[i]["amplitude"],
                       snr=peaks[i]["snr"], offset_bins=float(offset))
    return row


@lru_cache(maxsize=16)
def _side_lobe_envelope(window: str, n: int) -> np.ndarray:
    """max over |δ'| ≥ δ of |W(δ')|/W(0), δ in bins (0 … n/4) at ``KERNEL_PAD`` per bin.

    The maximum runs up to n/2 bins, past the periodic kernel's rise near n/2: an upper
    bound of the kernel of any longer window."""
    envelope = np.maximum.accumulate(window_kernel(window, n)[::-1])[::-1]
    return envelope[: n * KERNEL_PAD // 4 + 1]


@lru_cache(maxsize=16)
def _resolution_bins(window: str, n: int) -> float:
    """The kernel's full width at half its height (bins): Hann 2.0, rect 1.2."""
    kernel = window_kernel(window, n)
    return 2.0 * int(np.argmax(kernel < 0.5)) / KERNEL_PAD


def _envelope_at(envelope: np.ndarray, distance_bins: float) -> float:
    j = max(distance_bins, 0.0) * KERNEL_PAD
    if j < envelope.size - 1:
        return float(envelope[int(j)])
    # beyond the tabulated half-length: no window's side lobes decay slower than 1/δ
    return float(envelope[-1] * (envelope.size - 1) / j)
