"""Speed of damper identification: 35,000 samples, 20 IPOPT starts (target: at most 10 s).

Data: 70 s at 500 Hz of direct-form samples -- a 1-10 Hz swept base velocity of varying
amplitude (peak 0.25 m/s), the paper's 2 Hz, 0-5 V voltage and the exact modified Bingham force
with 0.02 N white noise -- every sample fitted. ``seconds`` is the first fit in this process,
wall clock, everything included: building the per-chunk CasADi functions and loading their
compiled code (compiling it too when the cache in ``$STUDIO_CACHE`` is cold, see
``cold_cache``), building the NLP, 20 IPOPT solves, the Jacobian statistics; ``cpu_seconds`` is the
process CPU time of the same call (the machine is shared, so wall time varies with its load).
Also timed: a second fit, and the whole
paper pipeline (simulate the experiment, reconstruct the force, fit both models).

Run: ``/work/venv/bin/python benchmarks/identify.py``; the last line is a JSON object.
"""

from __future__ import annotations

import json
import resource
import sys
import time

import numpy as np


def main() -> dict:
    t_import = time.perf_counter()
    from studio import jit
    from studio.identification import ForceData, compare_models, fit_nonlinear, select_moving, simulate_experiment
    from studio.models.dampers import make_damper
    from studio.problem import default_problem

    DEVICE = default_problem().damper.params
    import_s = time.perf_counter() - t_import

    n, dt, starts = 35_000, 0.002, 20
    t = np.arange(n) * dt
    phase = 2 * np.pi * (1.0 * t + 9.0 * t ** 2 / (2 * t[-1]))
    xd = 0.25 * (0.55 + 0.45 * np.sin(2 * np.pi * t / (t[-1] / 4))) * np.sin(phase)
    v = 2.5 + 2.5 * np.sin(2 * np.pi * 2.0 * t)
    f = make_damper("modified-bingham", DEVICE).force(xd, v) + 0.02 * np.random.default_rng(0).standard_normal(n)
    data = select_moving(ForceData(t, xd, v, f, source="benchmark"), min_speed=0.0)
    assert data.used.sum() == n

    cold = not any(jit.cache_dir().glob("idf_modified_bingham_tanh_h_*"))

    t0, c0 = time.perf_counter(), time.process_time()
    fit = fit_nonlinear(data, starts=starts, seed=0)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    t0 = time.perf_counter()
    fit_nonlinear(data, starts=starts, seed=1)
    second = time.perf_counter() - t0
    err = max(abs(fit.params[k] - x) / x for k, x in DEVICE.items())
    iters = sum(s.iterations for s in fit.starts)

    problem = default_problem()
    t0 = time.perf_counter()
    exp = simulate_experiment(problem, noise_seed=0)
    cmp = compare_models(exp.signals, problem, starts=starts)
    pipeline = time.perf_counter() - t0

    out = {
        "seconds": round(seconds, 3), "starts": starts, "samples": n, "target_seconds": 10.0,
        "cpu_seconds": round(cpu, 3),
        "second_fit_seconds": round(second, 3), "ipopt_iterations": iters,
        "converged_starts": sum(s.success for s in fit.starts),
        "max_rel_param_error": err, "rms_n": fit.rms_n, "cold_cache": cold,
        "import_seconds": round(import_s, 3),
        "pipeline_seconds": round(pipeline, 3), "pipeline_fitted_samples": int(cmp.data.used.sum()),
        "pipeline_rms_modified_n": cmp.modified.rms_n, "pipeline_rms_standard_n": cmp.standard.rms_n,
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
    }
    print(f"fit {n} samples x {starts} starts: {seconds:.2f} s (second fit {second:.2f} s, {iters} IPOPT iterations); "
          f"pipeline {pipeline:.2f} s", file=sys.stderr)
    return out


if __name__ == "__main__":
    print(json.dumps(main()))
