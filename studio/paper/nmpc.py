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

Figures: ``nmpc_el_centro_0.6g.png`` (time histories), ``nmpc_robustness.png``.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

from studio.paper import published as paper
from studio.controllers.base import Controller
from studio.controllers.registry import resolve
from studio.errors import StudioError
from studio.excitation import GroundMotion
from studio.metrics import case_metrics
from studio.problem import Problem
from studio.simulation.case import prepare_motion, run_case
from studio.simulation.simulate import SimulationResult, simulate
from studio.simulation.variants import PlantVariant, variant_plant

#: seconds of El Centro 0.6 g (at the problem's time scale) for the IPOPT comparisons in quick mode
QUICK_SECONDS = 2.0
TABLE_KEYS = ("peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm", "rms_drift_cm")


def log(msg: str) -> None:
    print(f"[studio] nmpc: {msg}", file=sys.stderr, flush=True)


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


def closed_loop_section(problem: Problem, setups: dict, settings, ipopt: Controller | None) -> dict:
    """Nominal closed loops for the paper's cases; ``setups`` name -> controller."""
    rows, best = [], []
    for record, g in _cases(problem):
        passive = {}
        for v in range(int(problem.damper.v_max) + 1):
            passive[v] = run_case(problem, record, g, f"passive:{v}").row["peak_acc2_cm_s2"]
        v_best = min(passive, key=passive.get)
        ref = _row(run_case(problem, record, g, "passive:4").result, settings, problem)
        best_row = _row(run_case(problem, record, g, f"passive:{v_best}").result, settings, problem)
        items = list(setups.items()) + ([("nmpc_ipopt", ipopt)] if ipopt is not None else [])
        for name, setup in items:
            t0 = time.perf_counter()
            row = _row(run_case(problem, record, g, setup).result, settings, problem)
            row.update({"record": record, "pga_g": g, "controller": name, "seconds": time.perf_counter() - t0})
            for k in TABLE_KEYS + ("realised_cost_per_step",):
                row[f"{k}_vs_passive_4v"] = row[k] / ref[k]
                row[f"{k}_vs_best_passive"] = row[k] / best_row[k]
            rows.append(row)
            log(f"{record} {g:g} g {name:>16}: peak acc2 {row['peak_acc2_cm_s2']:7.1f} cm/s^2 "
                f"({row['peak_acc2_cm_s2_vs_passive_4v']:.3f} of passive 4 V), peak drift {row['peak_drift_cm']:.3f} cm")
        best.append({"record": record, "pga_g": g, "best_passive_v": v_best, "peak_acc2_by_voltage": passive})
    return {"rows": rows, "best_passive": best}


