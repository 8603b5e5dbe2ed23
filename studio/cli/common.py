"""Options shared by the ``studio`` subcommands."""

from __future__ import annotations

import argparse
import json
import math

from studio.errors import SolverError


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
