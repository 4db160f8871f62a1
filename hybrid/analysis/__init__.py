"""Analysis of records: amplitude spectra, peaks above a noise floor, expected lines, and the
fundamental (pore period) of a periodic signal below the FFT bin, with PNG plots.

Use it through one namespace, ``from hybrid.analysis import spectrum as sp`` (see
hybrid.analysis.spectrum). Pure numpy/scipy/pyfftw; matplotlib (Agg) only for the plots.
"""
