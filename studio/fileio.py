"""Reading the studio's data files (TOML, JSON) with errors that name the file."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from studio.errors import StudioInputError


def _text(path: Path, what: str) -> str:
    if not path.is_file():
        raise StudioInputError(f"{what} not found: {path}")
    try:
        return path.read_text()
    except UnicodeDecodeError as exc:
        raise StudioInputError(f"{path}: not a text file: {exc}") from None


def read_toml(path: str | Path, what: str = "file") -> dict:
    """The parsed TOML file; a missing, binary or malformed file raises StudioInputError."""
    p = Path(path)
    try:
        return tomllib.loads(_text(p, what))
    except tomllib.TOMLDecodeError as exc:
        raise StudioInputError(f"{p}: not valid TOML: {exc}") from None


def json_default(o):
    """``json.dumps(..., default=json_default)``: numpy scalars and arrays, paths."""
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_json(path: str | Path, what: str = "file"):
    """The parsed JSON file; a missing, binary or malformed file raises StudioInputError."""
    p = Path(path)
    try:
        return json.loads(_text(p, what))
    except json.JSONDecodeError as exc:
        raise StudioInputError(f"{p}: not valid JSON: {exc}") from None


# -- the studio's design and controller files ---------------------------------------------------
#: every design or controller file starts with these keys: ``format`` (``studio.<kind>``),
#: ``version`` (of that format), ``studio_version`` (that wrote it), ``content_sha256`` (of the
#: rest of the file, canonical JSON), so that a file is recognised, versioned and checked alike
ARTIFACT_KEYS = ("format", "version", "studio_version", "content_sha256")


def content_hash(body: dict) -> str:
    """SHA-256 of ``body`` (without ``content_sha256``) as canonical JSON."""
    import hashlib

    data = {k: v for k, v in body.items() if k != "content_sha256"}
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=json_default)
    return hashlib.sha256(text.encode()).hexdigest()


def write_artifact(path: str | Path, fmt: str, version: int, payload: dict) -> Path:
    """Write a design or controller file: the :data:`ARTIFACT_KEYS` header, then ``payload``."""
    from studio import __version__

    body = {"format": fmt, "version": int(version), "studio_version": __version__, **payload}
    body = json.loads(json.dumps(body, default=json_default))  # the hash is of what is written
    body["content_sha256"] = content_hash(body)
    p = Path(path)
    p.write_text(json.dumps(body, indent=1))
    return p


def artifact_format(data) -> str | None:
    """The ``format`` of a parsed design or controller file, or ``None`` if it has none."""
    return data.get("format") if isinstance(data, dict) and isinstance(data.get("format"), str) else None


def read_artifact(path: str | Path, fmt: str, version: int, what: str = "file") -> dict:
    """A design or controller file of format ``fmt`` and ``version``, its content hash checked;
    anything else raises :class:`StudioInputError` naming the file and the field."""
    data = read_json(path, what)
    found = artifact_format(data)
    if found != fmt:
        raise StudioInputError(f"{path}: field 'format' is {found!r}, expected {fmt!r} (a {what})")
    if data.get("version") != version:
        raise StudioInputError(f"{path}: field 'version' is {data.get('version')!r}; this studio reads {fmt} "
                               f"version {version}")
    if data.get("content_sha256") != content_hash(data):
        raise StudioInputError(f"{path}: field 'content_sha256' does not match the file's content "
                               "(edited or damaged since it was written)")
    return data
