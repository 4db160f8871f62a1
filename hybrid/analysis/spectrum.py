"""The analysis of a record in one namespace: ``from hybrid.analysis import spectrum as sp``.

- ``sp.spectrum(t, y, detrend=, window=, pad=, band=) -> Spectrum``: the single-sided
  amplitude spectrum (hybrid.analysis.fourier);
- ``sp.find_peaks(spec) -> (peaks, noise_floor)`` and ``sp.match_lines(peaks, expected,
  harmonics=, tolerance_bins=, bin_hz=)`` (hybrid.analysis.peaks);
- ``sp.estimate_fundamental(t, y, f_guess)``, ``sp.estimate_period(t, y, speed,
  period_guess)`` and ``sp.fit_harmonics`` below the FFT bin (hybrid.analysis.period);
- ``sp.plot_spectrum`` and ``sp.plot_series`` (hybrid.analysis.plots; matplotlib is
  imported when a plot is drawn).
"""
from hybrid.analysis.fourier import WINDOWS, Spectrum, spectrum
from hybrid.analysis.peaks import find_peaks, match_lines, noise_floor
from hybrid.analysis.period import (HarmonicFit, estimate_fundamental, estimate_period,
                                    fit_harmonics)
from hybrid.analysis.plots import plot_series, plot_spectrum

__all__ = ["WINDOWS", "Spectrum", "spectrum", "find_peaks", "match_lines", "noise_floor",
           "HarmonicFit", "fit_harmonics", "estimate_fundamental", "estimate_period",
           "plot_spectrum", "plot_series"]
