"""The ``lpv`` section of ``studio reproduce``: design (or take from the design cache), verify,
save the design and a figure."""

from __future__ import annotations

import time
from pathlib import Path

from studio.controllers.design_cache import lpv_design
from studio.synthesis.figures import peak_table, plot_frozen_responses


def reproduce_section(problem, out_dir, quick: bool = False, design_problem=None, progress=None) -> dict:
    """The ``lpv`` section of ``results.json``: design, verify, save the design and a figure.

    Designs on ``design_problem`` (default ``problem``: e.g. the problem with its identified
    damper) with its ``[design.lpv]`` settings, through the design cache
    (:mod:`studio.controllers.design_cache`: a stored design is rebuilt and verified again before
    it is used; ``from_cache`` says which). Writes ``out_dir/lpv_design.json`` and
    ``out_dir/lpv_frequency_response.png``. ``quick`` changes nothing here: coarser grids do not
    earn the certificate (the inequality fails between their points near ``rho = 0``), and the
    design takes seconds.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    design_problem = design_problem if design_problem is not None else problem
    n = design_problem.design.lpv.grid_points
    say = progress.note if progress is not None else (lambda msg: None)
    t0 = time.perf_counter()
    design, cached = lpv_design(design_problem, grid_points=n)
    seconds = time.perf_counter() - t0
    v = design.verification
    section = design.summary() | {
        "grid_points": n, "verified": design.verified, "worst_frozen_norm": v.worst_frozen_norm,
        "verification_points": v.points, "verification_seconds": v.seconds, "total_seconds": seconds,
        "from_cache": cached,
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
    say(f"lpv: {n}-point grid, gamma = {design.gamma:.4f} (gamma_opt {design.gamma_opt:.4f}), "
        f"verified = {design.verified}, " + ("from the design cache, verified again, " if cached else "designed, ")
        + f"{seconds:.2f} s")
    if progress is not None:
        progress.advance()
    return section
