"""The ground-motion records shipped with the studio (``studio/data/records/``).

Resolved with :mod:`importlib.resources`, so they load from a source tree and from a wheel.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import importlib.resources
import os
import re
from pathlib import Path

from studio.errors import StudioInputError
from studio.excitation.at2 import read_at2
from studio.excitation.motion import GroundMotion

__all__ = ["load_record", "packaged_records"]


_PACKAGED = {
    "el-centro": "RSN6_IMPVALL.I_I-ELC180.AT2",
    "northridge": "NORTHR_MUL009.at2",
}
_resource_stack = contextlib.ExitStack()
atexit.register(_resource_stack.close)


def _normalise_name(name: str) -> str:
    return re.sub(r"[^0-9a-z]", "", name.lower())


@functools.cache
def _packaged_paths() -> tuple[tuple[str, Path], ...]:
    base = importlib.resources.files("studio") / "data" / "records"
    out = []
    for name, filename in _PACKAGED.items():
        res = base / filename
        if isinstance(res, Path):
            out.append((name, res))
        else:  # pragma: no cover - zip imports only: extract once for the session
            extracted = _resource_stack.enter_context(importlib.resources.as_file(res))
            out.append((name, Path(extracted)))
    return tuple(out)


def packaged_records() -> dict[str, Path]:
    """The records shipped with the studio (``studio/data/records/``, provenance in README.md).

    Resolved with :mod:`importlib.resources`, so it works from a source tree and from an
    installed wheel (a zipped install is extracted to a temporary file for the session).

    Returns
    -------
    dict of str to pathlib.Path
        ``{"el-centro": .../RSN6_IMPVALL.I_I-ELC180.AT2, "northridge": .../NORTHR_MUL009.at2}``.
    """
    return dict(_packaged_paths())


def load_record(name_or_path: str | os.PathLike) -> GroundMotion:
    """Load a packaged record by name, or any ``.AT2`` file by path.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A packaged name, case-insensitive and ignoring ``-``, ``_`` and spaces (``"el-centro"``,
        ``"elcentro"``, ``"El_Centro"``, ``"northridge"``), or a path to an AT2 file.

    Returns
    -------
    GroundMotion
        Accelerations in m/s^2. A packaged record is named by its packaged name
        (``"el-centro"``); a file by its stem.

    Raises
    ------
    StudioInputError
        For an unknown name (the message lists the packaged names), a missing file, or a
        malformed one (see :func:`read_at2`).
    """
    records = packaged_records()
    if isinstance(name_or_path, str):
        key = _normalise_name(name_or_path)
        for name, path in records.items():
            if key and key == _normalise_name(name):
                gm = read_at2(path)
                return GroundMotion(name, gm.dt, gm.acc, gm.source)
        p = Path(name_or_path)
        looks_like_path = (
            p.suffix.lower() == ".at2" or os.sep in name_or_path or "/" in name_or_path
        )
        if p.is_file() or looks_like_path:
            return read_at2(p)
        raise StudioInputError(
            f"unknown record {name_or_path!r}: packaged records are "
            f"{', '.join(sorted(records))}; or give the path of an .AT2 file"
        )
    if isinstance(name_or_path, os.PathLike):
        return read_at2(name_or_path)
    raise StudioInputError(
        f"record must be a packaged name or a path, got {name_or_path!r}"
    )
