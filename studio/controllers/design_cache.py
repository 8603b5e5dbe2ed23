"""Designs kept on disk, so that a second ``studio simulate --controller lpv`` costs about the
simulation.

A design is stored in ``$STUDIO_CACHE/designs/`` (default ``~/.cache/studio/designs``; or
``$STUDIO_DESIGN_CACHE`` when set) under a
key made of the problem's :meth:`~studio.problem.Problem.fingerprint` (structure, damper,
sensors, simulation and the ``[design.*]`` settings), the explicit settings of the call, the
studio version and a hash of the source files that decide a design (synthesis, models, problem,
settings, the LPV runtime). A stored design is trusted only after the checks of a fresh one:
the reader rebuilds the controller and compares it with the stored matrices, the stored problem
must have the same fingerprint, and the design is verified again on the dense grid; a file that
fails any of these is designed anew and replaced. Only verified designs are stored.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from studio import __version__
from studio.errors import StudioError
from studio.fileio import source_hash
from studio.jit import cache_dir

_SOURCES = ("synthesis", "models", "problem.py", "settings.py", "controllers/lpv.py", "controllers/design_cache.py")


def code_hash() -> str:
    """Hash of the source files that decide an LPV design (so an edit invalidates the cache)."""
    return source_hash(_SOURCES)


def design_key(problem, settings: dict) -> str:
    text = json.dumps({"problem": problem.fingerprint(), "settings": settings, "studio": __version__,
                       "code": code_hash()}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _explicit(problem, settings: dict) -> dict:
    """The settings that differ from the problem's ``[design.lpv]`` (so that ``grid_points=21``
    on a problem whose grid is 21 finds the same design as no settings at all)."""
    own = problem.design.lpv
    return {k: v for k, v in sorted(settings.items()) if not (hasattr(own, k) and getattr(own, k) == v)}


def designs_dir() -> Path:
    d = Path(os.environ["STUDIO_DESIGN_CACHE"]) if os.environ.get("STUDIO_DESIGN_CACHE") else cache_dir() / "designs"
    d.mkdir(parents=True, exist_ok=True)
    return d


def lpv_path(problem, settings: dict) -> Path:
    return designs_dir() / f"lpv-{design_key(problem, _explicit(problem, settings))}.json"


def _load_verified(path: Path, problem):
    from studio.synthesis.storage import load_design

    try:
        design = load_design(path)  # refuses unverified files and controllers that rebuild differently
    except (StudioError, OSError, ValueError):
        return None
    if design.problem.fingerprint() != problem.fingerprint():
        return None
    design.verify()
    return design if design.verified else None


def lpv_design(problem, **settings):
    """The LPV design of ``problem`` with ``settings`` (keyword arguments of
    :func:`studio.synthesis.design_lpv`), from the cache when a stored design passes the checks,
    else designed and (if verified) stored. Returns ``(design, from_cache)``."""
    from studio.synthesis import design_lpv

    path = lpv_path(problem, settings)
    if path.exists():
        design = _load_verified(path, problem)
        if design is not None:
            return design, True
    design = design_lpv(problem, **settings)
    if design.verified:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        try:
            design.save(tmp)
            os.replace(tmp, path)
        except OSError:  # a read-only cache only costs the next call a design
            tmp.unlink(missing_ok=True)
    return design, False
