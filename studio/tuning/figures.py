"""Figures of a tuning: convergence, and the Pareto plane of peak acceleration and drift."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def convergence_figure(history: list[dict], path: Path, title: str = "") -> Path:
    """Each candidate's objective in evaluation order (feasible dots, infeasible crosses at the
    top), the best so far, and the passive frontier (1.0) and the goal (0.9)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    obj = np.array([float(r["objective"]) for r in history])
    feas = np.array([bool(r.get("feasible")) for r in history])
    k = np.arange(1, obj.size + 1)
    best = np.minimum.accumulate(np.where(feas, obj, np.inf))
    fig, ax = plt.subplots(figsize=(7, 4))
    if feas.any():
        ax.plot(k[feas], obj[feas], "o", ms=3, color="tab:blue", alpha=0.6, label="candidate")
        top = max(1.1, float(np.nanmax(obj[feas])) * 1.02)
    else:
        top = 1.1
    if (~feas).any():
        ax.plot(k[~feas], np.full((~feas).sum(), top), "x", ms=4, color="tab:red", label="infeasible / uncertified")
    finite = np.isfinite(best)
    ax.step(k[finite], best[finite], where="post", color="k", label="best so far")
    ax.axhline(1.0, color="gray", ls="--", lw=1, label="passive frontier")
    ax.axhline(0.9, color="tab:green", ls=":", lw=1, label="goal 0.90")
    ax.set_xlabel("candidate")
    ax.set_ylabel("objective (acc. / passive frontier at equal drift)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def pareto_figure(groups: dict, path: Path, title: str = "") -> Path:
    """Peak 2nd-floor acceleration against peak base drift, medians per panel.

    ``groups[panel] = {"passive": (volts, drifts, accs), "controllers": {name: (drift, acc)}}``:
    the passive voltages as a curve (labelled by voltage), each controller as a point.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = len(groups)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), squeeze=False)
    markers = "sD^v<>po*h"
    for ax, (panel, g) in zip(axes.ravel(), groups.items()):
        volts, drifts, accs = g["passive"]
        ax.plot(drifts, accs, "-", color="gray", marker=".", label="passive 0-8 V")
        for v, d, a in zip(volts, drifts, accs):
            if abs(v - round(v)) < 1e-9 and int(round(v)) in (0, 2, 4, 8):
                ax.annotate(f"{v:g} V", (d, a), fontsize=7, color="gray", xytext=(3, 3), textcoords="offset points")
        for j, (name, (d, a)) in enumerate(g["controllers"].items()):
            ax.plot([d], [a], markers[j % len(markers)], ms=7, label=name)
        ax.set_title(str(panel), fontsize=9)
        ax.set_xlabel("median peak base drift (cm)")
        ax.set_ylabel("median peak 2nd-floor acc. (cm/s$^2$)")
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
