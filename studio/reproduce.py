"""``studio reproduce``: the paper end to end on a problem (default: the paper's testbed).

Sections run in data-flow order: damper identification, the time-scale fit, the passive
voltage sweep (Fig. 3), the LPV design, the four earthquake cases for every available
controller (Tables I-II, Figs. 4-5), then sections that build on those (robustness, code
generation, NMPC). A section whose module is not part of this installation is skipped and
listed under ``skipped``. Writes ``results.json``, ``table1.csv``, ``table2.csv`` (and ``.txt``),
and PNG figures into the output directory.
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from pathlib import Path

import numpy as np

from studio import __version__, baselines, paper, report
from studio.controllers.registry import known_kinds
from studio.fileio import json_default
from studio.metrics import j_indices
from studio.problem import Problem, load_problem
from studio.runner import run_case

#: (results.json key, module with ``reproduce_section``), run before the cases
DESIGN_SECTIONS = (("identification", "studio.identify"), ("lpv", "studio.synthesis"))
#: run after the cases
LATER_SECTIONS = (("robustness", "studio.robustness"), ("codegen", "studio.codegen"), ("nmpc", "studio.nmpc_report"))
#: controllers of Tables I-II, in row order, as registry specs (lpv gets its design file)
TABLE_CONTROLLERS = ("without", f"passive:{paper.PASSIVE_VOLTAGE_V:g}", "lpv", "lpv_no_aw", "lpv_paper",
                     "clipped_optimal", "nmpc_ipopt", "nmpc_rti")


def log(msg: str) -> None:
    print(f"[studio] {msg}", file=sys.stderr, flush=True)


def _section_module(name: str):
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name == name:
            return None
        raise


#: left out of ``--quick``: IPOPT at every sample runs in a Python loop (minutes for the four cases)
SLOW_CONTROLLERS = ("nmpc_ipopt",)


def table_controllers(out: Path, quick: bool = False) -> list[str]:
    kinds = set(known_kinds())
    specs = []
    for spec in TABLE_CONTROLLERS:
        kind = spec.split(":")[0]
        if kind not in kinds or (quick and kind in SLOW_CONTROLLERS):
            continue
        if kind in ("lpv", "lpv_no_aw") and (out / "lpv_design.json").exists():
            spec = f"{kind}:{out / 'lpv_design.json'}"
        specs.append(spec)
    return specs


def run_sections(sections, problem, out, quick, results, timings) -> None:
    for key, module_name in sections:
        module = _section_module(module_name)
        if module is None or not hasattr(module, "reproduce_section"):
            results["skipped"].append(key)
            continue
        log(f"{key} ...")
        t0 = time.perf_counter()
        results[key] = module.reproduce_section(problem, out, quick)
        timings[key] = round(time.perf_counter() - t0, 3)
        log(f"{key} done in {timings[key]:.1f} s")


def reproduce(problem: Problem | str | Path | None = None, out: str | Path = "results", quick: bool = False) -> dict:
    """Run everything available for ``problem`` and write results into ``out``; returns results."""
    problem = problem if isinstance(problem, Problem) else load_problem(problem)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    results: dict = {"studio_version": __version__, "problem": problem.name, "problem_source": problem.source,
                     "quick": quick, "time_scale": problem.simulation.time_scale, "skipped": []}
    timings: dict[str, float] = {}

    run_sections(DESIGN_SECTIONS, problem, out, quick, results, timings)

    log("time-scale fit of the without-damper rows ...")
    t0 = time.perf_counter()
    candidates = np.arange(3.0, 7.01, 0.5 if quick else 0.25)
    fit = baselines.fit_time_scale(problem, candidates)
    results["time_scale_fit"] = fit.as_dict() | {"used": problem.simulation.time_scale}
    report.figure_time_scale_fit(fit, out / "time_scale_fit.png")
    timings["time_scale_fit"] = round(time.perf_counter() - t0, 3)
    log(f"best time scale {fit.best:g} (residual {fit.best_residual:.3f}); problem uses {problem.simulation.time_scale:g}")

    log("passive voltage sweep (Fig. 3) ...")
    t0 = time.perf_counter()
    voltages = (0, 2, 4, 6, 8) if quick else None
    sweep = baselines.passive_sweep(problem, voltages=voltages, progress=True)
    results["passive_sweep"] = sweep.as_dict()
    report.figure_passive_sweep(sweep, out / "fig3_passive_sweep.png")
    timings["passive_sweep"] = round(time.perf_counter() - t0, 3)

    specs = table_controllers(out, quick)
    log(f"earthquake cases: {len(paper.CASES)} cases x {len(specs)} controllers ({', '.join(specs)})")
    t0 = time.perf_counter()
    cases, runs = [], {}
    for record, g in paper.CASES:
        for spec in specs:
            run = run_case(problem, record, g, spec)
            cases.append(run.row)
            runs[(record, g, run.row["controller"])] = run.result
            log(f"  {record} {g:g} g {run.row['controller']:>16}: peak acc2 {run.row['peak_acc2_cm_s2']:7.1f} cm/s^2, "
                f"peak drift {run.row['peak_drift_cm']:.3f} cm")
    mass = problem.structure.mass
    for row in cases:
        ref = runs.get((row["record"], row["pga_g"], "without"))
        if ref is not None and row["controller"] != "without":
            row["j_indices"] = j_indices(runs[(row["record"], row["pga_g"], row["controller"])], ref, mass)
    results["cases"] = cases
    timings["cases"] = round(time.perf_counter() - t0, 3)
    results["paper"] = paper.as_dict()

    run_sections(LATER_SECTIONS, problem, out, quick, results, timings)

    t1, t2 = report.table1(cases), report.table2(cases)
    report.write_csv(t1, out / "table1.csv")
    report.write_csv(t2, out / "table2.csv")
    (out / "table1.txt").write_text("TABLE I: maximum responses (simulated vs paper)\n" + report.text_table(t1) + "\n")
    (out / "table2.txt").write_text(
        "TABLE II: RMS responses (simulated vs paper)\n" + report.text_table(t2) + "\n"
        "Simulated RMS values are over the record itself; the paper's ground row implies a longer averaging window\n"
        "(0.87x the record RMS for El Centro, 0.61x for Northridge): see docs/baselines.md.\n")
    runs[("northridge", 0.7, "passive_0v")] = run_case(problem, "northridge", 0.7, "passive:0").result
    _figures(runs, cases, out)
    timings["total"] = round(time.perf_counter() - t_start, 3)
    results["timings_s"] = timings
    (out / "results.json").write_text(json.dumps(results, indent=2, default=json_default))
    log(f"wrote {out / 'results.json'}, table1.csv, table2.csv and figures in {timings['total']:.1f} s")
    return results


def _figures(runs: dict, cases: list[dict], out: Path) -> None:
    def pick(record, g, names):
        return {report.CONTROLLER_LABELS.get(n, n): runs[(record, g, n)] for n in names if (record, g, n) in runs}

    report.figure_time_histories(pick("northridge", 0.7, ["passive_0v", "lpv"]), out / "fig4_northridge_0.7g.png",
                                 "Northridge 0.7 g: 0 V passive and LPV")
    report.figure_time_histories(pick("el-centro", 0.6, ["without", "lpv"]), out / "fig5_el_centro_0.6g.png",
                                 "El Centro 0.6 g")
    report.bar_comparison(cases, "peak_acc2_cm_s2", out / "peak_acc2_comparison.png", "peak 2nd-floor acc. (cm/s$^2$)")
    report.bar_comparison(cases, "peak_drift_cm", out / "peak_drift_comparison.png", "peak base drift (cm)")
