"""Search spaces: a design's free choices as a box, mapped to the unit cube the optimiser sees.

Each :class:`Parameter` is a settings field (or a derived choice) with its range; positive
quantities that span decades are searched in ``log10``. A categorical choice is searched as a
number in ``[0, 1)`` cut into equal bins. The optimiser works on ``u`` in ``[0, 1]^d``;
:meth:`SearchSpace.decode` turns ``u`` into the settings values, :meth:`SearchSpace.encode` the
other way (the start point is the problem's own settings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.errors import StudioInputError


@dataclass(frozen=True)
class Parameter:
    """One free choice: ``name`` (a settings field), ``low``/``high`` (SI, the field's unit),
    ``log`` (search in log10), ``integer``, or ``choices`` (categorical; then low/high unused)."""

    name: str
    low: float = 0.0
    high: float = 1.0
    log: bool = False
    integer: bool = False
    choices: tuple = ()
    doc: str = ""

    def decode(self, u: float):
        u = min(max(float(u), 0.0), 1.0)
        if self.choices:
            return self.choices[min(int(u * len(self.choices)), len(self.choices) - 1)]
        if self.log:
            value = 10.0 ** (math.log10(self.low) + u * (math.log10(self.high) - math.log10(self.low)))
        else:
            value = self.low + u * (self.high - self.low)
        return int(round(value)) if self.integer else float(value)

    def encode(self, value) -> float:
        if self.choices:
            if value not in self.choices:
                raise StudioInputError(f"tuning parameter {self.name}: {value!r} is not one of {list(self.choices)}")
            return (self.choices.index(value) + 0.5) / len(self.choices)
        v = float(value)
        if self.log:
            u = (math.log10(v) - math.log10(self.low)) / (math.log10(self.high) - math.log10(self.low))
        else:
            u = (v - self.low) / (self.high - self.low)
        return min(max(u, 0.0), 1.0)


@dataclass(frozen=True)
class SearchSpace:
    """An ordered set of parameters."""

    parameters: tuple[Parameter, ...]

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parameters]

    @property
    def dimension(self) -> int:
        return len(self.parameters)

    def decode(self, u) -> dict:
        u = np.asarray(u, dtype=float).reshape(-1)
        if u.size != self.dimension:
            raise ValueError(f"search space has {self.dimension} dimensions, got {u.size}")
        return {p.name: p.decode(x) for p, x in zip(self.parameters, u)}

    def encode(self, values: dict) -> np.ndarray:
        return np.array([p.encode(values[p.name]) for p in self.parameters])

    def without(self, *names: str) -> "SearchSpace":
        return SearchSpace(tuple(p for p in self.parameters if p.name not in names))
