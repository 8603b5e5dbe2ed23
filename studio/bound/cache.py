"""Bounds solved once: every bound :func:`cached_bound` solves is kept in ``$STUDIO_CACHE/bounds/``.

A bound is an IPOPT solve of seconds to a minute; ``studio reproduce`` asks for the same ones
every run (the bound curve of each case at the passive voltages' drifts). The key is everything
the result depends on: the problem's :meth:`~studio.problem.Problem.fingerprint` without its
``[design.*]`` tables (the controllers' settings do not change the bound), the record (its name,
or the content of an AT2 file), the PGA, the drift limit, the bound's settings, the passive
voltages of the warm start (given, or the problem's passive sweep), the studio version and a
hash of the source files that compute it (the bound, the models, the simulator). A file that
cannot be read is solved anew and replaced; a failed solve is not stored.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pickle
import tempfile
from pathlib import Path

from studio import __version__
from studio.bound.solve import BoundResult, BoundSettings, semi_active_bound
from studio.fileio import source_hash
from studio.jit import cache_dir

_SOURCES = ("bound", "models", "simulation", "problem.py", "excitation")


def bounds_dir() -> Path:
    d = cache_dir() / "bounds"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _record_key(record) -> str:
    path = Path(str(record))
    if path.suffix and path.is_file():  # an AT2 file: its content, wherever it lies
        return "file:" + hashlib.sha256(path.read_bytes()).hexdigest()
    return f"name:{record}"


def bound_key(problem, record, pga_g: float, drift_cm: float, settings: BoundSettings, passive_voltages) -> str:
    # the plant, not the controllers' design tables: a re-tuned controller leaves the bound as it was
    plant = dataclasses.replace(problem, design=type(problem.design)())
    voltages = repr(problem.passive_sweep) if passive_voltages is None else [float(v) for v in passive_voltages]
    text = json.dumps({"problem": plant.fingerprint(), "record": _record_key(record), "pga_g": float(pga_g),
                       "drift_cm": round(float(drift_cm), 9), "settings": repr(settings), "voltages": voltages,
                       "studio": __version__, "code": source_hash(_SOURCES)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def cached_bound(problem, record: str, pga_g: float, drift_cm: float, settings: BoundSettings,
                 passive_voltages=None) -> tuple[BoundResult, bool]:
    """``(bound, from_cache)``: :func:`~studio.bound.solve.semi_active_bound` of the case at
    ``drift_cm`` (cm), solved once and kept on disk (see the module docstring)."""
    path = bounds_dir() / f"bound-{bound_key(problem, record, pga_g, drift_cm, settings, passive_voltages)}.pkl"
    if path.is_file():
        try:
            with open(path, "rb") as f:
                result = pickle.load(f)
            if isinstance(result, BoundResult):
                return result, True
        except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError, TypeError, ValueError):
            pass  # written by another version, or damaged: solved again below
    result = semi_active_bound(problem, record, pga_g, drift_cm=drift_cm, settings=settings,
                               passive_voltages=passive_voltages)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".bound-", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            pickle.dump(result, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return result, False
