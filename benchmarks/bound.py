"""The clairvoyant bound on a paper record: solve time, iterations, the bound and its replay gap.

El Centro at 0.6 g, the problem's time scale (5.25: 5,116 intervals of 2 ms), peak objective,
drift at most passive 4 V's. ``semi_active_bound`` runs ``REPEATS`` times (the first one
compiles the interval kernels unless they are cached); the median is ``seconds`` (target: at most
60 s per case). The baseline, in the same run, solves the same NLP from the same warm start with
the derivatives CasADi generates itself from the mapped graph (virtual machine), as the issue's
prototype did; ``speedup_vs_casadi_derivatives`` compares solver setup plus IPOPT of both
(``ipopt_seconds``, median, against ``baseline_seconds``). Deterministic figures beside the timings: intervals, IPOPT iterations, the
nonzeros of the constraint Jacobian and of the Hessian.

Prints, last, a JSON object: ``intervals``, ``seconds``, ``ipopt_iterations``,
``bound_peak_acc2_cm_s2``, ``replay_gap_pct``, ``replay_peak_drift_cm``, ``drift_limit_cm``,
``passive_4v_peak_acc2_cm_s2``, ``seconds_runs``, ``ipopt_seconds``, ``baseline_seconds``,
``baseline_ipopt_iterations``, ``baseline_objective_cm_s2``, ``speedup_vs_casadi_derivatives``,
``seconds_per_iteration``, ``baseline_seconds_per_iteration``, ``jacobian_nnz``, ``hessian_nnz``,
``load_average_1min`` (the machine's load when it finished: timings on a shared machine scale
with it), ``peak_rss_mb``.
"""

import os
import statistics
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402  (prints the figures with json.dumps as the last line)

from studio.bound import MultipleShooting, semi_active_bound  # noqa: E402
from studio.bound.solve import _state_scale  # noqa: E402
from studio.models.plant import CoupledPlant  # noqa: E402
from studio.problem import default_problem  # noqa: E402
from studio.simulation import prepare_motion  # noqa: E402

RECORD, PGA_G, REPEATS = "el-centro", 0.6, 3


def baseline(problem, result) -> dict:
    """The same NLP, warm start and bounds, with CasADi's own derivatives of the mapped graph."""
    settings = result.settings.transcription
    plant = CoupledPlant.from_problem(problem, smooth=True, delta=settings.delta)
    ag = np.asarray(prepare_motion(problem, RECORD, PGA_G).resampled(problem.sensors.dt).acc)
    ag_nodes = np.append(ag, ag[-1])
    N = ag.size
    V0 = np.full(N, result.warm_start_voltage_v)
    X0, A0 = MultipleShooting(plant, problem.sensors.dt, N, settings, np.ones(plant.nx)).rollout(
        plant.initial_state(), V0, ag_nodes)
    ms = MultipleShooting(plant, problem.sensors.dt, N, settings, _state_scale(X0, result.drift_limit_cm / 100))
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": result.settings.tol,
            "ipopt.mu_strategy": "adaptive", "calc_lam_p": False}
    t0 = time.perf_counter()
    solver = ca.nlpsol("bound_baseline", "ipopt", ms.nlp, opts)
    sol = solver(x0=ms.pack(X0, V0, float(np.max(np.abs(A0)))), p=ag_nodes,
                 **ms.bounds(plant.initial_state(), result.drift_limit_cm / 100, problem.damper.v_max))
    seconds = time.perf_counter() - t0
    st = solver.stats()
    jac = ms.derivatives["jac_g"].sparsity_out(1).nnz()
    hess = ms.derivatives["hess_lag"].sparsity_out(0).nnz()
    return {"seconds": seconds, "iterations": int(st["iter_count"]), "status": st["return_status"],
            "objective_cm_s2": float(sol["f"]) * 100, "jacobian_nnz": jac, "hessian_nnz": hess}


def main():
    problem = default_problem()
    runs, results = [], []
    for i in range(REPEATS):
        t0 = time.perf_counter()
        results.append(semi_active_bound(problem, RECORD, PGA_G))
        runs.append(time.perf_counter() - t0)
        r = results[-1]
        print(f"run {i + 1}: {runs[-1]:.1f} s, {r.ipopt_iterations} iterations, bound {r.bound_cm_s2:.2f} cm/s^2 "
              f"(solver {r.solver_cm_s2:.2f}) at {r.peak_drift_cm:.4f} cm", file=sys.stderr)
    r = results[-1]
    base = baseline(problem, r)
    print(f"baseline (CasADi derivatives): {base['seconds']:.1f} s, {base['iterations']} iterations, "
          f"{base['status']}, {base['objective_cm_s2']:.2f} cm/s^2", file=sys.stderr)
    median = statistics.median(runs)
    ipopt_median = statistics.median(x.timings["solver_setup_s"] + x.timings["ipopt_s"] for x in results)
    emit({
        "record": RECORD, "pga_g": PGA_G, "time_scale": r.time_scale,
        "intervals": r.intervals, "seconds": round(median, 2), "seconds_runs": [round(x, 2) for x in runs],
        "ipopt_seconds": round(ipopt_median, 2), "ipopt_iterations": r.ipopt_iterations,
        "bound_peak_acc2_cm_s2": round(r.bound_cm_s2, 3), "solver_peak_acc2_cm_s2": round(r.solver_cm_s2, 3),
        "replay_gap_pct": round(r.replay_gap_pct, 4), "replay_peak_drift_cm": round(r.peak_drift_cm, 5),
        "drift_limit_cm": round(r.drift_limit_cm, 5), "passive_4v_peak_acc2_cm_s2": round(r.passive.at(r.drift_limit_cm), 3),
        "baseline_seconds": round(base["seconds"], 2), "baseline_ipopt_iterations": base["iterations"],
        "baseline_objective_cm_s2": round(base["objective_cm_s2"], 3),
        "speedup_vs_casadi_derivatives": round(base["seconds"] / ipopt_median, 2),
        "seconds_per_iteration": round(ipopt_median / r.ipopt_iterations, 3),
        "baseline_seconds_per_iteration": round(base["seconds"] / base["iterations"], 3),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "jacobian_nnz": base["jacobian_nnz"], "hessian_nnz": base["hessian_nnz"],
    })


if __name__ == "__main__":
    main()
