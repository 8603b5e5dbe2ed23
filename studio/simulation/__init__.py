"""Closed-loop simulation: the compiled sampled loop and the earthquake case built on it.

:func:`simulate` runs a controller against a plant on a table motion (already scaled);
:func:`run_case` is one earthquake case (record -> scaled, time-scaled motion -> controller ->
simulation -> metrics), the unit that ``studio simulate``, ``studio reproduce`` and studies share.
"""

from studio.simulation.case import CaseRun, prepare_motion, run_case
from studio.simulation.simulate import SimulationResult, build_plant, simulate

__all__ = ["CaseRun", "SimulationResult", "build_plant", "prepare_motion", "run_case", "simulate"]
