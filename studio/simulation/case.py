"""Run one earthquake case: record -> scaled motion -> controller -> simulation -> metrics.

The CLI's ``simulate``, ``reproduce`` and studies all go through :func:`run_case`, so a case
means the same everywhere: the record scaled to ``pga_g`` at its recorded time scale, then
played ``time_scale`` times faster (the problem's default unless given).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.controllers.base import Controller
from studio.controllers.registry import resolve
from studio.errors import SolverError, StudioInputError
from studio.excitation import GroundMotion, ShakerLimits, check_shaker, load_record
from studio.excitation.motion import G_ACC
from studio.metrics import METRICS, OPTIONAL_METRICS, case_metrics, floor_metrics
from studio.problem import Problem
from studio.simulation.simulate import SimulationResult, build_plant, simulate


#: longest played record, in samples of the loop (an hour at 500 Hz; beyond it a typo, not a test)
MAX_SAMPLES = 1_800_000
#: a played record whose peak, sampled by the loop, falls this far below the requested PGA is
#: flagged ``pga_shortfall`` (the record is too coarse for the loop after time scaling)
PGA_SHORTFALL = 0.05
#: flags of a case row besides the metrics (``results.json`` cases and study rows), with what they mean
CHECKS: dict[str, str] = {
    "controller_faults": "samples whose controller command was NaN or infinite (or that generated C "
                         "flagged as a fault); the loop applied the safe voltage 0 V there",
    "stroke_exceeded": "the peak displacement of a damper (the base drift of the paper's) exceeded its stroke "
                       "(the damper's stroke_m)",
    "shaker_exceeded": "the table motion exceeded these shaker limits (disp, vel, acc; [shaker])",
    "pga_played_ratio": "peak table acceleration as the loop sampled it over the requested PGA",
    "pga_shortfall": f"pga_played_ratio below {1 - PGA_SHORTFALL:g}: the record is too coarse for the "
                     "loop after time scaling",
    "rate_bound_exceeded": "the LPV scheduling parameter moved faster than the design's rate bound (or "
                           "left its range); None for controllers without a rate bound",
    "warnings": "one message per flag raised",
}
#: keys of the rows of LPV controllers only, with what they mean (:func:`case_checks`)
LPV_CHECKS: dict[str, str] = {
    "max_rho_dot": "the largest |d rho/dt| of the damper velocity itself (m/s^2)",
    "rho_dot_beyond_bound_fraction": "the fraction of samples with |d rho/dt| above the design's rate bound",
    "design_verified": "whether the design earned its rate-bounded certificate",
}


def prepare_motion(problem: Problem, record: str | GroundMotion, pga_g: float, time_scale: float | None = None) -> GroundMotion:
    """The table motion of a case: a packaged name, an AT2 path or a motion; scaled, time-scaled.

    Raises :class:`StudioInputError` for a PGA or time scale that is not a positive number, and
    for a played record shorter than two samples of the loop or longer than :data:`MAX_SAMPLES`.
    """
    if not np.isfinite(pga_g) or pga_g <= 0:
        raise StudioInputError(f"pga must be a positive number of g, got {pga_g!r}")
    motion = record if isinstance(record, GroundMotion) else load_record(record)
    ts = problem.simulation.time_scale if time_scale is None else time_scale
    if not np.isfinite(ts) or ts <= 0:
        raise StudioInputError(f"time scale must be positive, got {ts!r}")
    played = motion.scaled_to_pga(pga_g).time_scaled(ts)
    dt = problem.sensors.dt
    samples = played.duration / dt
    if samples < 2:
        raise StudioInputError(f"{motion.name} played {ts:g}x faster lasts {played.duration:.3g} s, less than two "
                               f"samples of the {problem.sensors.sample_rate_hz:g} Hz loop: lower the time scale")
    if samples > MAX_SAMPLES:
        raise StudioInputError(f"{motion.name} played {ts:g}x faster lasts {played.duration:.4g} s, "
                               f"{samples:.3g} samples of the {problem.sensors.sample_rate_hz:g} Hz loop "
                               f"(at most {MAX_SAMPLES:,}): raise the time scale")
    return played


@dataclass
class CaseRun:
    """One earthquake case: the simulation and its ``results.json`` row (identification and
    :data:`studio.metrics.METRICS`)."""

    result: SimulationResult
    row: dict

    @property
    def metrics(self) -> dict[str, float]:
        """The case's metrics (:data:`studio.metrics.METRICS`), units in the names."""
        return {k: self.row[k] for k in METRICS}

    @property
    def per_floor(self) -> dict:
        """Per-level arrays (:data:`studio.metrics.FLOOR_METRICS`) with the ``levels`` and ``stories`` names."""
        return self.row["per_floor"]

    @property
    def per_damper(self) -> dict:
        """Per-damper arrays (:data:`studio.metrics.DAMPER_METRICS`) with the ``dampers`` names."""
        return self.row["per_damper"]

    @property
    def warnings(self) -> list[str]:
        """One message per flag of :data:`CHECKS` that the case raised."""
        return list(self.row.get("warnings", []))

    def require_finite(self) -> None:
        """Raise :class:`SolverError` if any metric is NaN or infinite (the simulation diverged)."""
        bad = [k for k in METRICS if k not in OPTIONAL_METRICS and not np.isfinite(self.row[k])]
        if bad:
            r = self.row
            raise SolverError(f"the simulation of {r['record']} at {r['pga_g']:g} g with {r['controller_spec']} "
                              f"diverged: {', '.join(bad[:3])}{' ...' if len(bad) > 3 else ''} not finite")

    def plot(self, path=None, title: str | None = None):
        """Time histories of the case (top-floor acceleration, base drift, voltage, force); saved
        to ``path`` (PNG/SVG) if given; returns the matplotlib figure."""
        from studio.simulation.figures import time_histories

        r = self.row
        return time_histories({r["controller"]: self.result}, path,
                              title or f"{r['record']} {r['pga_g']:g} g, played {r['time_scale']:g}x faster")


