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

The names below are loaded on first use (``import studio`` itself reads no numerical library,
so the command line starts, and answers a Ctrl-C, at once); ``from studio import run_case`` and
``studio.run_case`` work as usual.
"""

__version__ = "0.2.0"

from typing import TYPE_CHECKING

from studio.errors import SolverError, StudioError, StudioInputError

#: the public names and the module that owns each (loaded when the name is first used)
_OWNERS = {
    "check": "api", "controller": "api", "generate_c": "api", "load_c": "api", "lpv_controller": "api",
    "reproduce": "api", "run_study": "api", "tune_lpv": "api",
    "semi_active_bound": "bound",
    "CasadiController": "controllers.base", "Controller": "controllers.base", "PythonController": "controllers.base",
    "design_clipped_optimal": "controllers.clipped_optimal",
    "GroundMotion": "excitation", "load_record": "excitation",
    "identify": "identification", "load_csv": "identification", "simulate_experiment": "identification",
    "METRICS": "metrics",
    "Problem": "problem", "load_problem": "problem",
    "run_case": "simulation", "simulate": "simulation",
    "design_lpv": "synthesis", "design_lpv_h2": "synthesis",
}


def _owner(module: str):
    # plain imports, one per owner (no importlib between studio's modules)
    if module == "api":
        from studio import api as m
    elif module == "bound":
        from studio import bound as m
    elif module == "controllers.base":
        from studio.controllers import base as m
    elif module == "controllers.clipped_optimal":
        from studio.controllers import clipped_optimal as m
    elif module == "excitation":
        from studio import excitation as m
    elif module == "identification":
        from studio import identification as m
    elif module == "metrics":
        from studio import metrics as m
    elif module == "problem":
        from studio import problem as m
    elif module == "simulation":
        from studio import simulation as m
    else:
        from studio import synthesis as m
    return m


def __getattr__(name: str):
    if name not in _OWNERS:
        raise AttributeError(f"module 'studio' has no attribute {name!r}")
    value = getattr(_owner(_OWNERS[name]), name)
    globals()[name] = value  # once loaded, an ordinary attribute
    return value


def __dir__():
    return sorted(set(globals()) | set(_OWNERS))


if TYPE_CHECKING:  # what the lazy names are, for type checkers and the API documentation
    from studio.api import check, controller, generate_c, load_c, lpv_controller, reproduce, run_study, tune_lpv
    from studio.bound import semi_active_bound
    from studio.controllers.base import CasadiController, Controller, PythonController
    from studio.controllers.clipped_optimal import design_clipped_optimal
    from studio.excitation import GroundMotion, load_record
    from studio.identification import identify, load_csv, simulate_experiment
    from studio.metrics import METRICS
    from studio.problem import Problem, load_problem
    from studio.simulation import run_case, simulate
    from studio.synthesis import design_lpv, design_lpv_h2

__all__ = [
    "CasadiController", "Controller", "GroundMotion", "METRICS", "Problem", "PythonController", "SolverError",
    "StudioError", "StudioInputError", "check", "controller", "design_clipped_optimal", "design_lpv", "design_lpv_h2",
    "generate_c", "identify", "load_c", "load_csv", "load_problem", "load_record", "lpv_controller", "reproduce",
    "run_case", "run_study", "semi_active_bound", "simulate", "simulate_experiment", "tune_lpv",
]
