"""Strategies and checks shared by the fuzz tests (``tests/test_fuzz_*.py``).

Two profiles: ``fuzz-short`` (the default: derandomised, a few dozen examples per reader, the
whole fuzz suite in about a minute) and ``fuzz-long`` (``STUDIO_FUZZ=long``: random, thousands
of examples per reader)::

    STUDIO_FUZZ=long python -m pytest -q -m fuzz
"""

from __future__ import annotations

import math
import os
import string

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from studio.errors import StudioError

_COMMON = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                                     HealthCheck.function_scoped_fixture])
settings.register_profile("fuzz-short", max_examples=40, derandomize=True, **_COMMON)
settings.register_profile("fuzz-long", max_examples=2000, **_COMMON)
LONG = os.environ.get("STUDIO_FUZZ", "").lower() == "long"
PROFILE = "fuzz-long" if LONG else "fuzz-short"


def examples(short: int) -> settings:
    """The fuzz profile, with ``short`` examples in the short profile."""
    return settings(settings.get_profile(PROFILE), max_examples=settings.get_profile(PROFILE).max_examples
                    if LONG else short)


# -- values ---------------------------------------------------------------------------------
NASTY_TEXT = ["nan", "NaN", "inf", "-inf", "1e999", "-0", "0", "1e-320", "0x10", "", " ", "\t", "\x00", "é", "∞",
              "1,5", "--", "[", "]", "{", "}", "=", '"', "'", "#", "\\", "\n", ",", ";", "E", "D+03", ".", "-.5E-3"]
token_text = st.one_of(st.sampled_from(NASTY_TEXT), st.text(string.printable, max_size=12),
                       st.text(max_size=6))
numbers = st.one_of(st.integers(-10**20, 10**20), st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0, -1, 1, 1e-300, 1e300, 0.5, 2, 1e9]))
scalars = st.one_of(st.none(), st.booleans(), numbers, token_text)
json_values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                            st.dictionaries(token_text, inner, max_size=3)),
                           max_leaves=8)
#: what TOML can hold (no None; tables and arrays of them)
toml_values = st.recursive(st.one_of(st.booleans(), numbers, token_text),
                           lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                   st.dictionaries(st.text(string.ascii_letters + "_", min_size=1,
                                                                           max_size=8), inner, max_size=3)),
                           max_leaves=8)


# -- text mutations -------------------------------------------------------------------------
@st.composite
def mutated_text(draw, base: str, max_edits: int = 4) -> str:
    """``base`` with a few random edits: characters replaced, spans deleted or inserted, lines
    deleted, duplicated or swapped, the file truncated."""
    text = base
    for _ in range(draw(st.integers(1, max_edits))):
        op = draw(st.sampled_from(["replace", "delete", "insert", "line_delete", "line_dup", "line_swap",
                                   "truncate", "token"]))
        n = len(text)
        if n == 0:
            text = draw(token_text)
            continue
        i = draw(st.integers(0, n - 1))
        if op == "replace":
            text = text[:i] + draw(st.characters(blacklist_categories=("Cs",))) + text[i + 1:]
        elif op == "delete":
            text = text[:i] + text[i + draw(st.integers(1, 40)):]
        elif op == "insert":
            text = text[:i] + draw(token_text) + text[i:]
        elif op == "token":  # replace the number or word at i
            j = i
            while j < n and text[j] not in " \t\n,=[]":
                j += 1
            text = text[:i] + draw(st.one_of(token_text, numbers.map(repr))) + text[j:]
        else:
            lines = text.split("\n")
            k = draw(st.integers(0, len(lines) - 1))
            if op == "line_delete":
                del lines[k]
            elif op == "line_dup":
                lines.insert(k, lines[k])
            elif op == "line_swap":
                m = draw(st.integers(0, len(lines) - 1))
                lines[k], lines[m] = lines[m], lines[k]
            else:
                lines = lines[:k]
            text = "\n".join(lines)
    return text


# -- structured mutations -------------------------------------------------------------------
def _paths(data, prefix=()):
    yield prefix
    if isinstance(data, dict):
        for k, v in data.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from _paths(v, prefix + (i,))


@st.composite
def mutated_data(draw, base, values=json_values, max_edits: int = 3):
    """A deep copy of ``base`` (dicts and lists) with a few entries replaced by random values,
    deleted, or new keys added."""
    import copy

    data = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, max_edits))):
        paths = [p for p in _paths(data) if p]
        if not paths:
            return draw(values)
        path = draw(st.sampled_from(paths))
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        op = draw(st.sampled_from(["replace", "replace", "delete", "add"]))
        if op == "replace":
            parent[path[-1]] = draw(values)
        elif op == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.text(string.ascii_letters + "_", min_size=1, max_size=8))] = draw(values)
        else:
            parent.append(draw(values))
    return data


# -- the property ---------------------------------------------------------------------------
def read_or_refuse(read, where: str):
    """Call ``read()``; a refusal must be a StudioError whose message is one line naming ``where``
    (the file). Any other exception fails the test. Returns the result, or None if refused."""
    try:
        return read()
    except StudioError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg.strip(), f"not one line: {msg!r}"
        assert where in msg, f"the message does not name {where}: {msg!r}"
        return None


def all_finite(x) -> bool:
    """Every number inside ``x`` (nested dicts, lists, tuples, numpy arrays, dataclasses) is finite."""
    import dataclasses

    import numpy as np

    if isinstance(x, bool) or x is None or isinstance(x, str):
        return True
    if isinstance(x, (int, float, np.floating, np.integer)):
        return math.isfinite(float(x))
    if isinstance(x, np.ndarray):
        return x.dtype.kind not in "fc" or bool(np.all(np.isfinite(x)))
    if isinstance(x, dict):
        return all(all_finite(v) for v in x.values())
    if isinstance(x, (list, tuple)):
        return all(all_finite(v) for v in x)
    if dataclasses.is_dataclass(x):
        return all(all_finite(getattr(x, f.name)) for f in dataclasses.fields(x))
    return True
