"""Benchmark: ``studio tune lpv``, a 200-candidate tuning over 40 training records, then validation.

Runs :func:`studio.tune_lpv` (CMA-ES, every candidate designed, certified and run over the 40
training cases on a local Dask cluster) into a temporary directory, then judges the best on the
validation suite (40 other generated records plus the problem's cases). Target: <= 15 minutes
on 2 cores.

    python benchmarks/tune.py [--budget 200] [--workers 2] [--train SPEC] [--validation SPEC] [--dir DIR]

The last line printed is a JSON object: candidates, closed_loops (every closed loop run:
candidates x training cases, the passive frontiers and the validation), seconds (wall),
cpu_seconds (this process and the workers' candidates), train_ratio and validation_ratio (the
tuned design's median peak 2nd-floor acceleration over the passive frontier at equal drift),
validation_better (share of validation cases below the frontier), start_train_ratio,
start_validation_ratio (the problem's own [design.lpv]), certified, peak_rss_mb.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--train", default=None)
    ap.add_argument("--validation", default=None)
    ap.add_argument("--dir", default=None, help="keep the store here (resumable) instead of a temporary folder")
    args = ap.parse_args(argv)

    import studio
    from studio.tuning.suite import FRONTIER_STEPS

    tmp = tempfile.TemporaryDirectory(prefix="studio-tune-bench-")
    out = Path(args.dir) if args.dir else Path(tmp.name)
    t0 = time.perf_counter()
    result = studio.tune_lpv(budget=args.budget, train=args.train, validation=args.validation, out_dir=out,
                             workers=args.workers, progress=sys.stderr.isatty())
    seconds = time.perf_counter() - t0
    b, v = result.best, result.validation
    tuned, start = "lpv (tuned)", "lpv (start)"
    n_train = result.train.n_cases
    n_val = v["validation_cases"]
    loops = sum(r.get("closed_loops", 0) for r in result.history if r.get("generation") is not None)
    loops += (FRONTIER_STEPS + 1) * (n_train + n_val) + len(v["validation"]) * (n_train + n_val)
    figures = {
        "candidates": len(result.history), "evaluated": result.evaluated, "closed_loops": int(loops),
        "seconds": round(seconds, 1), "cpu_seconds": round(result.cpu_seconds, 1),
        "train_ratio": round(b.get("median_ratio", float("nan")), 4),
        "validation_ratio": round(v["validation"][tuned]["all"]["median_ratio"], 4) if tuned in v["validation"] else None,
        "validation_better": round(v["validation"][tuned]["all"]["share_better"], 3) if tuned in v["validation"] else None,
        "start_train_ratio": round(result.start.get("median_ratio", float("nan")), 4),
        "start_validation_ratio": round(v["validation"][start]["all"]["median_ratio"], 4)
        if start in v["validation"] else None,
        "certified": bool(b.get("certificate", {}).get("verified")),
        "train_cases": n_train, "validation_cases": n_val,
    }
    emit(figures)
    tmp.cleanup()
    return figures


if __name__ == "__main__":
    main()
