"""Options shared by the ``studio`` subcommands, and the help texts they share."""

from __future__ import annotations

import argparse
import json
import math

from studio.errors import SolverError

#: every controller spec form the registry knows (``studio.controllers.registry``), for help texts;
#: tests/test_cli_help.py checks that each registered kind is listed here
CONTROLLER_FORMS = {
    "without": "without: the structure without its damper",
    "passive": "passive:V: constant voltage V (0 to the damper's v_max)",
    "lpv": "lpv[:FILE]: the LPV controller (the problem's design, cached on disk, or a design file)",
    "lpv_no_aw": "lpv_no_aw[:FILE]: the same without anti-windup",
    "lpv_paper": "lpv_paper: the LPV controller of the paper's literal procedure (uncertified, for comparison)",
    "lpv_h2": "lpv_h2[:FILE]: the observer-based LPV H2 controller in force coordinates ([design.lpv_h2], or a file)",
    "clipped_optimal": "clipped_optimal[:FILE]: clipped-optimal (LQG) control, designed or from a saved design",
    "nmpc_rti": "nmpc_rti[:OPTION=VALUE,...]: NMPC, one real-time iteration per sample ([design.nmpc] options)",
    "nmpc_ipopt": "nmpc_ipopt[:OPTION=VALUE,...]: NMPC solved by IPOPT at every sample (slow, a reference)",
    "c": "c:DIR: generated C in the loop (a folder written by 'studio codegen')",
}


def controller_help(prefix: str = "") -> str:
    """``prefix`` and every spec form, separated by semicolons (argparse wraps the lines)."""
    return prefix + "; ".join(CONTROLLER_FORMS.values())


def add_case_options(p: argparse.ArgumentParser) -> None:
    """``--record``, ``--pga`` and ``--time-scale``: one earthquake case, as ``studio simulate``
    and ``studio bound`` take it."""
    p.add_argument("--record", required=True, help="a packaged record name (see 'studio records') or an AT2 file")
    p.add_argument("--pga", type=float, required=True, metavar="G", help="peak ground acceleration (g)")
    p.add_argument("--time-scale", type=float, default=None, metavar="S",
                   help="play the record S times faster (default: the problem's [simulation] time_scale)")


def add_problem_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--problem", metavar="FILE", default=None,
                   help="problem file (TOML); default: the paper's two-story testbed")


def _first_nonfinite(obj, path: str = "") -> str | None:
    if isinstance(obj, float) and not math.isfinite(obj):
        return path or "(the value)"
    if isinstance(obj, dict):
        for k, v in obj.items():
            found = _first_nonfinite(v, f"{path}.{k}" if path else str(k))
            if found:
                return found
    if isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            found = _first_nonfinite(v, f"{path}[{i}]")
            if found:
                return found
    return None


def finite_json(obj, **kw) -> str:
    """``json.dumps(obj)`` for the CLI's output, refusing NaN and inf: a command never prints a
    non-finite number with exit status 0 (:class:`~studio.errors.SolverError` names the key)."""
    where = _first_nonfinite(obj)
    if where is not None:
        raise SolverError(f"the result is not finite at '{where}'; nothing printed")
    return json.dumps(obj, **kw)


def add_json_option(p: argparse.ArgumentParser, what: str = "the result") -> None:
    p.add_argument("--json", action="store_true", help=f"print {what} as one JSON object on stdout instead of text")


def add_quiet_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", action="store_true", help="no progress display on stderr")
