"""``studio reproduce``: the paper end to end on a problem (default: the paper's testbed).

Sections run in data-flow order: damper identification (the identified damper flows on into
every design), the LPV design, the time-scale fit (where the problem has the paper's cases), the
passive voltage sweep (Fig. 3), the problem's ``[[cases]]`` for every controller of the tables
(Tables I-II, Figs. 4-5), then sections that build on those (robustness, code generation,
NMPC). Writes ``results.json``, ``table1.csv``, ``table2.csv`` (and ``.txt``), the per-floor
tables ``table_floors.csv`` (and ``.txt``) and PNG figures into the output directory.

A problem's ``[reproduce]`` table chooses the controllers (with labels), the sections and the
published numbers to compare with: ``problems/dyke1996_three_story.toml`` runs Dyke et al.
(1996)'s four rows (uncontrolled, passive-off, passive-on, clipped-optimal) on its cases only,
and sets the per-floor peaks beside the paper's Table 2 (:mod:`studio.paper.floors`).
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
from studio.paper import baselines, codegen, floors, identification, lpv, nmpc, report, robustness
from studio.paper import published as paper
from studio.paper.controllers import table_controllers
from studio.fileio import json_default
from studio.metrics import benchmark_indices, j_indices
from studio.problem import REPRODUCE_SECTIONS, Problem, load_problem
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
              design_damper: str | None = None) -> dict:
    """Run the paper's pipeline on ``problem`` (default: the paper's testbed) and write the
    results into ``out``: ``results.json``, ``table1.csv``/``table2.csv`` (and ``.txt``), the
    per-floor tables ``table_floors.csv``/``.txt``, figures.

    What runs comes from the problem's ``[reproduce]`` table (:class:`~studio.problem.ReproduceSpec`):
    its controllers (default: the paper's Tables I-II), its sections (default: all of
    :data:`~studio.problem.REPRODUCE_SECTIONS`) and the published numbers the per-floor tables
    are set beside.

    Parameters
    ----------
    problem : a :class:`~studio.problem.Problem`, a problem file, or ``None`` for the paper's testbed
    out : output folder
    quick : coarser grids, fewer starts and samples, no IPOPT-in-the-loop NMPC (a fast check)
    design_damper : ``"identified"``: the controllers are designed on the damper the
        identification section identifies (the problem with ``fit.into(problem)``), while every
        closed loop runs on the problem's own damper; ``"nominal"``: designed on the problem's
        damper; ``None`` (default): the problem's ``[reproduce] design_damper``, else
        ``"identified"`` when the identification section runs

    Returns
    -------
    dict
        The contents of ``results.json``.
    """
    problem = problem if isinstance(problem, Problem) else load_problem(problem)
    spec = problem.reproduce
    sections = spec.sections or REPRODUCE_SECTIONS
    design_damper = design_damper or spec.design_damper or ("identified" if "identification" in sections
                                                            else "nominal")
    if design_damper not in DESIGN_DAMPERS:
        raise StudioInputError(f"design_damper must be one of {', '.join(DESIGN_DAMPERS)}, got {design_damper!r}")
    if design_damper == "identified" and "identification" not in sections:
        raise StudioInputError(f"{problem.source}: design_damper = 'identified' needs the 'identification' section")
    if not problem.cases:
        raise StudioInputError(f"{problem.source}: the problem has no [[cases]] to reproduce")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    results: dict = {"studio_version": __version__, "problem": problem.name, "problem_source": problem.source,
                     "quick": quick, "time_scale": problem.simulation.time_scale, "skipped": [],
                     "sections": [sec for sec in REPRODUCE_SECTIONS if sec in sections]}
    timings: dict[str, float] = {}

    fit = None
    if "identification" in sections:
        results["identification"], fit = _timed("identification", timings, identification.identify_testbed,
                                                problem, out, quick)
    else:
        results["skipped"].append("identification")
    design_problem = fit.into(problem) if design_damper == "identified" else problem
    results["design_damper"] = {"source": design_damper, "model": design_problem.damper.model,
                                "params": dict(design_problem.damper.params)}
    log(f"controllers are designed on the {design_damper} damper ({design_problem.damper.model}: "
        + ", ".join(f"{k} = {v:.4g}" for k, v in design_problem.damper.params.items())
        + "); every closed loop runs on the problem's own damper")
    if "lpv" in sections:
        results["lpv"] = _timed("lpv", timings, lpv.reproduce_section, problem, out, quick, design_problem)
    else:
        results["skipped"].append("lpv")

    pairs = [(c.record, c.pga_g) for c in problem.cases]
    if "time_scale_fit" in sections and set(paper.CASES) <= set(pairs):  # the fit is to the paper's without-damper rows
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

    if "passive_sweep" in sections:
        log("passive voltage sweep (Fig. 3) ...")
        t0 = time.perf_counter()
        voltages = (0, 2, 4, 6, 8) if quick and not spec.controllers else None
        sweep = baselines.passive_sweep(problem, voltages=voltages, progress=True)
        results["passive_sweep"] = sweep.as_dict()
        report.figure_passive_sweep(sweep, out / "fig3_passive_sweep.png")
        timings["passive_sweep"] = round(time.perf_counter() - t0, 3)
    else:
        results["skipped"].append("passive_sweep")

    labelled = list(spec.controllers) or [(None, s) for s in table_controllers(out, quick)]
    log(f"earthquake cases: {len(pairs)} cases x {len(labelled)} controllers ({', '.join(s for _, s in labelled)})")
    t0 = time.perf_counter()
    controllers = [(label, sp, resolve(sp, design_problem)) for label, sp in labelled]
    cases, runs = [], {}
    for record, g in pairs:
        for label, sp, controller in controllers:
            run = run_case(problem, record, g, controller)
            run.row["controller_spec"] = sp
            if label is not None:
                run.row["label"] = label
            cases.append(run.row)
            runs[(record, g, label or run.row["controller"])] = run.result
            log(f"  {record} {g:g} g {label or run.row['controller']:>16}: peak acc2 {run.row['peak_acc2_cm_s2']:7.1f} "
                f"cm/s^2, peak drift {run.row['peak_drift_cm']:.3f} cm")
    mass = problem.structure.mass
    without = next((label or c.kind for label, _, c in controllers if c.kind == "without"), None)
    by_case = {(r["record"], r["pga_g"]): r for r in cases if r["controller"] == "without"}
    for row in cases:
        key = (row["record"], row["pga_g"], row.get("label", row["controller"]))
        ref = runs.get((row["record"], row["pga_g"], without)) if without is not None else None
        if ref is not None and row["controller"] != "without":
            row["j_indices"] = {**j_indices(runs[key], ref, mass),
                                **benchmark_indices(row, by_case[(row["record"], row["pga_g"])])}
    results["cases"] = cases
    timings["cases"] = round(time.perf_counter() - t0, 3)
    if not spec.controllers:
        results["paper"] = paper.as_dict()
    if spec.published:
        results["published"] = {"source": spec.source, "comparison": floors.comparison(cases, spec.published)}

    for key, section in (("robustness", robustness.reproduce_section), ("codegen", codegen.reproduce_section),
                         ("nmpc", nmpc.reproduce_section)):
        if key in sections:
            results[key] = _timed(key, timings, section, problem, out, quick, design_problem)
        else:
            results["skipped"].append(key)

    floors.write_tables(problem, cases, out)
    if spec.controllers:
        floors.figures(problem, runs, cases, out)
    else:
        t1, t2 = report.table1(cases), report.table2(cases)
        report.write_csv(t1, out / "table1.csv")
        report.write_csv(t2, out / "table2.csv")
        (out / "table1.txt").write_text("TABLE I: maximum responses (simulated vs paper)\n" + report.text_table(t1)
                                        + "\n")
        (out / "table2.txt").write_text(
            "TABLE II: RMS responses (simulated vs paper)\n" + report.text_table(t2) + "\n"
            "Simulated RMS values are over the record itself; the paper's ground row implies a longer averaging window\n"
            "(0.87x the record RMS for El Centro, 0.61x for Northridge): see docs/baselines.md.\n")
        _figures(problem, runs, cases, out)
    timings["total"] = round(time.perf_counter() - t_start, 3)
    results["timings_s"] = timings
    (out / "results.json").write_text(json.dumps(results, indent=2, default=json_default))
    log(f"wrote {out / 'results.json'}, the tables and figures in {timings['total']:.1f} s")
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
