"""Core commands: reproduce, simulate, modal, records, passive-sweep, time-scale."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from studio.cli.common import add_case_options, add_json_option, add_problem_option, add_quiet_option, controller_help, finite_json
from studio.errors import StudioInputError
from studio.fileio import check_output_dir, check_output_file
from studio.problem import load_problem


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper end to end (index.html, results.json, tables, figures)",
                       description="Run the paper's pipeline (identification, LPV design, time-scale fit, passive "
                                   "sweeps, Tables I-II for every controller, robustness, generated C, NMPC) and "
                                   "write index.html (the report), results.json, CSV and text tables and PNG figures "
                                   "into DIR. Designs come from the design cache in $STUDIO_CACHE when a verified "
                                   "one is stored.")
    add_problem_option(p)
    p.add_argument("--out", default="results", metavar="DIR", help="output folder (default: results)")
    p.add_argument("--quick", action="store_true",
                   help="coarser grids, fewer starts and samples, no IPOPT closed loops: a fast check")
    p.add_argument("--design-damper", choices=("identified", "nominal"), default=None,
                   help="design the controllers on the identified damper or on the problem's own (default: the "
                        "problem's [reproduce] design_damper; identified when the identification runs)")
    add_quiet_option(p)
    p.set_defaults(handler=cmd_reproduce)

    p = sub.add_parser("simulate", help="simulate one earthquake case",
                       description="Simulate one earthquake case: the record scaled to PGA G, played the problem's "
                                   "time scale faster, the controller in the compiled 500 Hz loop; prints the "
                                   "case's metrics.")
    add_problem_option(p)
    add_case_options(p)
    p.add_argument("--controller", default="passive:4", metavar="SPEC",
                   help=controller_help("controller spec (default: passive:4): "))
    p.add_argument("--noise-seed", type=int, default=None, metavar="N",
                   help="add sensor noise at the problem's levels, seeded with N (default: no noise)")
    add_json_option(p, "the case's keys")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="also save the time histories to FILE (PNG or SVG by suffix)")
    p.set_defaults(handler=cmd_simulate)

    p = sub.add_parser("modal", help="natural frequencies and damping ratios of the problem's structure")
    add_problem_option(p)
    add_json_option(p, "the frequencies (Hz) and damping ratios")
    p.set_defaults(handler=cmd_modal)

    p = sub.add_parser("records", help="list the packaged ground-motion records, as recorded and as the problem plays them",
                       description="List the packaged records: sampling, duration and PGA as recorded, and as the "
                                   "problem plays them (its time scale): duration, 5-95 %% significant duration, "
                                   "Arias intensity at the recorded PGA, and the problem's cases on each record.")
    add_problem_option(p)
    add_json_option(p, "the records")
    p.set_defaults(handler=cmd_records)

    p = sub.add_parser("passive-sweep", help="constant-voltage sweep (paper Fig. 3)",
                       description="Peak top-floor acceleration for constant voltages, per intensity, and the best "
                                   "voltage (defaults from the problem's [passive_sweep] table and cases).")
    add_problem_option(p)
    p.add_argument("--record", default=None, metavar="RECORD",
                   help="record name or AT2 file (default: the problem's [passive_sweep] record)")
    p.add_argument("--pga", type=float, nargs="+", default=None, metavar="G",
                   help="intensities (g) (default: the problem's [passive_sweep] pga_g)")
    add_json_option(p, "the sweep")
    add_quiet_option(p)
    p.set_defaults(handler=cmd_passive_sweep)

    p = sub.add_parser("fit-time-scale", help="fit the record time-scale factor to the paper's without-damper rows")
    add_problem_option(p)
    add_json_option(p, "the fit")
    add_quiet_option(p)
    p.set_defaults(handler=cmd_fit_time_scale)


def cmd_reproduce(args) -> int:
    from studio.paper.reproduce import reproduce

    check_output_dir(args.out, "--out")
    reproduce(args.problem, args.out, quick=args.quick, design_damper=args.design_damper, quiet=args.quiet)
    return 0


def cmd_simulate(args) -> int:
    from studio.metrics import benchmark_indices
    from studio.simulation.case import run_case

    if args.plot:
        check_output_file(args.plot, "--plot")
    problem = load_problem(args.problem)
    run = run_case(problem, args.record, args.pga, args.controller, time_scale=args.time_scale,
                   noise_seed=args.noise_seed)
    run.require_finite()
    row = dict(run.row)
    if row["controller"] != "without":  # the benchmark indices are ratios to the structure without damper
        ref = run_case(problem, args.record, args.pga, "without", time_scale=args.time_scale,
                       noise_seed=args.noise_seed).row
        row["j_indices"] = benchmark_indices(row, ref)
    for w in run.warnings:
        print(f"studio simulate: warning: {w}", file=sys.stderr)
    if args.plot:
        run.plot(Path(args.plot), f"{args.record} {args.pga:g} g")
    if args.json:
        print(finite_json(row))
        return 0
    nested = {k: row.pop(k) for k in ("per_floor", "per_damper", "j_indices") if k in row}
    width = max(len(k) for k in row)
    for k, v in row.items():
        if k != "warnings":
            print(f"{k:<{width}}  {v:.4g}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    for key, names in (("per_floor", "levels"), ("per_damper", "dampers")):
        table = nested[key]
        print(f"\n  {key.replace('_', ' '):<26}" + "  ".join(f"{x:>10}" for x in table[names]))
        for metric, values in table.items():
            if isinstance(values, list) and values and not isinstance(values[0], str):
                print(f"  {metric:<26}" + "  ".join(f"{x:10.4g}" for x in values))
    if "j_indices" in nested:
        print("\nbenchmark indices (ratios to the structure without damper; J6, J9 within the run)")
        print("  " + "  ".join(f"{k}={v:.3f}" for k, v in nested["j_indices"].items()))
    return 0


def cmd_modal(args) -> int:
    from studio.models.structure import ShearBuilding

    problem = load_problem(args.problem)
    m = ShearBuilding.from_spec(problem.structure).modal()
    # overdamped modes have no damped frequency: their damping ratio is reported as null (>= 1)
    zetas = [float(z) if np.isfinite(z) else None for z in m.damping_ratios]
    if args.json:
        print(finite_json({"frequencies_hz": m.frequencies_hz.tolist(), "damping_ratios": zetas,
                           "undamped_frequencies_hz": m.undamped_frequencies_hz.tolist()}))
    else:
        print(f"{problem.name}: modes of the structure without damper")
        print(" mode  frequency (Hz)  damping ratio (%)")
        for i, (f, z) in enumerate(zip(m.frequencies_hz, zetas)):
            print(f" {i + 1:4d}  {f:14.3f}  " + (f"{100 * z:17.3f}" if z is not None else f"{'overdamped':>17}"))
    return 0


def cmd_records(args) -> int:
    from studio.excitation import load_record, packaged_records
    from studio.report.spectra import record_measures

    problem = load_problem(args.problem)
    ts = problem.simulation.time_scale
    rows = []
    for name, path in packaged_records().items():
        m = load_record(name)
        played = record_measures(m.time_scaled(ts).acc, m.dt / ts)
        rows.append({"name": name, "file": Path(path).name, "dt_s": m.dt, "points": m.n, "duration_s": m.duration,
                     "pga_g": m.pga_g, "time_scale": ts, "played_dt_s": played["dt_s"],
                     "played_duration_s": played["duration_s"], "played_d5_95_s": played["d5_95_s"],
                     "played_arias_m_s": played["arias_m_s"],
                     "cases_pga_g": [c.pga_g for c in problem.cases if c.record == name]})
    if args.json:
        print(finite_json(rows))
    else:
        print(f"{problem.name}: records played {ts:g}x faster; Arias intensity and 5-95 % duration as played, "
              "at the recorded PGA")
        print(f"{'name':<12} {'file':<30} {'dt (s)':>7} {'points':>7} {'duration (s)':>12} {'PGA (g)':>8}"
              f" {'played (s)':>10} {'D5-95 (s)':>9} {'Arias (m/s)':>11}  cases (g)")
        for r in rows:
            cases = ", ".join(f"{g:g}" for g in r["cases_pga_g"]) or "-"
            print(f"{r['name']:<12} {r['file']:<30} {r['dt_s']:7.3f} {r['points']:7d} {r['duration_s']:12.2f} "
                  f"{r['pga_g']:8.3f} {r['played_duration_s']:10.2f} {r['played_d5_95_s']:9.2f} "
                  f"{r['played_arias_m_s']:11.4f}  {cases}")
    return 0


def cmd_passive_sweep(args) -> int:
    from studio.paper.baselines import passive_sweep

    problem = load_problem(args.problem)
    if args.pga is not None and any(not np.isfinite(g) or g <= 0 for g in args.pga):
        raise StudioInputError(f"--pga values must be positive, got {args.pga}")
    from studio.report.progress import Progress

    spec = problem.sweep_plan()
    n = len(args.pga if args.pga is not None else spec.pga_g) * len(spec.voltages_v)
    progress = Progress("passive-sweep", quiet=args.json or args.quiet)
    progress.start("closed loops", n, "closed loops")
    sweep = passive_sweep(problem, record=args.record, pga_g=args.pga, progress=progress)
    progress.close()
    if args.json:
        print(finite_json(sweep.as_dict()))
    else:
        print("peak 2nd-floor acceleration (cm/s^2) by voltage")
        print("  pga  " + " ".join(f"{v:6g}V" for v in sweep.voltages_v) + "   best")
        for g, row, b in zip(sweep.pga_g, sweep.peak_acc2_cm_s2, sweep.best_v):
            print(f" {g:4.2f}  " + " ".join(f"{x:7.1f}" for x in row) + f"   {b:g} V")
    return 0


def cmd_fit_time_scale(args) -> int:
    from studio.paper.baselines import fit_time_scale

    problem = load_problem(args.problem)
    from studio.report.progress import Progress

    progress = Progress("fit-time-scale", quiet=args.json or args.quiet)
    candidates = np.arange(2.0, 8.01, 0.25)
    progress.start("time scales", len(candidates), "time scales")
    fit = fit_time_scale(problem, candidates, progress=progress)
    progress.close()
    if args.json:
        print(finite_json(fit.as_dict()))
    else:
        print(f"best time scale {fit.best:g}, RMS log residual {fit.best_residual:.3f}")
        for m, r in fit.ratios.items():
            print(f"  {m:<18} sim/paper: " + ", ".join(f"{x:.2f}" for x in r))
    if not args.quiet:
        print(f"(the problem file uses time_scale = {problem.simulation.time_scale:g})", file=sys.stderr)
    return 0
