"""``studio reproduce``: the paper end to end on a problem (default: the paper's testbed).

Sections run in data-flow order: damper identification (the identified damper flows on into
every design), the LPV design, the time-scale fit (where the problem has the paper's cases), the
passive voltage sweep (Fig. 3), the problem's ``[[cases]]`` for every controller of the tables
(Tables I-II, Figs. 4-5), then sections that build on those (robustness, code generation,
NMPC). Writes ``results.json``, ``table1.csv``, ``table2.csv`` (and ``.txt``),
and PNG figures into the output directory.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from studio import __version__
from studio.controllers.registry import resolve
from studio.errors import StudioInputError
from studio.paper import baselines, codegen, frontier, identification, lpv, nmpc, report, robustness
from studio.paper import published as paper
from studio.paper.controllers import table_controllers
from studio.fileio import json_default
from studio.metrics import j_indices
from studio.problem import Problem, load_problem
from studio.simulation.case import run_case

#: where the controllers' damper comes from (see :func:`reproduce`)
DESIGN_DAMPERS = ("identified", "nominal")


def log(msg: str) -> None:
    print(f"[studio] {msg}", file=sys.stderr, flush=True)


def _timed(key: str, timings: dict, fn, *args, **kw):
    log(f"{key} ...")
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    timings[key] = round(time.perf_counter() - t0, 3)
    log(f"{key} done in {timings[key]:.1f} s")
    return out


def reproduce(problem: Problem | str | Path | None = None, out: str | Path = "results", quick: bool = False,
              design_damper: str = "identified") -> dict:
    """Run the paper's pipeline on ``problem`` (default: the paper's testbed) and write the
    results into ``out``: ``results.json``, ``table1.csv``/``table2.csv`` (and ``.txt``), figures.

    Parameters
    ----------
    problem : a :class:`~studio.problem.Problem`, a problem file, or ``None`` for the paper's testbed
    out : output folder
    quick : coarser grids, fewer starts and samples, no IPOPT-in-the-loop NMPC (a fast check)
    design_damper : ``"identified"`` (default): the controllers are designed on the damper the
        identification section identifies (the problem with ``fit.into(problem)``), while every
        closed loop runs on the problem's own damper; ``"nominal"``: designed on the problem's damper

    Returns
    -------
    dict
        The contents of ``results.json``.
    """
    problem = problem if isinstance(problem, Problem) else load_problem(problem)
    if design_damper not in DESIGN_DAMPERS:
        raise StudioInputError(f"design_damper must be one of {', '.join(DESIGN_DAMPERS)}, got {design_damper!r}")
    if not problem.cases:
        raise StudioInputError(f"{problem.source}: the problem has no [[cases]] to reproduce")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    results: dict = {"studio_version": __version__, "problem": problem.name, "problem_source": problem.source,
                     "quick": quick, "time_scale": problem.simulation.time_scale, "skipped": []}
    timings: dict[str, float] = {}

    results["identification"], fit = _timed("identification", timings, identification.identify_testbed,
                                            problem, out, quick)
    design_problem = fit.into(problem) if design_damper == "identified" else problem
    results["design_damper"] = {"source": design_damper, "model": design_problem.damper.model,
                                "params": dict(design_problem.damper.params)}
    log(f"controllers are designed on the {design_damper} damper ({design_problem.damper.model}: "
        + ", ".join(f"{k} = {v:.4g}" for k, v in design_problem.damper.params.items())
        + "); every closed loop runs on the problem's own damper")
    results["lpv"] = _timed("lpv", timings, lpv.reproduce_section, problem, out, quick, design_problem)

    pairs = [(c.record, c.pga_g) for c in problem.cases]
    if set(paper.CASES) <= set(pairs):  # the fit is to the paper's without-damper rows
        log("time-scale fit of the without-damper rows ...")
        t0 = time.perf_counter()
        candidates = np.arange(3.0, 7.01, 0.5 if quick else 0.25)
        fit_ts = baselines.fit_time_scale(problem, candidates)
        results["time_scale_fit"] = fit_ts.as_dict() | {"used": problem.simulation.time_scale}
        report.figure_time_scale_fit(fit_ts, out / "time_scale_fit.png")
        timings["time_scale_fit"] = round(time.perf_counter() - t0, 3)
        log(f"best time scale {fit_ts.best:g} (residual {fit_ts.best_residual:.3f}); "
            f"problem uses {problem.simulation.time_scale:g}")
    else:
        results["skipped"].append("time_scale_fit")

    log("passive voltage sweep (Fig. 3) ...")
    t0 = time.perf_counter()
    voltages = (0, 2, 4, 6, 8) if quick else None
    sweep = baselines.passive_sweep(problem, voltages=voltages, progress=True)
    results["passive_sweep"] = sweep.as_dict()
    report.figure_passive_sweep(sweep, out / "fig3_passive_sweep.png")
    timings["passive_sweep"] = round(time.perf_counter() - t0, 3)

    specs = table_controllers(out, quick)
    log(f"earthquake cases: {len(pairs)} cases x {len(specs)} controllers ({', '.join(specs)})")
    t0 = time.perf_counter()
    controllers = {spec: resolve(spec, design_problem) for spec in specs}
    cases, runs = [], {}
    for record, g in pairs:
        for spec, controller in controllers.items():
            run = run_case(problem, record, g, controller)
            run.row["controller_spec"] = spec
            cases.append(run.row)
            runs[(record, g, run.row["controller"])] = run.result
            log(f"  {record} {g:g} g {run.row['controller']:>16}: peak acc2 {run.row['peak_acc2_cm_s2']:7.1f} cm/s^2, "
                f"peak drift {run.row['peak_drift_cm']:.3f} cm")
    mass = problem.structure.mass
    for row in cases:
        ref = runs.get((row["record"], row["pga_g"], "without"))
        if ref is not None and row["controller"] != "without":
            row["j_indices"] = j_indices(runs[(row["record"], row["pga_g"], row["controller"])], ref, mass)
    results["frontier"] = frontier.frontier_section(problem, cases, out)
    results["cases"] = cases
    timings["cases"] = round(time.perf_counter() - t0, 3)
    results["paper"] = paper.as_dict()

    for key, section in (("robustness", robustness.reproduce_section), ("codegen", codegen.reproduce_section),
                         ("nmpc", nmpc.reproduce_section)):
        results[key] = _timed(key, timings, section, problem, out, quick, design_problem)

    t1, t2 = report.table1(cases), report.table2(cases)
    report.write_csv(t1, out / "table1.csv")
    report.write_csv(t2, out / "table2.csv")
    (out / "table1.txt").write_text("TABLE I: maximum responses (simulated vs paper)\n" + report.text_table(t1) + "\n")
    (out / "table2.txt").write_text(
        "TABLE II: RMS responses (simulated vs paper)\n" + report.text_table(t2) + "\n"
        "Simulated RMS values are over the record itself; the paper's ground row implies a longer averaging window\n"
        "(0.87x the record RMS for El Centro, 0.61x for Northridge): see docs/baselines.md.\n")
    _figures(problem, runs, cases, out)
    timings["total"] = round(time.perf_counter() - t_start, 3)
    results["timings_s"] = timings
    (out / "results.json").write_text(json.dumps(results, indent=2, default=json_default))
    log(f"wrote {out / 'results.json'}, table1.csv, table2.csv and figures in {timings['total']:.1f} s")
    return results


def _figure_name(prefix: str, record: str, g: float) -> str:
    return f"{prefix}_{record.replace('-', '_')}_{g:g}g.png"


def _figures(problem: Problem, runs: dict, cases: list[dict], out: Path) -> None:
    """Fig. 4: the last case, 0 V passive and LPV; Fig. 5: the strongest case of the first
    record, without damper and LPV (for the paper's testbed: Northridge 0.7 g, El Centro 0.6 g)."""
    def pick(record, g, names):
        return {report.CONTROLLER_LABELS.get(n, n): runs[(record, g, n)] for n in names if (record, g, n) in runs}

    last = problem.cases[-1]
    first = max((c for c in problem.cases if c.record == problem.cases[0].record), key=lambda c: c.pga_g)
    runs[(last.record, last.pga_g, "passive_0v")] = run_case(problem, last.record, last.pga_g, "passive:0").result
    report.figure_time_histories(pick(last.record, last.pga_g, ["passive_0v", "lpv"]),
                                 out / _figure_name("fig4", last.record, last.pga_g),
                                 f"{report.case_label(last.record, last.pga_g)}: 0 V passive and LPV")
    report.figure_time_histories(pick(first.record, first.pga_g, ["without", "lpv"]),
                                 out / _figure_name("fig5", first.record, first.pga_g),
                                 report.case_label(first.record, first.pga_g))
    report.bar_comparison(cases, "peak_acc2_cm_s2", out / "peak_acc2_comparison.png", "peak 2nd-floor acc. (cm/s$^2$)")
    report.bar_comparison(cases, "peak_drift_cm", out / "peak_drift_comparison.png", "peak base drift (cm)")
