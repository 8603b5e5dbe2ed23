"""``studio reproduce``: the paper end to end on a problem (default: the paper's testbed).

Sections run in data-flow order: damper identification (the identified damper flows on into
every design), the LPV design, the time-scale fit (where the problem has the paper's cases), the
passive voltage sweeps (Fig. 3 and one per case), the problem's ``[[cases]]`` for every
controller of the tables (Tables I-II, Figs. 4-5), then sections that build on those
(robustness, code generation, NMPC). Every closed loop runs once (:class:`~studio.paper.runs.RunCache`);
designs come from the design cache when a verified one is stored. One progress display on
stderr shows the section, its bar and ETA (``quiet`` for none).

Writes into the output folder: ``index.html`` (the report: tables, figures with captions, what
to take from each section), ``results.json``, ``table1.csv``, ``table2.csv`` (and ``.txt``),
the per-floor tables ``table_floors.csv`` (and ``.txt``), ``records.csv``,
``robustness.csv``/``.txt``, the PNG figures, ``lpv_design.json`` and the generated C in ``c/``.

A problem's ``[reproduce]`` table chooses the controllers (with labels), the sections and the
published numbers to compare with: ``problems/dyke1996_three_story.toml`` runs Dyke et al.
(1996)'s four rows (uncontrolled, passive-off, passive-on, clipped-optimal) on its cases only,
and sets the per-floor peaks beside the paper's Table 2 (:mod:`studio.paper.floors`); its
``index.html`` is the per-floor report of :func:`studio.paper.floors.write_page`.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import signal
import sys
import time
from pathlib import Path

import numpy as np

from studio import __version__
from studio.errors import StudioInputError
from studio.fileio import check_output_dir, json_default, staged_dir
from studio.bound.section import bound_section
from studio.metrics import benchmark_indices, j_indices
from studio.paper import baselines, codegen, floors, frontier, identification, lpv, nmpc, report, robustness
from studio.paper import published as paper
from studio.paper.controllers import SLOW_CONTROLLERS, table_controllers
from studio.paper.runs import RunCache
from studio.problem import REPRODUCE_SECTIONS, Problem, load_problem
from studio.report.labels import case_name, controller_name
from studio.report.progress import Progress
from studio.simulation.case import prepare_motion

#: where the controllers' damper comes from (see :func:`reproduce`)
DESIGN_DAMPERS = ("identified", "nominal")

#: in the order they run: the slow loops (on worker processes since the start) are collected
#: after the sections that do not need them
SECTIONS = ("identification", "LPV design", "time-scale fit", "passive sweeps", "closed loops", "robustness",
            "code generation", "NMPC (IPOPT) closed loops", "bound", "NMPC comparison", "report")


#: results.json ``timings_s`` keys (kept from before the progress display) -> its sections
TIMING_KEYS = {"identification": ("identification",), "lpv": ("LPV design",), "time_scale_fit": ("time-scale fit",),
               "passive_sweep": ("passive sweeps",), "cases": ("closed loops", "NMPC (IPOPT) closed loops"),
               "robustness": ("robustness",), "codegen": ("code generation",), "nmpc": ("NMPC comparison",),
               "bound": ("bound",), "report": ("report",)}


def timings(times: dict[str, float]) -> dict:
    """``timings_s``: the seconds of each results.json section (same keys as before) and of each
    progress section (``sections``)."""
    out = {key: round(sum(times.get(s, 0.0) for s in names), 3) for key, names in TIMING_KEYS.items()
           if any(s in times for s in names)}
    out["sections"] = {k: round(v, 3) for k, v in times.items()}
    return out


def _samples(problem: Problem, record: str, g: float) -> int:
    m = prepare_motion(problem, record, g)
    return int(round(m.duration / problem.sensors.dt)) + 1


def _python_loop(problem: Problem, design_problem: Problem, spec: str, record: str, g: float):
    """One closed loop of a Python-loop controller, in a worker process: (row, result, log,
    wall seconds, CPU seconds)."""
    from studio.controllers.registry import resolve
    from studio.simulation.case import run_case

    controller = resolve(spec, design_problem)
    t0, c0 = time.perf_counter(), time.process_time()
    run = run_case(problem, record, g, controller)
    log = {k: list(v) for k, v in getattr(controller, "log", {}).items()}
    return run, log, time.perf_counter() - t0, time.process_time() - c0


def _quiet_worker(parent: int) -> None:
    """A loop worker leaves Ctrl-C to the parent (which stops the pool): no tracebacks from it;
    and it ends itself when the parent is gone (killed outright, it cannot stop the pool)."""
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _say_loop(prog, record: str, g: float, spec: str, row: dict, seconds: float) -> None:
    prog.note(f"  {case_name(record, g)} {controller_name(spec)}: peak top-floor acc. "
              f"{row['peak_acc2_cm_s2']:.1f} cm/s², in {seconds:.1f} s")


class _SlowLoops:
    """The closed loops of the controllers that run in a Python loop (IPOPT at every sample: a
    minute per case), started on worker processes as soon as the design problem is known, so
    that they run while this process does the other sections; :meth:`collect` waits for them.

    It takes all processors but one (the one this process keeps for the other sections), at
    most one per loop; on a one-processor machine the loops run in :meth:`collect`, here, with
    the progress bar moving every 100 samples."""

    def __init__(self, problem: Problem, design_problem: Problem, specs: list[str], pairs):
        self.problem, self.design_problem, self.specs, self.pairs = problem, design_problem, list(specs), list(pairs)
        cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        self.workers = min(len(self.specs) * len(self.pairs), cpus - 1)
        self.pool, self.futures = None, {}
        if self.workers >= 1 and self.specs:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self.pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                            initializer=_quiet_worker, initargs=(os.getpid(),))
            self.futures = {self.pool.submit(_python_loop, problem, design_problem, spec, record, g): (spec, record, g)
                            for spec in self.specs for record, g in self.pairs}

    def collect(self, cache: RunCache, prog) -> dict:
        """Put every loop into ``cache``; the controllers' logs per (record, pga)."""
        if self.pool is None:
            return self._here(cache, prog)
        from concurrent.futures import as_completed

        prog.note(f"  {len(self.futures)} {', '.join(map(controller_name, self.specs))} closed loops on "
                  f"{self.workers} process{'es' if self.workers > 1 else ''}, in the background since the design "
                  "problem was known")
        logs = {}
        for fut in as_completed(self.futures):
            spec, record, g = self.futures[fut]
            run, log, seconds, cpu = fut.result()
            run.row["controller_spec"] = spec
            cache.put(record, g, spec, run, seconds, cpu)
            logs[(record, g)] = log
            prog.advance(_samples(self.problem, record, g))
            _say_loop(prog, record, g, spec, run.row, seconds)
        self.close()
        return logs

    def _here(self, cache: RunCache, prog) -> dict:
        logs = {}
        for spec in self.specs:
            for record, g in self.pairs:
                holder = {}

                def wrap(controller):
                    holder["c"] = nmpc.TickingController(controller, prog.advance)
                    return holder["c"]

                cache.case(record, g, spec, wrap=wrap)
                logs[(record, g)] = {k: list(v) for k, v in holder["c"].log.items()}
                _say_loop(prog, record, g, spec, cache.case(record, g, spec).row, cache.seconds(record, g, spec))
        return logs

    def close(self) -> None:
        """Stop the workers (at once: after an interrupt or an error their loops are not needed)."""
        if self.pool is not None:
            for proc in list(getattr(self.pool, "_processes", {}).values()):
                proc.terminate()
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None