def cost_per_step_section(problem: Problem, rti, ipopt, quick: bool) -> tuple[dict, dict]:
    """RTI against IPOPT on El Centro 0.6 g; returns the section and the two results."""
    seconds = QUICK_SECONDS if quick else None
    stride = 10 if quick else 5
    motion = _segment(problem, "el-centro", 0.6, seconds)
    r_rti = simulate(problem, motion, rti, pga_g=0.6)
    rep = rti.replay(r_rti.measurements)
    m, ip = rti.model, ipopt
    n = r_rti.time.size
    ks = np.arange(int(0.1 * n), n, stride)  # skip the first samples at rest
    excess, costs = [], []
    for k in ks:
        z, vp, plan = rep["z_filt"][:, k], rep["v_prev"][k], rep["plan"][:, k]
        j_rti = float(m.objective(ca.DM(z[:m.nx]), z[rti.estimator.i_ag], z[rti.estimator.i_dF], plan, vp))
        _, _, stats, _, j_opt = ip.solve(z, vp, plan)
        if stats["success"]:
            excess.append((j_rti - j_opt) / max(j_opt, 1e-12))
            costs.append((j_rti, j_opt))
    excess = np.array(excess)
    t0 = time.perf_counter()
    r_ip = simulate(problem, motion, ip, pga_g=0.6)
    t_ip = time.perf_counter() - t0
    solve = np.array(ip.log["solve_s"]) * 1e3
    st = np.array(ip.log["status"])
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
        "rti_status_counts": {str(s): int(np.sum(rep["status"] == s)) for s in (0, 1, 2)},
        "ipopt_status_counts": {str(s): int(np.sum(st == s)) for s in (0, 1, 2)},
        "ipopt_solve_ms": {"median": float(np.median(solve)), "p99": float(np.percentile(solve, 99)),
                           "max": float(solve.max())},
        "ipopt_iterations_median": float(np.median(ip.log["iterations"])),
        "ipopt_loop_s": t_ip,
        "voltage_difference_v": {"rms": float(np.sqrt(np.mean((r_rti.voltage - r_ip.voltage) ** 2))),
                                 "median": float(np.median(np.abs(r_rti.voltage - r_ip.voltage)))},
        "metrics": {"nmpc_rti": _row(r_rti, settings, problem), "nmpc_ipopt": _row(r_ip, settings, problem)},
    }
    log(f"RTI plan vs IPOPT optimum from the same estimate: cost excess median {section['same_state']['relative_excess_median']:.2e}, "
        f"p95 {section['same_state']['relative_excess_p95']:.2e}; IPOPT solve median {section['ipopt_solve_ms']['median']:.2f} ms")
    return section, {"nmpc_rti": r_rti, "nmpc_ipopt": r_ip}


def robustness_section(problem: Problem, setups: dict, settings, nominal_rows: list[dict]) -> dict:
    """Bouc-Wen truth damper and sensor noise, for the compiled controllers."""
    nominal = {(r["record"], r["pga_g"], r["controller"]): r for r in nominal_rows}
    rows = []
    for scenario in ("bouc_wen", "noise"):
        for record, g in _cases(problem):
            for name, setup in setups.items():
                plant = variant_plant(problem, PlantVariant(damper_model="bouc-wen"), setup.damper) \
                    if scenario == "bouc_wen" else None
                seed = 1 if scenario == "noise" else None
                row = _row(run_case(problem, record, g, setup, plant=plant, noise_seed=seed).result, settings, problem)
                ref = nominal[(record, g, name)]
                row.update({"scenario": scenario, "record": record, "pga_g": g, "controller": name})
                for k in TABLE_KEYS:
                    row[f"{k}_vs_nominal"] = row[k] / ref[k]
                rows.append(row)
        log(f"robustness: {scenario} done")
    summary = []
    for scenario in ("bouc_wen", "noise"):
        for name in setups:
            sel = [r for r in rows if r["scenario"] == scenario and r["controller"] == name]
            summary.append({"scenario": scenario, "controller": name,
                            **{f"{k}_mean": float(np.mean([r[k] for r in sel])) for k in TABLE_KEYS},
                            **{f"{k}_worst_vs_nominal": float(np.max([r[f'{k}_vs_nominal'] for r in sel]))
                               for k in TABLE_KEYS}})
    return {"rows": rows, "summary": summary}


