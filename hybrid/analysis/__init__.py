"""Analysis of records: amplitude spectra, peaks above a noise floor, expected lines, and the
fundamental (pore period) of a periodic signal to a fraction of the FFT bin.

Pure numpy/scipy/pyfftw; plots (matplotlib, Agg) in ``hybrid.analysis.plots``.
"""
from hybrid.analysis.peaks import find_peaks, match_lines, noise_floor
from hybrid.analysis.period import (HarmonicFit, estimate_fundamental, estimate_period,
                                    fit_harmonics)
from hybrid.analysis.spectrum import Spectrum, spectrum

__all__ = ["Spectrum", "spectrum", "find_peaks", "match_lines", "noise_floor",
           "HarmonicFit", "fit_harmonics", "estimate_fundamental", "estimate_period"]
