"""The ground motion: a uniformly sampled table acceleration and what can be done to it.

Everything is SI: time in s, acceleration in m/s^2, velocity in m/s, displacement in m.
:data:`G_ACC` is the one value of g in the studio; the small validation helpers here are shared
by the other excitation modules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.errors import StudioInputError

__all__ = ["G", "G_ACC", "GroundMotion"]

G_ACC: float = 9.81
"""Acceleration of gravity used to convert g to m/s^2 [m/s^2 per g].

The paper uses 9.81 (its Table I gives 0.2 g = 196.2 cm/s^2), so the studio does too.
"""

G: float = G_ACC
"""Alias of :data:`G_ACC` [m/s^2 per g] (one value of g in the whole studio, never 9.80665)."""


# --------------------------------------------------------------------------------------------
# small validation helpers
# --------------------------------------------------------------------------------------------
def _finite_float(value, what: str) -> float:
    """Return ``value`` as a finite float, or raise StudioInputError naming ``what``."""
    if isinstance(value, bool):
        raise StudioInputError(f"{what} must be a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise StudioInputError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise StudioInputError(f"{what} must be finite, got {value!r}")
    return x


def _positive(value, what: str) -> float:
    """Return ``value`` as a finite float > 0, or raise StudioInputError naming ``what``."""
    x = _finite_float(value, what)
    if x <= 0.0:
        raise StudioInputError(f"{what} must be > 0, got {value!r}")
    return x


def _nonnegative(value, what: str) -> float:
    """Return ``value`` as a finite float >= 0, or raise StudioInputError naming ``what``."""
    x = _finite_float(value, what)
    if x < 0.0:
        raise StudioInputError(f"{what} must be >= 0, got {value!r}")
    return x


def _n_samples(duration_s: float, dt: float) -> int:
    """Number of samples of a uniform grid of step ``dt`` [s] covering [0, duration_s] [s].

    The last sample is at or just below ``duration_s`` (a relative tolerance of 1e-9 of a step
    absorbs rounding, so that 70 s at 0.002 s gives exactly 35001 samples).
    """
    return int(math.floor(duration_s / dt + 1e-9)) + 1


def _scale_to_peak(acc: np.ndarray, peak: float) -> np.ndarray:
    """Scale ``acc`` so that max |acc| equals ``peak`` exactly (bit for bit).

    A plain multiplication can miss the target by an ulp or two; the values within those ulps
    of the peak are clipped and the largest sample is set to +-peak.

    Parameters
    ----------
    acc : numpy.ndarray
        Samples, any unit, not all zero.
    peak : float
        Wanted max |acc|, same unit, > 0.
    """
    a = np.asarray(acc, dtype=np.float64)
    current = float(np.max(np.abs(a)))
    out = np.clip(a * (peak / current), -peak, peak)
    k = int(np.argmax(np.abs(a)))
    out[k] = math.copysign(peak, a[k])
    return out


def _cumtrapz(y: np.ndarray, dt: float) -> np.ndarray:
    """Cumulative trapezoidal integral of ``y`` sampled every ``dt`` [s], starting at 0."""
    out = np.empty_like(y)
    out[0] = 0.0
    np.cumsum((y[1:] + y[:-1]) * (0.5 * dt), out=out[1:])
    return out


# --------------------------------------------------------------------------------------------
# the ground motion
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, repr=False)
class GroundMotion:
    """A uniformly sampled table (ground) acceleration record.

    Immutable: ``acc`` is stored as a read-only float64 copy, and every transformation returns a
    new GroundMotion (with the same ``name`` and ``source``).

    Parameters
    ----------
    name : str
        Short name used in tables and file names (e.g. ``"el-centro"``).
    dt : float
        Sample interval [s], finite and > 0.
    acc : array_like
        Table (ground) acceleration samples [m/s^2], 1-D, at least one sample, all finite.
    source : str, optional
        Provenance: a file path or a description of how the motion was made.

    Raises
    ------
    StudioInputError
        If ``dt`` or ``acc`` is not as described.
    """

    name: str
    dt: float
    acc: np.ndarray
    source: str = ""

    def __post_init__(self):
        if not isinstance(self.name, str):
            raise StudioInputError(f"GroundMotion name must be a string, got {self.name!r}")
        if not isinstance(self.source, str):
            raise StudioInputError(f"GroundMotion source must be a string, got {self.source!r}")
        dt = _positive(self.dt, f"GroundMotion {self.name!r}: dt [s]")
        try:
            acc = np.array(self.acc, dtype=np.float64, copy=True)
        except (TypeError, ValueError):
            raise StudioInputError(
                f"GroundMotion {self.name!r}: acc must be an array of numbers"
            ) from None
        if acc.ndim != 1:
            raise StudioInputError(
                f"GroundMotion {self.name!r}: acc must be 1-D, got shape {acc.shape}"
            )
        if acc.size == 0:
            raise StudioInputError(f"GroundMotion {self.name!r}: acc has no samples")
        bad = ~np.isfinite(acc)
        if bad.any():
            k = int(np.argmax(bad))
            raise StudioInputError(
                f"GroundMotion {self.name!r}: acc[{k}] = {acc[k]} is not finite"
            )
        acc.flags.writeable = False
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "acc", acc)

    # equality and hashing by value (the generated ones would compare arrays element-wise)
    def __eq__(self, other):
        if not isinstance(other, GroundMotion):
            return NotImplemented
        return (
            self.name == other.name
            and self.dt == other.dt
            and self.source == other.source
            and np.array_equal(self.acc, other.acc)
        )

    def __hash__(self):
        return hash((self.name, self.dt, self.source, self.acc.tobytes()))

    def __repr__(self):
        return (
            f"GroundMotion(name={self.name!r}, dt={self.dt!r}, n={self.n}, "
            f"duration={self.duration:.6g} s, pga={self.pga_g:.4g} g, source={self.source!r})"
        )

    # ---- derived quantities ---------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.acc.size)

    @property
    def duration(self) -> float:
        """Duration [s], ``(n - 1) * dt``: the time of the last sample."""
        return (self.n - 1) * self.dt

    @property
    def time(self) -> np.ndarray:
        """Sample times [s], ``arange(n) * dt`` (a new array on every call)."""
        return np.arange(self.n) * self.dt

    @property
    def pga(self) -> float:
        """Peak ground (table) acceleration, max |acc| [m/s^2]."""
        return float(np.max(np.abs(self.acc)))

    @property
    def pga_g(self) -> float:
        """Peak ground (table) acceleration in g, ``pga / G_ACC`` [g]."""
        return self.pga / G_ACC

    # ---- transformations ------------------------------------------------------------------
    def _with_acc(self, acc: np.ndarray, dt: float | None = None) -> GroundMotion:
        return GroundMotion(self.name, self.dt if dt is None else dt, acc, self.source)

    def scaled_to_pga(self, pga_g: float) -> GroundMotion:
        """Scale the amplitude so that the peak acceleration is ``pga_g``.

        Parameters
        ----------
        pga_g : float
            Wanted peak |acc| [g], finite and > 0.

        Returns
        -------
        GroundMotion
            Same ``dt``; ``pga`` equals ``pga_g * G_ACC`` [m/s^2] exactly.

        Raises
        ------
        StudioInputError
            If ``pga_g`` is not finite and > 0, or the record is all zeros.
        """
        target_g = _positive(pga_g, f"{self.name}: target PGA [g]")
        if self.pga == 0.0:
            raise StudioInputError(f"{self.name}: cannot scale a record that is all zeros")
        return self._with_acc(_scale_to_peak(self.acc, target_g * G_ACC))

    def time_scaled(self, factor: float) -> GroundMotion:
        """Play the record ``factor`` times faster (``factor`` > 1) or slower (< 1).

        The acceleration samples are kept as they are; only the sample interval changes, as in
        scaled-model shaking-table tests.

        Parameters
        ----------
        factor : float
            Time compression factor [-], finite and > 0; the new step is ``dt / factor`` [s].

        Returns
        -------
        GroundMotion
            Same samples, ``dt / factor``, duration divided by ``factor``.
        """
        f = _positive(factor, f"{self.name}: time scale factor")
        return self._with_acc(self.acc, self.dt / f)

    def resampled(self, dt: float) -> GroundMotion:
        """Linearly interpolate onto a uniform grid of step ``dt`` covering [0, duration].

        Parameters
        ----------
        dt : float
            New sample interval [s], finite and > 0. The new grid is ``k * dt`` for
            ``k = 0 .. floor(duration / dt)``, so its last sample is at or before the old one
            (no extrapolation).

        Returns
        -------
        GroundMotion
            The interpolated record [m/s^2]. No anti-alias filter is applied: when ``dt`` is
            coarser than the old step, low-pass the record first if that matters.
        """
        new_dt = _positive(dt, f"{self.name}: resampling dt [s]")
        n_new = _n_samples(self.duration, new_dt)
        t_new = np.arange(n_new) * new_dt
        return self._with_acc(np.interp(t_new, self.time, self.acc), new_dt)

    def padded(self, seconds: float) -> GroundMotion:
        """Append zeros for ``seconds`` of free vibration after the record.

        Parameters
        ----------
        seconds : float
            Length of the appended quiet part [s], finite and >= 0; rounded to a whole number
            of samples, ``round(seconds / dt)``.

        Returns
        -------
        GroundMotion
            The record followed by zeros, same ``dt``.
        """
        s = _nonnegative(seconds, f"{self.name}: padding [s]")
        k = int(round(s / self.dt))
        return self._with_acc(np.concatenate([self.acc, np.zeros(k)]))

    def table_motion(self) -> tuple[np.ndarray, np.ndarray]:
        """Table velocity and displacement a shaker would play for this acceleration.

        The acceleration is integrated twice with the trapezoidal rule, with linear baseline
        corrections so that the table returns home:

        1. ``v1 = cumtrapz(acc)``; subtract the line ``v1[-1] * t / T`` so that the velocity ends
           where it started (a constant offset removed from the acceleration).
        2. ``d1 = cumtrapz(v2)``; subtract the line ``d1[-1] * t / T`` from the displacement so it
           ends at zero, and the matching constant ``d1[-1] / T`` from the velocity, so that the
           returned displacement is the trapezoidal integral of the returned velocity.

        Altogether the velocity gets a linear baseline and the displacement a linear one, both
        chosen from the end values. For a real record the constant velocity offset is tiny; for
        a sine of whole periods it is exactly the steady-state offset, so the results are the
        analytic ``-A/w cos(w t)`` and ``-A/w**2 sin(w t)``.

        Returns
        -------
        velocity : numpy.ndarray
            Table velocity [m/s], one value per sample; starts and ends at the same value.
        displacement : numpy.ndarray
            Table displacement [m], one value per sample; starts and ends at 0.
        """
        n = self.n
        if n < 2:
            return np.zeros(n), np.zeros(n)
        t = self.time
        big_t = self.duration
        v1 = _cumtrapz(self.acc, self.dt)
        v2 = v1 - v1[-1] * (t / big_t)
        d1 = _cumtrapz(v2, self.dt)
        offset = d1[-1] / big_t
        velocity = v2 - offset
        displacement = d1 - offset * t
        displacement[-1] = 0.0  # exact in exact arithmetic; drop the rounding residue
        return velocity, displacement
