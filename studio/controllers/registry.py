"""Controller specifications as strings, shared by the API, the CLI and studies.

``kind[:argument]`` resolves to a :class:`~studio.controllers.base.Controller` for a problem:

=====================  ==========================================================================
``without``            the structure without its damper
``passive:V``          constant voltage ``V``
``lpv[:FILE]``         the LPV controller (default design of the problem, or a design file)
``lpv_no_aw[:FILE]``   the same without anti-windup
``lpv_paper``          the LPV controller of the paper's literal procedure (uncertified, for comparison)
``lpv_h2[:FILE]``      the observer-based LPV H2 controller in force coordinates (``[design.lpv_h2]``)
``clipped_optimal``    clipped-optimal (LQG) control, ``[:FILE]`` a saved design
``nmpc_rti[:opts]``    NMPC, real-time iteration (``option=value,...``)
``nmpc_ipopt[:opts]``  NMPC solved to convergence by IPOPT (slow, a reference)
``c:DIR``              generated C (a folder written by ``studio codegen``), through ctypes
=====================  ==========================================================================
"""

from __future__ import annotations

from typing import Callable

from studio.controllers import clipped_optimal, generated, lpv, lpv_h2, nmpc
from studio.controllers.base import Controller
from studio.controllers.passive import Passive, Without
from studio.errors import StudioInputError

Factory = Callable[[object, str | None], Controller]  # (problem, argument after ':') -> controller


def _without(problem, arg) -> Controller:
    if arg:
        raise StudioInputError(f"controller 'without' takes no argument, got {arg!r}")
    return Without(problem.n_dampers)


def _passive(problem, arg) -> Controller:
    if arg is None:
        raise StudioInputError("controller 'passive' needs a voltage: passive:V, e.g. passive:4 (passive:V1,V2,... "
                               "gives each damper its own)")
    try:
        volts = [float(x) for x in arg.split(",")]
    except ValueError:
        raise StudioInputError(f"controller 'passive:{arg}': the voltage must be a number") from None
    if len(volts) not in (1, problem.n_dampers):
        raise StudioInputError(f"controller 'passive:{arg}': {len(volts)} voltages for {problem.n_dampers} dampers")
    volts = volts * problem.n_dampers if len(volts) == 1 else volts
    for v, d in zip(volts, problem.dampers):
        if not 0 <= v <= d.v_max:
            raise StudioInputError(f"controller 'passive:{arg}': voltage must be in [0, {d.v_max:g}] V"
                                   + (f" for damper {d.name!r}" if problem.n_dampers > 1 else ""))
    return Passive(volts if problem.n_dampers > 1 else volts[0], problem.n_dampers)


def _generated_c(problem, arg) -> Controller:
    if not arg:
        raise StudioInputError("controller 'c' needs a directory written by `studio codegen`: c:DIR")
    return generated.load_generated(arg, problem)


_FACTORIES: dict[str, Factory] = {
    "without": _without,
    "passive": _passive,
    "lpv": lpv.from_spec,
    "lpv_no_aw": lpv.from_spec_no_aw,
    "lpv_paper": lpv.from_spec_paper,
    "lpv_h2": lpv_h2.from_spec,
    "clipped_optimal": clipped_optimal.from_spec,
    "nmpc_rti": nmpc.rti_from_spec,
    "nmpc_ipopt": nmpc.ipopt_from_spec,
    "c": _generated_c,
}


def _lpv_check(problem) -> None:
    from studio.models.dampers import BinghamType, make_damper

    d = problem.single_damper("the LPV controller")
    if not isinstance(make_damper(d.model, d.params), BinghamType):
        raise StudioInputError(f"damper {d.name!r} is {d.model!r}; the quasi-LPV model needs a Bingham-type damper "
                               "(modified-bingham or bingham)")
    lpv.required_inputs(problem)


def _nmpc_check(problem) -> None:
    from studio.controllers.estimation import channel_model
    from studio.controllers.nmpc.model import check_dampers
    from studio.models.structure import ShearBuilding

    check_dampers(problem)
    channel_model(ShearBuilding.from_spec(problem.structure), problem.sensors, "the NMPC estimator")


def _lpv_h2_check(problem) -> None:
    _lpv_check(problem)
    lpv.required_inputs(problem, "lpv_h2", displacement=True)


#: what each kind needs of a problem, checked without designing anything
_CHECKS = {"lpv": _lpv_check, "lpv_no_aw": _lpv_check, "lpv_paper": _lpv_check, "lpv_h2": _lpv_h2_check,
           "clipped_optimal": lambda p: clipped_optimal.required_inputs(p),
           "nmpc_rti": _nmpc_check, "nmpc_ipopt": _nmpc_check}


def requirements(problem) -> dict[str, str]:
    """For each registered kind, ``"ok"`` if ``problem`` has what it needs (dampers, channels),
    else the reason it would be refused (without designing anything; ``c`` is not checked)."""
    out = {}
    for kind in known_kinds():
        if kind == "c":
            continue
        try:
            check = _CHECKS.get(kind)
            if check is not None:
                check(problem)
            out[kind] = "ok"
        except StudioInputError as exc:
            out[kind] = str(exc)
    return out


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
