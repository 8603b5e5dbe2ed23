"""Benchmark: a study of 44 generated records x 4 intensities x 4 controllers (704 runs) on Dask.

Runs the whole pipeline of ``studio sweep`` through :func:`studio.study.run_study` (the local
cluster's start, planning, batched simulation, per-case storage, tables, figures, the cluster's
close) into a temporary directory, with a fresh compiled-simulator cache (so the time includes
compiling each closed loop once). Targets: <= 60 s on 2 cores with a cold cache; <= 4 s with a
warm one (issue 13).

    python benchmarks/sweep.py [--workers 2] [--records 44] [--duration 20] [--time-scale 1]
                               [--controllers without,passive:0,passive:4,passive:8] [--samples 1]
                               [--warm-cache] [--repeat 1]

The last line printed is a JSON object: runs, seconds (the whole run_study), runs_per_second,
workers, peak_rss_mb (this process), worker_peak_rss_mb (largest worker), cluster_seconds
(the local cluster's scheduler; its workers start in the background), plan_seconds,
workers_seconds (waiting after the plan for the workers to finish starting), compute_seconds, outputs_seconds (collect_seconds: reading the stored cases,
tables_seconds, figures_seconds: from the figures' submission to their files,
figures_draw_seconds: their drawing time summed, figures_on_workers of figures), close_seconds,
client_cpu_seconds and worker_cpu_seconds (CPU time of this process during the run and of each
worker: less sensitive to a loaded machine than the wall times), simulated_seconds_per_run,
samples_per_run. With ``--repeat N`` the study runs N times (each into a fresh folder) and
every timing is the median, ``seconds_all`` listing each run's.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import tempfile
import time


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _once(spec, out: str, workers: int) -> dict:
    from distributed import default_client

    from studio.study import run_study

    seen: dict = {}

    def on_progress(done: int, total: int) -> None:
        if done == total:  # the last batch is in: the workers' peak memory and CPU time so far
            client = default_client()
            seen["rss"] = client.run(_rss_mb)
            seen["cpu"] = client.run(_cpu_seconds)

    c0 = _cpu_seconds()
    t0 = time.perf_counter()
    result = run_study(spec, out, workers=workers, progress=sys.stderr.isatty(), on_progress=on_progress)
    seconds = time.perf_counter() - t0
    client_cpu = _cpu_seconds() - c0
    runs = int((result.rows["status"] == "ok").sum())
    if runs != len(result.rows):
        raise SystemExit(f"{len(result.rows) - runs} runs failed")
    t = result.timings
    return {
        "runs": runs, "seconds": seconds, "workers": len(seen["rss"]), "worker_peak_rss_mb": max(seen["rss"].values()),
        "cluster_seconds": t.get("cluster_s", 0.0), "plan_seconds": t.get("plan_s", 0.0),
        "workers_seconds": t.get("workers_s", 0.0),
        "compute_seconds": t.get("compute_s", 0.0), "outputs_seconds": t.get("outputs_s", 0.0),
        "collect_seconds": t.get("collect_s", 0.0), "tables_seconds": t.get("tables_s", 0.0),
        "figures_seconds": t.get("figures_s", 0.0), "figures_draw_seconds": t.get("figures_draw_s", 0.0),
        "figures": int(t.get("figures", 0)), "figures_on_workers": int(t.get("figures_on_workers", 0)),
        "close_seconds": t.get("close_s", 0.0), "client_cpu_seconds": client_cpu,
        "worker_cpu_seconds": sorted(seen["cpu"].values()),
        "simulated_seconds_per_run": float(result.rows["duration_s"].median()),
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--records", type=int, default=44)
    ap.add_argument("--duration", type=float, default=20.0, help="record length before time scaling (s)")
    ap.add_argument("--time-scale", type=float, default=1.0,
                    help="time scale (1: each run simulates the full record length)")
    ap.add_argument("--pga", default="0.1,0.2,0.3,0.4")
    ap.add_argument("--controllers", default="without,passive:0,passive:4,passive:8")
    ap.add_argument("--samples", type=int, default=1,
                    help="uncertainty samples per case (>1: damper +-20 %%, masses and stiffness +-10 %%, sensor noise)")
    ap.add_argument("--warm-cache", action="store_true", help="use the user's STUDIO_CACHE instead of a fresh one")
    ap.add_argument("--repeat", type=int, default=1, help="run the study this many times; report medians")
    args = ap.parse_args(argv)

    tmp = tempfile.TemporaryDirectory(prefix="studio-sweep-bench-")
    if not args.warm_cache:
        os.environ["STUDIO_CACHE"] = os.path.join(tmp.name, "cache")  # inherited by the workers
    from studio.study import spec_from_dict

    spec = spec_from_dict({
        "study": {"name": "bench", "seed": 1, "controllers": args.controllers.split(","), "figures": True},
        "records": {"stochastic": {"n": args.records, "seed": 2024, "duration_s": args.duration, "dt": 0.01}},
        "intensity": {"pga_g": [float(x) for x in args.pga.split(",")], "time_scale": args.time_scale},
        "uncertainty": {} if args.samples == 1 else {"samples": args.samples, "damper_pct": 20.0, "mass_pct": 10.0,
                                                     "stiffness_pct": 10.0, "sensor_noise": True},
    }, source="benchmarks/sweep.py")
    runs = [_once(spec, os.path.join(tmp.name, f"out{i}"), args.workers) for i in range(max(1, args.repeat))]

    def med(key):
        return statistics.median(r[key] for r in runs)

    seconds = med("seconds")
    first = runs[0]
    out = {
        "runs": first["runs"],
        "seconds": round(seconds, 2),
        "runs_per_second": round(first["runs"] / seconds, 1),
        "workers": first["workers"],
        "peak_rss_mb": round(_rss_mb(), 1),
        "worker_peak_rss_mb": round(max(r["worker_peak_rss_mb"] for r in runs), 1),
        **{k: round(med(k), 2) for k in ("cluster_seconds", "plan_seconds", "workers_seconds", "compute_seconds", "outputs_seconds",
                                         "collect_seconds", "tables_seconds", "figures_seconds",
                                         "figures_draw_seconds", "close_seconds", "client_cpu_seconds")},
        "figures": first["figures"],
        "figures_on_workers": min(r["figures_on_workers"] for r in runs),
        "worker_cpu_seconds": [round(statistics.median(r["worker_cpu_seconds"][i] for r in runs), 2)
                               for i in range(first["workers"])],
        "simulated_seconds_per_run": round(first["simulated_seconds_per_run"], 3),
        "samples_per_run": int(round(first["simulated_seconds_per_run"] / 0.002)) + 1,
        "cold_cache": not args.warm_cache,
        "repeat": len(runs),
        "seconds_all": [round(r["seconds"], 2) for r in runs],
    }
    print(json.dumps(out))
    tmp.cleanup()
    return out


if __name__ == "__main__":
    main()
