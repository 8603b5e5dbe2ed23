"""One candidate: designed, certified, run over a suite in one batch, scored at equal drift."""

from __future__ import annotations

import time

import numpy as np

from studio.problem import Problem
from studio.simulation.batch import simulate_batch
from studio.tuning.objective import ratio_at_equal_drift, statistic, summarise_ratios
from studio.tuning.suite import controller_cases
from studio.tuning.tunables import build_candidate, tunable

#: objective of a candidate whose design failed or is not certified (above any feasible one)
INFEASIBLE = 10.0


def score_metrics(metrics: list[dict], frontiers, passive4_drift, stat: str, stroke_cm: float) -> dict:
    """The figures and the objective of a controller's metrics on a suite (one dict per case)."""
    accs = np.array([m["peak_acc2_cm_s2"] for m in metrics], dtype=float)
    drifts = np.array([m["peak_drift_cm"] for m in metrics], dtype=float)
    pairs = [ratio_at_equal_drift(a, d, f) for a, d, f in zip(accs, drifts, frontiers)]
    ratios = [p[0] for p in pairs]
    wheres = [p[1] for p in pairs]
    out = summarise_ratios(ratios, wheres, drifts, accs, passive4_drift)
    out["ratios"] = [float(r) for r in ratios]
    out["where"] = wheres
    out["acc2_cm_s2"] = accs.tolist()
    out["drift_cm"] = drifts.tolist()
    value = statistic(ratios, stat)
    # constraints on drift: the stroke on every case, the equal-drift comparison on 90 % of them
    over_stroke = float(np.nanmax(drifts) / stroke_cm - 1.0) if drifts.size else 0.0
    outside = 0.9 - out["share_inside"]
    violation = max(0.0, over_stroke) + max(0.0, outside)
    out["drift_violation"] = violation
    out["objective"] = value if violation == 0.0 and np.isfinite(value) else INFEASIBLE + violation
    out["feasible"] = bool(violation == 0.0 and np.isfinite(value))
    return out


def evaluate_candidate(kind: str, problem: Problem, values: dict, suite_data: dict, stat: str) -> dict:
    """Design the candidate ``values`` of controller ``kind``, run it on the suite, score it.

    ``suite_data``: ``motions``, ``noise_seeds``, ``frontiers``, ``passive4_drift`` (per case), from
    :func:`studio.tuning.engine.suite_payload`. Returns a JSON-ready dict: ``status`` (``ok``,
    ``uncertified``, ``design_failed``), ``objective``, ``feasible``, the certificate, the figures
    of :func:`score_metrics` and the seconds spent designing and simulating.
    """
    t0 = time.perf_counter()
    c0 = time.process_time()
    t = tunable(kind)
    ctl, cert, status, message = build_candidate(t, problem, values)
    t1 = time.perf_counter()
    out = {"kind": kind, "values": values, "status": status, "message": message, "certificate": cert,
           "design_seconds": t1 - t0}
    if ctl is None:
        out.update(objective=INFEASIBLE + 1.0, feasible=False, closed_loops=0)
    else:
        metrics = simulate_batch(problem, controller_cases(suite_data["motions"], suite_data["noise_seeds"], ctl))
        out.update(score_metrics(metrics, suite_data["frontiers"], suite_data["passive4_drift"], stat,
                                 100.0 * float(problem.damper.stroke_m)))
        out["closed_loops"] = len(metrics)
    out["simulate_seconds"] = time.perf_counter() - t1
    out["seconds"] = time.perf_counter() - t0
    out["cpu_seconds"] = time.process_time() - c0
    return out
