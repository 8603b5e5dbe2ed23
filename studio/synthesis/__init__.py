"""LMI synthesis: LTI H-infinity and gridded, rate-bounded LPV output feedback (paper IV-C..E).

Public API::

    design = design_lpv(problem)                        # the problem's [design.lpv] ("lpv")
    design = design_lpv(problem, LPVSettings.paper())   # the paper's procedure ("lpv_paper")
    design = design_lpv(problem, rate_bound=10.0)       # any LPVSettings field overrides
    AK, BK, CK, DK = design.controller_matrices(rho)   # y (m/s^2) -> u (V), continuous time
    design.save("lpv_design.json"); LPVDesign.load("lpv_design.json")

    hinf_lmi(generalised_plant) -> LTIDesign           # LTI, cross-checked against control.hinfsyn

    design = design_lpv_h2(problem)                     # observer-based LPV H2, force coordinates

Modules: :mod:`.weights` (weights, sampled loop, generalised plant), :mod:`.lmi` (eliminated
LMIs), :mod:`.sdp` (assembly, Clarabel/SCS), :mod:`.reconstruct` (explicit controller formulas),
:mod:`.lti`, :mod:`.lpv`, :mod:`.verify`, :mod:`.h2` (the observer-based LPV H2 design),
:mod:`.sampled` (the frozen sampled loop), :mod:`.rate` (the rate assumption in a simulation),
:mod:`.storage`, :mod:`.figures` (frequency responses).
The options are :class:`studio.settings.LPVSettings` (a problem's ``[design.lpv]``).
"""

from __future__ import annotations

from studio.settings import LPVSettings
from studio.synthesis.h2 import LPVH2Design, design_lpv_h2, verify_h2
from studio.synthesis.lpv import LPVDesign, design_lpv
from studio.synthesis.lti import LTIDesign, hinf_lmi
from studio.synthesis.rate import RateCheck, rate_assumption
from studio.synthesis.verify import Verification, verify_design
from studio.synthesis.weights import (
    DesignWeights,
    GeneralizedPlant,
    TransferWeight,
    augment,
    modal_band_weight,
)

__all__ = [
    "DesignWeights",
    "GeneralizedPlant",
    "LPVDesign",
    "LPVH2Design",
    "LPVSettings",
    "LTIDesign",
    "RateCheck",
    "TransferWeight",
    "Verification",
    "augment",
    "design_lpv",
    "design_lpv_h2",
    "hinf_lmi",
    "modal_band_weight",
    "rate_assumption",
    "verify_design",
    "verify_h2",
]
