"""Save and load LPV designs as JSON: problem, grid, weights, bounds, solution, verification.

The file holds everything needed to rebuild the controller at any ``rho`` (the problem itself,
``X``, ``Y_k``, the bounds, the scaling and the reconstruction gains) plus version metadata. A
fingerprint (the controller matrices at ``rho_max``) is stored too: loading recomputes it and
refuses a file whose controller no longer comes out the same (for example after a change of the
plant model). Only verified designs are exported. The file has the common header of the
studio's design files (:func:`studio.fileio.write_artifact`: format, version, studio version,
content hash); files of the two versions before that header are read too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studio.errors import StudioInputError, VerificationError
from studio.fileio import read_artifact, write_artifact
from studio.problem import problem_to_dict

FORMAT = "studio.lpv-design"
FORMAT_VERSION = 3
#: the files before the common header: version 1 (before the sampled loop and the strict
#: verification) and version 2 (today's content)
LEGACY = ("studio-lpv-design", (1, 2))


def _fingerprint(design) -> list:
    return [m.tolist() for m in design.controller_matrices(design.rho_max)]


def design_to_dict(design) -> dict:
    v = design.verification
    return {
        "metadata": design.metadata,
        "problem": problem_to_dict(design.problem), "settings": design.settings.to_dict(),
        "grid": design.grid.tolist(), "eps": design.eps,
        "weights": design.weights.to_dict(),
        "base_weights": design.base_weights.to_dict() if design.base_weights is not None else None,
        "loop": design.loop.to_dict() if design.loop is not None else None,
        "gamma": design.gamma, "gamma_opt": design.gamma_opt,
        "X": design.X.tolist(), "Y": [Yk.tolist() for Yk in design.Y], "bound_mode": design.bound_mode,
        "bound_values": design.bound_values.tolist(), "scaling": design.scaling.to_dict(),
        "tau_y": design.tau_y.tolist(), "tau_x": design.tau_x.tolist(), "symmetric": design.symmetric,
        "relax": design.relax,
        "modal_bounds": design.modal_bounds.tolist() if design.modal_bounds is not None else None,
        "conditioning": design.conditioning,
        "verification": v.to_dict() if v is not None else None,
        "solver_stats": design.solver_stats, "solve_seconds": design.solve_seconds,
        "design_seconds": design.design_seconds, "fingerprint": _fingerprint(design),
    }


def save_design(design, path) -> Path:
    """Write ``design`` to ``path`` (JSON). Raises :class:`VerificationError` if it is not verified."""
    design.require_verified()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_artifact(path, FORMAT, FORMAT_VERSION, design_to_dict(design))


def _settings_v1(d: dict):
    """The settings of a version-1 file (written before the settings existed): the procedure
    of that time, as far as the file records it."""
    from studio.settings import LPVSettings

    grid = np.asarray(d["grid"], dtype=float)
    return LPVSettings(name="lpv", grid_points=int(grid.size), grid_spacing="uniform",
                       rho_max=float(d["rho_max"]), rate_bound=float(d["rate_bound"]), eps=float(d["eps"]),
                       basis=d["basis"], objective=d["objective"], backoff=float(d["backoff"]),
                       sampled_loop=False, static_control_weight=False, modal_band_hz=(1.5, 10.0),
                       sensor_noise=float(d["weights"].get("noise", 0.0)), modal_penalty=0.0,
                       reconstruction_relax=float(d.get("relax", 0.0)) or LPVSettings.reconstruction_relax)


def _problem_v1(p: dict) -> dict:
    """A version-1 file's problem in today's layout (the paper's best voltages left the
    passive-sweep table for ``studio.paper``)."""
    p = dict(p)
    if isinstance(p.get("passive_sweep"), dict):
        p["passive_sweep"] = {k: v for k, v in p["passive_sweep"].items() if k != "paper_best_v"}
    return p


def load_design(path, require_verified: bool = True):
    """Read a design written by :func:`save_design`.

    Version-1 files (before the sampled loop and the strict verification) are read too, for
    re-verification: their stored verification is dropped, so they load only with
    ``require_verified=False``.
    """
    from studio.problem import problem_from_dict
    from studio.synthesis.lpv import LPVDesign
    from studio.synthesis.scaling import Scaling
    from studio.settings import LPVSettings
    from studio.synthesis.verify import Verification
    from studio.synthesis.weights import DesignWeights, SampledLoop

    path = Path(path)
    d = read_artifact(path, FORMAT, FORMAT_VERSION, "studio LPV design file", legacy=LEGACY)
    version = d["version"]
    try:
        problem = problem_from_dict(d["problem"] if version >= 2 else _problem_v1(d["problem"]),
                                    source=f"{path} [problem]")
        settings = LPVSettings.from_dict(d["settings"]) if version >= 2 else _settings_v1(d)
        verification = Verification.from_dict(d["verification"]) if version >= 2 and d.get("verification") else None
        design = LPVDesign(
            problem=problem, settings=settings, grid=np.asarray(d["grid"], dtype=float), eps=float(d["eps"]),
            weights=DesignWeights.from_dict(d["weights"]),
            loop=SampledLoop.from_dict(d["loop"]) if d.get("loop") else None,
            gamma=float(d["gamma"]), gamma_opt=float(d["gamma_opt"]), X=np.asarray(d["X"], dtype=float),
            Y=[np.asarray(Yk, dtype=float) for Yk in d["Y"]], bound_mode=d["bound_mode"],
            bound_values=np.asarray(d["bound_values"], dtype=float), scaling=Scaling.from_dict(d["scaling"]),
            tau_y=np.asarray(d["tau_y"], dtype=float), tau_x=np.asarray(d["tau_x"], dtype=float),
            symmetric=bool(d["symmetric"]),
            modal_bounds=np.asarray(d["modal_bounds"], dtype=float) if d.get("modal_bounds") is not None else None,
            relax=float(d.get("relax", 0.0)),
            base_weights=DesignWeights.from_dict(d["base_weights"]) if d.get("base_weights") else None,
            conditioning=d.get("conditioning", {}), verification=verification,
            solver_stats=d.get("solver_stats", {}), solve_seconds=float(d.get("solve_seconds", 0.0)),
            design_seconds=float(d.get("design_seconds", 0.0)), metadata=d.get("metadata", {}))
    except (KeyError, TypeError, ValueError) as exc:
        raise StudioInputError(f"{path}: malformed design file ({type(exc).__name__}: {exc})") from None
    if require_verified and not design.verified:
        why = ("it predates the current verification (format version 1); re-verify it with "
               "load_design(path, require_verified=False).verify() or redesign it") if version == 1 else "the stored design is not verified"
        raise VerificationError(f"{path}: {why}")
    try:  # rebuilding the controller from inconsistent arrays fails in numpy: a malformed file
        stored = [np.asarray(m, dtype=float) for m in d.get("fingerprint", [])]
        now = design.controller_matrices(design.rho_max)
    except (TypeError, ValueError, IndexError, np.linalg.LinAlgError, StudioInputError) as exc:
        raise StudioInputError(f"{path}: the controller cannot be rebuilt from this file "
                               f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
    if len(stored) != 4 or any(a.shape != b.shape or not np.allclose(a, b, rtol=1e-7, atol=1e-9 * max(1.0, np.abs(a).max()))
                               for a, b in zip(stored, now)):
        raise StudioInputError(f"{path}: the controller rebuilt from this file differs from the one saved "
                               f"(plant model or reconstruction changed since it was designed); redesign it")
    return design
