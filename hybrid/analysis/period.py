"""Fundamental frequency of a periodic signal to a fraction of the FFT bin, with its uncertainty.

A pore row of period P under a tip sliding at speed V gives the friction force a pulse per
period: a line at f = V/P and its harmonics. The record may hold only a few periods, so the
FFT bin 1/T is a large fraction of f (a quarter of it for 4 periods). The fundamental is
estimated by fitting the record with

.. math::

    y(t_i) = \\sum_{h=1}^{H} [a_h \\cos(2π h f τ_i) + b_h \\sin(2π h f τ_i)]
             + \\sum_{j=1}^{p} c_j (τ_i/T)^j + \\text{const} + ε_i ,

τ_i = t_i − (t_0 + t_{n−1})/2, by nonlinear least squares in f (S. M. Kay, *Fundamentals
of Statistical Signal Processing: Estimation Theory*, 1993, ch. 3 for the Cramér–Rao bound
of a sinusoid's frequency, ch. 8 for nonlinear least squares; B. G. Quinn and E. J. Hannan,
*The Estimation and Tracking of Frequency*, 2001, for the harmonic model).

The fit is made on the record's DFT (no window, no padding) restricted to the *fit band*,
by default (f/2, (H + ½)f): by Parseval the least squares of the DFT over all frequencies
is that of the samples, and keeping only the band leaves out other lines (the lattice
line V/d), broadband noise and the low-frequency transient that the polynomial does not
describe. The DFT of each term is closed-form (a Dirichlet kernel; the constant has none in
the band). For white noise the band's DFT values are independent with equal variance, so

- the estimate is the maximum-likelihood one given the band;
- its uncertainty is σ_f = sqrt(s²·[(JᵀJ)⁻¹]_ff) with J the Jacobian of the band's
  residuals at the optimum and s² = RSS/(2K − m) their variance (K complex values, m
  parameters). It is first-order (the Cramér–Rao bound with the estimated noise level) and
  optimistic when the residual is correlated or structured: coloured noise across the
  band, harmonics above H or other lines leaking into it, a transient that the polynomial
  does not follow.

Start: the interpolated highest peak of the Hann spectrum (padding 4) in
f_guess·(1 ± search) — the fundamental must be the strongest line there, as it is for a
train of pulses — then the minimum of the band's residual over that f ± 1 bin in steps of
1/(8H) bin (the linear parameters solved exactly at each f), then ``least_squares``.
Keep (H + ½)·f below other strong lines (the lattice line V/d): a line in the fit band is
not in the model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybrid.analysis.fourier import interpolate_peak, rfft, spectrum
from hybrid.analysis.record import check_record
from mca.errors import InputError, NumericalError

#: fewest residual degrees of freedom 2K − m of a fit (for its noise estimate s²)
MIN_DOF = 3
#: farthest the fit may move the fundamental from the spectrum's interpolated peak (bins):
#: a clear line's peak is within a small fraction of a bin of it (the tests' pulse trains of
#: 4 and 8 periods: |f_fit − f_peak| < 0.05 bin); a fit that moves it by a bin has found
#: another optimum (the default tribo record with a quadratic trend: 0.998 bin, to 45.5 nm)
MAX_MOVE_BINS = 0.5


@dataclass(frozen=True)
class HarmonicFit:
    """The fit of a fundamental and its harmonics (``fit_harmonics``).

    Attributes:
        frequency_hz: the fundamental f (Hz).
        sigma_hz: its one-standard-deviation uncertainty (Hz), see the module docstring.
        start_hz: the start of the least-squares fit (Hz).
        amplitudes: amplitude sqrt(a_h² + b_h²) of harmonics 1 … H (record unit), shape (H,).
        band_hz: the fit band (Hz): the DFT frequencies k/T with k in it were fitted.
        n_bins: K, the DFT frequencies in the band.
        dof: 2K − m, the residual's degrees of freedom.
        noise_rms: s, the per-sample noise standard deviation that the band's residual
            implies (record unit; the DFT values are scaled by 1/sqrt(n/2)).
        bin_hz: the record's resolution 1/T (Hz).
    """

    frequency_hz: float
    sigma_hz: float
    start_hz: float
    amplitudes: np.ndarray
    band_hz: tuple[float, float]
    n_bins: int
    dof: int
    noise_rms: float
    bin_hz: float


def estimate_fundamental(t, y, f_guess: float, *, harmonics: int = 3,
                         **options) -> tuple[float, float]:
    """The fundamental frequency f (Hz) and its uncertainty σ_f (Hz) of a record.

    Args:
        t: sample times (s), shape (n,), uniform.
        y: sample values, shape (n,).
        f_guess: a guess of the fundamental (Hz); the line is sought within
            f_guess·(1 ± search).
        harmonics: H, the harmonics fitted together with the fundamental.
        **options: trend_order, search, band_hz of ``fit_harmonics``.

    Returns:
        ``(f, sigma_f)`` in Hz.
    """
    fit = fit_harmonics(t, y, f_guess, harmonics=harmonics, **options)
    return fit.frequency_hz, fit.sigma_hz


def estimate_period(t, y, speed: float, period_guess: float, *, harmonics: int = 3,
                    **options) -> tuple[float, float]:
    """The spatial period P = V/f (m) of a record taken while sliding at speed V.

    Args:
        t: sample times (s), shape (n,), uniform.
        y: sample values (e.g. the friction force, N), shape (n,).
        speed: the sliding speed V (m/s, > 0).
        period_guess: a guess of P (m, > 0); f is sought near V/period_guess.
        harmonics: H, as in ``fit_harmonics``.
        **options: trend_order, search, band_hz of ``fit_harmonics``.

    Returns:
        ``(P, sigma_P)`` in m, with sigma_P = V·σ_f/f² (first order).
    """
    for key, value in (("speed", speed), ("period_guess", period_guess)):
        _require_positive(key, value, "")
    f, sigma_f = estimate_fundamental(t, y, speed / period_guess, harmonics=harmonics,
                                      **options)
    return speed / f, speed * sigma_f / f**2


def fit_harmonics(t, y, f_guess: float, *, harmonics: int = 3, trend_order: int = 2,
                  search: float = 0.25, band_hz: tuple[float, float] | None = None
                  ) -> HarmonicFit:
    """Fit a fundamental, its harmonics and a polynomial trend to a record (module docstring).

    Args:
        t: sample times (s), shape (n,), uniform, covering at least 2 periods of f_guess.
        y: sample values, shape (n,).
        f_guess: a guess of the fundamental (Hz, > 0).
        harmonics: H ≥ 1; (H + ½)·f_guess·(1 + search) must stay below the Nyquist
            frequency.
        trend_order: p, the degree of the polynomial trend (0 … 4).
        search: the fundamental is sought in f_guess·(1 ± search), 0 ≤ search < 0.5
            (0: f_guess is trusted to within a bin).
        band_hz: (f_lo, f_hi), the fit band in Hz; None: (f_0/2, (H + ½)·f_0) around the
            start f_0.

    Returns:
        The ``HarmonicFit``.

    Raises:
        InputError: naming the argument and the reason.
        NumericalError: if the fit leaves the start's neighbourhood or is singular.
    """
    y, dt = check_record(t, y)
    n = y.size
    duration = n * dt
    _check_options(f_guess, harmonics, trend_order, search, duration, dt)
    f0 = _start(t, y, f_guess, search)
    k = _band_bins(band_hz, f0, harmonics, trend_order, duration, n)
    problem = _BandProblem(y, k, harmonics, trend_order)
    nu_scan = problem.scan(f0 * duration)
    theta = problem.solve(nu_scan)
    if abs(theta[0] - nu_scan) > 1.0 or abs(theta[0] - f0 * duration) > MAX_MOVE_BINS:
        raise NumericalError(
            f"fit_harmonics: the least-squares fit of the fundamental moved from the spectrum's "
            f"peak at {f0:.6g} Hz to {theta[0] / duration:.6g} Hz (more than {MAX_MOVE_BINS} "
            f"bin): no clear line near f_guess, a record too noisy for its harmonics, or a "
            f"trend of too high a degree trading off with the line over a short record")
    sigma_nu, s = problem.uncertainty(theta)
    h = harmonics
    return HarmonicFit(frequency_hz=float(theta[0] / duration),
                       sigma_hz=float(sigma_nu / duration), start_hz=float(f0),
                       amplitudes=np.hypot(theta[1:1 + h], theta[1 + h:1 + 2 * h]),
                       band_hz=(k[0] / duration, k[-1] / duration), n_bins=int(k.size),
                       dof=problem.dof, noise_rms=float(s),
                       bin_hz=1.0 / duration)


class _BandProblem:
    """Least squares of the fit model against the record's DFT on the bins ``k``.

    Parameters θ = (ν, a_1 … a_H, b_1 … b_H, c_1 … c_p), ν = f·T in cycles per record.
    The DFT is taken with the phase origin at the record's centre: the DFT of
    exp(2πiν(i − (n−1)/2)/n) at bin k is then the real Dirichlet kernel D_n(ν − k).
    """

    def __init__(self, y: np.ndarray, k: np.ndarray, harmonics: int, trend_order: int):
        n = y.size
        self.n, self.k, self.h = n, k.astype(float), np.arange(1, harmonics + 1)
        # (−1)^k exp(−iπk/n) = exp(iπk(n−1)/n), exact in k
        rotation = np.where(k % 2 == 0, 1.0, -1.0) * np.exp(-1j * np.pi * k / n)
        scale = 1.0 / math.sqrt(0.5 * n)  # noise σ -> σ in each real part
        self.data = _stack(rfft(y, n)[k] * rotation) * scale
        u = (np.arange(n) - 0.5 * (n - 1)) / n
        trend = [_stack(rfft(u**j, n)[k] * rotation) * scale
                 for j in range(1, trend_order + 1)]
        self.trend = np.array(trend).T.reshape(2 * k.size, trend_order)
        self.scale = scale
        self.m = 1 + 2 * harmonics + trend_order
        self.dof = 2 * k.size - self.m

    def columns(self, nu: float) -> tuple[np.ndarray, np.ndarray]:
        """The design matrix at ν, shape (2K, m − 1), and its derivative in ν."""
        x_pos = self.h[None, :] * nu - self.k[:, None]  # shape (K, H)
        x_neg = -self.h[None, :] * nu - self.k[:, None]
        d_pos, dd_pos = _dirichlet(x_pos, self.n)
        d_neg, dd_neg = _dirichlet(x_neg, self.n)
        zeros = np.zeros_like(d_pos)
        cos = np.vstack([0.5 * (d_pos + d_neg), zeros])
        sin = np.vstack([zeros, -0.5 * (d_pos - d_neg)])
        d_cos = np.vstack([0.5 * self.h * (dd_pos - dd_neg), zeros])
        d_sin = np.vstack([zeros, -0.5 * self.h * (dd_pos + dd_neg)])
        design = np.hstack([cos, sin]) * self.scale
        derivative = np.hstack([d_cos, d_sin]) * self.scale
        return np.hstack([design, self.trend]), derivative

    def linear(self, nu: float) -> tuple[np.ndarray, float]:
        """The linear parameters solved at ν, and the residual sum of squares."""
        design, _ = self.columns(nu)
        coef, *_ = np.linalg.lstsq(design, self.data, rcond=None)
        r = design @ coef - self.data
        return coef, float(r @ r)

    def scan(self, nu0: float) -> float:
        """The ν of least residual in ν0 ± 1 in steps of 1/(8H) (cycles per record)."""
        steps = 8 * self.h.size
        grid = nu0 + np.arange(-steps, steps + 1) / steps
        rss = [self.linear(nu)[1] for nu in grid]
        return float(grid[int(np.argmin(rss))])

    def residual(self, theta: np.ndarray) -> np.ndarray:
        design, _ = self.columns(theta[0])
        return design @ theta[1:] - self.data

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        design, derivative = self.columns(theta[0])
        nh = 2 * self.h.size
        d_nu = derivative @ theta[1:1 + nh]
        return np.hstack([d_nu[:, None], design])

    def solve(self, nu_start: float) -> np.ndarray:
        from scipy.optimize import least_squares
        coef, _ = self.linear(nu_start)
        result = least_squares(self.residual, np.concatenate([[nu_start], coef]),
                               jac=self.jacobian, x_scale="jac", xtol=1e-12, ftol=1e-12,
                               gtol=1e-12, method="lm")
        return result.x

    def uncertainty(self, theta: np.ndarray) -> tuple[float, float]:
        """σ_ν (cycles per record) and s, the residual's standard deviation."""
        r = self.residual(theta)
        s2 = float(r @ r) / self.dof
        jac = self.jacobian(theta)
        _, sv, vt = np.linalg.svd(jac, full_matrices=False)
        if sv[-1] <= sv[0] * 1e-12:
            raise NumericalError("fit_harmonics: singular Jacobian at the optimum (a "
                                 "harmonic without content in the band, or trend_order too "
                                 "high for the band): lower harmonics or trend_order")
        var_nu = s2 * float(np.sum((vt[:, 0] / sv) ** 2))
        return math.sqrt(var_nu), math.sqrt(s2)


