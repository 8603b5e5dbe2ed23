"""Deterministic cost of the generated controllers on microcontrollers (qemu, instruction counts).

Every controller (LPV, clipped-optimal, NMPC RTI) is generated to C, run in the El Centro 0.6 g
closed loop with sensor noise (seed 1) through ctypes to record the raw sensor channels, then
cross-compiled with arm-none-eabi-gcc for Cortex-M4F (float) and Cortex-M7 (double) and replayed
over the first ``--samples`` samples on qemu-system-arm (mps2-an386 / mps2-an500, ``-icount``),
counting the instructions of every step (:mod:`studio.codegen.embedded`). The counts and sizes
do not depend on the host or its load.

Prints, last, a JSON object: per controller and target ``text_bytes`` (code and constants kept by
``--gc-sections``), ``data_bytes``, ``bss_bytes``, ``state_bytes`` (sizeof the state struct),
``stack_bytes`` (high-water mark of the step), ``static_ram_bytes`` (state + data + bss),
``instructions_per_step_max``, ``instructions_per_step_median``, ``ms_per_step_at_clock`` (the
worst case at a typical clock: 168 MHz M4F, 480 MHz M7, one instruction per cycle: an estimate),
``float_vs_double_max_v`` (largest voltage difference between the M4F float and the M7 double
replays) and ``vs_host_max_v`` (the target against the host build of the same precision); for the
LPV controller also ``table_bytes`` (its look-up tables in flash); and ``peak_rss_mb``. Without the cross toolchain or qemu it prints ``{"skipped": reason}``.

    python benchmarks/embedded.py [--samples 1500] [--controllers lpv,clipped_optimal,nmpc_rti]
"""

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402  (prints the figures with json.dumps as the last line)

from studio.codegen import GeneratedController, generate  # noqa: E402
from studio.codegen.embedded import TARGETS, cross_build, missing_tools, replay  # noqa: E402
from studio.paper.codegen import RecordingController  # noqa: E402
from studio.controllers.registry import resolve  # noqa: E402
from studio.problem import default_problem  # noqa: E402
from studio.simulation.case import prepare_motion  # noqa: E402
from studio.simulation.simulate import simulate  # noqa: E402


def controller_figures(problem, spec: str, work: Path, samples: int) -> dict:
    controller = resolve(spec, problem)
    name = controller.kind
    d = work / name
    generate(controller, problem, d, name=name)
    rec = RecordingController(GeneratedController(d))
    simulate(problem, prepare_motion(problem, "el-centro", 0.6), rec, noise_seed=1)
    raw = rec.raw[:, :samples]
    runs, out = {}, {}
    for tname, target in TARGETS.items():
        build = cross_build(d, tname, work / f"{name}_{tname}")
        run = replay(build, raw)
        host = GeneratedController(d, real=build.real).run(raw)
        runs[tname] = run
        fig = {"real": build.real, "text_bytes": build.text_bytes, "data_bytes": build.data_bytes,
               "bss_bytes": build.bss_bytes, **run.figures(),
               "static_ram_bytes": run.state_bytes + build.data_bytes + build.bss_bytes,
               "ms_per_step_at_clock": 1e3 * float(run.instructions.max()) / target.clock_hz,
               "clock_mhz": target.clock_hz / 1e6, "vs_host_max_v": float(np.max(np.abs(run.voltage - host))),
               "faults": int(np.count_nonzero(run.fault)), "exported": list(build.exported)}
        runtime = getattr(controller, "runtime", None)
        if runtime is not None:  # LPV: flash of the look-up tables (float values, grid in the build's precision)
            m = runtime.n_states ** 2 + 3 * runtime.n_states + 1
            fig["table_bytes"] = 4 * runtime.rho_grid.size * m + (4 if build.real == "float" else 8) * runtime.rho_grid.size
            fig["table_points"] = int(runtime.rho_grid.size)
        out[tname] = fig
        print(f"{name} {tname} ({build.real}): text {fig['text_bytes']} B, state {fig['state_bytes']} B, "
              f"stack {fig['stack_bytes']} B, instructions/step median {fig['instructions_per_step_median']} "
              f"max {fig['instructions_per_step_max']} ({fig['ms_per_step_at_clock']:.3f} ms at "
              f"{fig['clock_mhz']:g} MHz), vs host {fig['vs_host_max_v']:.2g} V", file=sys.stderr)
    dv = float(np.max(np.abs(runs["cortex-m4f"].voltage - runs["cortex-m7"].voltage)))
    for fig in out.values():
        fig["float_vs_double_max_v"] = dv
    out["samples"] = int(raw.shape[1])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1500, help="replayed samples (from the start of the record)")
    ap.add_argument("--controllers", default="lpv,clipped_optimal,nmpc_rti")
    args = ap.parse_args()
    missing = missing_tools()
    if missing:
        reason = f"{', '.join(missing)} not found (installed by .ci/setup-system)"
        print(f"embedded benchmark skipped: {reason}", file=sys.stderr)
        emit({"skipped": reason})
        return
    problem = default_problem()
    figures = {}
    with tempfile.TemporaryDirectory() as tmp:
        for spec in args.controllers.split(","):
            figures[spec] = controller_figures(problem, spec.strip(), Path(tmp), args.samples)
    emit({"controllers": figures, "targets": {k: {"machine": t.machine, "real": t.real} for k, t in TARGETS.items()},
          "goals": {"nmpc_rti": {"cortex-m7": {"instructions_per_step_max": 150_000, "text_bytes": 120_000},
                                 "cortex-m4f": {"instructions_per_step_max": 300_000}},
                    "lpv": {"cortex-m4f": {"instructions_per_step_max": 3_000}, "table_bytes": 32_768,
                            "static_ram_bytes": 8192}}})


if __name__ == "__main__":
    main()
