"""The ``lpv`` section of ``studio reproduce``: design, verify, save the design and a figure."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from studio.synthesis import design_lpv
from studio.synthesis.figures import peak_table, plot_frozen_responses


def reproduce_section(problem, out_dir, quick: bool = False, design_problem=None) -> dict:
    """The ``lpv`` section of ``results.json``: design, verify, save the design and a figure.

    Designs on ``design_problem`` (default ``problem``: e.g. the problem with its identified
    damper) with its ``[design.lpv]`` settings. Writes ``out_dir/lpv_design.json`` and
    ``out_dir/lpv_frequency_response.png``. ``quick`` uses an 11-point design grid (the
    verification grid stays 10x denser).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    design_problem = design_problem if design_problem is not None else problem
    n = 11 if quick else design_problem.design.lpv.grid_points
    print(f"lpv: designing on a {n}-point grid", file=sys.stderr)
    t0 = time.perf_counter()
    design = design_lpv(design_problem, grid_points=n)
    seconds = time.perf_counter() - t0
    v = design.verification
    section = design.summary() | {
        "grid_points": n, "verified": design.verified, "worst_frozen_norm": v.worst_frozen_norm,
        "verification_points": v.points, "verification_seconds": v.seconds, "total_seconds": seconds,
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
