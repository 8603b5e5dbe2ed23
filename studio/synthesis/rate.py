"""Is the design's rate assumption true in a simulation? ``|rho'|`` against the design bound.

The LPV guarantee holds along trajectories with ``|rho'| <= rate_bound``; ``rho`` is the damper
(base) velocity, so ``rho'`` is the base acceleration relative to the table. A simulation's
``outputs["damper_velocity"]`` sampled at ``dt`` gives it by differences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.errors import StudioInputError


@dataclass(frozen=True)
class RateCheck:
    """``max_rho_dot`` (m/s^2) and the fraction of samples with ``|rho'|`` above ``rate_bound``."""

    max_rho_dot: float
    rho_dot_beyond_bound_fraction: float
    rate_bound: float
    max_abs_rho: float

    def row(self) -> dict:
        """The keys a case row gets (``studio.runner.run_case``)."""
        return {"max_rho_dot": self.max_rho_dot, "rho_dot_beyond_bound_fraction": self.rho_dot_beyond_bound_fraction}


def rate_assumption(result, design) -> RateCheck:
    """The largest ``|rho'|`` of ``result`` and the fraction of samples beyond ``design``'s bound.

    Parameters
    ----------
    result : SimulationResult
        Needs ``outputs["damper_velocity"]`` (m/s) and ``dt`` (s).
    design : LPVDesign or float
        A design (its ``rate_bound``) or the bound itself (m/s^2).

    Returns
    -------
    RateCheck
        ``rho'`` is the first difference of the velocity over ``dt``; the fraction counts the
        differences (one per sample interval) with ``|rho'| > rate_bound``.
    """
    bound = float(getattr(design, "rate_bound", design))
    if not bound >= 0:  # NaN or negative; an infinite bound is none
        raise StudioInputError(f"rate bound must be a number >= 0 (m/s^2), got {bound!r}")
    try:
        v = np.asarray(result.outputs["damper_velocity"], dtype=float).ravel()
    except KeyError:
        raise StudioInputError("the simulation result has no output 'damper_velocity' (a plant without damper?)") from None
    dt = float(result.dt)
    if not (np.isfinite(dt) and dt > 0):
        raise StudioInputError(f"the simulation result's dt must be positive, got {dt!r}")
    if v.size < 2:
        return RateCheck(0.0, 0.0, bound, float(np.abs(v).max()) if v.size else 0.0)
    rd = np.abs(np.diff(v)) / dt
    return RateCheck(float(rd.max()), float(np.mean(rd > bound)), bound, float(np.abs(v).max()))
