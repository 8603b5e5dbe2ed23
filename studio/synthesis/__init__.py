"""LMI synthesis: LTI H-infinity and gridded, rate-bounded LPV output feedback (paper IV-C..E).

Public API::

    design = design_lpv(problem)                        # the studio's design ("lpv")
    design = design_lpv(problem, LPVSettings.paper())   # the paper's procedure ("lpv_paper")
    design = design_lpv(problem, rate_bound=10.0)       # any LPVSettings field overrides
    AK, BK, CK, DK = design.controller_matrices(rho)   # y (m/s^2) -> u (V), continuous time
    design.save("lpv_design.json"); LPVDesign.load("lpv_design.json")

    hinf_lmi(generalised_plant) -> LTIDesign           # LTI, cross-checked against control.hinfsyn

Modules: :mod:`.settings` (the options, the named designs), :mod:`.weights` (weights, sampled
loop, generalised plant), :mod:`.lmi` (eliminated LMIs), :mod:`.sdp` (assembly, Clarabel/SCS),
:mod:`.reconstruct` (explicit controller formulas), :mod:`.lti`, :mod:`.lpv`, :mod:`.verify`,
:mod:`.sampled` (the frozen sampled loop), :mod:`.rate` (rate assumption in a simulation),
:mod:`.storage`, :mod:`.report` (frequency responses).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from studio.synthesis.lpv import LPVDesign, design_lpv
from studio.synthesis.lti import LTIDesign, hinf_lmi
from studio.synthesis.rate import RateCheck, rate_assumption
from studio.synthesis.settings import LPVSettings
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
    "reproduce_section",
    "verify_design",
]


def reproduce_section(problem, out_dir, quick: bool = False) -> dict:
    """The ``lpv`` section of ``results.json``: design, verify, save the design and a figure.

    Writes ``out_dir/lpv_design.json`` and ``out_dir/lpv_frequency_response.png``. ``quick``
    changes nothing here: coarser grids do not earn the certificate (the inequality fails between
    their points near ``rho = 0``), and the 21-point design takes seconds.
    """
    from studio.synthesis.report import peak_table, plot_frozen_responses

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    n = 21
    print(f"lpv: designing on a {n}-point grid", file=sys.stderr)
    t0 = time.perf_counter()
    design = design_lpv(problem, grid_points=n)
    seconds = time.perf_counter() - t0
    v = design.verification
    section = design.summary() | {
        "grid_points": n, "total_seconds": seconds,
        "solver_status": {k: s["status"] for k, s in design.solver_stats.items()},
        "solver_iterations": {k: s["iterations"] for k, s in design.solver_stats.items()},
    }
    if design.verified:
        path = out_dir / "lpv_design.json"
        design.save(path)
        section["design_file"] = path.name
    else:
        section["verification_messages"] = list(v.messages)
    fig = out_dir / "lpv_frequency_response.png"
    responses = plot_frozen_responses(design, fig)
    section["figure"] = fig.name
    section["modal_peaks"] = peak_table(responses)
    print(f"lpv: gamma = {design.gamma:.4f} (gamma_opt {design.gamma_opt:.4f}), verified = {design.verified}, "
          f"{seconds:.2f} s", file=sys.stderr)
    return section
