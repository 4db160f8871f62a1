"""Validation of a sampled record (t, y) shared by the spectrum and the period estimators.

A record is a uniformly sampled signal: times ``t`` (s, shape (n,)), strictly increasing
with a constant step, and values ``y`` (any unit, shape (n,)), all finite.
"""
from __future__ import annotations

import numpy as np

from mca.errors import InputError

#: fewest samples a record may have
MIN_SAMPLES = 8
#: largest deviation of a time step from the mean step, relative to it, still "uniform";
#: a simulation's t = i·dt is uniform to ~1e-12, a CSV written with 9 digits to ~1e-9·n
UNIFORM_RTOL = 1e-3


def check_record(t, y) -> tuple[np.ndarray, float]:
    """Check a record and return its values and its time step.

    Args:
        t: sample times (s), shape (n,), strictly increasing and uniform to within
            ``UNIFORM_RTOL`` of the mean step.
        y: sample values, shape (n,), finite.

    Returns:
        ``(y, dt)``: the values as a float64 array of shape (n,) and the mean time step
        (t[-1] − t[0])/(n − 1) in s.

    Raises:
        InputError: naming ``t`` or ``y`` and the reason (shape, fewer than
            ``MIN_SAMPLES`` samples, not finite, not increasing, not uniform).
    """
    t = _finite_vector(t, "t")
    y = _finite_vector(y, "y")
    if y.shape != t.shape:
        raise InputError(f"y: {y.size} samples for {t.size} times in t")
    steps = np.diff(t)
    if not np.all(steps > 0):
        i = int(np.argmax(steps <= 0))
        raise InputError(f"t: not strictly increasing at index {i + 1} "
                         f"(t[{i}] = {t[i]!r}, t[{i + 1}] = {t[i + 1]!r})")
    dt = (t[-1] - t[0]) / (t.size - 1)
    deviation = float(np.max(np.abs(steps - dt)) / dt)
    if deviation > UNIFORM_RTOL:
        raise InputError(f"t: not uniformly sampled (a step deviates by {deviation:.3g} of "
                         f"the mean step {dt:.6g} s; allowed {UNIFORM_RTOL:g}): resample "
                         "the record or write its times with more digits")
    return y, float(dt)


def _finite_vector(values, name: str) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: not an array of numbers ({exc})") from None
    if a.ndim != 1:
        raise InputError(f"{name}: must be one-dimensional, got shape {a.shape}")
    if a.size < MIN_SAMPLES:
        raise InputError(f"{name}: at least {MIN_SAMPLES} samples needed, got {a.size}")
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"{name}: not finite at index {i} ({a[i]!r})")
    return a
