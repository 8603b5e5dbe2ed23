"""``studio design lpv`` and ``studio design lpv_h2``: design, verify and save an LPV controller."""

from __future__ import annotations

import json
import sys


#: option -> (settings field, help); every default is the problem's ``[design.lpv]``
LPV_OPTIONS = {
    "--grid": ("grid_points", int, "design grid points over [-rho_max, rho_max]"),
    "--rho-max": ("rho_max", float, "range of the base velocity rho (m/s)"),
    "--rate-bound": ("rate_bound", float, "bound on |d rho/dt| (m/s^2)"),
    "--eps": ("eps", float, "quasi-LPV eps of sign(rho)/rho -> 1/(|rho|+eps) (m/s)"),
    "--backoff": ("backoff", float, "relative gamma back-off of the second objective"),
    "--objective": ("objective", str, "second objective at the backed-off gamma: modal or gamma"),
    "--basis": ("basis", str, "basis of Y(rho): abs, affine, constant or quadratic"),
    "--solver": ("solver", str, "SDP solver: CLARABEL or SCS"),
}


def register(subparsers) -> None:
    from studio.cli.common import add_problem_option

    design = subparsers.add_parser("design", help="controller synthesis (studio design lpv)",
                                   description="Controller synthesis. 'studio design lpv --help' for the LPV design.")
    sub = design.add_subparsers(dest="design_command", required=True)
    p = sub.add_parser("lpv", help="gridded, rate-bounded LPV H-infinity output feedback (LMIs)",
                       description="Design and verify the LPV controller, print its summary as JSON, and save it "
                                   "with --out. Every setting not given here comes from the problem's [design.lpv] "
                                   "table.")
    add_problem_option(p)
    p.add_argument("--design", choices=("lpv", "lpv_paper"), default="lpv",
                   help="named procedure: the problem's [design.lpv] (lpv, the studio's) or the paper's literal "
                        "one (lpv_paper)")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="write the verified design to FILE (JSON), for 'lpv:FILE' and 'studio codegen'; default: "
                        "write no file (the design cache in $STUDIO_CACHE keeps it for 'lpv')")
    for option, (field, kind, text) in LPV_OPTIONS.items():
        p.add_argument(option, dest=field, type=kind, default=None, help=f"{text} (default: the problem's)")
    p.add_argument("--figure", metavar="FILE", default=None,
                   help="also write the frozen-rho frequency responses to FILE (PNG)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object on one line")
    p.set_defaults(handler=run_lpv)

    h = sub.add_parser("lpv_h2", help="observer-based LPV H2 in force coordinates (LMIs; docs/lpv-h2.md)",
                       description="Design and verify the LPV H2 controller of the problem's [design.lpv_h2], print "
                                   "its summary as JSON, and save it with --out (for 'lpv_h2:FILE').")
    add_problem_option(h)
    h.add_argument("--out", metavar="FILE", default=None, help="write the verified design to FILE (JSON)")
    h.add_argument("--json", action="store_true", help="print the summary as one JSON object on one line")
    h.set_defaults(handler=run_lpv_h2)


def run_lpv(args) -> int:
    from studio.fileio import check_output_file
    from studio.controllers.design_cache import lpv_design
    from studio.problem import load_problem

    if args.out:
        check_output_file(args.out, "--out")
    if args.figure:
        check_output_file(args.figure, "--figure")
    problem = load_problem(args.problem)
    given = {field: getattr(args, field) for field, _, _ in LPV_OPTIONS.values() if getattr(args, field) is not None}
    own = problem.design.lpv
    named = own.named(args.design)
    given = {f: getattr(named, f) for f in own.__dataclass_fields__ if getattr(named, f) != getattr(own, f)} | given
    design, cached = lpv_design(problem, **given)
    summary = design.summary() | {"from_cache": cached}
    for note in summary.get("solver_notes", []):
        print(f"studio design lpv: warning: {note}", file=sys.stderr)
    if _refuse_or_save(design, summary, args, "lpv"):
        return 1
    if args.figure:
        from studio.synthesis.figures import plot_frozen_responses

        plot_frozen_responses(design, args.figure)
        summary["figure"] = str(args.figure)
    print(json.dumps(summary, indent=None if args.json else 1))
    return 0


def _refuse_or_save(design, summary: dict, args, command: str) -> int:
    """1 after printing the summary and why, for a design that failed verification (it is not
    saved); else 0, having saved it to ``--out`` if given."""
    if not design.verified:
        print(json.dumps(summary, indent=None if args.json else 1))
        print(f"studio design {command}: error: the design failed verification and is not saved: "
              + "; ".join(design.verification.messages), file=sys.stderr)
        return 1
    if args.out:
        design.save(args.out)
        summary["design_file"] = str(args.out)
    return 0


def run_lpv_h2(args) -> int:
    from studio.fileio import check_output_file
    from studio.problem import load_problem
    from studio.synthesis.h2 import design_lpv_h2

    if args.out:
        check_output_file(args.out, "--out")
    design = design_lpv_h2(load_problem(args.problem))
    summary = design.summary() | {"messages": design.verification.messages}
    if _refuse_or_save(design, summary, args, "lpv_h2"):
        return 1
    print(json.dumps(summary, indent=None if args.json else 1))
    return 0
