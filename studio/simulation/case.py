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
from studio.errors import StudioInputError
from studio.excitation import GroundMotion, ShakerLimits, check_shaker, load_record
from studio.metrics import METRICS, case_metrics
from studio.problem import Problem
from studio.simulation.simulate import SimulationResult, build_plant, simulate


def prepare_motion(problem: Problem, record: str | GroundMotion, pga_g: float, time_scale: float | None = None) -> GroundMotion:
    """The table motion of a case: a packaged name, an AT2 path or a motion; scaled, time-scaled."""
    if not np.isfinite(pga_g) or pga_g <= 0:
        raise StudioInputError(f"pga must be a positive number of g, got {pga_g!r}")
    motion = record if isinstance(record, GroundMotion) else load_record(record)
    ts = problem.simulation.time_scale if time_scale is None else time_scale
    if not np.isfinite(ts) or ts <= 0:
        raise StudioInputError(f"time scale must be positive, got {ts!r}")
    return motion.scaled_to_pga(pga_g).time_scaled(ts)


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
        ``result`` (the simulation) and ``row`` (the results.json case keys and more metrics).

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
    row.update(case_metrics(result))
    shaker = check_shaker(motion, ShakerLimits(**problem.shaker) if problem.shaker else ShakerLimits())
    row["shaker_exceeded"] = list(shaker.exceeded)
    if not shaker.ok:
        row["shaker_message"] = shaker.message()
    return CaseRun(result, row)
