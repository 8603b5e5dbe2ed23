"""Speed of the NMPC controllers: the generated-C RTI step, and IPOPT per sample.

The default RTI (``nmpc_rti``: horizon 20 intervals of 8 ms, at most 3 QP iterations) is generated to C
with :func:`studio.codegen.generate`, run in the closed loop on El Centro 0.6 g with sensor noise
(seed 1) through ctypes to record its raw inputs, and the record is then replayed ``--repeats``
times by the generated timing harness (strict flags, -O2), every ``nmpc_rti_step`` call timed
with clock_gettime. ``rti_max_us`` is the slowest call of all, including the shared host's
preemptions; ``rti_wcet_us`` the slowest sample of the per-sample fastest repeat (the code's own
worst case on this record). The IPOPT reference is timed per solve (wall clock around the
CasADi call, warm-started, tolerance 1e-8) in its closed loop over the first ``--ipopt-seconds``
of the same case. Prints, last, a JSON object with ``rti_median_us``, ``rti_max_us``,
``ipopt_median_us``, ``horizon``, ``static_ram_bytes``, ``rti_x86_instructions_per_step``
(valgrind's callgrind count inside the step, mean over the first ``--callgrind-samples``
samples: deterministic, unlike the timings) and more. Goals: RTI median at most
100 us, max at most 500 us, horizon at least 20, static RAM within 64 KB.

    python benchmarks/nmpc.py [--repeats 20] [--ipopt-seconds 2]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # prints the figures with json.dumps as the last line

from studio.codegen import GeneratedController, generate, measure, time_step
from studio.codegen.build import BuildError, callgrind_instructions
from studio.paper.codegen import RecordingController
from studio.controllers.nmpc import NMPCRTI, NMPCIpopt
from studio.excitation import GroundMotion
from studio.problem import default_problem
from studio.simulation.case import prepare_motion
from studio.simulation.simulate import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--ipopt-seconds", type=float, default=2.0)
    ap.add_argument("--callgrind-samples", type=int, default=500, help="samples counted under valgrind")
    args = ap.parse_args()
    problem = default_problem()
    rti = NMPCRTI(problem)
    motion = prepare_motion(problem, "el-centro", 0.6)

    t0 = time.perf_counter()
    simulate(problem, motion, rti, noise_seed=1)
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    r_py = simulate(problem, motion, rti, noise_seed=1)
    t_sim = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "nmpc_rti"
        t0 = time.perf_counter()
        generate(rti, problem, d, name="nmpc_rti")
        t_gen = time.perf_counter() - t0
        c_bytes = (d / "nmpc_rti_casadi.c").stat().st_size + (d / "nmpc_rti.c").stat().st_size
        t0 = time.perf_counter()
        rec = RecordingController(GeneratedController(d))
        t_build = time.perf_counter() - t0
        r_c = simulate(problem, motion, rec, noise_seed=1)
        timing = time_step(d, rec.raw, repeats=args.repeats)
        sizes = measure(d)
        try:  # deterministic beside the noisy microseconds: x86 instructions per step (valgrind)
            ir = callgrind_instructions(d, rec.raw[:, :args.callgrind_samples])["instructions_per_step"]
        except BuildError as exc:
            print(f"no instruction count: {exc}", file=sys.stderr)
            ir = None
    dv = float(np.max(np.abs(r_c.voltage - r_py.voltage)))
    print(f"RTI in C: {timing['samples']} samples x {args.repeats}: median {timing['median_ns'] / 1e3:.1f} us, "
          f"p99 {timing['p99_ns'] / 1e3:.1f} us, max {timing['max_ns'] / 1e3:.1f} us, per-sample best-of-repeats "
          f"worst {timing['wcet_ns'] / 1e3:.1f} us; code {sizes.code_bytes} B, static RAM {sizes.static_ram_bytes} B, "
          f"C source {c_bytes} B; |V_C - V_Python| max {dv:.2g} V", file=sys.stderr)

    m = prepare_motion(problem, "el-centro", 0.6)
    seg = GroundMotion(m.name, m.dt, m.acc[:round(args.ipopt_seconds / m.dt)], m.source)
    ip = NMPCIpopt(problem)
    t0 = time.perf_counter()
    simulate(problem, seg, ip)
    t_ip = time.perf_counter() - t0
    solve = np.array(ip.log["solve_s"]) * 1e6
    print(f"IPOPT: {solve.size} solves: median {np.median(solve):.0f} us, p99 {np.percentile(solve, 99):.0f} us, "
          f"max {solve.max():.0f} us, {np.median(ip.log['iterations']):.0f} iterations (median); "
          f"closed loop {t_ip:.1f} s for {args.ipopt_seconds:g} s of record", file=sys.stderr)

    fig = {
        "rti_median_us": timing["median_ns"] / 1e3, "rti_max_us": timing["max_ns"] / 1e3,
        "rti_p99_us": timing["p99_ns"] / 1e3, "rti_wcet_us": timing["wcet_ns"] / 1e3,
        "rti_untimed_mean_us": timing["untimed_mean_ns"] / 1e3, "rti_samples": timing["samples"],
        "rti_x86_instructions_per_step": ir, "callgrind_samples": args.callgrind_samples,
        "repeats": args.repeats,
        "ipopt_median_us": float(np.median(solve)), "ipopt_p99_us": float(np.percentile(solve, 99)),
        "ipopt_max_us": float(solve.max()), "ipopt_solves": int(solve.size),
        "ipopt_iterations_median": float(np.median(ip.log["iterations"])),
        "horizon": rti.model.N, "interval_s": rti.model.h, "horizon_s": rti.model.N * rti.model.h,
        "qp_iterations": rti.settings.qp_iterations,
        "static_ram_bytes": sizes.static_ram_bytes, "code_bytes": sizes.code_bytes,
        "stack_bytes_bound": sizes.stack_bytes_bound, "c_source_bytes": c_bytes,
        "c_vs_python_max_dv_v": dv, "generate_s": t_gen, "build_s": t_build,
        "simulate_first_s": t_first, "simulate_cached_s": t_sim, "record_samples": int(r_py.time.size),
        "goal_rti_median_us": 100, "goal_rti_max_us": 500, "goal_static_ram_bytes": 65536,
        "median_within_goal": timing["median_ns"] <= 100_000, "max_within_goal": timing["max_ns"] <= 500_000,
        "wcet_within_goal": timing["wcet_ns"] <= 500_000, "ram_within_goal": sizes.static_ram_bytes <= 65536,
    }
    emit(fig)


if __name__ == "__main__":
    main()
