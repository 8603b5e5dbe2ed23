"""Speed of the generated C step over a full record, in C (no Python in the timed loop).

Generates the LPV controller's C when ``studio.controllers.lpv`` is installed and its default design
for the problem can be made (else it is listed under ``unavailable``), and the clipped-optimal
controller's; records the raw sensor channels
of the El Centro 0.6 g closed loop with the generated controller in the loop (sensor noise on),
then runs the generated timing harness (compiled with the strict flags, -O2): the whole record
``--repeats`` times, every ``<name>_step`` call timed with clock_gettime (the timer's own cost,
about 20 ns, is included and reported; ``max_ns`` includes the shared host's preemptions,
``wcet_ns`` is the slowest sample of the per-sample fastest repeat). Prints, last, a JSON object with ``median_ns``,
``max_ns``, ``budget_ns`` (2,000,000: one sample at 500 Hz), ``code_bytes``,
``static_ram_bytes`` of the timed controller (``controller``: LPV if available), ``controllers`` with the same
figures for each (with ``x86_instructions_per_step``: valgrind's callgrind count inside the step,
mean over the first 5,000 samples, deterministic), and ``peak_rss_mb``. Goal: median at most 1 us.

    python benchmarks/codegen.py [--repeats 20]
"""

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402  (prints the figures with json.dumps as the last line)

from studio.codegen import GeneratedController, generate, measure, time_step  # noqa: E402
from studio.codegen.build import BuildError, callgrind_instructions  # noqa: E402
from studio.paper.codegen import BUDGET_NS, RecordingController  # noqa: E402
from studio.controllers.registry import known_kinds, resolve  # noqa: E402
from studio.errors import StudioError  # noqa: E402
from studio.problem import default_problem  # noqa: E402
from studio.simulation.case import prepare_motion  # noqa: E402
from studio.simulation.simulate import simulate  # noqa: E402


def bench(problem, spec: str, work: Path, repeats: int) -> dict:
    setup = resolve(spec, problem)
    d = work / setup.kind
    generate(setup, problem, d, name=setup.kind)
    rec = RecordingController(GeneratedController(d))
    simulate(problem, prepare_motion(problem, "el-centro", 0.6), rec, noise_seed=1)
    t = time_step(d, rec.raw, repeats=repeats)
    t32 = time_step(d, rec.raw, repeats=repeats, real="float")
    sizes = measure(d)
    try:  # deterministic beside the noisy nanoseconds: x86 instructions per step (valgrind)
        ir = callgrind_instructions(d, rec.raw[:, :5000])["instructions_per_step"]
        ir32 = callgrind_instructions(d, rec.raw[:, :5000], real="float")["instructions_per_step"]
    except BuildError as exc:
        print(f"{setup.kind}: no instruction count ({exc})", file=sys.stderr)
        ir = ir32 = None
    print(f"{setup.kind}: x86 instructions per step {ir} (float {ir32})", file=sys.stderr)
    print(f"{setup.kind}: {t['samples']} samples x {repeats}: median {t['median_ns']} ns, p99 {t['p99_ns']} ns, "
          f"max {t['max_ns']} ns, per-sample best-of-repeats worst {t['wcet_ns']} ns "
          f"(timer {t['timer_overhead_ns']} ns; untimed mean {t['untimed_mean_ns']:.0f} ns); "
          f"float median {t32['median_ns']} ns; code {sizes.code_bytes} B, static RAM {sizes.static_ram_bytes} B",
          file=sys.stderr)
    return {"median_ns": t["median_ns"], "p99_ns": t["p99_ns"], "p999_ns": t["p999_ns"], "max_ns": t["max_ns"],
            "wcet_ns": t["wcet_ns"],
            "timer_overhead_ns": t["timer_overhead_ns"], "untimed_mean_ns": t["untimed_mean_ns"],
            "float_median_ns": t32["median_ns"], "float_max_ns": t32["max_ns"], "samples": t["samples"],
            "repeats": repeats, "code_bytes": sizes.code_bytes, "static_ram_bytes": sizes.static_ram_bytes,
            "state_bytes": sizes.state_bytes, "stack_bytes_bound": sizes.stack_bytes_bound,
            "x86_instructions_per_step": ir, "x86_float_instructions_per_step": ir32}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    problem = default_problem()
    figures, unavailable = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for spec in ("lpv", "lpv_h2", "clipped_optimal"):
            if spec not in known_kinds():
                unavailable[spec] = "not installed"
                continue
            try:
                figures[spec] = bench(problem, spec, Path(tmp), args.repeats)
            except (ImportError, StudioError) as exc:  # e.g. the LPV synthesis not finished yet
                unavailable[spec] = f"{type(exc).__name__}: {exc}"
                print(f"{spec}: unavailable ({unavailable[spec]})", file=sys.stderr)
    timed = next(iter(figures))
    main_fig = figures[timed]
    emit({"controller": timed, "median_ns": main_fig["median_ns"], "max_ns": main_fig["max_ns"],
          "p99_ns": main_fig["p99_ns"], "wcet_ns": main_fig["wcet_ns"], "budget_ns": BUDGET_NS,
          "code_bytes": main_fig["code_bytes"],
          "static_ram_bytes": main_fig["static_ram_bytes"], "goal_median_ns": 1000,
          "median_within_goal": main_fig["median_ns"] <= 1000, "controllers": figures, "unavailable": unavailable})


if __name__ == "__main__":
    main()
