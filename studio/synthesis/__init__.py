"""LMI synthesis: LTI H-infinity and gridded, rate-bounded LPV output feedback (paper IV-C..E).

Public API::

    design = design_lpv(problem, grid_points=21, rho_max=0.3, rate_bound=5.0)
    AK, BK, CK, DK = design.controller_matrices(rho)   # y (m/s^2) -> u (V), continuous time
    design.save("lpv_design.json"); LPVDesign.load("lpv_design.json")

    hinf_lmi(generalised_plant) -> LTIDesign           # LTI, cross-checked against control.hinfsyn

Modules: :mod:`.weights` (weights, generalised plant), :mod:`.lmi` (eliminated LMIs),
:mod:`.sdp` (assembly, Clarabel/SCS), :mod:`.reconstruct` (explicit controller formulas),
:mod:`.lti`, :mod:`.lpv`, :mod:`.verify`, :mod:`.storage`, :mod:`.figures` (frequency responses).
"""

from __future__ import annotations

from studio.synthesis.lpv import LPVDesign, design_lpv
from studio.synthesis.lti import LTIDesign, hinf_lmi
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
    "LTIDesign",
    "TransferWeight",
    "Verification",
    "augment",
    "design_lpv",
    "hinf_lmi",
    "modal_band_weight",
    "verify_design",
]
