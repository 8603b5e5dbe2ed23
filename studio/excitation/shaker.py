"""Whether a shaking table can play a motion: stroke, velocity and acceleration limits."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from studio.errors import StudioInputError
from studio.excitation.motion import GroundMotion, _positive

__all__ = ["ShakerCheck", "ShakerLimits", "check_shaker"]


@dataclass(frozen=True)
class ShakerLimits:
    """Peak table motion a shaker can play (defaults: Quanser Shaker II).

    Parameters
    ----------
    disp_m : float
        Stroke, peak |displacement| [m].
    vel_m_s : float
        Peak |velocity| [m/s].
    acc_m_s2 : float
        Peak |acceleration| [m/s^2].
    """

    disp_m: float = 0.075
    vel_m_s: float = 0.838
    acc_m_s2: float = 24.5

    def __post_init__(self):
        for name in ("disp_m", "vel_m_s", "acc_m_s2"):
            object.__setattr__(self, name, _positive(getattr(self, name), f"shaker limit {name}"))


@dataclass(frozen=True)
class ShakerCheck:
    """Peak table motion of a record against the shaker limits.

    Parameters
    ----------
    peak_disp_m : float
        Peak |table displacement| [m] (baseline-corrected, see GroundMotion.table_motion).
    peak_vel_m_s : float
        Peak |table velocity| [m/s].
    peak_acc_m_s2 : float
        Peak |table acceleration| [m/s^2].
    exceeded : tuple of str
        The limits exceeded, among ``"disp"``, ``"vel"``, ``"acc"`` (in that order).
    limits : ShakerLimits
        The limits checked against (used by :meth:`message`).
    """

    peak_disp_m: float
    peak_vel_m_s: float
    peak_acc_m_s2: float
    exceeded: tuple[str, ...]
    limits: ShakerLimits = field(default_factory=ShakerLimits)

    @property
    def ok(self) -> bool:
        """True if no limit is exceeded."""
        return not self.exceeded

    def message(self) -> str:
        """One human-readable line: the peaks, the limits, and which are exceeded."""
        rows = (
            ("disp", "displacement", self.peak_disp_m * 1e3, self.limits.disp_m * 1e3, "mm"),
            ("vel", "velocity", self.peak_vel_m_s, self.limits.vel_m_s, "m/s"),
            ("acc", "acceleration", self.peak_acc_m_s2, self.limits.acc_m_s2, "m/s^2"),
        )
        parts = []
        for key, label, value, limit, unit in rows:
            flag = " EXCEEDED" if key in self.exceeded else ""
            parts.append(f"{label} {value:.4g} {unit} (limit {limit:.4g} {unit}){flag}")
        head = "within the shaker limits" if self.ok else (
            "exceeds the shaker limits: " + ", ".join(self.exceeded)
        )
        return f"{head}; " + "; ".join(parts)


def check_shaker(motion: GroundMotion, limits: ShakerLimits = ShakerLimits()) -> ShakerCheck:
    """Check whether a shaker can play a table motion.

    Parameters
    ----------
    motion : GroundMotion
        The table acceleration [m/s^2].
    limits : ShakerLimits
        Stroke [m], velocity [m/s] and acceleration [m/s^2] limits.

    Returns
    -------
    ShakerCheck
        Peaks of the baseline-corrected table displacement and velocity
        (:meth:`GroundMotion.table_motion`) and of the acceleration, and the limits exceeded
        (a peak strictly above its limit).
    """
    if not isinstance(motion, GroundMotion):
        raise StudioInputError(f"check_shaker needs a GroundMotion, got {type(motion).__name__}")
    if not isinstance(limits, ShakerLimits):
        raise StudioInputError(f"check_shaker needs ShakerLimits, got {type(limits).__name__}")
    vel, disp = motion.table_motion()
    peak_d = float(np.max(np.abs(disp)))
    peak_v = float(np.max(np.abs(vel)))
    peak_a = motion.pga
    exceeded = tuple(
        key
        for key, value, limit in (
            ("disp", peak_d, limits.disp_m),
            ("vel", peak_v, limits.vel_m_s),
            ("acc", peak_a, limits.acc_m_s2),
        )
        if value > limit
    )
    return ShakerCheck(peak_d, peak_v, peak_a, exceeded, limits)
