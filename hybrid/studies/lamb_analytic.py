"""Lamb's problem in closed form: the vertical surface displacement of an elastic half-space
under a vertical point load on its surface.

Step load (Heaviside). A force P H(t) pushes at the origin of the free surface; at the
surface point at distance r the displacement along the load is

    u(r, t) = P / (G r) · g(τ; ν),      τ = t v_S / r,

with g dimensionless. Kausel (2013), "Lamb's problem at its simplest", Proc. R. Soc. A 469:
20120462, eq. for u_zz (generalising Pekeris 1955, ν = 1/4, and Mooney 1974, ν > 0.2631, to
any ν): with a² = (v_S/v_P)² = (1 − 2ν)/(2 − 2ν) and x₁, x₂, x₃ the roots of the Rayleigh
function written in x = (v_S/c)²,

    R(x) = −16 (1 − a²) x³ + 8 (3 − 2a²) x² − 8 x + 1 = 0,

x₃ = (v_S/v_R)² > 1 the true (Rayleigh) root, x₁, x₂ < a² real for ν < 0.2631 and complex
conjugates above; f = (1 − ν)/(2π) (Boussinesq's static value) and
A_j = (x_j − ½)² √(a² − x_j) / Π_{k≠j} (x_j − x_k):

    τ < a:          g = 0
    a < τ < 1:      g = f/2 · (1 − Σ_j A_j / √(τ² − x_j))     (principal square roots)
    1 < τ < τ_R:    g = f · (1 − A₃ / √(x₃ − τ²))              τ_R = √x₃ = v_S / v_R
    τ > τ_R:        g = f                                      (the static solution)

(for j = 3 the ratio is written A₃ √(x₃ − a²)/√(x₃ − τ²), the same number). The Rayleigh
pole makes g → −∞ as τ → τ_R from below (integrable, ∝ (τ_R − τ)^−½): the surface moves
against the load just before the Rayleigh wave, then steps to the static value.

Any load history. u(r, t) = (1/(G r)) ∫₀ᵗ F'(s) g(v_S (t − s)/r) ds (Duhamel), evaluated by
adaptive quadrature between the arrivals, the Rayleigh singularity removed by the
substitution s = s_R + w² on the interval it bounds. For the sine dome
F(t) = F₀ sin(π t/T) on [0, T] (0 after) F' = F₀ (π/T) cos(π t/T) on [0, T].
"""
from __future__ import annotations

import numpy as np

from mca.errors import InputError

#: above this Poisson ratio two roots of the Rayleigh function are complex (Mooney 1974)
COMPLEX_ROOTS_NU = 0.2631


def check_nu(nu: float) -> float:
    nu = float(nu)
    if not (0.0 <= nu < 0.5):
        raise InputError(f"nu: Lamb's closed form needs 0 <= nu < 0.5, got {nu}")
    return nu


def rayleigh_roots(nu: float) -> tuple:
    """Roots (x₁, x₂, x₃) of the Rayleigh function in x = (v_S/c)²: x₃ = (v_S/v_R)² real
    > 1; x₁, x₂ real (x₁ ≤ x₂ < a²) or a complex-conjugate pair (x₁ with Im < 0 first)."""
    a2 = (1.0 - 2.0 * check_nu(nu)) / (2.0 - 2.0 * nu)
    roots = np.roots([-16.0 * (1.0 - a2), 8.0 * (3.0 - 2.0 * a2), -8.0, 1.0])
    real = roots[np.abs(roots.imag) <= 1e-12 * np.abs(roots)].real
    x3 = float(real.max())
    if not x3 > 1.0:
        raise InputError(f"nu: no Rayleigh root above 1 for nu = {nu} (roots {roots})")
    rest = roots[np.argsort(np.abs(roots - x3))[1:]]
    if np.all(np.abs(rest.imag) <= 1e-12 * np.abs(rest)):
        x1, x2 = np.sort(rest.real)
        return complex(x1), complex(x2), x3
    x1 = rest[np.argmin(rest.imag)]
    return complex(x1), complex(np.conj(x1)), x3


def rayleigh_speed(v_s: float, nu: float) -> float:
    """v_R (m/s) from v_S (m/s) and ν."""
    return float(v_s / np.sqrt(rayleigh_roots(nu)[2]))


