"""Reading the studio's data files (TOML, JSON) with errors that name the file, and checking
output paths before any work starts."""

from __future__ import annotations

import contextlib
import functools
import json
import os
import shutil
import tempfile
import time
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


def _probe_folder(folder: Path, label: str) -> None:
    """Raise unless a file can be created in the existing folder ``folder`` (tried, then removed)."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".studio-probe-", dir=folder)
    except OSError as exc:
        raise StudioInputError(f"{label}: cannot write into {folder} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(path: str | Path, label: str | None = None) -> Path:
    """Check, before any work starts, that the file ``path`` can be written.

    Its folder must exist and be writable, and the path must not be a folder; an existing file
    must be writable (it will be replaced). ``label`` names the option in the message (e.g.
    ``"--out"``). Returns the path; raises :class:`StudioInputError` with a one-line message.
    """
    p = Path(path)
    label = f"{label} {p}" if label else str(p)
    if str(path).strip() == "" or p.name in ("", ".", ".."):
        raise StudioInputError(f"{label}: not a file name")
    if p.is_dir():
        raise StudioInputError(f"{label}: is a folder, not a file")
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise StudioInputError(f"{label}: the folder {folder} {what}")
    _probe_folder(folder, label)
    if p.exists():
        try:
            with open(p, "r+b"):
                pass
        except OSError as exc:
            raise StudioInputError(f"{label}: cannot overwrite the existing file ({exc.strerror or exc})") from None
    return p


def check_output_dir(path: str | Path, label: str | None = None) -> Path:
    """Check, before any work starts, that the folder ``path`` can be written into.

    It may be missing (it will be created, its parent must exist and be writable); if it exists
    it must be a writable folder, not a file. Returns the path; raises :class:`StudioInputError`.
    """
    p = Path(path)
    label = f"{label} {p}" if label else str(p)
    if str(path).strip() == "":
        raise StudioInputError(f"{label}: not a folder name")
    if p.exists():
        if not p.is_dir():
            raise StudioInputError(f"{label}: is an existing file, not a folder")
        _probe_folder(p, label)
        return p
    parent = p.resolve().parent
    if not parent.is_dir():
        what = "is not a folder" if parent.exists() else "does not exist"
        raise StudioInputError(f"{label}: the folder {parent} {what}")
    _probe_folder(parent, label)
    return p


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to a temporary file beside ``path``, then rename it into place: readers
    see the old file or the new one, never half of it."""
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent if str(p.parent) else ".")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, p)
    finally:
        Path(tmp).unlink(missing_ok=True)  # gone already after a successful replace
    return p


#: the file a run's folder holds while it is being written (and keeps if the run did not finish)
INCOMPLETE = "INCOMPLETE.txt"
_TEXT_SUFFIXES = (".json", ".txt", ".csv", ".md", ".html")


@contextlib.contextmanager
def staged_dir(target: str | Path, what: str = "run"):
    """Write a run into a fresh folder beside ``target``, moved into place only when complete.

    Yields the folder ``<target>.incomplete-XXXX`` (holding :data:`INCOMPLETE` while it is
    written). When the body finishes, paths to it inside the run's text files are rewritten to
    ``target``, the marker is removed and the folder replaces ``target`` (an earlier run there is
    removed). If the body raises (or is interrupted), ``target`` is left as it was and the
    staging folder stays, its marker saying the run did not finish. Staging folders of earlier
    unfinished runs into the same target are removed first.
    """
    target = Path(target)
    parent = target.resolve().parent
    for stale in parent.glob(f"{target.name}.incomplete-*"):
        if (stale / INCOMPLETE).is_file():
            shutil.rmtree(stale, ignore_errors=True)
    work = Path(tempfile.mkdtemp(prefix=f"{target.name}.incomplete-", dir=parent))
    marker = work / INCOMPLETE
    marker.write_text(f"This {what} did not finish: it was being written here by studio (started "
                      f"{time.strftime('%Y-%m-%d %H:%M:%S')}, pid {os.getpid()}) and is incomplete.\n"
                      f"A complete {what} is moved to {target} when it finishes.\n")
    done = False
    try:
        yield work
        done = True
    finally:
        if done:
            _retarget_paths(work, target)
            marker.unlink()
            old = None
            if target.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=parent))
                os.replace(target, old / target.name)
            os.replace(work, target)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        else:
            with open(marker, "a") as f:
                f.write(f"It stopped at {time.strftime('%Y-%m-%d %H:%M:%S')}; {target} was left unchanged.\n")


def _retarget_paths(work: Path, target: Path) -> None:
    """Replace the staging folder's path by the target's in the run's text files."""
    pairs = [(str(work), str(target)), (str(work.resolve()), str(target.resolve()))]
    for f in work.rglob("*"):
        if f.suffix.lower() not in _TEXT_SUFFIXES or not f.is_file():
            continue
        try:
            text = f.read_text()
        except UnicodeDecodeError:
            continue
        new = text
        for a, b in pairs:
            new = new.replace(a, b)
        if new != text:
            f.write_text(new)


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


def read_artifact(path: str | Path, fmt: str, version: int, what: str = "file",
                  legacy: tuple[str, tuple[int, ...]] | None = None) -> dict:
    """A design or controller file of format ``fmt`` and ``version``, its content hash checked;
    anything else raises :class:`StudioInputError` naming the file and the field.

    ``legacy``: ``(format, versions)`` of the files this kind had before the common header (a
    ``format_version`` and no content hash), still read; their ``version`` is reported as the
    ``format_version`` they carry, so the caller can tell them apart."""
    data = read_json(path, what)
    found = artifact_format(data)
    if legacy is not None and found == legacy[0]:
        old = data.get("format_version")
        if old not in legacy[1]:
            raise StudioInputError(f"{path}: field 'format_version' is {old!r}; this studio reads {legacy[0]} "
                                   f"versions {', '.join(map(str, legacy[1]))} (and {fmt} version {version})")
        return {**data, "version": old}
    if found != fmt:
        raise StudioInputError(f"{path}: field 'format' is {found!r}, expected {fmt!r} (a {what})")
    if data.get("version") != version:
        raise StudioInputError(f"{path}: field 'version' is {data.get('version')!r}; this studio reads {fmt} "
                               f"version {version}")
    if data.get("content_sha256") != content_hash(data):
        raise StudioInputError(f"{path}: field 'content_sha256' does not match the file's content "
                               "(edited or damaged since it was written)")
    return data


@functools.lru_cache(maxsize=None)
def source_hash(names: tuple[str, ...]) -> str:
    """Hash of studio's source files ``names`` (paths below the package: files or folders), so
    that an on-disk cache of results they compute is invalidated by an edit of them; read once
    per process."""
    import hashlib

    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in names:
        p = root / name
        for f in sorted(p.rglob("*.py")) if p.is_dir() else [p]:
            h.update(f.relative_to(root).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]
