"""The ``nmpc`` section of ``results.json``: the NMPC controllers beside passive damping, the
clipped-optimal and the LPV controller, on the same four cases and the same sensors.

:func:`reproduce_section` returns (all accelerations in cm/s^2, drifts in cm, times in us or ms
as the key says):

* ``settings``: the NMPC design (:class:`~studio.controllers.nmpc.NMPCSettings`) with the
  interval and horizon in seconds;
* ``closed_loop``: per case and controller the table metrics, the realised NMPC cost per sample
  (:func:`realised_cost_per_step`) and the ratios to passive 4 V; the best constant voltage of
  the case found in hindsight and the RTI's ratios to it;
* ``cost_per_step``: on El Centro 0.6 g (the first :data:`QUICK_SECONDS` s in quick mode), the
  RTI's plan against IPOPT's optimum of the same problem from the same estimate at every
  ``stride``-th sample (relative excess of the NMPC cost), the two closed loops' realised cost,
  and IPOPT's solve times;
* ``robustness``: the same controllers with Spencer's Bouc-Wen damper as the truth plant and,
  separately, with the problem's sensor noise; ratios to each controller's nominal run;
* ``codegen``: :func:`studio.paper.codegen.codegen_report` for the RTI (sources in ``out_dir/c/nmpc_rti``:
  sizes, static RAM, C-vs-Python equality, float build, C timing of the step).

Every closed loop comes from the run's :class:`~studio.paper.runs.RunCache`: the table loops,
the passive sweeps and the robustness loops the sections before ran are not run again.

Figures: ``nmpc_el_centro_0.6g.png`` (time histories), ``nmpc_robustness.png``.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import casadi as ca
import numpy as np

from studio.paper import published as paper
from studio.controllers.base import Controller
from studio.errors import StudioError
from studio.excitation import GroundMotion
from studio.metrics import case_metrics
from studio.problem import Problem
from studio.simulation.case import prepare_motion
from studio.simulation.simulate import SimulationResult, simulate
from studio.simulation.variants import PlantVariant

#: seconds of El Centro 0.6 g (at the problem's time scale) for the IPOPT comparisons in quick mode
QUICK_SECONDS = 2.0
TABLE_KEYS = ("peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm", "rms_drift_cm")


def realised_cost_per_step(result: SimulationResult, settings, problem: Problem) -> float:
    """The NMPC stage cost along a closed-loop response, averaged over the samples: the
    objective the NMPC minimises, applied to what happened (any controller)."""
    a2 = result["acc_floor2"] / settings.acc_scale_m_s2
    xb = result["drift_base"]
    s = problem.damper.stroke_m
    hinge = np.maximum(0.0, np.abs(xb) - s) / s
    dv = np.diff(np.concatenate([[0.0], result.voltage])) / problem.damper.v_max
    cost = 0.5 * a2**2 + settings.drift_weight * (xb / settings.drift_scale_m) ** 2 \
        + settings.stroke_weight * hinge**2 + 0.5 * settings.rate_weight * dv**2
    return float(np.mean(cost))



class TickingController:
    """A Python-loop controller that reports to a progress display every ``every`` samples (the
    IPOPT loop runs for minutes) and keeps its ``log`` of the last run (IPOPT's solve times)."""

    def __init__(self, inner: Controller, tick, every: int = 100):
        self.inner, self.tick, self.every = inner, tick, every
        self.name, self.kind, self.reads, self.damper = inner.name, inner.kind, inner.reads, inner.damper
        self._k = 0

    def reset(self) -> None:
        self.inner.reset()
        self._k = 0

    def step(self, inputs) -> float:
        v = self.inner.step(inputs)
        self._k += 1
        if self._k % self.every == 0:
            self.tick(self.every)
        return v

    @property
    def log(self) -> dict:
        return getattr(self.inner, "log", {})


def comparison_specs(out_dir: Path) -> list[str]:
    """Registry specs beside the NMPC: passive 4 V, clipped-optimal, LPV (its design file from
    the ``lpv`` section when there is one) when installed."""
    from studio.paper.controllers import table_controllers

    return [s for s in table_controllers(out_dir) if s != "without" and not s.startswith("nmpc_")]


def _segment(problem: Problem, record: str, pga_g: float, seconds: float | None) -> GroundMotion:
    m = prepare_motion(problem, record, pga_g)
    if seconds is None:
        return m
    return GroundMotion(m.name, m.dt, m.acc[:round(seconds / m.dt)], m.source)


def _row(result: SimulationResult, settings, problem) -> dict:
    m = case_metrics(result)
    return {**{k: m[k] for k in TABLE_KEYS}, "peak_voltage_v": m["peak_voltage_v"],
            "mean_voltage_v": m["mean_voltage_v"],
            "realised_cost_per_step": realised_cost_per_step(result, settings, problem)}


def _cases(problem: Problem) -> list[tuple[str, float]]:
    return [(c.record, c.pga_g) for c in problem.cases]


def best_passive(problem: Problem, cache, record: str, g: float, progress=None) -> tuple[int, dict]:
    """The constant voltage (whole volts, 0 to ``v_max``) with the lowest peak top-floor
    acceleration in the case, and the peak by voltage (cm/s^2); every loop through ``cache``."""
    passive = {}
    for v in range(int(problem.damper.v_max) + 1):
        passive[v] = cache.case(record, g, f"passive:{v}").row["peak_acc2_cm_s2"]
        if progress is not None:
            progress.advance()
    return min(passive, key=passive.get), passive


def closed_loop_section(problem: Problem, names: dict[str, str], settings, cache) -> dict:
    """Nominal closed loops of the problem's cases; ``names``: row name -> registry spec. Every
    loop comes from ``cache`` (run by the sections before, or now)."""
    rows, best = [], []
    for record, g in _cases(problem):
        v_best, passive = best_passive(problem, cache, record, g)
        ref = _row(cache.case(record, g, f"passive:{paper.PASSIVE_VOLTAGE_V:g}").result, settings, problem)
        best_row = _row(cache.case(record, g, f"passive:{v_best}").result, settings, problem)
        for name, spec in names.items():
            run = cache.case(record, g, spec)
            row = _row(run.result, settings, problem)
            row.update({"record": record, "pga_g": g, "controller": name,
                        "seconds": cache.seconds(record, g, spec)})
            for k in TABLE_KEYS + ("realised_cost_per_step",):
                row[f"{k}_vs_passive_4v"] = row[k] / ref[k]
                row[f"{k}_vs_best_passive"] = row[k] / best_row[k]
            rows.append(row)
        best.append({"record": record, "pga_g": g, "best_passive_v": v_best, "peak_acc2_by_voltage": passive})
    return {"rows": rows, "best_passive": best}


def cost_per_step_section(problem: Problem, rti, ipopt, quick: bool, cache=None, ipopt_log: dict | None = None,
                          progress=None) -> tuple[dict, dict]:
    """RTI against IPOPT on El Centro 0.6 g; returns the section and the two results.

    Full runs take both closed loops from ``cache`` (the table's) and IPOPT's solve times from
    ``ipopt_log`` (the log of that loop); quick runs simulate the first :data:`QUICK_SECONDS`."""
    seconds = QUICK_SECONDS if quick else None
    stride = 10 if quick else 5
    if cache is not None and not quick:
        r_rti = cache.case("el-centro", 0.6, "nmpc_rti").result
    else:
        r_rti = simulate(problem, _segment(problem, "el-centro", 0.6, seconds), rti, pga_g=0.6)
    rep = rti.replay(r_rti.measurements)
    m, ip = rti.model, ipopt
    n = r_rti.time.size
    ks = np.arange(int(0.1 * n), n, stride)  # skip the first samples at rest
    if progress is not None:
        progress.add(len(ks))
    excess, costs = [], []
    for k in ks:
        z, vp, plan = rep["z_filt"][:, k], rep["v_prev"][k], rep["plan"][:, k]
        j_rti = float(m.objective(ca.DM(z[:m.nx]), z[rti.estimator.i_ag], z[rti.estimator.i_dF], plan, vp))
        _, _, stats, _, j_opt = ip.solve(z, vp, plan)
        if stats["success"]:
            excess.append((j_rti - j_opt) / max(j_opt, 1e-12))
            costs.append((j_rti, j_opt))
        if progress is not None:
            progress.advance()
    excess = np.array(excess)
    if cache is not None and not quick and ipopt_log is not None:
        r_ip = cache.case("el-centro", 0.6, "nmpc_ipopt").result
        t_ip, log = cache.seconds("el-centro", 0.6, "nmpc_ipopt"), ipopt_log
    else:
        t0 = time.perf_counter()
        r_ip = simulate(problem, _segment(problem, "el-centro", 0.6, seconds), ip, pga_g=0.6)
        t_ip, log = time.perf_counter() - t0, ip.log
    solve = np.array(log["solve_s"]) * 1e3
    st = np.array(log["status"])
    settings = rti.settings
    section = {
        "record": "el-centro", "pga_g": 0.6, "seconds": float(n * problem.sensors.dt), "samples": int(n),
        "same_state": {"samples_compared": int(excess.size), "stride": stride,
                       "relative_excess_median": float(np.median(excess)),
                       "relative_excess_p95": float(np.percentile(excess, 95)),
                       "relative_excess_max": float(np.max(excess)),
                       "mean_cost_rti": float(np.mean([c[0] for c in costs])),
                       "mean_cost_ipopt": float(np.mean([c[1] for c in costs]))},
        "realised_cost_per_step": {"nmpc_rti": realised_cost_per_step(r_rti, settings, problem),
                                   "nmpc_ipopt": realised_cost_per_step(r_ip, settings, problem)},
        "rti_status_counts": {str(s): int(np.sum(rep["status"] == s)) for s in (0, 1, 2, 3)},
        "ipopt_status_counts": {str(s): int(np.sum(st == s)) for s in (0, 1, 2)},
        "ipopt_solve_ms": {"median": float(np.median(solve)), "p99": float(np.percentile(solve, 99)),
                           "max": float(solve.max())},
        "ipopt_iterations_median": float(np.median(log["iterations"])),
        "ipopt_loop_s": t_ip,
        "voltage_difference_v": {"rms": float(np.sqrt(np.mean((r_rti.voltage - r_ip.voltage) ** 2))),
                                 "median": float(np.median(np.abs(r_rti.voltage - r_ip.voltage)))},
        "metrics": {"nmpc_rti": _row(r_rti, settings, problem), "nmpc_ipopt": _row(r_ip, settings, problem)},
    }
    return section, {"nmpc_rti": r_rti, "nmpc_ipopt": r_ip}


#: robustness scenarios of the section: name -> (plant variant, noise seed)
ROBUSTNESS = {"bouc_wen": (PlantVariant(damper_model="bouc-wen"), None), "noise": (PlantVariant(), 1)}


def robustness_section(problem: Problem, names: dict[str, str], settings, nominal_rows: list[dict], cache,
                       progress=None) -> dict:
    """Bouc-Wen truth damper and sensor noise, for the compiled controllers (loops through ``cache``)."""
    nominal = {(r["record"], r["pga_g"], r["controller"]): r for r in nominal_rows}
    rows = []
    for scenario, (variant, seed) in ROBUSTNESS.items():
        for record, g in _cases(problem):
            for name, spec in names.items():
                row = _row(cache.case(record, g, spec, variant=variant, noise_seed=seed).result, settings, problem)
                ref = nominal[(record, g, name)]
                row.update({"scenario": scenario, "record": record, "pga_g": g, "controller": name})
                for k in TABLE_KEYS:
                    row[f"{k}_vs_nominal"] = row[k] / ref[k]
                rows.append(row)
                if progress is not None:
                    progress.advance()
    summary = []
    for scenario in ROBUSTNESS:
        for name in names:
            sel = [r for r in rows if r["scenario"] == scenario and r["controller"] == name]
            summary.append({"scenario": scenario, "controller": name,
                            **{f"{k}_mean": float(np.mean([r[k] for r in sel])) for k in TABLE_KEYS},
                            **{f"{k}_worst_vs_nominal": float(np.max([r[f'{k}_vs_nominal'] for r in sel]))
                               for k in TABLE_KEYS}})
    return {"rows": rows, "summary": summary}


def robustness_figure(path: Path, robustness: dict, nominal_rows: list[dict]) -> Path:
    """Mean peak top-floor acceleration over the cases per controller: nominal, Bouc-Wen truth,
    sensor noise."""
    from studio.report.figures import grouped_bars
    from studio.report.labels import controller_name

    names = list(dict.fromkeys(r["controller"] for r in robustness["rows"]))
    groups = {"nominal": nominal_rows,
              "bouc_wen": [r for r in robustness["rows"] if r["scenario"] == "bouc_wen"],
              "noise": [r for r in robustness["rows"] if r["scenario"] == "noise"]}
    series = {k: [float(np.mean([r["peak_acc2_cm_s2"] for r in rows if r["controller"] == n])) for n in names]
              for k, rows in groups.items()}
    fig = grouped_bars([controller_name(n) for n in names],
                       {"nominal plant": series["nominal"], "Bouc-Wen damper as truth": series["bouc_wen"],
                        "sensor noise (seed 1)": series["noise"]},
                       "mean peak top-floor acceleration\nover the cases (cm/s²)", path, controllers=False)
    del fig
    return path


def figures(out_dir: Path, runs: dict, robustness: dict, nominal_rows: list[dict], passive_run,
            time_scale: float) -> list[str]:
    """``nmpc_el_centro_0.6g.png`` (IPOPT drawn wide and pale, RTI thin on top) and ``nmpc_robustness.png``."""
    from studio.report.figures import time_histories

    hist = {"passive:4": passive_run}
    styles = {}
    if "nmpc_ipopt" in runs:
        hist["nmpc_ipopt"] = runs["nmpc_ipopt"]
        styles["nmpc_ipopt"] = {"lw": 2.8, "alpha": 0.45}
    hist["nmpc_rti"] = runs["nmpc_rti"]
    styles["nmpc_rti"] = {"lw": 0.8}
    path = out_dir / "nmpc_el_centro_0.6g.png"
    time_histories(hist, path, "El Centro 0.6 g: NMPC (RTI on top of IPOPT) and passive 4 V", time_scale, styles)
    robustness_figure(out_dir / "nmpc_robustness.png", robustness, nominal_rows)
    return [path.name, "nmpc_robustness.png"]


def settings_summary(rti) -> dict:
    settings = rti.settings
    return {**dataclasses.asdict(settings), "passive_voltage_v": rti.passive_voltage_v, "interval_s": rti.model.h,
            "horizon_s": rti.model.h * rti.model.N,
            "v_max": rti.model.v_max, "stroke_m": rti.model.stroke}


def reproduce_section(problem: Problem, out_dir: Path, quick: bool, design_problem: Problem | None = None,
                      cache=None, progress=None, codegen: dict | None = None, ipopt_log: dict | None = None) -> dict:
    """The ``nmpc`` section of results.json (see the module docstring); the controllers are
    designed on ``design_problem`` (default ``problem``), the closed loops run on ``problem``.

    ``cache`` (:class:`studio.paper.runs.RunCache`) supplies every closed loop the sections
    before have run; ``codegen`` is the RTI's :func:`studio.paper.codegen.codegen_report` when
    already made; ``ipopt_log`` the IPOPT controller's log of its El Centro 0.6 g table loop.
    """
    from studio.paper.codegen import codegen_report
    from studio.paper.runs import RunCache
    from studio.report.progress import Progress

    out_dir = Path(out_dir)
    design_problem = design_problem if design_problem is not None else problem
    cache = cache if cache is not None else RunCache(problem, design_problem)
    progress = progress if progress is not None else Progress("nmpc", quiet=True, remember=False)
    rti = cache.controller("nmpc_rti")
    settings = rti.settings
    ipopt = cache.controller("nmpc_ipopt")
    names = {"nmpc_rti": "nmpc_rti"}
    left_out: dict[str, str] = {}
    for spec in comparison_specs(out_dir):
        try:
            setup = cache.controller(spec)
        except StudioError as exc:  # e.g. an LPV design not available or not verified
            progress.note(f"nmpc: {spec}: left out ({type(exc).__name__}: {exc})")
            left_out[spec] = f"{type(exc).__name__}: {exc}"
            continue
        names[setup.kind if setup.kind != "passive" else "passive_4v"] = spec
    section = {"settings": settings_summary(rti), "quick": quick, "controllers": list(names) + ["nmpc_ipopt"],
               "left_out": left_out}
    all_names = dict(names) if quick else {**names, "nmpc_ipopt": "nmpc_ipopt"}
    section["closed_loop"] = closed_loop_section(problem, all_names, settings, cache)
    section["cost_per_step"], runs = cost_per_step_section(problem, rti, ipopt, quick, cache, ipopt_log, progress)
    c = section["cost_per_step"]
    progress.note(f"nmpc: RTI plan vs IPOPT optimum from the same estimate: cost excess median "
                  f"{c['same_state']['relative_excess_median']:.2e}, p95 {c['same_state']['relative_excess_p95']:.2e}; "
                  f"IPOPT solve median {c['ipopt_solve_ms']['median']:.2f} ms")
    nominal = section["closed_loop"]["rows"]
    progress.add(len(ROBUSTNESS) * len(_cases(problem)) * len(names))
    section["robustness"] = robustness_section(problem, names, settings, nominal, cache, progress)
    if codegen is None:
        codegen = codegen_report(problem, rti, out_dir / "c" / "nmpc_rti", name="nmpc_rti", quick=quick,
                                 log=lambda msg: progress.note(f"codegen: {msg}"),
                                 python_run=cache.case("el-centro", 0.6, "nmpc_rti", noise_seed=1).result)
    section["codegen"] = codegen
    t = codegen["timing"]
    section["speed"] = {"rti_median_us": t["median_ns"] / 1e3, "rti_max_us": t["max_ns"] / 1e3,
                        "rti_wcet_us": t["wcet_ns"] / 1e3, "rti_p99_us": t["p99_ns"] / 1e3,
                        "ipopt_median_us": c["ipopt_solve_ms"]["median"] * 1e3,
                        "horizon": rti.model.N, "static_ram_bytes": codegen["sizes"]["double"]["static_ram_bytes"],
                        "code_bytes": codegen["sizes"]["double"]["code_bytes"]}
    if quick:
        passive_run = simulate(problem, _segment(problem, "el-centro", 0.6, runs["nmpc_rti"].time[-1] + problem.sensors.dt),
                               cache.controller(f"passive:{paper.PASSIVE_VOLTAGE_V:g}"))
    else:
        passive_run = cache.case("el-centro", 0.6, f"passive:{paper.PASSIVE_VOLTAGE_V:g}").result
    section["figures"] = figures(out_dir, runs, section["robustness"], nominal, passive_run,
                                 problem.simulation.time_scale)
    return section