def _dirichlet(x: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """D_n(x) = sin(πx)/sin(πx/n) and dD_n/dx, for |x| < n; a series near x = 0."""
    small = np.abs(x) < 1e-3
    a = np.pi * np.where(small, 1.0, x)
    s, c = np.sin(a), np.cos(a)
    sn, cn = np.sin(a / n), np.cos(a / n)
    d = s / sn
    dd = np.pi * (c * sn - s * cn / n) / sn**2
    q = 1.0 - 1.0 / n**2
    a0 = np.pi * x
    d_small = n * (1.0 - a0**2 * q / 6.0)
    dd_small = -n * np.pi * a0 * q / 3.0
    return np.where(small, d_small, d), np.where(small, dd_small, dd)


def _stack(z: np.ndarray) -> np.ndarray:
    return np.concatenate([z.real, z.imag])


def _start(t, y, f_guess: float, search: float) -> float:
    """The interpolated highest peak of the Hann spectrum in f_guess·(1 ± search) (Hz)."""
    if search == 0:
        return float(f_guess)
    spec = spectrum(t, y, detrend="linear", window="hann", pad=4)
    f, a = spec.frequencies_hz, spec.amplitude
    inside = np.flatnonzero((f >= f_guess * (1 - search)) & (f <= f_guess * (1 + search)))
    if inside.size == 0:  # an interval narrower than the spacing
        return float(f_guess)
    return interpolate_peak(spec, int(inside[np.argmax(a[inside])]))[0]


def _band_bins(band_hz, f0: float, harmonics: int, trend_order: int, duration: float,
               n: int) -> np.ndarray:
    """The DFT bins of the fit band; at least ``MIN_DOF`` residual degrees of freedom."""
    if band_hz is None:
        lo, hi = 0.5 * f0 * duration, (harmonics + 0.5) * f0 * duration
    else:
        try:
            lo, hi = (float(f) * duration for f in band_hz)
        except (TypeError, ValueError):
            raise InputError(f"band_hz: must be a pair (f_lo, f_hi) in Hz, got {band_hz!r}"
                             ) from None
        if not (0 < lo < hi <= 0.5 * n):
            raise InputError(f"band_hz: ({lo / duration:.6g}, {hi / duration:.6g}) Hz must "
                             f"satisfy 0 < f_lo < f_hi <= Nyquist {0.5 * n / duration:.6g} Hz")
    k = np.arange(max(1, math.ceil(lo)), min(math.floor(hi), (n - 1) // 2) + 1)
    needed = (1 + 2 * harmonics + trend_order + MIN_DOF + 1) // 2
    if k.size < needed:
        key = "band_hz" if band_hz is not None else "harmonics"
        raise InputError(f"{key}: the fit band holds {k.size} DFT frequencies, fewer than the "
                         f"{needed} that {harmonics} harmonics and a trend of order "
                         f"{trend_order} need (a record of {f0 * duration:.3g} periods)")
    return k


def _check_options(f_guess, harmonics, trend_order, search, duration, dt) -> None:
    _require_positive("f_guess", f_guess, " Hz")
    for key, value, top in (("harmonics", harmonics, None), ("trend_order", trend_order, 4)):
        if (isinstance(value, bool) or not isinstance(value, (int, np.integer))
                or value < (1 if key == "harmonics" else 0)
                or (top is not None and value > top)):
            raise InputError(f"{key}: must be an integer in "
                             f"[{1 if key == 'harmonics' else 0}, {top or '∞'}], got {value!r}")
    if not (isinstance(search, (int, float)) and 0 <= search < 0.5):
        raise InputError(f"search: must be a number in [0, 0.5), got {search!r}")
    periods = f_guess * (1 - search) * duration
    if periods < 2:
        raise InputError(f"f_guess: the record holds {periods:.3g} periods of "
                         f"f_guess·(1 − search) = {f_guess * (1 - search):.6g} Hz; at least "
                         "2 are needed")
    top_hz = (harmonics + 0.5) * f_guess * (1 + search)
    if top_hz > 0.5 / dt:
        raise InputError(f"harmonics: (H + ½)·f_guess·(1 + search) = {top_hz:.6g} Hz lies "
                         f"above the Nyquist frequency {0.5 / dt:.6g} Hz")


def _require_positive(key: str, value, unit: str) -> None:
    if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value)
            and value > 0):
        raise InputError(f"{key}: must be a finite number > 0{unit}, got {value!r}")
