"""``studio design lpv``: design, verify and save the gridded LPV controller."""

from __future__ import annotations

import argparse
import json
import sys

#: the command-line options that override a field of the named design's settings
_OVERRIDES = (("grid", "grid_points"), ("rho_max", "rho_max"), ("rate_bound", "rate_bound"), ("eps", "eps"),
              ("backoff", "backoff"), ("objective", "objective"), ("basis", "basis"), ("solver", "solver"))


def register(subparsers) -> None:
    from studio.cli import add_problem_option

    design = subparsers.add_parser("design", help="controller synthesis")
    sub = design.add_subparsers(dest="design_command", required=True)
    p = sub.add_parser("lpv", help="gridded, rate-bounded LPV H-infinity output feedback (LMIs)",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_problem_option(p)
    p.add_argument("--design", choices=("lpv", "lpv_paper"), default="lpv",
                   help="named procedure: the studio's (lpv) or the paper's literal one (lpv_paper)")
    p.add_argument("--out", metavar="FILE", default="lpv_design.json", help="design file to write (JSON)")
    p.add_argument("--grid", type=int, default=None, metavar="N", help="design grid points over [-rho_max, rho_max] (21)")
    p.add_argument("--rho-max", type=float, default=None, help="range of the base velocity rho (m/s; 0.3)")
    p.add_argument("--rate-bound", type=float, default=None, help="bound on |d rho/dt| (m/s^2; 5)")
    p.add_argument("--eps", type=float, default=None, help="quasi-LPV eps of sign(rho)/rho -> 1/(|rho|+eps) (m/s; 0.01)")
    p.add_argument("--backoff", type=float, default=None, help="relative gamma back-off of the later stages (0.2)")
    p.add_argument("--objective", choices=("modal", "gamma"), default=None,
                   help="second objective at the backed-off gamma (named design's)")
    p.add_argument("--basis", choices=("abs", "affine", "constant", "quadratic"), default=None,
                   help="basis of Y(rho) (named design's)")
    p.add_argument("--solver", choices=("CLARABEL", "SCS"), default=None)
    p.add_argument("--figure", metavar="PNG", default=None, help="also write frozen-rho frequency responses")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object on one line")
    p.set_defaults(handler=run_lpv)


def run_lpv(args) -> int:
    from studio.problem import load_problem
    from studio.synthesis import LPVSettings, design_lpv

    problem = load_problem(args.problem)
    overrides = {field: getattr(args, opt) for opt, field in _OVERRIDES if getattr(args, opt) is not None}
    design = design_lpv(problem, LPVSettings.named(args.design), **overrides)
    summary = design.summary()
    indent = None if args.json else 1
    if not design.verified:
        print(json.dumps(summary, indent=indent), file=sys.stdout)
        print("studio design lpv: error: the design failed verification and is not saved: "
              + "; ".join(design.verification.messages), file=sys.stderr)
        return 1
    design.save(args.out)
    summary["design_file"] = str(args.out)
    if args.figure:
        from studio.synthesis.report import plot_frozen_responses

        plot_frozen_responses(design, args.figure)
        summary["figure"] = str(args.figure)
    print(json.dumps(summary, indent=indent))
    return 0
