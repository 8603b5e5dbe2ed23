"""The tuning objective: acceleration at equal drift against the passive frontier, robustly.

Per case, the controller's peak 2nd-floor acceleration is divided by the passive frontier's at
the controller's own peak base drift (:mod:`studio.frontier`): below 1, the controller beats
every constant-voltage damper that drifts as much. Outside the passive range:

* stiffer than ``v_max`` (less drift than any constant voltage): divided by the ``v_max``
  damper's acceleration (it drifts more, so the comparison favours the passive side);
* softer than 0 V (more drift than any constant voltage): divided by the 0 V damper's
  acceleration and multiplied by the drift excess ``drift / drift(0 V)`` (a controller that
  drifts more than the softest damper and is not much better has lost).

The drift constraint of the tuner (:func:`studio.tuning.evaluate.score_metrics`) counts a case
as compared at equal drift only when its drift lies inside the passive range, away from its ends
(:data:`EDGE_FRACTION`): a controller that behaves as the softest (or the stiffest) damper is on
the frontier by construction and would otherwise score 1 on every case.

The statistic over the cases is one of :data:`STATISTICS`: ``median``, ``q80`` (the 80th
percentile: below 1 means better than the frontier on at least 80 % of the cases), ``cvar20``
(mean of the worst 20 %), or ``median+q80`` (their mean, the default: the goal is on both).
"""

from __future__ import annotations

import numpy as np

from studio.frontier import PassiveFrontier

STATISTICS = ("median", "q80", "cvar20", "median+q80")


#: the ends of the passive range: a drift within this fraction of the range from the softest or
#: the stiffest damper's is "at the edge" (there a controller that copies that damper is on the
#: frontier by construction, so the comparison says nothing)
EDGE_FRACTION = 0.02


def ratio_at_equal_drift(acc: float, drift: float, frontier: PassiveFrontier) -> tuple[float, str]:
    """``(ratio, where)`` with ``where`` one of ``"inside"``, ``"edge"`` (inside, within
    :data:`EDGE_FRACTION` of an end of the passive range), ``"stiffer"``, ``"softer"``,
    ``"failed"``."""
    if not (np.isfinite(acc) and np.isfinite(drift)):
        return float("nan"), "failed"
    value = frontier.at(drift)
    if np.isfinite(value):
        lo, hi = float(np.min(frontier.drifts)), float(np.max(frontier.drifts))
        edge = EDGE_FRACTION * (hi - lo)
        return acc / value, "inside" if lo + edge <= drift <= hi - edge else "edge"
    d, y = frontier.drifts, frontier.values
    if drift < d.min():
        return acc / float(y[int(np.argmin(d))]), "stiffer"
    i = int(np.argmax(d))
    return acc / float(y[i]) * drift / float(d[i]), "softer"


def statistic(ratios, name: str = "median+q80") -> float:
    """The robust statistic ``name`` (:data:`STATISTICS`) of the per-case ratios (a failed case,
    ``nan``, counts as infinitely bad)."""
    r = np.asarray(ratios, dtype=float)
    r = np.where(np.isfinite(r), r, np.inf)
    if r.size == 0:
        return float("inf")
    if name == "median":
        return float(np.median(r))
    if name == "q80":
        return float(np.quantile(r, 0.8))
    if name == "cvar20":
        k = max(1, int(np.ceil(0.2 * r.size)))
        return float(np.mean(np.sort(r)[-k:]))
    if name == "median+q80":
        return 0.5 * (float(np.median(r)) + float(np.quantile(r, 0.8)))
    raise ValueError(f"unknown statistic {name!r}; known: {', '.join(STATISTICS)}")


def summarise_ratios(ratios, wheres, drifts, accs, passive4_drift) -> dict:
    """The figures of one candidate on one suite (medians, share better, worst, drift)."""
    r = np.asarray(ratios, dtype=float)
    ok = np.isfinite(r)
    rf = r[ok]
    return {
        "median_ratio": float(np.median(rf)) if rf.size else float("nan"),
        "q80_ratio": float(np.quantile(rf, 0.8)) if rf.size else float("nan"),
        "worst_ratio": float(np.max(rf)) if rf.size else float("nan"),
        "share_better": float(np.mean(r < 1.0)) if r.size else float("nan"),
        "share_inside": float(np.mean([w == "inside" for w in wheres])) if len(wheres) else float("nan"),
        "median_acc2_cm_s2": float(np.nanmedian(accs)) if len(accs) else float("nan"),
        "median_drift_cm": float(np.nanmedian(drifts)) if len(drifts) else float("nan"),
        "median_drift_vs_passive4": float(np.nanmedian(np.asarray(drifts) / np.asarray(passive4_drift)))
        if len(drifts) else float("nan"),
        "failed_cases": int((~ok).sum()),
    }
