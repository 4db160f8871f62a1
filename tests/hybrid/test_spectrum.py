"""Spectrum analysis (hybrid.analysis): amplitude spectra, peaks above the noise floor, expected
lines, and the fundamental/pore-period estimator that beats the FFT bin.

References, all independent of the code under test: the amplitude of a sine (the window's
coherent gain divided out), numpy's FFT, the RMS amplitude 2σ·sqrt(ENBW/n) of white noise
(ENBW of Hann = 1.5 bins), the frequencies and amplitudes that the synthetic records are
built with, and a time-domain least squares of the same model. Bounds are about 3x the
largest deviation measured over 100 seeds (values in the comments; the tests run fewer).
"""
import numpy as np
import pytest

from hybrid.analysis.fourier import rfft
from hybrid.analysis.period import _BandProblem
from hybrid.analysis.spectrum import (WINDOWS, estimate_fundamental, estimate_period,
                                      find_peaks, fit_harmonics, match_lines, plot_series,
                                      plot_spectrum, spectrum)
from mca.errors import InputError

# lines of different amplitudes over 5 decades of SNR, each moved off its nominal frequency
LINES = ((1.0, 1.6667e9), (0.3, 3.3333e9), (0.1, 0.16667e9), (0.03, 0.5e9), (0.01, 5.01e9))


def lines_record(seed, n=20000, dt=1e-11, sigma=0.02):
    """LINES (amplitude, Hz) + white noise σ + an offset and a linear drift; T = 200 ns."""
    rng = np.random.default_rng(seed)
    t = 1e-9 + np.arange(n) * dt
    lines = [(a, f * (1 + rng.uniform(-1e-3, 1e-3))) for a, f in LINES]
    y = sum(a * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for a, f in lines)
    return t, y + sigma * rng.normal(size=n) + 3.0 + 2e9 * t, lines


V, PERIOD = 5.0, 30e-9  # sliding speed (m/s) and pore period (m): the pore line V/P
F_PORE = V / PERIOD  # 0.167 GHz


def pulse_train(periods, seed, *, samples_per_period=250, noise=0.3):
    """Gaussian pulses (height 1, FWHM P/6: ~8 harmonics above 1 %) at period P, random
    phase, + the lattice line V/d = 10·V/P (amplitude 1) + white noise + linear drift 0.3
    + a run-in transient exp(−t/(P/V)); t in s."""
    rng = np.random.default_rng(seed)
    n = int(round(periods * samples_per_period))
    t = np.arange(n) / (F_PORE * samples_per_period)
    phase = (t * F_PORE + rng.uniform()) % 1.0 - 0.5
    sigma = (1 / 6) / (2 * np.sqrt(2 * np.log(2)))
    with np.errstate(under="ignore"):
        pulses = np.exp(-0.5 * (phase / sigma) ** 2)
        transient = np.exp(-t * F_PORE)
    lattice = np.sin(2 * np.pi * 10 * F_PORE * t + rng.uniform(0, 2 * np.pi))
    return t, pulses + lattice + noise * rng.normal(size=n) + 0.3 * t / t[-1] + transient


# ---------------------------------------------------------------- spectrum


def _friction_analysis():
    """A scene's spectrum analysis of the friction record: lines V/d = 10 V/P and V/P, the
    period of V/P estimated at the speed V."""
    from types import SimpleNamespace
    lines = (SimpleNamespace(name="V/d", frequency_hz=10 * F_PORE),
             SimpleNamespace(name="V/P", frequency_hz=F_PORE))
    return SimpleNamespace(record="friction", component="x", skip=0.0, window="hann",
                           detrend="linear", pad=8, band=None, expected=lines, harmonics=3,
                           period_line="V/P", period_speed=V)


def test_scene_report_analyses_a_friction_record_through_this_namespace():
    # hybrid.scenes.report.analyse calls sp.spectrum, find_peaks, match_lines, estimate_period
    from hybrid.scenes.report import analyse
    t, y = pulse_train(8, 5)
    record = np.column_stack([t, y, np.zeros_like(y), np.ones_like(y)])  # t, F_x, F_y, F_z
    spec = _friction_analysis()
    entry, spectrum_, peaks = analyse(spec, record)
    matched = {(r["name"], r["harmonic"]): r for r in entry["expected_lines"]}
    for key in (("V/d", 1), ("V/P", 1), ("V/P", 2), ("V/P", 3)):
        # as for the lines above (6/snr); measured 0.006, 0.013, −0.010, −0.082 (snr ≈ 9)
        assert abs(matched[key]["offset_bins"]) < 6 / matched[key]["snr"], matched[key]
    assert matched["V/d", 2]["frequency_hz"] is None  # no line at 20 V/P
    # H = 3 here; measured error 3.8e-4, σ 1.07e-3 (bounds of the 8-period test below)
    assert abs(entry["pore_period_estimate_m"] / PERIOD - 1) < 8e-3
    assert 3e-4 * PERIOD < entry["pore_period_uncertainty_m"] < 2.5e-3 * PERIOD


