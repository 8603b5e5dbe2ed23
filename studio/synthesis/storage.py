"""Save and load LPV designs as JSON: problem, grid, weights, bounds, solution, verification.

The file holds everything needed to rebuild the controller at any ``rho`` (the problem itself,
``X``, ``Y_k``, the bounds, the scaling and the reconstruction gains) plus version metadata. A
fingerprint (the controller matrices at ``rho_max``) is stored too: loading recomputes it and
refuses a file whose controller no longer comes out the same (for example after a change of the
plant model). Only verified designs are exported.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from studio.errors import StudioInputError, VerificationError
from studio.fileio import json_default, read_json
from studio.problem import problem_to_dict

FORMAT = "studio-lpv-design"
FORMAT_VERSION = 1


def _fingerprint(design) -> list:
    return [m.tolist() for m in design.controller_matrices(design.rho_max)]


def design_to_dict(design) -> dict:
    v = design.verification
    return {
        "format": FORMAT, "format_version": FORMAT_VERSION, "metadata": design.metadata,
        "problem": problem_to_dict(design.problem),
        "grid": design.grid.tolist(), "rho_max": design.rho_max, "rate_bound": design.rate_bound,
        "eps": design.eps, "backoff": design.backoff, "objective": design.objective, "basis": design.basis_name,
        "weights": design.weights.to_dict(), "gamma": design.gamma, "gamma_opt": design.gamma_opt,
        "X": design.X.tolist(), "Y": [Yk.tolist() for Yk in design.Y], "bound_mode": design.bound_mode,
        "bound_values": design.bound_values.tolist(), "scaling": design.scaling.to_dict(),
        "tau_y": design.tau_y, "tau_x": design.tau_x, "symmetric": design.symmetric, "relax": design.relax,
        "modal_bounds": design.modal_bounds.tolist() if design.modal_bounds is not None else None,
        "verification": v.to_dict() if v is not None else None,
        "solver_stats": design.solver_stats, "solve_seconds": design.solve_seconds,
        "design_seconds": design.design_seconds, "fingerprint": _fingerprint(design),
        "measurement": list(design.measurement),
    }


def save_design(design, path) -> Path:
    """Write ``design`` to ``path`` (JSON). Raises :class:`VerificationError` if it is not verified."""
    design.require_verified()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(design_to_dict(design), indent=1, default=json_default))
    return path


def load_design(path):
    """Read a design written by :func:`save_design`."""
    from studio.problem import problem_from_dict
    from studio.synthesis.lpv import LPVDesign
    from studio.synthesis.scaling import Scaling
    from studio.synthesis.verify import Verification
    from studio.synthesis.weights import DesignWeights

    path = Path(path)
    d = read_json(path, "design file")
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise StudioInputError(f"{path}: not a studio LPV design file (field 'format' is {d.get('format') if isinstance(d, dict) else None!r})")
    if d.get("format_version") != FORMAT_VERSION:
        raise StudioInputError(f"{path}: design format version {d.get('format_version')!r} is not supported "
                               f"(this studio reads version {FORMAT_VERSION})")
    try:
        problem = problem_from_dict(d["problem"], source=f"{path} [problem]")
        design = LPVDesign(
            problem=problem, grid=np.asarray(d["grid"], dtype=float), rho_max=float(d["rho_max"]),
            rate_bound=float(d["rate_bound"]), eps=float(d["eps"]), backoff=float(d["backoff"]),
            objective=d["objective"], basis_name=d["basis"], weights=DesignWeights.from_dict(d["weights"]),
            gamma=float(d["gamma"]), gamma_opt=float(d["gamma_opt"]), X=np.asarray(d["X"], dtype=float),
            Y=[np.asarray(Yk, dtype=float) for Yk in d["Y"]], bound_mode=d["bound_mode"],
            bound_values=np.asarray(d["bound_values"], dtype=float), scaling=Scaling.from_dict(d["scaling"]),
            tau_y=float(d["tau_y"]), tau_x=float(d["tau_x"]), symmetric=bool(d["symmetric"]),
            modal_bounds=np.asarray(d["modal_bounds"], dtype=float) if d.get("modal_bounds") is not None else None,
            relax=float(d.get("relax", 0.0)),
            verification=Verification.from_dict(d["verification"]) if d.get("verification") else None,
            solver_stats=d.get("solver_stats", {}), solve_seconds=float(d.get("solve_seconds", 0.0)),
            design_seconds=float(d.get("design_seconds", 0.0)), metadata=d.get("metadata", {}),
            measurement=tuple(float(x) for x in d.get("measurement", (0.0, 0.0))))
    except (KeyError, TypeError, ValueError) as exc:
        raise StudioInputError(f"{path}: malformed design file ({type(exc).__name__}: {exc})") from None
    if not design.verified:
        raise VerificationError(f"{path}: the stored design is not verified")
    try:  # rebuilding the controller from inconsistent arrays fails in numpy: a malformed file
        stored = [np.asarray(m, dtype=float) for m in d.get("fingerprint", [])]
        now = design.controller_matrices(design.rho_max)
    except (TypeError, ValueError, IndexError, np.linalg.LinAlgError) as exc:
        raise StudioInputError(f"{path}: the controller cannot be rebuilt from this file "
                               f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
    if len(stored) != 4 or any(a.shape != b.shape or not np.allclose(a, b, rtol=1e-7, atol=1e-9 * max(1.0, np.abs(a).max()))
                               for a, b in zip(stored, now)):
        raise StudioInputError(f"{path}: the controller rebuilt from this file differs from the one saved "
                               f"(plant model or reconstruction changed since it was designed); redesign it")
    return design
