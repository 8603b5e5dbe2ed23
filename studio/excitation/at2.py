"""The PEER NGA ``.AT2`` reader.

Records are stored in g in ``.AT2`` files and converted to m/s^2 with :data:`G_ACC` on reading.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from studio.errors import StudioInputError
from studio.excitation.motion import G_ACC, GroundMotion

__all__ = ["read_at2"]


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][-+]?\d+)?"
_NUM_RE = re.compile(_NUM)
_NUM_FULL = re.compile(_NUM + r"\Z")
# Fortran E format drops the letter for three-digit exponents: ".1234567-100"
_FORTRAN_EXP3 = re.compile(r"([-+]?(?:\d+\.?\d*|\.\d+))([-+]\d{3})\Z")
# values run together when a field is full: "-.1234E-03-.5678E-03"
_EXP_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)[eEdD][-+]?\d+"
_FUSED = re.compile(rf"(?:{_EXP_NUM})+\Z")
_EXP_NUM_RE = re.compile(_EXP_NUM)
_NONFINITE = re.compile(r"[-+]?(?:nan|inf|infinity)\Z", re.IGNORECASE)

_NPTS_KEY = re.compile(r"\bNPTS\s*=\s*([^\s,;]*)", re.IGNORECASE)
_DT_KEY = re.compile(r"\bDT\s*=\s*([^\s,;]*)", re.IGNORECASE)
_LABELS_LAST = re.compile(
    r"^\s*(\S+)[\s,]+(\S+)[\s,]+(NPTS\s*,?\s*DT|DT\s*,?\s*NPTS)\b", re.IGNORECASE
)
_UNITS = re.compile(r"\bUNITS\s+OF\s+([^\s,;]+)", re.IGNORECASE)
_IN_G = re.compile(r"\bIN\s+G\b", re.IGNORECASE)
_G_UNITS = {"G", "G'S", "GS", "(G)"}


def _number(token: str) -> float | None:
    """Parse one numeric token (plain, E or D exponent); None if it is not a number."""
    if _NUM_FULL.match(token):
        return float(token.replace("d", "e").replace("D", "e"))
    return None


def _header_value(token: str, key: str, where: str) -> float:
    """The number at the start of ``token`` (``"5372,"``, ``".0100"``, ``"0.01SEC"``)."""
    m = _NUM_RE.match(token)
    rest = token[m.end():] if m else token
    if m is None or (rest and not re.fullmatch(r"[,;]?|(?:SEC|S)\b.*", rest, re.IGNORECASE)):
        if _NONFINITE.match(token.rstrip(",;")):
            raise StudioInputError(f"{where}: {key} is not finite: {token!r}")
        raise StudioInputError(f"{where}: cannot parse {key} value {token!r}")
    return float(m.group(0).replace("d", "e").replace("D", "e"))


def _parse_npts_dt(line: str, where: str) -> tuple[int, float]:
    """Read NPTS and DT from the fourth header line, in either of the PEER layouts.

    Layouts: ``NPTS=   5372, DT=   .0100 SEC,`` (keywords, any order, comma optional) and the
    older ``5372    0.0100    NPTS, DT`` (numbers first, labels after).
    """
    m_n, m_d = _NPTS_KEY.search(line), _DT_KEY.search(line)
    if m_n or m_d:
        if not (m_n and m_d):
            missing = "DT" if m_n else "NPTS"
            raise StudioInputError(
                f"{where}: NPTS/DT header line has no {missing}= value: {line.strip()!r}"
            )
        npts_raw = _header_value(m_n.group(1), "NPTS", where)
        dt = _header_value(m_d.group(1), "DT", where)
    else:
        m = _LABELS_LAST.match(line)
        if m is None:
            raise StudioInputError(
                f"{where}: expected the NPTS/DT header line (e.g. 'NPTS=   5372, DT=   .0100 SEC'"
                f" or '5372   0.0100   NPTS, DT'), got {line.strip()!r}"
            )
        first, second, labels = m.group(1), m.group(2), m.group(3).upper()
        npts_tok, dt_tok = (first, second) if labels.startswith("NPTS") else (second, first)
        npts_raw = _header_value(npts_tok, "NPTS", where)
        dt = _header_value(dt_tok, "DT", where)
    if npts_raw != int(npts_raw) or npts_raw < 1:
        raise StudioInputError(f"{where}: NPTS must be a whole number >= 1, got {npts_raw:g}")
    if not math.isfinite(dt):
        raise StudioInputError(f"{where}: DT is not finite: {dt}")
    if dt <= 0.0:
        raise StudioInputError(f"{where}: DT must be > 0 s, got {dt:g}")
    return int(npts_raw), dt


def _check_units(line: str, where: str) -> None:
    """Require the units line to say the values are in g."""
    m = _UNITS.search(line)
    if m is not None:
        unit = m.group(1).strip(".:").upper()
        if unit not in _G_UNITS:
            raise StudioInputError(
                f"{where}: values are in units of {m.group(1)!r}, expected g"
                f" (an acceleration record, 'UNITS OF G')"
            )
        return
    if _IN_G.search(line):
        return
    raise StudioInputError(
        f"{where}: no units found on the units line (expected e.g. "
        f"'ACCELERATION TIME SERIES IN UNITS OF G'), got {line.strip()!r}"
    )


def _parse_token(token: str, where: str, index: int) -> list[float]:
    """Parse a data token into one value (or several run-together E-notation values)."""
    x = _number(token)
    if x is not None:
        if not math.isfinite(x):
            raise StudioInputError(f"{where}: value {index} ({token!r}) overflows to inf")
        return [x]
    if _NONFINITE.match(token):
        raise StudioInputError(f"{where}: value {index} is {token!r}, not a finite number")
    m = _FORTRAN_EXP3.match(token)
    if m is not None:
        return [float(f"{m.group(1)}e{m.group(2)}")]
    if _FUSED.match(token):
        return [float(s.replace("d", "e").replace("D", "e")) for s in _EXP_NUM_RE.findall(token)]
    raise StudioInputError(f"{where}: non-numeric token {token!r} (value {index})")


def _read_text(p: Path) -> str:
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise StudioInputError(f"{p}: file not found") from None
    except IsADirectoryError:
        raise StudioInputError(f"{p}: is a directory, not an AT2 file") from None
    except OSError as exc:
        raise StudioInputError(f"{p}: cannot read the file ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return text.replace("\r\n", "\n").replace("\r", "\n").replace("\x1a", "")


def read_at2(path: str | os.PathLike) -> GroundMotion:
    """Read a PEER NGA ``.AT2`` acceleration record.

    Layout: four header lines (title; event and station; ``ACCELERATION TIME SERIES IN UNITS OF
    G``; ``NPTS=   5372, DT=   .0100 SEC,`` or the older ``5372   0.0100   NPTS, DT``), then NPTS
    accelerations in g, any number a line (usually five), in E-notation or plain decimals. Blank
    lines, CRLF line ends, Fortran D exponents and run-together E-notation fields are accepted.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.AT2`` file.

    Returns
    -------
    GroundMotion
        Named after the file stem, ``dt`` from the header [s], ``acc`` in m/s^2 (g times
        :data:`G_ACC`), ``source`` the path.

    Raises
    ------
    StudioInputError
        For a missing, empty or malformed file; the message names the file and the 1-based line
        (a missing or unparseable NPTS/DT line, DT <= 0, units other than g, a non-numeric
        token, NaN or inf, or a number of values different from NPTS).
    """
    try:
        p = Path(path)
    except TypeError:
        raise StudioInputError(f"AT2 path must be a path, got {path!r}") from None
    text = _read_text(p)
    if not text.strip():
        raise StudioInputError(f"{p}: line 1: the file is empty")
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    n_lines = len(lines)
    if n_lines < 3:
        raise StudioInputError(
            f"{p}: line {n_lines + 1}: missing the units line (file ends after {n_lines} "
            f"line(s); an AT2 file has 4 header lines)"
        )
    _check_units(lines[2], f"{p}: line 3")
    if n_lines < 4:
        raise StudioInputError(
            f"{p}: line 4: missing the NPTS/DT header line (file ends after 3 lines)"
        )
    npts, dt = _parse_npts_dt(lines[3], f"{p}: line 4")

    values: list[float] = []
    line_of: list[int] = []
    last_data_line = 4
    first_extra = 0
    for lineno in range(5, n_lines + 1):
        tokens = lines[lineno - 1].split()
        if not tokens:
            continue
        before = len(values)
        where = f"{p}: line {lineno}"
        for tok in tokens:
            values.extend(_parse_token(tok, where, len(values) + 1))
        line_of.extend([lineno] * (len(values) - before))
        last_data_line = lineno
        if before <= npts < len(values):
            first_extra = lineno
    if len(values) < npts:
        raise StudioInputError(
            f"{p}: line {last_data_line}: found {len(values)} values, fewer than NPTS={npts}"
            f" (the data ends at line {last_data_line})"
        )
    if len(values) > npts:
        raise StudioInputError(
            f"{p}: line {first_extra}: found {len(values)} values, more than NPTS={npts}"
            f" (value {npts + 1} is on line {first_extra})"
        )
    with np.errstate(over="ignore"):
        acc = np.asarray(values, dtype=np.float64) * G_ACC
    bad = np.flatnonzero(~np.isfinite(acc))
    if bad.size:
        k = int(bad[0])
        raise StudioInputError(f"{p}: line {line_of[k]}: value {k + 1} ({values[k]:g} g) overflows to inf in m/s^2")
    try:
        return GroundMotion(name=p.stem, dt=dt, acc=acc, source=str(p))
    except StudioInputError as exc:
        raise StudioInputError(f"{p}: {exc}") from None