def test_scene_report_gives_no_period_where_the_period_line_is_not_a_peak():
    """A record with the lattice line only (no pores): the least-squares fit would return
    some period from the noise (42 nm on the no-pore tribo scene); the report gives none
    and says why."""
    from hybrid.scenes.report import analyse
    t, y = pulse_train(8, 5)
    y = 1e-3 * np.sin(2 * np.pi * 10 * F_PORE * t) + 1e-6 * np.random.default_rng(3).standard_normal(len(t))
    record = np.column_stack([t, y, np.zeros_like(y), np.ones_like(y)])
    spec = _friction_analysis()
    entry, _, _ = analyse(spec, record)
    assert "pore_period_estimate_m" not in entry
    assert "not a peak" in entry["warning"]


@pytest.mark.parametrize("window", sorted(WINDOWS))
def test_sine_on_a_frequency_of_the_spectrum_gives_its_amplitude(window):
    n, dt, k, amplitude = 1024, 1e-9, 100, 0.7
    t = np.arange(n) * dt
    spec = spectrum(t, amplitude * np.sin(2 * np.pi * k / (n * dt) * t + 0.4), window=window,
                    detrend=None)
    assert spec.bin_hz == pytest.approx(1 / (n * dt), rel=1e-12)
    assert spec.spacing_hz == pytest.approx(1 / (4096 * dt), rel=1e-12)  # pad 4 -> 2**12
    i = int(np.argmin(np.abs(spec.frequencies_hz - k * spec.bin_hz)))
    assert spec.frequencies_hz[i] == pytest.approx(k * spec.bin_hz, rel=1e-12)
    assert spec.amplitude[i] == pytest.approx(amplitude, rel=1e-11)


def test_fftw_transform_is_numpy_s():
    x = np.random.default_rng(0).normal(size=777)
    for n_fft in (777, 1024, 4096):
        assert np.allclose(rfft(x, n_fft), np.fft.rfft(x, n_fft), rtol=1e-12, atol=1e-11)


def test_hann_enbw_and_band():
    t, y, _ = lines_record(0)
    spec = spectrum(t, y, band=(1e8, 2e9))
    assert spec.enbw_bins == pytest.approx(1.5, rel=1e-12)  # Hann: 3/2 exactly
    assert spec.frequencies_hz[0] >= 1e8 and spec.frequencies_hz[-1] <= 2e9
    assert spec.duration_s == pytest.approx(200e-9, rel=1e-12) and spec.n_samples == 20000


# ---------------------------------------------------------------- peaks


@pytest.mark.parametrize("seed", range(5))
def test_lines_recovered_with_amplitude_and_noise_floor(seed):
    t, y, lines = lines_record(seed)
    spec = spectrum(t, y)  # Hann, linear detrend, pad 4
    peaks, floor = find_peaks(spec)
    # no leakage peak, no noise peak (measured: 100 seeds give exactly the 5 lines)
    assert len(peaks) == len(lines), peaks
    found = np.array([p["frequency_hz"] for p in peaks])
    for amplitude, f in lines:
        p = peaks[int(np.argmin(np.abs(found - f)))]
        # noise-limited: measured max |offset|·snr = 2.06 bins and |ΔA/A|·snr = 2.38 (100
        # seeds); SNR from 28 (offset ≤ 0.21 bin) to 2900 (offset ≤ 0.002 bin)
        assert abs(p["frequency_hz"] - f) / spec.bin_hz <= 6.0 / p["snr"]
        assert abs(p["amplitude"] / amplitude - 1) <= 7.0 / p["snr"]
    # white noise σ gives an RMS amplitude 2σ·sqrt(ENBW/n): measured ratio 0.983 … 1.020
    assert floor / (2 * 0.02 * np.sqrt(1.5 / t.size)) == pytest.approx(1.0, abs=0.06)