def run_case(problem: Problem, record: str | GroundMotion, pga_g: float, controller: str | Controller,
             time_scale: float | None = None, noise_seed: int | None = None, plant=None) -> CaseRun:
    """Simulate one earthquake case.

    Parameters
    ----------
    problem : the design problem (structure, damper, sensors, time scale)
    record : a packaged record name, an AT2 path or a :class:`~studio.excitation.GroundMotion`
    pga_g : peak ground acceleration the record is scaled to (g)
    controller : any :class:`~studio.controllers.base.Controller` (Python or generated C), or a
        spec string such as ``"passive:4"`` or ``"lpv"`` (:mod:`studio.controllers.registry`)
    time_scale : play the record this many times faster (default: the problem's)
    noise_seed : seeded sensor noise at the problem's levels; ``None`` for none
    plant : the "truth" plant (default: the problem's, without damper for ``without``)

    Returns
    -------
    CaseRun
        ``result`` (the simulation) and ``row`` (the results.json case keys: identification,
        :data:`studio.metrics.METRICS`, and the per-level and per-damper arrays under
        ``per_floor`` and ``per_damper``).

    Examples
    --------
    >>> import studio
    >>> run = studio.run_case(studio.load_problem(), "el-centro", 0.2, "passive:4")
    >>> round(run.metrics["peak_acc2_cm_s2"], 1)
    148.6
    """
    ctl = resolve(controller, problem) if isinstance(controller, str) else controller
    if not isinstance(ctl, Controller):
        raise StudioInputError(f"run_case: {controller!r} is not a controller (reset, step, name, kind, reads, "
                               "damper) nor a controller spec string")
    motion = prepare_motion(problem, record, pga_g, time_scale)
    plant = plant if plant is not None else build_plant(problem, damper=ctl.damper)
    result = simulate(problem, motion, ctl, plant=plant, noise_seed=noise_seed, pga_g=pga_g)
    name = record.name if isinstance(record, GroundMotion) else str(record)
    row = {"record": name, "pga_g": float(pga_g), "controller": ctl.kind,
           "controller_spec": controller if isinstance(controller, str) else ctl.name,
           "time_scale": float(problem.simulation.time_scale if time_scale is None else time_scale)}
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged run is reported, not warned about
        row.update(case_metrics(result, problem.structure.mass, [d.between for d in problem.dampers]))
        row.update(floor_metrics(result))
    shaker = check_shaker(motion, ShakerLimits(**problem.shaker) if problem.shaker else ShakerLimits())
    row["shaker_exceeded"] = list(shaker.exceeded)
    if not shaker.ok:
        row["shaker_message"] = shaker.message()
    row.update(case_checks(problem, ctl, motion, result, row, shaker))
    return CaseRun(result, row)


