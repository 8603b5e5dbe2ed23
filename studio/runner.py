"""Run one earthquake case: record -> scaled motion -> controller -> simulation -> metrics.

The CLI's ``simulate``, ``reproduce`` and studies all go through :func:`run_case`, so a case
means the same everywhere: the record scaled to ``pga_g`` at its recorded time scale, then
played ``time_scale`` times faster (the problem's default unless given).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.controllers.registry import ControllerSetup, resolve
from studio.errors import StudioInputError
from studio.excitation import GroundMotion, ShakerLimits, check_shaker, load_record
from studio.metrics import case_metrics
from studio.problem import Problem
from studio.simulate import SimulationResult, build_plant, simulate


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
    result: SimulationResult
    row: dict


def run_case(problem: Problem, record: str | GroundMotion, pga_g: float, controller: str | ControllerSetup,
             time_scale: float | None = None, noise_seed: int | None = None, plant=None) -> CaseRun:
    """Simulate one case; ``row`` has the results.json case keys and more metrics."""
    setup = resolve(controller, problem) if isinstance(controller, str) else controller
    motion = prepare_motion(problem, record, pga_g, time_scale)
    plant = plant if plant is not None else build_plant(problem, damper=setup.damper)
    result = simulate(problem, motion, setup.controller, plant=plant, noise_seed=noise_seed, pga_g=pga_g)
    name = record.name if isinstance(record, GroundMotion) else str(record)
    row = {"record": name, "pga_g": float(pga_g), "controller": setup.name,
           "controller_spec": controller if isinstance(controller, str) else setup.controller.name,
           "time_scale": float(problem.simulation.time_scale if time_scale is None else time_scale)}
    row.update(case_metrics(result))
    bound = getattr(setup.controller, "design_rate_bound", None)
    if bound is not None:  # an LPV controller: was its design's rate assumption true here?
        from studio.synthesis.rate import rate_assumption

        row.update(rate_assumption(result, bound).row())
        row["design_verified"] = bool(getattr(setup.controller, "design_verified", True))
    shaker = check_shaker(motion, ShakerLimits(**problem.shaker) if problem.shaker else ShakerLimits())
    row["shaker_exceeded"] = list(shaker.exceeded)
    if not shaker.ok:
        row["shaker_message"] = shaker.message()
    return CaseRun(result, row)
