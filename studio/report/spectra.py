"""Intensity measures and response spectra of a ground motion, through eqsig.

Computed on the motion *as played* (scaled to the case's PGA and time-compressed), which is what
the structure feels on the shaking table:

* :func:`response_spectrum`: 5 % damped pseudo-spectral acceleration and spectral displacement
  of linear single-degree-of-freedom oscillators (eqsig's Nigam-Jennings recursion, exact for an
  acceleration linear between samples);
* :func:`arias_intensity`: ``I_a = pi / (2 g) * integral(a^2 dt)`` (m/s);
* :func:`significant_duration`: the time between 5 % and 95 % of ``I_a`` (Trifunac and Brady 1975).

Time compression by ``s`` divides every period by ``s``, the significant duration by ``s`` and
the Arias intensity by ``s``; the peak is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.errors import StudioInputError
from studio.excitation import G_ACC  # 9.81 m/s^2, also eqsig's g in the Arias intensity



@dataclass(frozen=True)
class Spectrum:
    """A response spectrum: ``periods_s`` (s), ``psa_m_s2`` pseudo-spectral acceleration
    (``omega^2 S_d``, m/s^2), ``sd_m`` spectral displacement (m), at ``damping`` (fraction)."""

    periods_s: np.ndarray
    psa_m_s2: np.ndarray
    sd_m: np.ndarray
    damping: float


def _check(acc, dt) -> tuple[np.ndarray, float]:
    a = np.asarray(acc, dtype=float).reshape(-1)
    if a.size < 2 or not np.all(np.isfinite(a)):
        raise StudioInputError("a ground motion needs at least two finite acceleration samples")
    if not (np.isfinite(dt) and dt > 0):
        raise StudioInputError(f"dt must be a positive number of seconds, got {dt!r}")
    return a, float(dt)


def default_periods(dt: float, n: int = 120) -> np.ndarray:
    """Log-spaced periods from ``10 dt`` (the shortest eqsig resolves, at least 0.01 s) to 4 s."""
    return np.geomspace(max(0.01, 10 * dt), 4.0, n)


def response_spectrum(acc, dt: float, periods=None, damping: float = 0.05) -> Spectrum:
    """The linear SDOF response spectrum of ``acc`` (m/s^2, sampled every ``dt`` s).

    Parameters
    ----------
    acc : ground acceleration (m/s^2)
    dt : sample interval (s)
    periods : oscillator periods (s, > 0); default :func:`default_periods`
    damping : fraction of critical damping (default 0.05)
    """
    import eqsig

    a, dt = _check(acc, dt)
    periods = default_periods(dt) if periods is None else np.asarray(periods, dtype=float)
    if periods.ndim != 1 or periods.size == 0 or np.any(~np.isfinite(periods)) or np.any(periods <= 0):
        raise StudioInputError("periods must be positive numbers of seconds")
    if not 0 <= damping < 1:
        raise StudioInputError(f"damping must be in [0, 1), got {damping!r}")
    sd, _, psa = eqsig.sdof.pseudo_response_spectra(a, dt, periods, damping)
    return Spectrum(periods, np.asarray(psa, dtype=float), np.asarray(sd, dtype=float), float(damping))


def husid(acc, dt: float) -> np.ndarray:
    """The cumulative Arias intensity (m/s) at every sample (eqsig's trapezoidal rule)."""
    import eqsig

    a, dt = _check(acc, dt)
    return np.asarray(eqsig.im.calc_arias_intensity(eqsig.AccSignal(a, dt)), dtype=float)


def arias_intensity(acc, dt: float) -> float:
    """``pi / (2 g) * integral(a^2 dt)`` (m/s) of ``acc`` (m/s^2)."""
    return float(husid(acc, dt)[-1])


def significant_duration(acc, dt: float, start: float = 0.05, end: float = 0.95) -> tuple[float, float]:
    """``(t_start, t_end)`` (s) where the cumulative Arias intensity passes ``start`` and ``end``
    of its total (linear interpolation between samples); the duration is their difference."""
    if not 0 <= start < end <= 1:
        raise StudioInputError(f"significant duration needs 0 <= start < end <= 1, got {start}, {end}")
    h = husid(acc, dt)
    if h[-1] <= 0:
        return 0.0, 0.0
    t = np.arange(h.size) * float(dt)
    frac = h / h[-1]
    return float(np.interp(start, frac, t)), float(np.interp(end, frac, t))


def record_measures(acc, dt: float) -> dict[str, float]:
    """The record-table entries of a motion as played: ``pga_g``, ``pga_m_s2``, ``duration_s``,
    ``arias_m_s`` and the 5-95 % significant duration ``d5_95_s`` with its start and end."""
    a, dt = _check(acc, dt)
    t5, t95 = significant_duration(a, dt)
    pga = float(np.max(np.abs(a)))
    return {"pga_m_s2": pga, "pga_g": pga / G_ACC, "dt_s": dt, "duration_s": (a.size - 1) * dt,
            "arias_m_s": arias_intensity(a, dt), "d5_95_s": t95 - t5, "t5_s": t5, "t95_s": t95}