def case_checks(problem: Problem, controller: Controller, motion: GroundMotion, result: SimulationResult,
                row: dict, shaker, damper_peaks=None) -> dict:
    """The :data:`CHECKS` flags of a run, and a warning message for each one raised; for LPV
    controllers also the :data:`LPV_CHECKS`. ``damper_peaks``: each damper's peak displacement
    (m) when ``result`` has no state history (a batched run, :mod:`studio.simulation.batch`)."""
    warnings = []
    faults = int(result.info.get("controller_faults", 0))
    if faults:
        warnings.append(f"the controller's command was NaN or infinite (or a fault) at {faults} of "
                        f"{result.time.size} samples; 0 V was applied there")
    stroke_exceeded = False
    if controller.damper:
        q = np.asarray(result.states)[:problem.structure.n_dof]
        for k, d in enumerate(problem.dampers):
            i, j = d.between
            if damper_peaks is not None:
                peak = float(damper_peaks[k])
            else:
                peak = float(np.max(np.abs(q[j - 1] - (q[i - 1] if i > 0 else 0.0)))) if q.size else 0.0
            if peak > d.stroke_m:
                stroke_exceeded = True
                what = ("base drift" if problem.n_dampers == 1 and d.between == (0, 1)
                        else f"displacement of damper {d.name!r}")
                warnings.append(f"peak {what} {100 * peak:.3g} cm exceeds the damper's stroke "
                                f"+-{100 * d.stroke_m:.3g} cm")
    if not shaker.ok:
        warnings.append(shaker.message())
    requested = row["pga_g"] * G_ACC * 100.0
    ratio = float(row["peak_ground_acc_cm_s2"] / requested)
    shortfall = bool(ratio < 1.0 - PGA_SHORTFALL)
    if shortfall:
        warnings.append(f"played {row['time_scale']:g}x faster, the record has a sample interval of "
                        f"{motion.dt:.3g} s against the loop's {result.dt:g} s: the loop sees a peak of "
                        f"{row['peak_ground_acc_cm_s2']:.4g} cm/s^2, {100 * ratio:.0f} % of the requested "
                        f"{requested:.4g} cm/s^2 (lower the time scale)")
    rate_exceeded = None
    scheduling = getattr(controller, "scheduling", None)
    if scheduling is not None:
        rho = result.measurements[scheduling["channel"]]
        rate = np.abs(np.diff(rho)) / result.dt
        peak_rate = float(np.max(rate)) if rate.size else 0.0
        peak_rho = float(np.max(np.abs(rho))) if rho.size else 0.0
        over_rate, over_range = peak_rate > scheduling["rate_bound"], peak_rho > scheduling["rho_max"]
        rate_exceeded = bool(over_rate or over_range)
        if over_rate:
            warnings.append(f"the scheduling parameter changed at up to {peak_rate:.3g} m/s^2, beyond the design's "
                            f"rate bound {scheduling['rate_bound']:g} m/s^2 ({100 * np.mean(rate > scheduling['rate_bound']):.2g} "
                            "% of the samples): the LPV guarantees do not cover this run")
        if over_range:
            warnings.append(f"the scheduling parameter reached {peak_rho:.3g} m/s, beyond the design range "
                            f"+-{scheduling['rho_max']:g} m/s (clipped there)")
    out = {"controller_faults": faults, "stroke_exceeded": stroke_exceeded, "pga_played_ratio": ratio,
           "pga_shortfall": shortfall, "rate_bound_exceeded": rate_exceeded, "warnings": warnings}
    if scheduling is not None and "damper_velocity" in result.outputs:
        # the design's rate assumption on the true base velocity (the scheduling check above uses
        # the measured one): was it true in this run?
        from studio.synthesis.rate import rate_assumption

        out.update(rate_assumption(result, scheduling["rate_bound"]).row())
        out["design_verified"] = bool(getattr(controller, "design_verified", True))
    return out