def test_rect_window_side_lobes_are_not_peaks():
    # a rect window's side lobes (−13 dB, decaying as 1/δ) of the 1.0 line stand far above
    # the floor (measured: before the leakage bound a side lobe 260 bins away was a peak)
    t, y, lines = lines_record(0)
    spec = spectrum(t, y, window="rect")
    peaks, _ = find_peaks(spec)
    assert len(peaks) == len(lines)


def test_white_noise_floor_and_no_peaks():
    rng = np.random.default_rng(1)
    n, sigma = 16384, 0.1
    t = np.arange(n) * 1e-6
    for window, enbw in (("hann", 1.5), ("rect", 1.0)):
        spec = spectrum(t, sigma * rng.normal(size=n), window=window)
        peaks, floor = find_peaks(spec)
        assert peaks == []
        # measured over 100 seeds: Hann 0.981 … 1.018, rect 0.983 … 1.011
        assert floor / (2 * sigma * np.sqrt(enbw / n)) == pytest.approx(1.0, abs=0.06)


def test_lines_closer_than_the_resolution_merge():
    # Hann resolves lines 2 bins apart (its kernel's full width at half height)
    n = 4096
    t = np.arange(n) * 1.0
    noise = 0.01 * np.random.default_rng(0).normal(size=n)
    for separation_bins, expected_peaks in ((0.5, 1), (4.0, 2)):
        f1, f2 = 300.3 / n, (300.3 + separation_bins) / n
        for phase in np.linspace(0, 6, 7):  # measured: 1 and 2 peaks at every phase
            y = np.sin(2 * np.pi * f1 * t) + np.sin(2 * np.pi * f2 * t + phase) + noise
            peaks, _ = find_peaks(spectrum(t, y))
            assert len(peaks) == expected_peaks, (separation_bins, phase, peaks)
    [peak] = find_peaks(spectrum(t, np.sin(2 * np.pi * f1 * t) + noise))[0]
    assert peak["frequency_hz"] == pytest.approx(f1, abs=0.01 / n)


def test_match_lines_reports_unmatched_lines():
    t, y, lines = lines_record(2)
    spec = spectrum(t, y)
    peaks, _ = find_peaks(spec)
    # V/P at 0.167 GHz: harmonic 3 is the 0.5 GHz line, harmonic 2 (0.333 GHz) is absent;
    # "ghost" is no line at all
    rows = match_lines(peaks, {"V/P": LINES[2][1], "ghost": 0.9e9}, harmonics=3,
                       bin_hz=spec.bin_hz)
    assert [(r["name"], r["harmonic"]) for r in rows] == [
        ("V/P", 1), ("V/P", 2), ("V/P", 3), ("ghost", 1), ("ghost", 2), ("ghost", 3)]
    got = {(r["name"], r["harmonic"]): r for r in rows}
    assert got["V/P", 1]["frequency_hz"] == pytest.approx(lines[2][1], abs=0.2 * spec.bin_hz)
    assert abs(got["V/P", 1]["offset_bins"]) < 1.0 and got["V/P", 1]["amplitude"] > 0.09
    assert got["V/P", 3]["frequency_hz"] == pytest.approx(lines[3][1], abs=0.5 * spec.bin_hz)
    # 3·0.16667 GHz vs the 0.5 GHz line, both moved by up to 1e-3: |offset| < 0.4 bin
    assert abs(got["V/P", 3]["offset_bins"]) < 0.4
    unmatched = [k for k, r in got.items() if r["frequency_hz"] is None]
    assert unmatched == [("V/P", 2), ("ghost", 1), ("ghost", 2), ("ghost", 3)]
    for key in unmatched:
        assert got[key]["amplitude"] is None and got[key]["offset_bins"] is None
    # 1.8 GHz (2·ghost) lies 26 bins from the 1.6667 GHz line: unmatched at 1 bin, matched at 30
    wide = match_lines(peaks, {"ghost": 0.9e9}, harmonics=2, tolerance_bins=30,
                       bin_hz=spec.bin_hz)
    assert wide[1]["frequency_hz"] == pytest.approx(lines[0][1], abs=0.1 * spec.bin_hz)


# ---------------------------------------------------------------- fundamental, pore period


