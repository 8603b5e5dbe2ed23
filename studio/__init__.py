"""studio: semi-active MR-damper control of base-isolated structures, centred on CasADi.

One way through, each stage consuming the last (SI units inside, cm and cm/s^2 in tables)::

    problem file -> Problem -> identify (IPOPT) -> fit.into(problem) -> design_lpv / lpv_controller
      -> run_case (compiled closed loop, metrics) -> generate_c -> load_c -> run_case again
      -> run_study (Dask) / reproduce (the paper end to end)

A designer's session::

    import studio

    problem = studio.load_problem()                         # the paper's testbed
    fit = studio.identify(studio.simulate_experiment(problem).signals, problem=problem)
    problem = fit.into(problem)                             # design on the identified damper
    ctl = studio.lpv_controller(problem)                    # synthesised, verified, tabulated
    run = studio.run_case(problem, "el-centro", 0.6, ctl)   # or a spec: "passive:4", "lpv", ...
    studio.generate_c(ctl, problem, "out/c")
    c_run = studio.run_case(problem, "el-centro", 0.6, studio.load_c("out/c", problem))

The packages, in the order data flows: :mod:`studio.models` (dampers, structure, sensors,
plant, as CasADi expressions), :mod:`studio.problem` and :mod:`studio.settings` (the problem
and its design settings, as data), :mod:`studio.excitation`, :mod:`studio.identification`,
:mod:`studio.synthesis`, :mod:`studio.controllers` (runtimes), :mod:`studio.simulation`,
:mod:`studio.metrics`, :mod:`studio.bound` (the clairvoyant limit of semi-active control),
:mod:`studio.codegen`, :mod:`studio.study`, :mod:`studio.paper`
(everything specific to the reference paper), :mod:`studio.cli`.
"""

__version__ = "0.2.0"

from studio.api import check, controller, generate_c, load_c, lpv_controller, reproduce, run_study, tune_lpv
from studio.bound import semi_active_bound
from studio.controllers.base import CasadiController, Controller, PythonController
from studio.controllers.clipped_optimal import design_clipped_optimal
from studio.errors import SolverError, StudioError, StudioInputError
from studio.excitation import GroundMotion, load_record
from studio.identification import identify, load_csv, simulate_experiment
from studio.metrics import METRICS
from studio.problem import Problem, load_problem
from studio.simulation import run_case, simulate
from studio.synthesis import design_lpv

__all__ = [
    "CasadiController", "Controller", "GroundMotion", "METRICS", "Problem", "PythonController", "SolverError",
    "StudioError", "StudioInputError", "check", "controller", "design_clipped_optimal", "design_lpv", "generate_c",
    "identify", "load_c", "load_csv", "load_problem", "load_record", "lpv_controller", "reproduce", "run_case",
    "run_study", "semi_active_bound", "simulate", "simulate_experiment", "tune_lpv",
]
