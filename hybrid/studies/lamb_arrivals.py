"""Arrival picking for the Lamb problem: which sample of a probe record is a wave front, and
the speed of a front from two probes.

Criteria (each applied identically at the near and the far probe of a pair; the speed is
Δr / Δt between them, which cancels the source's and the pulse's offsets):

- P, the first arrival: the tangent onset of the radial displacement a = |u·e_r| (e_r from
  the source to the probe): at the steepest rise of a before its largest value on the clean
  record, the tangent's zero, t* − a(t*)/a'(t*). For the far-field pulse F(t − R/v_P) of
  the sine dome (steepest at its start) this is the front itself; a threshold crossing
  instead moves with the near field's share of the peak (20 % of the peak: +6 % on
  v_P between 0.25 and 0.5 of a 0.09 m cube, against +1.8 % for the tangent).
- S: the half-amplitude time of the leading flank of the largest lobe of the transverse
  displacement u·e_θ (e_θ the polar unit vector, in the vertical plane through source and
  probe, normal to e_r) after the P onset: R/v_S + T/6 for the far-field pulse
  −F(t − R/v_S). The lobe's peak (R/v_S + T/2) sits on a flat bottom that the near field
  and the discretisations reshape by up to 0.8 µs (v_S from −2.7 % to +11 % across SC,
  FCC and P1 runs, against +0.7 … +1.5 % for the flank); the steepest rise follows the
  dispersion of short waves (−7.5 % on P1 tetrahedra of 2.5 mm). The near field
  (∝ ∫ τ F(t − τ) dτ over R/v_P < τ < R/v_S) biases the flank too: in the full-space
  solution of a point force (Stokes) it reads +1.6 % on v_S between 33 and 58 mm at
  T = 5 µs.
- Rayleigh: the time of the largest surface displacement against the load before the
  largest displacement along it (the leading lobe of the Rayleigh pulse). In the closed
  form (hybrid.studies.lamb_analytic) the Rayleigh pole meets the jump of F' at the start
  of the dome there: the minimum sits at r/v_R (within 0.02 µs for r = 15 … 150 mm);
  the largest displacement along the load (the following lobe) instead trails by
  3.0 … 3.5 µs, drifting with r (−3 % on v_R between 22.5 and 45 mm).

Times of extrema are refined by the parabola through the extreme sample and its two
neighbours; an extremum on the last clean sample is no pick (the pulse is cut by the
first reflection).

Clean record. Nothing reflected by a free face can reach a probe before
|x_probe − x_image| / v_P, x_image the mirror image of the source across that face (the
shortest path via the face, at the fastest speed); the symmetry planes are part of the
problem and reflect nothing. Picks and errors only use samples before that time.
"""
from __future__ import annotations

import numpy as np

from mca.errors import NumericalError


def clean_time(position, size: float, v_p: float) -> float:
    """Earliest arrival (s) of anything reflected by the free faces x = size, y = size,
    z = −size of the quarter cube at a probe at ``position`` (3,) (m)."""
    images = 2.0 * size * np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    return float(np.min(np.linalg.norm(images - np.asarray(position, float), axis=1)) / v_p)


def unit_vectors(position) -> tuple:
    """(e_r, e_θ) (3,) each at ``position`` (source at the origin, body below z = 0): with θ
    the polar angle from the downward vertical and e_h the horizontal direction to the probe,
    e_r = sin θ e_h − cos θ ẑ and e_θ = cos θ e_h + sin θ ẑ."""
    p = np.asarray(position, float)
    r = np.linalg.norm(p)
    horiz = np.array([p[0], p[1], 0.0])
    rho = np.linalg.norm(horiz)
    e_h = horiz / rho if rho > 0 else np.array([1.0, 0.0, 0.0])
    sin_t, cos_t = rho / r, -p[2] / r
    return p / r, cos_t * e_h + sin_t * np.array([0.0, 0.0, 1.0])


