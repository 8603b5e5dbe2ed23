"""LMI synthesis: LTI H-infinity and gridded, rate-bounded LPV output feedback (paper IV-C..E).

Public API::

    design = design_lpv(problem)                        # the problem's [design.lpv] ("lpv")
    design = design_lpv(problem, LPVSettings.paper())   # the paper's procedure ("lpv_paper")
    design = design_lpv(problem, rate_bound=10.0)       # any LPVSettings field overrides
    AK, BK, CK, DK = design.controller_matrices(rho)   # y (m/s^2) -> u (V), continuous time
    design.save("lpv_design.json"); LPVDesign.load("lpv_design.json")

    hinf_lmi(generalised_plant) -> LTIDesign           # LTI, cross-checked against control.hinfsyn

Modules: :mod:`.weights` (weights, sampled loop, generalised plant), :mod:`.lmi` (eliminated
LMIs), :mod:`.sdp` (assembly, Clarabel/SCS), :mod:`.reconstruct` (explicit controller formulas),
:mod:`.lti`, :mod:`.lpv`, :mod:`.verify`, :mod:`.sampled` (the frozen sampled loop), :mod:`.rate`
(the rate assumption in a simulation), :mod:`.storage`, :mod:`.figures` (frequency responses).
The options are :class:`studio.settings.LPVSettings` (a problem's ``[design.lpv]``).
"""

from __future__ import annotations

from studio.settings import LPVSettings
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
    "LPVSettings",
    "LTIDesign",
    "RateCheck",
    "TransferWeight",
    "Verification",
    "augment",
    "design_lpv",
    "hinf_lmi",
    "modal_band_weight",
    "rate_assumption",
    "verify_design",
]