def test_band_design_is_the_dft_of_the_model_columns():
    n, nu = 1000, 7.3  # the closed-form Dirichlet columns against numpy's FFT
    k = np.arange(3, 40)
    problem = _BandProblem(np.random.default_rng(0).normal(size=n), k, 3, 2)
    design, derivative = problem.columns(nu)
    u = (np.arange(n) - 0.5 * (n - 1)) / n
    rotation = np.exp(1j * np.pi * k * (n - 1) / n)

    def dft(x):
        z = np.fft.rfft(x)[k] * rotation
        return np.concatenate([z.real, z.imag]) / np.sqrt(n / 2)

    columns = ([np.cos(2 * np.pi * h * nu * u) for h in (1, 2, 3)]
               + [np.sin(2 * np.pi * h * nu * u) for h in (1, 2, 3)] + [u, u**2])
    reference = np.array([dft(c) for c in columns]).T
    assert np.abs(design - reference).max() < 1e-12 * np.abs(reference).max()  # meas. 1.6e-14
    step = 1e-6
    central = (problem.columns(nu + step)[0] - problem.columns(nu - step)[0]) / (2 * step)
    assert np.abs(central[:, :6] - derivative).max() < 1e-8 * np.abs(derivative).max()


def test_band_fit_over_all_frequencies_is_the_time_domain_least_squares():
    from scipy.optimize import least_squares
    t, y = pulse_train(6.325, 0, samples_per_period=40)  # n = 253: odd, no Nyquist bin
    n, dt, harmonics, order = t.size, t[1] - t[0], 3, 2
    nyquist = 0.5 / dt
    fit = fit_harmonics(t, y, F_PORE, harmonics=harmonics, trend_order=order,
                        band_hz=(0.9 / (n * dt), nyquist))
    tau = (np.arange(n) - 0.5 * (n - 1)) / n  # the same model on the samples

    def residual(p):
        phase = 2 * np.pi * p[0] * np.outer(tau, np.arange(1, harmonics + 1))
        model = np.cos(phase) @ p[1:4] + np.sin(phase) @ p[4:7]
        return model + np.polyval(p[7:][::-1], tau) - y

    start = np.concatenate([[fit.frequency_hz * n * dt], np.zeros(6 + order + 1)])
    result = least_squares(residual, start, x_scale="jac", xtol=1e-14, ftol=1e-14)
    nu = result.x[0]
    jac = result.jac
    s2 = 2 * result.cost / (n - jac.shape[1])
    sigma_nu = np.sqrt(s2 * np.linalg.inv(jac.T @ jac)[0, 0])
    # the band leaves out only DC (n odd: no Nyquist frequency): measured 7.5e-6 σ and 2e-7
    assert abs(fit.frequency_hz * n * dt - nu) < 3e-5 * sigma_nu
    assert fit.sigma_hz * n * dt == pytest.approx(sigma_nu, rel=1e-6)
    assert fit.noise_rms == pytest.approx(np.sqrt(s2), rel=1e-6)


def _errors(periods, seeds):
    """Relative errors of f and σ_f/f of the estimator, and the error of the FFT peak."""
    errors, sigmas, fft_errors = [], [], []
    for seed in seeds:
        t, y = pulse_train(periods, seed)
        f, sigma_f = estimate_fundamental(t, y, 1.1 * F_PORE, harmonics=5)
        errors.append(f / F_PORE - 1)
        sigmas.append(sigma_f / F_PORE)
        peaks, _ = find_peaks(spectrum(t, y))
        nearest = min(peaks, key=lambda p: abs(p["frequency_hz"] - F_PORE))
        fft_errors.append(nearest["frequency_hz"] / F_PORE - 1)
    return np.array(errors), np.array(sigmas), np.array(fft_errors)


def test_fundamental_of_8_periods_beats_the_bin_with_a_consistent_sigma():
    errors, sigmas, fft_errors = _errors(8, range(20))
    # the FFT bin is f/8. Measured over 100 seeds: max |error| 2.6e-3 (rms 8.5e-4); the
    # interpolated Hann peak of the same records: rms 3.2e-3, max 1.0e-2
    assert np.abs(errors).max() < 8e-3
    assert np.sqrt(np.mean(errors**2)) < 0.5 * np.sqrt(np.mean(fft_errors**2))
    # σ is the error's spread: measured rms(error/σ) 0.99 (0.86 … 1.16 per 20 seeds),
    # |error| < 3σ in 100 of 100 seeds; σ/f 6.0e-4 … 1.1e-3
    assert np.mean(np.abs(errors) < 3 * sigmas) >= 0.9
    assert 0.6 < np.sqrt(np.mean((errors / sigmas) ** 2)) < 1.6
    assert np.all((sigmas > 3e-4) & (sigmas < 2.5e-3))


