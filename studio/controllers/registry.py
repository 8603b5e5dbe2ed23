"""Controller specifications as strings, shared by the API, the CLI and studies.

``kind[:argument]`` resolves to a :class:`~studio.controllers.base.Controller` for a problem:

=====================  ==========================================================================
``without``            the structure without its damper
``passive:V``          constant voltage ``V``
``lpv[:FILE]``         the LPV controller (default design of the problem, or a design file)
``lpv_no_aw[:FILE]``   the same without anti-windup
``lpv_paper``          the LPV controller of the paper's literal procedure (uncertified, for comparison)
``clipped_optimal``    clipped-optimal (LQG) control, ``[:FILE]`` a saved design
``nmpc_rti[:opts]``    NMPC, real-time iteration (``option=value,...``)
``nmpc_ipopt[:opts]``  NMPC solved to convergence by IPOPT (slow, a reference)
``c:DIR``              generated C (a folder written by ``studio codegen``), through ctypes
=====================  ==========================================================================
"""

from __future__ import annotations

from typing import Callable

from studio.controllers import clipped_optimal, lpv, nmpc
from studio.controllers.base import Controller
from studio.controllers.passive import Passive, Without
from studio.errors import StudioInputError

Factory = Callable[[object, str | None], Controller]  # (problem, argument after ':') -> controller


def _without(problem, arg) -> Controller:
    if arg:
        raise StudioInputError(f"controller 'without' takes no argument, got {arg!r}")
    return Without()


def _passive(problem, arg) -> Controller:
    if arg is None:
        raise StudioInputError("controller 'passive' needs a voltage: passive:V, e.g. passive:4")
    try:
        v = float(arg)
    except ValueError:
        raise StudioInputError(f"controller 'passive:{arg}': the voltage must be a number") from None
    if not 0 <= v <= problem.damper.v_max:
        raise StudioInputError(f"controller 'passive:{arg}': voltage must be in [0, {problem.damper.v_max:g}] V")
    return Passive(v)


def _generated_c(problem, arg) -> Controller:
    # generated C is loaded through the code generator's build step; imported here so that the
    # controllers layer does not import codegen at start-up
    from studio.codegen import load_generated

    if not arg:
        raise StudioInputError("controller 'c' needs a directory written by `studio codegen`: c:DIR")
    return load_generated(arg, problem)


_FACTORIES: dict[str, Factory] = {
    "without": _without,
    "passive": _passive,
    "lpv": lpv.from_spec,
    "lpv_no_aw": lpv.from_spec_no_aw,
    "lpv_paper": lpv.from_spec_paper,
    "clipped_optimal": clipped_optimal.from_spec,
    "nmpc_rti": nmpc.rti_from_spec,
    "nmpc_ipopt": nmpc.ipopt_from_spec,
    "c": _generated_c,
}


def register(kind: str, factory: Factory) -> None:
    """Add a controller kind (e.g. a user's own controller) to the spec strings."""
    _FACTORIES[kind] = factory


def known_kinds() -> list[str]:
    return sorted(_FACTORIES)


def resolve(spec: str, problem) -> Controller:
    """Turn ``kind[:argument]`` into a controller for ``problem``."""
    kind, _, arg = spec.partition(":")
    kind = kind.strip().lower().replace("-", "_")
    if kind not in _FACTORIES:
        raise StudioInputError(f"unknown controller {spec!r}; known: {', '.join(sorted(_FACTORIES))}")
    return _FACTORIES[kind](problem, arg or None)
