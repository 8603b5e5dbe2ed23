"""Speed of the LPV synthesis with its verification, against a direct cvxpy transcription.

Runs, in one process:

1. ``design_lpv`` (the studio's default design ``lpv``: three solves, reconstruction and the full
   verification) on the 21-point grid, ``--repeat`` times (target: median <= 3 s), and on the
   41-point grid, ``--repeat-41`` times (target: median <= 6 s);
2. the same design's stage 1 alone on the direct transcription's grid, for a like-for-like
   comparison;
3. the direct transcription of the paper's LMIs in cvxpy + Clarabel: every controller variable
   free (``A^, B^, C^, DK`` constant, ``X``, ``Y0 + rho Y1``), minimise ``gamma``, on the same
   balanced and scaled plant, at fewer grid points (``--direct-points``, default 5) to bound
   its time: the baseline measured in the same run.

Timings are medians (the machine is shared; the 1-minute load average before and after is
recorded); iteration counts, LMI counts and cone rows are the deterministic figures beside them.
The verification's check points are split over the processors (:mod:`studio.parallel`); the
same verification on one worker is timed once for the ratio. Prints a JSON object of the figures as its last line.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import time

import numpy as np


def direct_transcription(problem, grid_points: int, rho_max: float = 0.3, rate_bound: float = 5.0,
                         margin: float = 1e-7, bound: float = 1e4):
    """Phase 1 of the paper's LMIs written directly in cvxpy; returns (gamma, status, seconds)."""
    import cvxpy as cp

    from studio.synthesis.lpv import G_UNIT, PlantFamily
    from studio.synthesis.scaling import make_scaling
    from studio.synthesis.weights import DesignWeights

    rhos = np.linspace(-rho_max, rho_max, grid_points)
    fam = PlantFamily(problem, DesignWeights.paper(), 0.01)
    plants = [fam.at(float(r)) for r in rhos]
    sc = make_scaling(plants, w_unit=G_UNIT, u_unit=problem.damper.v_max, y_unit=G_UNIT)
    plants = [sc.apply(p) for p in plants]
    gp0 = plants[0]
    n, nw, nz, nu, ny = gp0.n, gp0.nw, gp0.nz, gp0.nu, gp0.ny
    t0 = time.perf_counter()
    X = cp.Variable((n, n), symmetric=True)
    Y0 = cp.Variable((n, n), symmetric=True)
    Y1 = cp.Variable((n, n), symmetric=True)
    Ah, Bh, Ch, Dk = cp.Variable((n, n)), cp.Variable((n, ny)), cp.Variable((nu, n)), cp.Variable((nu, ny))
    g = cp.Variable()
    I = np.eye(n)
    cons = [X << bound * I, Y0 + Y1 << bound * I, Y0 - Y1 << bound * I]
    for gp, r in zip(plants, rhos):
        A, B1, B2, C1, D11, D12, C2, D21, _ = gp.matrices()
        Y = Y0 + (r / rho_max) * Y1
        cons.append(cp.bmat([[X, I], [I, Y]]) >> margin * np.eye(2 * n))
        for rd in (-rate_bound, rate_bound):
            Yd = (rd / rho_max) * Y1
            L11 = A @ Y + B2 @ Ch
            L22 = X @ A + Bh @ C2
            L21 = Ah + (A + B2 @ Dk @ C2).T
            L31 = (B1 + B2 @ Dk @ D21).T
            L32 = (X @ B1 + Bh @ D21).T
            L41 = C1 @ Y + D12 @ Ch
            L42 = C1 + D12 @ Dk @ C2
            L43 = D11 + D12 @ Dk @ D21
            M = cp.bmat([[L11 + L11.T - Yd, L21.T, L31.T, L41.T],
                         [L21, L22 + L22.T, L32.T, L42.T],
                         [L31, L32, -g * np.eye(nw), L43.T],
                         [L41, L42, L43, -g * np.eye(nz)]])
            m = M.shape[0]
            # each LMI divided by the size of its data, as studio's assembler does
            s = max(np.abs(A).max(), np.abs(B1).max(), np.abs(C1).max(), 1.0)
            cons.append(0.5 * (M + M.T) / s << -margin * np.eye(m))
    prob = cp.Problem(cp.Minimize(g), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return float("nan"), "solver_error", time.perf_counter() - t0, float("nan")
    seconds = time.perf_counter() - t0
    stats = prob.solver_stats
    return float(g.value) if g.value is not None else float("nan"), prob.status, seconds, \
        float(stats.solve_time or 0.0)


def timed_designs(problem, grid: int, repeat: int):
    from studio.synthesis import design_lpv

    seconds, design = [], None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        design = design_lpv(problem, grid_points=grid)
        seconds.append(time.perf_counter() - t0)
    return seconds, design


def figures(seconds, design) -> dict:
    v = design.verification
    stats = design.solver_stats
    return {
        "seconds_median": round(statistics.median(seconds), 3), "seconds_min": round(min(seconds), 3),
        "runs": len(seconds), "verified": design.verified, "gamma": design.gamma, "gamma_opt": design.gamma_opt,
        "certified_rate_bound": v.certified_rate_bound, "worst_frozen_norm": v.worst_frozen_norm,
        "sampled_worst_norm": v.sampled_worst_norm, "controller_max_pole_rad_s": v.controller_max_pole_rad_s,
        "verification_points": v.points, "verification_seconds": round(v.seconds, 3),
        "solver_seconds": round(sum(s["solve_seconds"] for s in stats.values()), 3),
        "stage_solve_seconds": {k: round(s["solve_seconds"], 3) for k, s in stats.items()},
        "stage_iterations": {k: s["iterations"] for k, s in stats.items()},
        "stage_lmis": {k: s["n_lmis"] for k, s in stats.items()},
        "stage_cone_rows": {k: s["cone_rows"] for k, s in stats.items()},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--direct-points", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=5, help="runs of the 21-point design (median)")
    ap.add_argument("--repeat-41", type=int, default=3, help="runs of the 41-point design (median)")
    args = ap.parse_args(argv)

    import scipy.signal  # noqa: F401  (import costs, outside the timing)

    import studio.synthesis.verify  # noqa: F401
    from studio.problem import default_problem
    from studio.synthesis import design_lpv

    from studio.parallel import usable_workers
    from studio.synthesis.verify import verify_design

    load_before = os.getloadavg()[0]
    problem = default_problem()
    design_lpv(problem, grid_points=5, verify=False)  # warm-up: imports, caches
    s21, d21 = timed_designs(problem, 21, args.repeat)
    s41, d41 = timed_designs(problem, 41, args.repeat_41)
    t0 = time.perf_counter()
    small = design_lpv(problem, grid_points=args.direct_points, verify=False)
    small_seconds = time.perf_counter() - t0
    small_stage1 = small.solver_stats["stage1"]["solve_seconds"] + small.solver_stats["stage1"]["setup_seconds"]
    dg, dstatus, dsec, dsolve = direct_transcription(problem, args.direct_points)
    serial = verify_design(d21, workers=1)  # the verification on one worker, for the ratio
    f21, f41 = figures(s21, d21), figures(s41, d41)
    print(f"studio lpv, 21 points: median {f21['seconds_median']:.2f} s over {len(s21)} runs (verified {d21.verified}); "
          f"41 points: median {f41['seconds_median']:.2f} s over {len(s41)} runs (verified {d41.verified})", file=sys.stderr)
    print(f"direct cvxpy: {args.direct_points} points phase 1 in {dsec:.2f} s ({dsolve:.2f} s in Clarabel), "
          f"status {dstatus}, gamma {dg:.6g}; studio's stage 1 on the same grid {small_stage1:.2f} s", file=sys.stderr)
    out = {
        "seconds": f21["seconds_median"], "grid_points": 21, "target_seconds": 3.0,
        "seconds_41": f41["seconds_median"], "target_seconds_41": 6.0,
        "lpv_21": f21, "lpv_41": f41,
        "direct_grid_points": args.direct_points, "direct_seconds": round(dsec, 3),
        "direct_solver_seconds": round(dsolve, 3), "direct_status": dstatus, "direct_gamma": dg,
        "studio_stage1_same_grid_seconds": round(small_stage1, 3), "studio_same_grid_design_seconds": round(small_seconds, 3),
        "studio_stage1_same_grid_gamma": small.gamma_opt,
        "speedup_stage1_vs_direct": round(dsec / small_stage1, 2),
        "ratio_21_to_direct": round(f21["seconds_median"] / dsec, 3),
        "note": "ratio_21_to_direct compares studio's full design (three solves and the verification) on 21 "
                "points with the direct transcription's phase 1 alone on direct_grid_points, both in this run",
        "verification_workers": usable_workers(),
        "verification_serial_seconds_21": round(serial.seconds, 3),
        "verification_speedup_21": round(serial.seconds / d21.verification.seconds, 2),
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
