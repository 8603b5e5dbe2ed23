"""The designer's API: one way through the studio, from damper data to a controller in C.

Everything here is re-exported by :mod:`studio`; each function is a thin, documented entry
into the module that owns the concept. A session::

    import studio

    problem = studio.load_problem()                              # the paper's testbed
    exp = studio.simulate_experiment(problem)                    # or studio.load_csv("lab.csv")
    fit = studio.identify(exp.signals, problem=problem)          # IPOPT, multi-start
    problem = fit.into(problem)                                  # design on the identified damper
    ctl = studio.lpv_controller(problem)                         # synthesis + verification
    run = studio.run_case(problem, "el-centro", 0.6, ctl)        # one earthquake case
    run.metrics["peak_acc2_cm_s2"], run.plot("lpv.png")
    studio.generate_c(ctl, problem, "out/c")                     # C99 for the 500 Hz loop
    c_run = studio.run_case(problem, "el-centro", 0.6, studio.load_c("out/c", problem))

Heavy layers (code generation, studies, the paper) are imported when first called, so
``import studio`` stays quick.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studio.controllers.base import Controller
from studio.problem import Problem, default_problem


def controller(spec: str, problem: Problem | None = None) -> Controller:
    """A controller from its spec string, designed for ``problem`` (default: the paper's testbed).

    Specs: ``without``, ``passive:V``, ``lpv[:FILE]``, ``lpv_no_aw[:FILE]``, ``lpv_h2[:FILE]``,
    ``clipped_optimal[:FILE]``, ``nmpc_rti[:option=value,...]``, ``nmpc_ipopt``, ``c:DIR``
    (see :mod:`studio.controllers.registry`).

    Examples
    --------
    >>> import studio
    >>> studio.controller("passive:4").voltage_v
    4.0
    """
    from studio.controllers.registry import resolve

    return resolve(spec, problem if problem is not None else default_problem())


def lpv_controller(problem: Problem | None = None, design=None, antiwindup: bool = True):
    """The runtime LPV controller (Tustin tables, scheduling on the measured base velocity,
    anti-windup) of ``design``, or of the problem's default design (synthesised and verified on
    first use, then cached per problem).

    Parameters
    ----------
    problem : default the paper's testbed
    design : an :class:`~studio.synthesis.LPVDesign` (e.g. from :func:`design_lpv`), or a path
        to a saved design file
    antiwindup : the observer-based anti-windup for the 0-``v_max`` saturation
    """
    from studio.controllers import lpv

    problem = problem if problem is not None else default_problem()
    if isinstance(design, (str, Path)):
        design = lpv.load_design(design)
    return lpv.controller_for(problem, design, antiwindup=antiwindup, name="lpv" if antiwindup else "lpv_no_aw")


def check(problem: Problem | str | Path | None = None) -> dict:
    """What the studio makes of a problem, before anything is designed: the structure (levels,
    masses, natural frequencies and damping ratios, how the sampled loop resolves it), the
    dampers (model, the levels each connects, limits, force scale), the sensors (channels with
    their noise, filter and rate; the velocities derived; what a controller sees) and, for each
    controller kind, ``"ok"`` or why it would refuse the problem. ``studio check`` prints it.

    Examples
    --------
    >>> import studio
    >>> report = studio.check()
    >>> [round(f, 2) for f in report["structure"]["frequencies_hz"]], report["controllers"]["lpv"]
    ([2.08, 5.48, 9.01], 'ok')
    """
    from studio.controllers.registry import requirements
    from studio.models.dampers import force_capacity, make_damper
    from studio.models.sensors import SensorModel
    from studio.models.structure import ShearBuilding
    from studio.problem import load_problem

    problem = problem if isinstance(problem, Problem) else load_problem(problem)
    st = problem.structure
    sb = ShearBuilding.from_spec(st)
    modes = sb.modal()
    levels = ("ground",) + st.levels
    sensors = SensorModel(problem.sensors)
    spec = problem.sensors
    return {
        "problem": problem.name, "source": problem.source,
        "structure": {"kind": st.kind, "levels": list(st.levels), "stories": list(st.stories),
                      "mass_kg": np.diag(st.mass).tolist(), "frequencies_hz": modes.frequencies_hz.tolist(),
                      "damping_ratios": modes.damping_ratios.tolist(),
                      "loop": sb.loop_resolution(spec.sample_rate_hz, problem.simulation.substeps).as_dict()},
        "dampers": [{"name": d.name, "model": d.model,
                     "between": [levels[i] for i in d.between] if d.between is not None else None,
                     "v_max": d.v_max, "stroke_m": d.stroke_m,
                     "force_capacity_n": force_capacity(make_damper(d.model, d.params), d.v_max, d.stroke_m),
                     "min_substeps": make_damper(d.model, d.params).min_substeps} for d in problem.dampers],
        "sensors": {"sample_rate_hz": spec.sample_rate_hz,
                    "channels": [{"name": c.name, "measure": c.quantity, "noise": spec.noise_level(c),
                                  "lowpass_hz": spec.cutoff(c), "sample_rate_hz": c.sample_rate_hz or spec.sample_rate_hz}
                                 for c in sensors.channels],
                    "velocities": [{"name": v.name, "dampers": [problem.dampers[j].name for j in v.dampers]}
                                   for v in sensors.layout.velocities],
                    "measurements": list(sensors.measurement_names)},
        "controllers": requirements(problem),
    }


def generate_c(controller: Controller, problem: Problem, out_dir: str | Path, real: str = "double", name=None):
    """Generate the C99 of ``controller`` on ``problem``'s sensors into ``out_dir`` (sources,
    header, Makefile, CMakeLists.txt, example main, ``controller.json``); returns the
    :class:`~studio.codegen.GeneratedCode`. See :func:`studio.codegen.generate`."""
    from studio.codegen import generate

    return generate(controller, problem, out_dir, name=name, real=real)


def load_c(directory: str | Path, problem: Problem | None = None) -> Controller:
    """The generated C in ``directory``, built with the strict flags and loaded through ctypes,
    as a controller interchangeable with the Python one (it reads the raw sensor channels)."""
    from studio.codegen import load_generated

    return load_generated(directory, problem if problem is not None else default_problem())


def run_study(spec, out: str | Path, scheduler: str | None = None, **kwargs):
    """Run a study (a spec file or a :class:`~studio.study.StudySpec`) on Dask into ``out``;
    resumable. See :func:`studio.study.run_study`."""
    from studio.study import load_spec
    from studio.study import run_study as _run

    spec = load_spec(spec) if isinstance(spec, (str, Path)) else spec
    return _run(spec, out, scheduler=scheduler, **kwargs)


def tune_lpv(problem: Problem | None = None, train=None, budget: int = 200, out_dir: str | Path = "tune-lpv",
             validation=None, seed: int = 0, workers: int | None = None, statistic: str = "median+q80", **kwargs):
    """Tune the problem's ``[design.lpv]`` settings by closed-loop optimisation, then validate.

    CMA-ES over the LPV design's free choices (weights' gains, corners and damping, modal
    channel, noise weight, eps, scheduling range and rate bound, back-off); every candidate is
    synthesised, certified (an uncertified design is an infeasible candidate) and run over the
    training suite on Dask; the objective is a robust statistic of the peak 2nd-floor
    acceleration over the passive frontier at the same drift. Resumable: candidates are stored in
    ``out_dir``. The best is then judged on ``validation`` (other seeds, plus the problem's
    cases). See :func:`studio.tuning.tune` and :mod:`studio.tuning`.

    Parameters
    ----------
    problem : default the paper's testbed (its ``[design.lpv]`` is the start point)
    train, validation : suite specs (``"n=40,seed=1000,pga=0.2/0.3/0.4/0.5,at2=DIR"``) or suites
    budget : candidates to evaluate, the start point included
    out_dir : the store, ``history.csv``, ``convergence.png``, ``pareto.png``, ``validation.md``,
        ``tuning.json``
    workers : local Dask workers (``0``: in this process)
    statistic : ``median``, ``q80``, ``cvar20`` or ``median+q80``

    Returns
    -------
    studio.tuning.TuningResult
        ``best`` (values, figures, certificate), ``table`` (the tuned ``[design.lpv]``),
        ``history``, ``validation`` (train and validation figures, the markdown table).
    """
    from studio.tuning import tune
    from studio.tuning.validate import validate_result

    problem = problem if problem is not None else default_problem()
    result = tune("lpv", problem, train=train, budget=budget, out_dir=out_dir, seed=seed, workers=workers,
                  statistic=statistic, **kwargs)
    validate_result(result, problem, validation, statistic)
    return result


def reproduce(problem=None, out: str | Path = "results", quick: bool = False, design_damper: str | None = None):
    """Reproduce the paper end to end on ``problem`` into ``out`` (see
    :func:`studio.paper.reproduce.reproduce`; a problem's ``[reproduce]`` table chooses the
    controllers, the sections and the published numbers); returns the contents of ``results.json``."""
    from studio.paper.reproduce import reproduce as _reproduce

    return _reproduce(problem, out, quick=quick, design_damper=design_damper)