def reproduce(problem: Problem | str | Path | None = None, out: str | Path = "results", quick: bool = False,
              design_damper: str | None = None, quiet: bool = False) -> dict:
    """Run the paper's pipeline on ``problem`` (default: the paper's testbed) and write the
    results into ``out``: ``index.html``, ``results.json``, ``table1.csv``/``table2.csv`` (and
    ``.txt``), the per-floor tables ``table_floors.csv``/``.txt``, figures.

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
    quiet : no progress display

    Returns
    -------
    dict
        The contents of ``results.json``.

    The run is written into a staging folder beside ``out`` and moved to ``out`` when it is
    complete (:func:`studio.fileio.staged_dir`): ``out`` holds one complete run, and an
    interrupted run leaves ``out`` as it was and a ``<out>.incomplete-*`` folder that says so.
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
    target = check_output_dir(out)
    # written into a staging folder beside the target, moved into place only when complete
    with staged_dir(target, "reproduce run") as work:
        results = _reproduce_into(problem, work, quick, design_damper, quiet)
    if not quiet:
        print(f"[studio] moved the complete run to {target}", file=sys.stderr, flush=True)
    return results


def _progress_sections(sections, fit_time_scale: bool, quick: bool, slow: bool, single_damper: bool = True) -> list[str]:
    """The progress display's sections of a run of the :data:`~studio.problem.REPRODUCE_SECTIONS`
    ``sections``."""
    out = []
    for name in SECTIONS:
        keys = [k for k, names in TIMING_KEYS.items() if name in names]
        key = keys[0] if keys else name
        if key in REPRODUCE_SECTIONS and key not in sections:
            continue
        if name == "time-scale fit" and not fit_time_scale:
            continue
        if name == "NMPC (IPOPT) closed loops" and (quick or not slow):
            continue
        if name == "bound" and (quick or not single_damper or "cases" not in sections):
            continue
        out.append(name)
    return out


def _label(row: dict) -> str:
    return row.get("label", row["controller"])


def _reproduce_into(problem: Problem, out: Path, quick: bool, design_damper: str, quiet: bool) -> dict:
    t_start = time.perf_counter()
    cpu_start = time.process_time()
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_children0 = r0.ru_utime + r0.ru_stime  # compilers, the C timing harness
    spec = problem.reproduce
    wanted = spec.sections or REPRODUCE_SECTIONS
    #: the paper's own pipeline: its Tables I-II, every section, the paper's report page
    paper_run = not spec.controllers and set(REPRODUCE_SECTIONS) <= set(wanted)
    results: dict = {"studio_version": __version__, "problem": problem.name, "problem_source": problem.source,
                     "quick": quick, "time_scale": problem.simulation.time_scale, "skipped": [],
                     "sections": [sec for sec in REPRODUCE_SECTIONS if sec in wanted]}
    pairs = [(c.record, c.pga_g) for c in problem.cases]
    fit_time_scale = "time_scale_fit" in wanted and set(paper.CASES) <= set(pairs)  # fit to the paper's rows

    def table_specs() -> list[tuple[str | None, str]]:
        return list(spec.controllers) or [(None, s) for s in table_controllers(out, quick)]

    labelled = table_specs()
    slow_any = any(s.split(":")[0] in SLOW_CONTROLLERS for _, s in labelled) or not spec.controllers
    sections = _progress_sections(wanted, fit_time_scale, quick, slow_any, problem.n_dampers == 1)
    prog = Progress("reproduce --quick" if quick else "reproduce", sections, quiet=quiet)
    with prog.captured(), contextlib.ExitStack() as stack:
        fit = None
        if "identification" in wanted:
            prog.start("identification", 2, "experiments")
            results["identification"], fit = identification.identify_testbed(problem, out, quick, progress=prog)
        else:
            results["skipped"].append("identification")
        design_problem = fit.into(problem) if design_damper == "identified" else problem
        results["design_damper"] = {"source": design_damper, "model": design_problem.damper.model,
                                    "params": dict(design_problem.damper.params)}
        prog.note(f"controllers are designed on the {design_damper} damper ({design_problem.damper.model}: "
                  + ", ".join(f"{k} = {v:.4g}" for k, v in design_problem.damper.params.items())
                  + "); every closed loop runs on the problem's own damper")
        cache = RunCache(problem, design_problem)
        # the slow loops need only the design problem: they run while the sections below do
        slow_loops = _SlowLoops(problem, design_problem, [s for _, s in labelled if s.split(":")[0] in SLOW_CONTROLLERS]
                                if "cases" in wanted else [], pairs)
        stack.callback(slow_loops.close)

        if "lpv" in wanted:
            prog.start("LPV design", 1, "designs")
            results["lpv"] = lpv.reproduce_section(problem, out, quick, design_problem, progress=prog)
            labelled = table_specs()  # with the LPV design file now written
        else:
            results["skipped"].append("lpv")
        specs = [s for _, s in labelled]

        if fit_time_scale:
            candidates = np.arange(3.0, 7.01, 0.5 if quick else 0.25)
            prog.start("time-scale fit", len(candidates), "time scales")
            fit_ts = baselines.fit_time_scale(problem, candidates, progress=prog)
            results["time_scale_fit"] = fit_ts.as_dict() | {"used": problem.simulation.time_scale}
            report.figure_time_scale_fit(fit_ts, out / "time_scale_fit.png")
            prog.note(f"best time scale {fit_ts.best:g} (residual {fit_ts.best_residual:.3f}); "
                      f"the problem uses {problem.simulation.time_scale:g}")
        else:
            results["skipped"].append("time_scale_fit")

        if "passive_sweep" in wanted:
            plan = problem.sweep_plan()
            voltages = (0, 2, 4, 6, 8) if quick and not spec.controllers else None
            n_sweep = len(plan.pga_g) * len(voltages or plan.voltages_v)
            whole_volts = int(problem.damper.v_max) + 1
            prog.start("passive sweeps", n_sweep + len(pairs) * whole_volts, "closed loops")
            sweep = baselines.passive_sweep(problem, voltages=voltages, progress=prog,
                                            runner=lambda rec, g, s: cache.case(rec, g, s))
            results["passive_sweep"] = sweep.as_dict()
            report.figure_passive_sweep(sweep, out / "fig3_passive_sweep.png")
            for record, g in pairs:
                nmpc.best_passive(problem, cache, record, g, progress=prog)
            results["passive_by_case"] = report.passive_by_case(problem, cache, pairs)
        else:
            results["skipped"].append("passive_sweep")

        ipopt_logs: dict = {}
        cases, runs = [], {}
        if "cases" in wanted:
            fast = [s for s in specs if s.split(":")[0] not in SLOW_CONTROLLERS]
            prog.start("closed loops", len(pairs) * len(fast), "closed loops")
            if spec.controllers:
                prog.note(f"earthquake cases: {len(pairs)} cases x {len(labelled)} controllers "
                          f"({', '.join(label or controller_name(s) for label, s in labelled)})")
            for record, g in pairs:
                for sp in fast:
                    cache.case(record, g, sp)
                    prog.advance()

        if "robustness" in wanted:
            prog.start("robustness", robustness.n_loops(problem, out, quick), "closed loops")
            results["robustness"] = robustness.reproduce_section(problem, out, quick, design_problem, cache=cache,
                                                                 progress=prog)
        else:
            results["skipped"].append("robustness")

        rti_codegen = None
        if "codegen" in wanted:
            prog.start("code generation", len(codegen.section_specs(out)) + ("nmpc" in wanted), "controllers")
            results["codegen"] = codegen.reproduce_section(problem, out, quick, design_problem, cache=cache,
                                                           progress=prog)
            if "nmpc" in wanted:
                rti = cache.controller("nmpc_rti")
                rti_codegen = codegen.codegen_report(
                    problem, rti, out / "c" / "nmpc_rti", name="nmpc_rti", quick=quick,
                    log=lambda msg: prog.note(f"codegen: {msg}"),
                    python_run=cache.case("el-centro", 0.6, "nmpc_rti", noise_seed=1).result,
                    python_seconds=cache.seconds("el-centro", 0.6, "nmpc_rti", noise_seed=1))
                prog.advance()
        else:
            results["skipped"].append("codegen")

        if "cases" in wanted:  # the slow loops, then every case's row
            slow = [s for s in specs if s.split(":")[0] in SLOW_CONTROLLERS]
            if slow:
                prog.start("NMPC (IPOPT) closed loops", sum(_samples(problem, r, g) for r, g in pairs) * len(slow),
                           "samples")
                ipopt_logs.update(slow_loops.collect(cache, prog))
            for record, g in pairs:
                for label, sp in labelled:
                    run = cache.case(record, g, sp)
                    run.require_finite()
                    for w in run.warnings:
                        prog.note(f"  warning: {case_name(record, g)} {label or controller_name(sp)}: {w}")
                    row = dict(run.row)
                    if label is not None:
                        row["label"] = label
                    cases.append(row)
                    runs[(record, g, _label(row))] = run.result
            mass = problem.structure.mass
            without = {(r["record"], r["pga_g"]): r for r in cases if r["controller"] == "without"}
            for row in cases:
                ref = without.get((row["record"], row["pga_g"]))
                if ref is not None and row["controller"] != "without":
                    row["j_indices"] = {**j_indices(runs[(row["record"], row["pga_g"], _label(row))],
                                                    runs[(ref["record"], ref["pga_g"], _label(ref))], mass),
                                        **benchmark_indices(row, ref)}
            if "bound" in wanted and not quick and problem.n_dampers == 1:
                prog.start("bound", len(pairs), "cases")
                # the bound at each controller's drift, interpolated on each case's five-point curve
                # (solved once: later runs read the solves from the cache)
                results["bound"] = bound_section(problem, out, cases=cases, solve_each=False, progress=prog)
            elif "bound" in wanted:
                results["skipped"].append("bound")
                prog.note("bound: skipped (" + ("--quick" if quick else "several dampers") + ")")
            if problem.n_dampers == 1:
                results["frontier"] = frontier.frontier_section(problem, cases, out, results.get("bound"))
        else:
            results["skipped"].append("cases")
        results["cases"] = cases
        if not spec.controllers:
            results["paper"] = paper.as_dict()
        if spec.published:
            results["published"] = {"source": spec.source, "comparison": floors.comparison(cases, spec.published)}

        if "nmpc" in wanted:
            prog.start("NMPC comparison", 0, "solves and loops")
            results["nmpc"] = nmpc.reproduce_section(problem, out, quick, design_problem, cache=cache, progress=prog,
                                                     codegen=rti_codegen, ipopt_log=ipopt_logs.get(("el-centro", 0.6)))
        else:
            results["skipped"].append("nmpc")

        prog.start("report", 1, "pages")
        if cases:
            if not spec.controllers:
                report.write_tables(cases, out)
            floors.write_tables(problem, cases, out)
        results["records"] = report.record_table(problem, pairs, out)
        results["controllers"] = report.design_summaries(specs, cache, results)
        results["closed_loops"] = cache.stats()
        results["summary"] = report.summary(results)
        results["timings_s"] = timings(prog.times)
        results["timings_s"]["sections_cpu"] = {k: round(v, 3) for k, v in prog.cpu_times.items()}
        if paper_run:
            figures = report.figures(problem, cache, cases, results, out)
        else:
            figures = floors.figures(problem, runs, cases, out) if cases else {}
        results["figures"] = figures
        results["timings_s"]["total"] = round(time.perf_counter() - t_start, 3)
        results["timings_s"]["cpu_total"] = round(time.process_time() - cpu_start, 3)
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        results["timings_s"]["cpu_children"] = round(children.ru_utime + children.ru_stime - cpu_children0, 3)
        results["report"] = "index.html"
        head = ("studio_version", "problem", "problem_source", "quick", "time_scale", "summary", "report")
        results = {**{k: results[k] for k in head}, **{k: v for k, v in results.items() if k not in head}}
        (out / "results.json").write_text(json.dumps(results, indent=2, default=json_default))
        if paper_run:
            from studio.paper.page import write_page

            write_page(results, out)
        else:
            floors.write_page(problem, results, out)
        prog.advance()
    prog.close()
    s = results["closed_loops"]
    prog.note(f"wrote {out / 'index.html'}, results.json, tables and {len(figures)} figures in "
              f"{time.perf_counter() - t_start:.1f} s; {s['closed_loops_run']} closed loops, "
              f"{s['reused']} requests reused ({s['seconds_saved']:.1f} s wall, {s['cpu_seconds_saved']:.1f} s CPU saved)")
    return results
