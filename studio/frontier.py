"""The passive frontier at equal drift, and the share of the achievable gain a controller captures.

Constant-voltage (passive) dampers trace a frontier: a higher voltage means less base drift and,
past some point, more floor acceleration. A controller is compared with the passive damper *at
its own drift*: the frontier is interpolated at the controller's peak base drift, linearly in
drift between the two constant voltages whose drifts bracket it. Where the controller's drift lies
outside the passive range (softer than 0 V or stiffer than ``v_max``), no passive damper matches
it and the frontier value is ``nan``.

With the clairvoyant bound of :mod:`studio.bound` computed at the same drift, a controller's
*efficiency* is ``(frontier - controller) / (frontier - bound)``: 0 is no better than the passive
damper at equal drift, 1 is the physical limit. Values above 1 mean the controller beat the
bound that was computed, i.e. that solve found a local optimum only (the bound is an achieved,
replayed voltage history, not a certificate of global optimality).

All values are "lower is better" figures (peak or RMS acceleration in cm/s^2, say); drifts are
in whatever unit the caller uses consistently (the tables use cm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.errors import StudioInputError


@dataclass(frozen=True)
class PassiveFrontier:
    """Constant-voltage results of one case, sorted by voltage.

    Attributes
    ----------
    voltages_v : the constant voltages (V), increasing
    drifts : peak base drift at each voltage (cm in the tables)
    values : the compared figure at each voltage (e.g. peak 2nd-floor acceleration, cm/s^2)
    """

    voltages_v: np.ndarray
    drifts: np.ndarray
    values: np.ndarray

    def bracket(self, drift: float) -> tuple[float, float] | None:
        """The two adjacent voltages (V) whose drifts bracket ``drift`` and give the lowest
        interpolated value (drift need not fall monotonically with voltage), or ``None``."""
        best = self._best(drift)
        return None if best is None else (float(self.voltages_v[best[0]]), float(self.voltages_v[best[0] + 1]))

    def at(self, drift: float) -> float:
        """The frontier's value at ``drift``: linear in drift between the bracketing voltages;
        ``nan`` when no pair of voltages brackets it."""
        best = self._best(drift)
        return float("nan") if best is None else best[1]

    def _best(self, drift: float) -> tuple[int, float] | None:
        d, y = self.drifts, self.values
        if not np.isfinite(drift):
            return None
        best = None
        for i in range(d.size - 1):
            lo, hi = min(d[i], d[i + 1]), max(d[i], d[i + 1])
            if not lo <= drift <= hi:
                continue
            w = 0.0 if hi == lo else (drift - d[i]) / (d[i + 1] - d[i])
            value = float(y[i] + w * (y[i + 1] - y[i]))
            if best is None or value < best[1]:
                best = (i, value)
        return best


def passive_frontier(voltages_v, drifts, values) -> PassiveFrontier:
    """A :class:`PassiveFrontier` from constant-voltage results (any order, at least two).

    Parameters
    ----------
    voltages_v : constant voltages (V)
    drifts : peak base drift at each voltage (cm)
    values : the compared figure at each voltage (cm/s^2)
    """
    v, d, y = (np.asarray(a, dtype=float).reshape(-1) for a in (voltages_v, drifts, values))
    if not v.size == d.size == y.size:
        raise StudioInputError(f"passive frontier: {v.size} voltages, {d.size} drifts and {y.size} values differ in number")
    if v.size < 2:
        raise StudioInputError("passive frontier: needs results at two constant voltages at least")
    if len(set(v.tolist())) != v.size:
        raise StudioInputError(f"passive frontier: voltages repeat ({v.tolist()})")
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(d)) and np.all(np.isfinite(y))):
        raise StudioInputError("passive frontier: voltages, drifts and values must be finite")
    order = np.argsort(v)
    frozen = []
    for a in (v, d, y):
        a = a[order].copy()
        a.setflags(write=False)
        frozen.append(a)
    return PassiveFrontier(*frozen)


def passive_voltage(label: str) -> float | None:
    """The voltage of a ``passive:V`` controller label, else ``None``."""
    kind, _, arg = str(label).partition(":")
    if kind.strip().lower() != "passive" or not arg:
        return None
    try:
        return float(arg)
    except ValueError:
        return None


def frontier_from_rows(rows, metric: str = "peak_acc2_cm_s2", drift: str = "peak_drift_cm",
                       label: str = "controller_spec") -> PassiveFrontier | None:
    """The frontier from result rows of one case whose ``label`` column is ``passive:V``
    (``controller_spec`` in reproduce's rows, ``controller`` in a study's); ``None`` with fewer
    than two passive voltages."""
    points = {}
    for row in rows:
        v = passive_voltage(row.get(label, ""))
        if v is not None and np.isfinite(row.get(metric, np.nan)) and np.isfinite(row.get(drift, np.nan)):
            points[v] = (row[drift], row[metric])
    if len(points) < 2:
        return None
    vs = sorted(points)
    return passive_frontier(vs, [points[v][0] for v in vs], [points[v][1] for v in vs])


def efficiency(controller: float, frontier: float, bound: float) -> float:
    """``(frontier - controller) / (frontier - bound)``: the share of the achievable gain over
    the passive frontier that the controller captures, all three at the same drift; ``nan`` when
    the frontier value is unknown or the bound is not below it."""
    c, f, b = float(controller), float(frontier), float(bound)
    if not (np.isfinite(c) and np.isfinite(f) and np.isfinite(b)) or f - b <= 0:
        return float("nan")
    return (f - c) / (f - b)


def efficiency_at_drift(controller: float, controller_drift: float, frontier: PassiveFrontier,
                        bound: float) -> float:
    """:func:`efficiency` with the frontier interpolated at the controller's drift; ``bound``
    must have been computed with the drift limited to ``controller_drift``."""
    return efficiency(controller, frontier.at(controller_drift), bound)
