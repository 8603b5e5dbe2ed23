"""What the report issue promised, measured in one run: the design cache and ``reproduce``.

1. ``studio simulate --controller lpv`` twice in fresh processes with an empty design cache
   (``STUDIO_DESIGN_CACHE`` in a temporary folder; the compile cache stays warm): the first
   designs the LPV controller, the second loads the stored design, rebuilds and verifies it
   again. The ratio of the two is the cache's gain; the
   passive simulation in the same way is the floor (process start, import, simulation).
2. ``studio reproduce`` (``--quick`` unless ``--full``) with the caches as they are: wall and CPU
   seconds (this process and its children), closed loops run and reused, and the CPU seconds the
   reuse saved (results.json ``closed_loops``).

    python benchmarks/report.py [--full]

The last line printed is a JSON object: ``lpv_first_s``, ``lpv_second_s``, ``passive_s``,
``lpv_second_vs_first``, ``lpv_second_vs_passive``, ``reproduce_wall_s``, ``reproduce_cpu_s``,
``closed_loops_run``, ``closed_loops_reused``, ``cpu_seconds_saved``, ``peak_rss_mb``
(the reproduce process).
"""

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402  (prints the figures with json.dumps as the last line)


def timed(argv: list[str], env: dict) -> tuple[float, float, subprocess.CompletedProcess]:
    """(wall s, CPU s of the child and its children, the process)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "studio.cli", *argv], capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"studio {' '.join(argv)} failed: {proc.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), proc


def main() -> None:
    full = "--full" in sys.argv
    env = dict(os.environ)
    case = ["simulate", "--record", "el-centro", "--pga", "0.6", "--json"]
    with tempfile.TemporaryDirectory() as tmp:
        cold = dict(env, STUDIO_DESIGN_CACHE=str(Path(tmp) / "designs"))  # an empty design cache
        first, _, _ = timed(case + ["--controller", "lpv"], cold)
        second, _, _ = timed(case + ["--controller", "lpv"], cold)
        passive, _, _ = timed(case + ["--controller", "passive:4"], env)
        out = Path(tmp) / "results"
        wall, cpu, _ = timed(["reproduce", "--out", str(out), "--quiet"] + ([] if full else ["--quick"]), env)
        res = json.loads((out / "results.json").read_text())
        rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    cl = res["closed_loops"]
    emit({"lpv_first_s": round(first, 2), "lpv_second_s": round(second, 2), "passive_s": round(passive, 2),
          "lpv_second_vs_first": round(second / first, 3), "lpv_second_vs_passive": round(second / passive, 3),
          "reproduce": "full" if full else "quick", "reproduce_wall_s": round(wall, 1), "reproduce_cpu_s": round(cpu, 1),
          "closed_loops_run": cl["closed_loops_run"], "closed_loops_reused": cl["reused"],
          "cpu_seconds_saved": cl["cpu_seconds_saved"], "peak_rss_mb": round(rss, 1)})


if __name__ == "__main__":
    main()