def test_fundamental_of_4_periods():
    errors, sigmas, fft_errors = _errors(4, range(20))
    # bin = f/4. Measured over 100 seeds: rms error 2.6e-3, max 1.06e-2 (a 4.2σ seed);
    # FFT peak rms 9.2e-3; rms(error/σ) 1.03 (0.88 … 1.27 per 20 seeds), 99 % within 3σ
    assert np.abs(errors).max() < 3e-2
    assert np.sqrt(np.mean(errors**2)) < 0.5 * np.sqrt(np.mean(fft_errors**2))
    assert np.mean(np.abs(errors) < 3 * sigmas) >= 0.9
    assert 0.6 < np.sqrt(np.mean((errors / sigmas) ** 2)) < 1.6


def test_fit_band_residual_is_the_record_noise():
    t, y = pulse_train(8, 4)
    fit = fit_harmonics(t, y, 1.1 * F_PORE, harmonics=5)
    # band (f/2, 5.5 f): the lattice line at 10 f is outside it; noise σ = 0.3
    assert fit.band_hz[0] == pytest.approx(0.5 * F_PORE, rel=0.1)
    assert fit.band_hz[1] == pytest.approx(5.5 * F_PORE, rel=0.1)
    # dof = 2K − m = 67: s/σ has a spread of 1/sqrt(2·67) = 8.6 %; measured −27 … +27 %
    # over 100 seeds
    assert fit.dof == 67 and fit.noise_rms == pytest.approx(0.3, rel=0.3)
    # Fourier amplitudes of Gaussian pulses (height 1, s.d. σ_p = FWHM/2.355 in periods):
    # 2·σ_p·sqrt(2π)·exp(−2π²h²σ_p²) = 0.321, 0.239, 0.146, 0.073, 0.030; the noise gives
    # each a spread σ·sqrt(2/n) = 0.0095: measured max |error| 0.034 over 100 seeds
    sigma_p = (1 / 6) / (2 * np.sqrt(2 * np.log(2)))
    h = np.arange(1, 6)
    expected = 2 * sigma_p * np.sqrt(2 * np.pi) * np.exp(-2 * (np.pi * h * sigma_p) ** 2)
    assert np.allclose(fit.amplitudes, expected, rtol=0, atol=0.04)


def test_period_is_speed_over_the_fundamental():
    t, y = pulse_train(8, 3)
    period, sigma = estimate_period(t, y, V, 33e-9, harmonics=5)
    f, sigma_f = estimate_fundamental(t, y, V / 33e-9, harmonics=5)
    assert period == pytest.approx(V / f, rel=1e-12)
    assert sigma == pytest.approx(V * sigma_f / f**2, rel=1e-12)
    assert abs(period / PERIOD - 1) < 8e-3  # as the fundamental above


# ---------------------------------------------------------------- input errors


def _record(n=64):
    return np.arange(n) * 1e-9, np.sin(np.arange(n))


@pytest.mark.parametrize("call, key", [
    (lambda: spectrum(*_record(7)), "t"),
    (lambda: spectrum(np.r_[0.0, 2.0, 1.0, np.arange(3, 64)], _record()[1]), "t"),
    (lambda: spectrum(np.r_[np.arange(32), np.arange(32) * 1.01 + 32], _record()[1]), "t"),
    (lambda: spectrum(_record()[0], np.r_[_record()[1][:-1], np.nan]), "y"),
    (lambda: spectrum(np.r_[_record()[0][:-1], np.inf], _record()[1]), "t"),
    (lambda: spectrum(_record()[0], _record()[1][:-1]), "y"),
    (lambda: spectrum(*_record(), band=(0.0, 6e8)), "band"),  # Nyquist = 5e8 Hz
    (lambda: spectrum(*_record(), band=(-1.0, 1e8)), "band"),
    (lambda: spectrum(*_record(), band=(2e8, 1e8)), "band"),
    (lambda: spectrum(*_record(), window="kaiser"), "window"),
    (lambda: spectrum(*_record(), detrend="quadratic"), "detrend"),
    (lambda: spectrum(*_record(), pad=0), "pad"),
    (lambda: find_peaks(spectrum(*_record()), floor_factor=0), "floor_factor"),
    (lambda: match_lines([], {"V/P": -1.0}, bin_hz=1.0), "expected['V/P']"),
    (lambda: match_lines([], {"V/P": 1.0}, bin_hz=0.0), "bin_hz"),
    (lambda: estimate_period(*_record(), speed=0.0, period_guess=1.0), "speed"),
    (lambda: estimate_fundamental(*_record(), f_guess=1e6), "f_guess"),  # 0.06 periods
    (lambda: estimate_fundamental(*_record(), f_guess=2e8, harmonics=3), "harmonics"),
    # 2.25 periods: the band (f/2, 3f/2) holds 2 DFT frequencies (4 values), 5 parameters
    (lambda: estimate_fundamental(*_record(), f_guess=4.5e7, harmonics=1), "harmonics"),
    (lambda: fit_harmonics(*_record(), f_guess=4.5e7, band_hz=(1e7, 1e9)), "band_hz"),
])
def test_bad_input_is_refused_naming_the_argument(call, key):
    with pytest.raises(InputError) as info:
        call()
    assert str(info.value).startswith(f"{key}:"), str(info.value)


