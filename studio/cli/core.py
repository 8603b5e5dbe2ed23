"""Core commands: reproduce, simulate, modal, records, passive-sweep, time-scale."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from studio.cli.common import add_problem_option
from studio.errors import StudioInputError
from studio.problem import load_problem


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper end to end (results.json, tables, figures)")
    add_problem_option(p)
    p.add_argument("--out", default="results", metavar="DIR", help="output directory (default: results)")
    p.add_argument("--quick", action="store_true", help="coarser grids and fewer starts, for a fast check")
    p.add_argument("--design-damper", choices=("identified", "nominal"), default="identified",
                   help="design the controllers on the identified damper (default) or on the problem's own")
    p.set_defaults(handler=cmd_reproduce)

    p = sub.add_parser("simulate", help="simulate one earthquake case")
    add_problem_option(p)
    p.add_argument("--record", required=True, help="packaged record name (see `studio records`) or an AT2 file")
    p.add_argument("--pga", type=float, required=True, metavar="G", help="peak ground acceleration (g)")
    p.add_argument("--time-scale", type=float, default=None, metavar="S",
                   help="play the record S times faster (default: the problem's)")
    p.add_argument("--controller", default="passive:4", help="without | passive:V | lpv[:FILE] | clipped_optimal | ...")
    p.add_argument("--noise-seed", type=int, default=None, help="add seeded sensor noise")
    p.add_argument("--json", action="store_true", help="print one JSON object with the case keys")
    p.add_argument("--plot", metavar="PNG", default=None, help="save time histories to this file")
    p.set_defaults(handler=cmd_simulate)

    p = sub.add_parser("modal", help="natural frequencies and damping ratios of the problem's structure")
    add_problem_option(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(handler=cmd_modal)

    p = sub.add_parser("records", help="list the packaged ground-motion records")
    add_problem_option(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(handler=cmd_records)

    p = sub.add_parser("passive-sweep", help="constant-voltage sweep (paper Fig. 3)")
    add_problem_option(p)
    p.add_argument("--record", default=None)
    p.add_argument("--pga", type=float, nargs="+", default=None, metavar="G")
    p.add_argument("--json", action="store_true")
    p.set_defaults(handler=cmd_passive_sweep)

    p = sub.add_parser("fit-time-scale", help="fit the record time-scale factor to the paper's without-damper rows")
    add_problem_option(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(handler=cmd_fit_time_scale)


def cmd_reproduce(args) -> int:
    from studio.paper.reproduce import reproduce

    reproduce(args.problem, args.out, quick=args.quick, design_damper=args.design_damper)
    return 0


def cmd_simulate(args) -> int:
    from studio.simulation.case import run_case

    problem = load_problem(args.problem)
    run = run_case(problem, args.record, args.pga, args.controller, time_scale=args.time_scale,
                   noise_seed=args.noise_seed)
    row = dict(run.row)
    if row.get("shaker_exceeded"):
        print(f"warning: {row['shaker_message']}", file=sys.stderr)
    if args.plot:
        run.plot(Path(args.plot), f"{args.record} {args.pga:g} g")
    if args.json:
        print(json.dumps(row))
    else:
        width = max(len(k) for k in row)
        for k, v in row.items():
            print(f"{k:<{width}}  {v:.4g}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    return 0


def cmd_modal(args) -> int:
    from studio.models.structure import ShearBuilding

    problem = load_problem(args.problem)
    m = ShearBuilding.from_spec(problem.structure).modal()
    if args.json:
        print(json.dumps({"frequencies_hz": m.frequencies_hz.tolist(), "damping_ratios": m.damping_ratios.tolist(),
                          "undamped_frequencies_hz": m.undamped_frequencies_hz.tolist()}))
    else:
        print(f"{problem.name}: modes of the structure without damper")
        print(" mode  frequency (Hz)  damping ratio (%)")
        for i, (f, z) in enumerate(zip(m.frequencies_hz, m.damping_ratios)):
            print(f" {i + 1:4d}  {f:14.3f}  {100 * z:17.3f}")
    return 0


def cmd_records(args) -> int:
    from studio.excitation import load_record, packaged_records

    rows = []
    for name, path in packaged_records().items():
        m = load_record(name)
        rows.append({"name": name, "file": Path(path).name, "dt_s": m.dt, "points": m.n, "duration_s": m.duration,
                     "pga_g": m.pga_g})
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"{'name':<12} {'file':<30} {'dt (s)':>7} {'points':>7} {'duration (s)':>12} {'PGA (g)':>8}")
        for r in rows:
            print(f"{r['name']:<12} {r['file']:<30} {r['dt_s']:7.3f} {r['points']:7d} {r['duration_s']:12.2f} {r['pga_g']:8.3f}")
    return 0


def cmd_passive_sweep(args) -> int:
    from studio.paper.baselines import passive_sweep

    problem = load_problem(args.problem)
    if args.pga is not None and any(not np.isfinite(g) or g <= 0 for g in args.pga):
        raise StudioInputError(f"--pga values must be positive, got {args.pga}")
    sweep = passive_sweep(problem, record=args.record, pga_g=args.pga, progress=not args.json)
    if args.json:
        print(json.dumps(sweep.as_dict()))
    else:
        print("peak 2nd-floor acceleration (cm/s^2) by voltage")
        print("  pga  " + " ".join(f"{v:6g}V" for v in sweep.voltages_v) + "   best")
        for g, row, b in zip(sweep.pga_g, sweep.peak_acc2_cm_s2, sweep.best_v):
            print(f" {g:4.2f}  " + " ".join(f"{x:7.1f}" for x in row) + f"   {b:g} V")
    return 0


def cmd_fit_time_scale(args) -> int:
    from studio.paper.baselines import fit_time_scale

    problem = load_problem(args.problem)
    fit = fit_time_scale(problem, progress=not args.json)
    if args.json:
        print(json.dumps(fit.as_dict()))
    else:
        print(f"best time scale {fit.best:g}, RMS log residual {fit.best_residual:.3f}")
        for m, r in fit.ratios.items():
            print(f"  {m:<18} sim/paper: " + ", ".join(f"{x:.2f}" for x in r))
    print(f"(the problem file uses time_scale = {problem.simulation.time_scale:g})", file=sys.stderr)
    return 0