def step_response(tau, nu: float) -> np.ndarray:
    """g(τ; ν) (dimensionless, shape of ``tau``): u G r / P at the surface for a vertical
    step load P H(t), along the load, τ = t v_S / r (Kausel 2013, see the module)."""
    tau = np.asarray(tau, float)
    a2 = (1.0 - 2.0 * nu) / (2.0 - 2.0 * nu)
    x = np.array(rayleigh_roots(nu), complex)
    x3 = x[2].real
    f = (1.0 - nu) / (2.0 * np.pi)
    amp = []
    for j in range(3):
        others = np.prod([x[j] - x[k] for k in range(3) if k != j])
        amp.append((x[j] - 0.5) ** 2 * np.sqrt(a2 - x[j] + 0j) / others)
    g = np.zeros_like(tau)
    early = (tau > np.sqrt(a2)) & (tau < 1.0)
    t2 = tau[early] ** 2 + 0j
    total = sum(amp[j] / np.sqrt(t2 - x[j]) for j in range(3))
    g[early] = 0.5 * f * (1.0 - total.real)
    middle = (tau >= 1.0) & (tau < np.sqrt(x3))
    a3 = (amp[2] * np.sqrt(x3 - a2) / np.sqrt(a2 - x3 + 0j)).real   # the same A₃ as a real number
    g[middle] = f * (1.0 - a3 / np.sqrt(x3 - tau[middle] ** 2))
    g[tau >= np.sqrt(x3)] = f
    return g


def static_response(nu: float) -> float:
    """Boussinesq: u G r / P = (1 − ν)/(2π) at the surface under a static point load."""
    return (1.0 - nu) / (2.0 * np.pi)


def sine_dome_rate(t, amplitude: float, duration: float) -> np.ndarray:
    """F'(t) (N/s) of the sine dome F = amplitude·sin(π t/duration) on [0, duration]."""
    t = np.asarray(t, float)
    inside = (t >= 0.0) & (t <= duration)
    return np.where(inside, amplitude * np.pi / duration * np.cos(np.pi * t / duration), 0.0)


def sine_dome(t, amplitude: float, duration: float) -> np.ndarray:
    """F(t) (N): amplitude·sin(π t/duration) on [0, duration], 0 elsewhere."""
    t = np.asarray(t, float)
    inside = (t >= 0.0) & (t <= duration)
    return np.where(inside, amplitude * np.sin(np.pi * np.clip(t, 0.0, duration) / duration), 0.0)


def surface_displacement(r: float, times, material, amplitude: float, duration: float,
                         rtol: float = 1e-8) -> np.ndarray:
    """Vertical surface displacement (m, along the load) at distance ``r`` (m) and ``times``
    (s) under the sine-dome point force of ``amplitude`` (N) and ``duration`` (s):
    u(t) = (1/(G r)) ∫ F'(s) g(v_S (t − s)/r) ds (module docstring), shape of ``times``."""
    from scipy.integrate import quad
    if not (r > 0 and duration > 0):
        raise InputError(f"surface_displacement: r and duration must be > 0, got {r}, {duration}")
    nu, v_s, G = material.nu, material.v_s, material.G
    x3 = rayleigh_roots(nu)[2]
    tau_p = np.sqrt((1.0 - 2.0 * nu) / (2.0 - 2.0 * nu))
    # arrival delays (s) of P, S and the Rayleigh pole at r
    t_p, t_s, t_r = (k * r / v_s for k in (tau_p, 1.0, np.sqrt(x3)))
    out = np.zeros(np.shape(times))
    tiny = 1e-14 * abs(amplitude)             # N: far below the integral's size F₀ f
    flat = out.reshape(-1)
    for n, t in enumerate(np.asarray(times, float).reshape(-1)):
        lo, hi = 0.0, min(t - t_p, duration)        # F'(s) g(t − s) ≠ 0 for s in [lo, hi]
        if hi <= lo:
            continue

        def integrand(s):
            return sine_dome_rate(s, amplitude, duration) * step_response(v_s * (t - s) / r, nu)

        cuts = sorted({c for c in (t - t_s, t - t_r) if lo < c < hi} | {lo, hi})
        total = 0.0
        for a, b in zip(cuts[:-1], cuts[1:]):
            if a == t - t_r:
                # g ∝ (s − s_R)^−½ just above s_R = t − t_R: s = a + w²
                val, _ = quad(lambda w: 2.0 * w * integrand(a + w * w), 0.0, np.sqrt(b - a),
                              epsabs=tiny, epsrel=rtol, limit=200)
            else:
                val, _ = quad(integrand, a, b, epsabs=tiny, epsrel=rtol, limit=200)
            total += val
        flat[n] = total / (G * r)
    return out