# ---------------------------------------------------------------- plots


def test_plots_write_png_with_expected_lines_and_never_overwrite(tmp_path):
    t, y, lines = lines_record(0)
    spec = spectrum(t, y)
    peaks, floor = find_peaks(spec)
    path = tmp_path / "spectrum.png"
    drawn = plot_spectrum(path, spec, peaks, {"V/d": 1.6667e9, "V/P": 1.6667e8}, harmonics=3,
                          band=(0.0, 4e9), noise_floor=floor)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # inside 0 … 4 GHz: V/d, 2·V/d (3·V/d = 5 GHz is outside) and the 3 harmonics of V/P
    assert [label for label, _ in drawn] == ["V/d", "2·V/d", "V/P", "2·V/P", "3·V/P"]
    assert dict(drawn)["2·V/d"] == pytest.approx(2 * 1.6667e9)
    size = path.stat().st_size
    with pytest.raises(InputError, match="^path:.*exists"):
        plot_spectrum(path, spec, peaks, {})
    assert path.stat().st_size == size
    series = tmp_path / "force.png"
    plot_series(series, t, {"F_x": y, "F_x − 3": y - 3}, "friction force (N)")
    assert series.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(InputError, match="^path:"):
        plot_series(series, t, {"F_x": y}, "N")
    with pytest.raises(InputError, match=r"^columns\['F'\]"):
        plot_series(tmp_path / "bad.png", t, {"F": y[:-1]}, "N")
    assert not (tmp_path / "bad.png").exists()


# ---------------------------------------------------------------- the default scene's record

def _default_scene_record():
    """The embedded default scene's friction record (tests/hybrid/data: block means of 10
    samples of a `hybrid run` record, three pore periods; F_x stored as float32) as the
    4-column record of a reaction."""
    import os
    z = np.load(os.path.join(os.path.dirname(__file__), "data", "tribo_reduced_friction_x.npz"))
    fx = z["fx"].astype(float)
    t = z["t0"] + z["dt"] * np.arange(fx.size)
    return np.column_stack([t, fx, np.zeros_like(fx), np.zeros_like(fx)])


def test_default_scene_record_gives_the_pore_period():
    """The scene's own analysis (tribo-reduced.toml) on its friction record: the pores' period
    P = 30 nm (the scene's pore spacing, not fitted) from three periods of record. Measured
    30.21 ± 0.51 nm with the analysis's linear trend (29.98 ± 0.47 on the full-rate record);
    with a quadratic trend the fit traded off with the line and reported 45.5 ± 0.8 nm (the
    summary of every default run until the trend followed the analysis's detrend)."""
    from hybrid.scenes.library import load
    from hybrid.scenes.report import analyse
    spec = load("tribo-reduced").analyses[0]
    entry, _, _ = analyse(spec, _default_scene_record())
    p, s = entry["pore_period_estimate_m"], entry["pore_period_uncertainty_m"]
    print(f"default scene: P = {p * 1e9:.2f} ± {s * 1e9:.2f} nm (trend {entry['period_trend_order']})")
    assert entry["period_trend_order"] == 1
    assert abs(p - 30e-9) < 3 * s and 0.2e-9 < s < 1.5e-9


def test_a_fit_that_leaves_the_spectrum_peak_is_refused():
    """With a quadratic trend the same record's fit moves the fundamental from the spectrum's
    peak (171 MHz) to 110 MHz, about a bin: refused (more than half a bin), not reported."""
    from mca.errors import NumericalError
    r = _default_scene_record()
    t, y = r[:, 0], r[:, 1]
    keep = t >= t[0] + 0.1 * (t[-1] - t[0])
    with pytest.raises(NumericalError, match="more than 0.5 bin"):
        fit_harmonics(t[keep], y[keep], 5.0 / 30e-9, harmonics=3, trend_order=2)