def _figures(out_dir: Path, runs: dict, robustness: dict, nominal_rows: list[dict], passive_run) -> list[str]:
    from studio.paper import report

    plt = report._plt()
    files = []
    hist = {"Passive 4 V": passive_run, **{report.CONTROLLER_LABELS.get(k, k): v for k, v in runs.items()}}
    path = out_dir / "nmpc_el_centro_0.6g.png"
    report.figure_time_histories(hist, path, "El Centro 0.6 g: NMPC (RTI and IPOPT) and passive 4 V")
    files.append(path.name)
    names = sorted({r["controller"] for r in robustness["rows"]})
    fig, ax = plt.subplots(figsize=(7, 3.2))
    width = 0.8 / 3
    for i, (label, rows) in enumerate((("nominal", nominal_rows),
                                       ("Bouc-Wen truth", [r for r in robustness["rows"] if r["scenario"] == "bouc_wen"]),
                                       ("sensor noise", [r for r in robustness["rows"] if r["scenario"] == "noise"]))):
        vals = [np.mean([r["peak_acc2_cm_s2"] for r in rows if r["controller"] == n]) for n in names]
        ax.bar(np.arange(len(names)) + (i - 1) * width, vals, width, label=label)
    ax.set_xticks(np.arange(len(names)))
    ax.set_xticklabels([report.CONTROLLER_LABELS.get(n.split(":")[0], n) for n in names], fontsize=8)
    ax.set_ylabel("mean peak 2nd-floor acc.\n(cm/s$^2$, 4 cases)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    path = out_dir / "nmpc_robustness.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    files.append(path.name)
    return files


def reproduce_section(problem: Problem, out_dir: Path, quick: bool, design_problem: Problem | None = None) -> dict:
    """The ``nmpc`` section of results.json (see the module docstring); the controllers are
    designed on ``design_problem`` (default ``problem``), the closed loops run on ``problem``."""
    from studio.paper.codegen import codegen_report
    from studio.controllers.nmpc import NMPCIpopt

    out_dir = Path(out_dir)
    design_problem = design_problem if design_problem is not None else problem
    rti = resolve("nmpc_rti", design_problem)
    settings = rti.settings
    ipopt = NMPCIpopt(design_problem, settings)
    setups = {"nmpc_rti": rti}
    section_left_out: dict[str, str] = {}
    for spec in comparison_specs(out_dir):
        try:
            setup = resolve(spec, design_problem)
        except StudioError as exc:  # e.g. an LPV design not available or not verified
            log(f"{spec}: left out ({type(exc).__name__}: {exc})")
            section_left_out[spec] = f"{type(exc).__name__}: {exc}"
            continue
        setups[setup.kind if setup.kind != "passive" else "passive_4v"] = setup
    section = {"settings": {**dataclasses.asdict(settings), "interval_s": rti.model.h,
                            "horizon_s": rti.model.h * rti.model.N, "v_max": rti.model.v_max,
                            "stroke_m": rti.model.stroke},
               "quick": quick, "controllers": list(setups) + ["nmpc_ipopt"], "left_out": section_left_out}
    log(f"closed loops: {', '.join(setups)}" + ("" if quick else " and nmpc_ipopt (Python loop, slow)"))
    section["closed_loop"] = closed_loop_section(problem, setups, settings,
                                                 None if quick else ipopt)
    log("cost per step: RTI against IPOPT ...")
    section["cost_per_step"], runs = cost_per_step_section(problem, rti, ipopt, quick)
    log("robustness: Bouc-Wen truth damper and sensor noise ...")
    nominal = section["closed_loop"]["rows"]
    section["robustness"] = robustness_section(problem, setups, settings, nominal)
    log("generated C of the RTI step ...")
    rep = codegen_report(problem, rti, out_dir / "c" / "nmpc_rti", name="nmpc_rti", quick=quick,
                         log=lambda msg: log(f"codegen: {msg}"))
    section["codegen"] = rep
    t = rep["timing"]
    section["speed"] = {"rti_median_us": t["median_ns"] / 1e3, "rti_max_us": t["max_ns"] / 1e3,
                        "rti_wcet_us": t["wcet_ns"] / 1e3, "rti_p99_us": t["p99_ns"] / 1e3,
                        "ipopt_median_us": section["cost_per_step"]["ipopt_solve_ms"]["median"] * 1e3,
                        "horizon": rti.model.N, "static_ram_bytes": rep["sizes"]["double"]["static_ram_bytes"],
                        "code_bytes": rep["sizes"]["double"]["code_bytes"]}
    passive_run = simulate(problem, _segment(problem, "el-centro", 0.6, runs["nmpc_rti"].time[-1] + problem.sensors.dt),
                           resolve("passive:4", problem))
    section["figures"] = _figures(out_dir, runs, section["robustness"], nominal, passive_run)
    return section