def tangent_onset(t, signal, t_end: float, what: str = "P") -> float:
    """Zero of the tangent at the steepest rise of |signal| before its largest value on
    t < ``t_end`` (the signal's sign taken from that value)."""
    t = np.asarray(t, float)
    keep = t < t_end
    s = np.asarray(signal, float)[keep]
    if len(s) < 3 or not np.abs(s).max() > 0:
        raise NumericalError(f"{what} arrival: no motion at the probe before {t_end:.3g} s "
                             "(record too short, or the probe outside the reached region)")
    top = int(np.argmax(np.abs(s)))
    a = np.sign(s[top]) * s
    rate = np.gradient(a, t[keep])
    k = int(np.argmax(rate[:top + 1]))
    if not rate[k] > 0:
        raise NumericalError(f"{what} arrival: the signal does not rise before its peak")
    return float(t[keep][k] - a[k] / rate[k])


def peak_time(t, signal, t_start: float, t_end: float, what: str, sign: int = 0) -> float:
    """Time of the largest |signal| (``sign`` 0), or of the largest ``sign``·signal (±1), on
    ``t_start`` ≤ t < ``t_end``, refined by a parabola."""
    t = np.asarray(t, float)
    a = np.asarray(signal, float)
    a = np.abs(a) if sign == 0 else sign * a
    inside = np.flatnonzero((t >= t_start) & (t < t_end))
    if len(inside) < 3 or not np.abs(a[inside]).max() > 0:
        raise NumericalError(f"{what} arrival: no motion in [{t_start:.3g}, {t_end:.3g}) s at the "
                             "probe (record too short?)")
    k = inside[np.argmax(a[inside])]
    if k == inside[-1] and k + 1 < len(t) and t[k + 1] >= t_end:
        raise NumericalError(f"{what} arrival: the largest value sits on the last sample before "
                             f"{t_end:.4g} s (the pulse is cut by the end of the clean record)")
    if k == inside[0] or k == inside[-1]:
        return float(t[k])
    y0, y1, y2 = a[k - 1], a[k], a[k + 1]
    den = y0 - 2.0 * y1 + y2
    shift = 0.5 * (y0 - y2) / den if den != 0 else 0.0
    return float(t[k] + shift * (t[k + 1] - t[k]))


def half_lobe_time(t, signal, t_start: float, t_end: float, what: str = "S") -> float:
    """Time at which the leading flank of the largest lobe of ``signal`` on ``t_start`` ≤ t <
    ``t_end`` reaches half the lobe's extreme (linear between samples)."""
    t = np.asarray(t, float)
    s = np.asarray(signal, float)
    top = peak_time(t, s, t_start, t_end, what)          # refuses a lobe cut by t_end
    inside = np.flatnonzero((t >= t_start) & (t < t_end))
    k = inside[np.argmax(np.abs(s[inside]))]
    a = np.sign(s[k]) * s
    level = 0.5 * a[k]
    j = k
    while j > inside[0] and a[j - 1] >= level:
        j -= 1
    if j == inside[0]:
        raise NumericalError(f"{what} arrival: the lobe peaking at {top:.4g} s does not rise from "
                             f"below half its extreme after {t_start:.4g} s")
    return float(t[j - 1] + (level - a[j - 1]) / (a[j] - a[j - 1]) * (t[j] - t[j - 1]))


def rayleigh_time(t, along, t_end: float, what: str = "Rayleigh") -> float:
    """Time of the largest displacement against the load (−``along``, m) before the largest
    along it, on t < ``t_end`` (the Rayleigh criterion of the module)."""
    t = np.asarray(t, float)
    along = np.asarray(along, float)
    keep = np.flatnonzero(t < t_end)
    if len(keep) < 3 or not along[keep].max() > 0:
        raise NumericalError(f"{what} arrival: no motion along the load before {t_end:.3g} s")
    top = t[keep[np.argmax(along[keep])]]
    return peak_time(t, -along, 0.0, min(top, t_end), what, sign=1)


def speed(r_near: float, t_near: float, r_far: float, t_far: float, what: str) -> float:
    """(r_far − r_near)/(t_far − t_near) (m/s); NumericalError if the front did not move out."""
    if not t_far > t_near:
        raise NumericalError(f"{what} front: arrival at the far probe ({t_far:.4g} s) not after "
                             f"the near one ({t_near:.4g} s): no outgoing front was picked")
    return float((r_far - r_near) / (t_far - t_near))
