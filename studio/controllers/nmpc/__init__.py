"""NMPC comparison controllers, from the same CasADi plant as the simulator.

Two variants of one optimal control problem (:mod:`~studio.controllers.nmpc.model`):

* ``nmpc_ipopt`` (:class:`NMPCIpopt`): the full nonlinear problem solved by IPOPT at every
  sample, in the simulator's Python loop: the offline quality reference;
* ``nmpc_rti`` (:class:`NMPCRTI`): one warm-started Gauss-Newton SQP iteration per sample with a
  condensed, box-constrained QP solved by a fixed number of projected-Newton iterations: a
  :class:`~studio.controllers.base.CasadiController` that runs inside the compiled simulator and
  is generated to static-memory C by :mod:`studio.codegen`.

Both estimate the state with the constant-gain extended Kalman filter of
:mod:`~studio.controllers.nmpc.estimator` from the paper's sensors. Design choices, weights and
measured figures: ``docs/tutorials/70-nmpc-beside-lpv.md``.

Registered controller kinds: ``nmpc_rti[:OPTIONS]`` and ``nmpc_ipopt[:OPTIONS]``, OPTIONS a
comma-separated list of :class:`NMPCSettings` fields, e.g. ``nmpc_rti:horizon=30,rate_weight=1``.
"""

from __future__ import annotations

import dataclasses

from studio.controllers.nmpc.estimator import Estimator, EstimatorDesign, design_estimator
from studio.controllers.nmpc.ipopt import NMPCIpopt
from studio.controllers.nmpc.model import PredictionModel
from studio.controllers.nmpc.qp import BoxQP
from studio.controllers.nmpc.rti import NMPCRTI, STATUS_OK, STATUS_PASSIVE, STATUS_SHIFTED, STATUS_UNCONVERGED
from studio.settings import NMPCSettings, unknown_key_message
from studio.errors import StudioInputError

__all__ = [
    "NMPCRTI",
    "STATUS_OK",
    "STATUS_PASSIVE",
    "STATUS_SHIFTED",
    "STATUS_UNCONVERGED",
    "BoxQP",
    "Estimator",
    "EstimatorDesign",
    "NMPCIpopt",
    "NMPCSettings",
    "PredictionModel",
    "design_estimator",
    "parse_options",
]


def parse_options(text: str | None, where: str = "NMPC options", base: NMPCSettings | None = None) -> NMPCSettings:
    """``base`` (default :class:`NMPCSettings`) with the fields of ``"field=value,field=value"``
    replaced (``None`` or empty: ``base`` itself)."""
    settings = base if base is not None else NMPCSettings()
    if not text:
        return settings
    fields = {f.name: f for f in dataclasses.fields(NMPCSettings)}
    changes = {}
    for item in text.split(","):
        key, sep, value = (s.strip() for s in item.partition("="))
        if not sep or not key:
            raise StudioInputError(f"{where}: {item!r} is not field=value")
        if key not in fields:
            raise StudioInputError(unknown_key_message(key, fields, where))
        default = getattr(settings, key)
        try:
            if isinstance(default, bool):
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError
                changes[key] = value.lower() in ("true", "1")
            elif isinstance(default, int):
                changes[key] = int(value)
            elif isinstance(default, float):
                changes[key] = float(value)
            else:
                changes[key] = value
        except ValueError:
            raise StudioInputError(f"{where}: field {key!r} must be a {type(default).__name__}, got {value!r}") \
                from None
    return settings.replace(**changes)


def rti_from_spec(problem, arg: str | None) -> NMPCRTI:
    """``nmpc_rti[:option=value,...]``: real-time iteration NMPC with :class:`NMPCSettings` options."""
    return NMPCRTI(problem, parse_options(arg, f"controller 'nmpc_rti:{arg}'", problem.design.nmpc))


def ipopt_from_spec(problem, arg: str | None) -> NMPCIpopt:
    """``nmpc_ipopt[:option=value,...]``: NMPC solved to convergence by IPOPT at every sample."""
    return NMPCIpopt(problem, parse_options(arg, f"controller 'nmpc_ipopt:{arg}'", problem.design.nmpc))
