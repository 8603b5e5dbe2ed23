"""Figures of the bound (PNG, matplotlib's object interface): the Pareto plane of each case
(passive frontier, bound curve, controllers) and an optimal voltage history."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from studio.bound.solve import BoundResult
from studio.metrics import CM
from studio.problem import Problem
from studio.simulation import run_case

_MARKERS = "os^vD<>ph*"


def figure_pareto(blocks: list[dict], path: Path) -> Path:
    """One panel per case: peak 2nd-floor acceleration against peak base drift for the passive
    constant voltages (labelled), the bound curve, and each controller with its efficiency."""
    n = len(blocks)
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(5.2 * cols, 4.0 * rows))
    for i, b in enumerate(blocks):
        ax = fig.add_subplot(rows, cols, i + 1)
        if b["passive"] is not None:
            d, a = b["passive"]["peak_drift_cm"], b["passive"]["peak_acc2_cm_s2"]
            ax.plot(d, a, "-", color="0.45", marker=".", label="passive (constant V)")
            for v, x, y in zip(b["passive"]["voltages_v"], d, a):
                ax.annotate(f"{v:g} V", (x, y), textcoords="offset points", xytext=(3, 3), fontsize=7, color="0.35")
        curve = sorted((p["drift_cm"], p["bound_cm_s2"]) for p in b["bound_curve"] if "bound_cm_s2" in p)
        if curve:
            ax.plot(*zip(*curve), "-", color="tab:green", lw=2, marker="o", ms=4, label="bound (clairvoyant)")
        for j, c in enumerate(b["controllers"]):
            eff = c.get("efficiency", float("nan"))
            label = f"{c['controller']}" + (f" (eff. {eff:.2f})" if np.isfinite(eff) else "")
            ax.plot(c["peak_drift_cm"], c["peak_acc2_cm_s2"], _MARKERS[j % len(_MARKERS)], ms=7, label=label)
        ax.set_title(f"{b['record']} {b['pga_g']:g} g")
        ax.set_xlabel("peak base drift [cm]")
        ax.set_ylabel("peak 2nd-floor abs. acc. [cm/s$^2$]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def figure_voltage(problem: Problem, result: BoundResult, path: Path, passive: str = "passive:4",
                   reference: str | None = None) -> Path:
    """The optimal voltage history, the base drift and velocity it acts on, and the 2nd-floor
    acceleration it achieves against the passive damper ``passive``, up to one second past the
    decisive window (shaded; after it the voltage does not change the peak). ``reference``
    names where the drift limit came from (default: the result's ``drift_reference``)."""
    t = result.time
    rep = result.replay
    top = [k for k in rep.outputs if k.startswith("acc_")][-1]
    ref = run_case(problem, result.record, result.pga_g, passive, time_scale=result.time_scale).result
    fig = Figure(figsize=(10.0, 7.5))
    ax1, ax2, ax3 = (fig.add_subplot(3, 1, k) for k in (1, 2, 3))
    ax1.step(t, result.voltage, where="post", color="tab:green", lw=0.8)
    ax1.set_ylabel("voltage [V]")
    ax1.set_title(f"{result.record} {result.pga_g:g} g: clairvoyant optimal voltage, drift <= "
                  f"{result.drift_limit_cm:.3f} cm ({reference or result.drift_reference})")
    ax2.plot(t, rep[f"drift_{rep.stories[0]}"] * CM, color="tab:blue", lw=0.8, label="base drift [cm]")
    for s in (-1, 1):
        ax2.axhline(s * result.drift_limit_cm, color="tab:red", lw=0.6, ls="--")
    ax2b = ax2.twinx()
    ax2b.plot(t, rep[f"{rep.damper_names[0]}_velocity"] * CM, color="tab:orange", lw=0.5, alpha=0.7)
    ax2b.set_ylabel("base velocity [cm/s]", color="tab:orange")
    ax2.set_ylabel("base drift [cm]", color="tab:blue")
    ax3.plot(ref.time, ref[top] * CM, color="0.5", lw=0.7, label=passive)
    ax3.plot(t, rep[top] * CM, color="tab:green", lw=0.8, label="bound")
    ax3.set_ylabel("2nd-floor abs. acc. [cm/s$^2$]")
    ax3.set_xlabel("time [s]")
    ax3.legend(fontsize=8, loc="upper right")
    end = result.decisive_until_s
    for ax in (ax1, ax2, ax3):
        ax.grid(True, alpha=0.3)
        ax.axvspan(0.0, end, color="tab:green", alpha=0.06)
        ax.set_xlim(0.0, min(float(t[-1]), end + 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
