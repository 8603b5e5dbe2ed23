"""``studio bound``: the best any semi-active controller could do on a record, see :mod:`studio.bound`."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from studio.cli.common import add_case_options, add_problem_option, finite_json
from studio.errors import StudioInputError
from studio.fileio import check_output_file


def register(sub) -> None:
    p = sub.add_parser("bound", help="the clairvoyant semi-active bound on one case (IPOPT, replayed exactly)",
                       description="The optimal voltage history for the whole record, the ground motion known in "
                                   "advance, with the peak base drift at most that of --drift-of (default passive:4) "
                                   "or --drift-cm; solved by IPOPT on the smoothed plant and replayed in the exact "
                                   "simulator. The replayed figure is the bound. Progress goes to stderr.")
    add_problem_option(p)
    add_case_options(p)
    drift = p.add_mutually_exclusive_group()
    drift.add_argument("--drift-cm", type=float, default=None, metavar="D", help="peak base drift allowed (cm)")
    drift.add_argument("--drift-of", default=None, metavar="CONTROLLER",
                       help="allow the peak base drift of this controller on the case (default: passive:4); "
                            "its efficiency is reported too")
    p.add_argument("--objective", choices=("peak", "rms"), default="peak",
                   help="minimise the peak (default) or the RMS 2nd-floor absolute acceleration")
    p.add_argument("--substeps", type=int, default=None, metavar="K", help="RK4 substeps per sample in the solver (default 2)")
    p.add_argument("--delta-mm-s", type=float, default=None, metavar="DELTA",
                   help="smoothing velocity of the Coulomb sign in the solver, mm/s (default 1)")
    p.add_argument("--voltage-csv", metavar="FILE", default=None, help="write the optimal voltage history (t, v) here")
    p.add_argument("--json", action="store_true", help="print one JSON object with the figures")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(handler=cmd_bound)


def cmd_bound(args) -> int:
    from studio.bound import BoundSettings, TranscriptionSettings, semi_active_bound
    from studio.bound.solve import OBJECTIVE_METRIC
    from studio.problem import load_problem

    if args.drift_cm is not None and (not math.isfinite(args.drift_cm) or args.drift_cm <= 0):
        raise StudioInputError(f"--drift-cm {args.drift_cm:g}: must be a positive number of cm")
    if args.voltage_csv:
        check_output_file(args.voltage_csv, "--voltage-csv")
    defaults = TranscriptionSettings()
    transcription = TranscriptionSettings(
        objective=args.objective, substeps=args.substeps if args.substeps is not None else defaults.substeps,
        delta=args.delta_mm_s * 1e-3 if args.delta_mm_s is not None else defaults.delta)
    problem = load_problem(args.problem)

    stream = sys.stderr  # bound now: the solver's own stderr is held back while IPOPT runs, progress is not

    def progress(line: str) -> None:
        print(f"[bound] {line}", file=stream, flush=True)

    result = semi_active_bound(problem, args.record, args.pga, drift_cm=args.drift_cm, drift_of=args.drift_of,
                               time_scale=args.time_scale, settings=BoundSettings(transcription),
                               progress=None if args.quiet else progress)
    if args.voltage_csv:
        path = Path(args.voltage_csv)
        lines = ["time_s,voltage_v"] + [f"{t:.6f},{v:.6f}" for t, v in zip(result.time, result.voltage)]
        path.write_text("\n".join(lines) + "\n")
    for warning in result.checks.get("warnings", []):
        print(f"warning: {warning}", file=sys.stderr)
    figures = result.as_dict()
    if args.json:
        print(finite_json(figures))
        return 0
    what = "peak" if result.objective == "peak" else "RMS"
    vs = figures["voltage"]
    print(f"{result.record} {result.pga_g:g} g (time scale {result.time_scale:g}), {what} 2nd-floor absolute acceleration")
    print(f"  drift limit          {result.drift_limit_cm:.4f} cm ({result.drift_reference})")
    print(f"  bound (replayed)     {result.bound_cm_s2:.2f} cm/s^2 at {result.peak_drift_cm:.4f} cm peak drift")
    print(f"  solver's figure      {result.solver_cm_s2:.2f} cm/s^2 (gap {result.replay_gap_pct:+.3f} %)")
    print(f"  passive frontier     {figures['passive_frontier_cm_s2']:.2f} cm/s^2 at the same drift")
    ref = figures["reference"]
    if ref is not None:
        print(f"  {ref['controller']:<20} {ref[OBJECTIVE_METRIC[result.objective]]:.2f} cm/s^2 at {ref['peak_drift_cm']:.4f} cm: "
              f"efficiency {ref['efficiency']:.3f}")
    print(f"  optimal voltage      mean {vs['mean_v']:.2f} V, {100 * vs['share_at_0v']:.1f} % of samples at 0 V, "
          f"{100 * vs['share_at_vmax']:.1f} % at {result.v_max:g} V")
    print(f"  IPOPT                {result.ipopt_iterations} iterations over {result.solves} solve(s), "
          f"{result.intervals} intervals, {result.seconds:.1f} s in all")
    return 0
