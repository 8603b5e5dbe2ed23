"""Figures of simulated cases: time histories of several controllers on one record."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure


def time_histories(results: dict, path: str | Path | None = None, title: str = "") -> Figure:
    """Top-floor absolute acceleration, base drift, voltage and rho (the base velocity measured)
    over time, one colour per controller (paper Figs. 4-5 style).

    Parameters
    ----------
    results : label -> :class:`~studio.simulation.SimulationResult`
    path : where to save the figure (PNG or SVG by suffix); ``None`` to only return it
    title : figure title
    """
    fig = Figure(figsize=(8, 8))
    axes = fig.subplots(4, 1, sharex=True)
    for i, (label, r) in enumerate(results.items()):
        kw = {"lw": 0.8, "color": f"C{i}", "label": label}
        axes[0].plot(r.time, r["acc_floor2"] * 100, **kw)
        axes[1].plot(r.time, r["drift_base"] * 100, **kw)
        axes[2].plot(r.time, r.voltage, **kw)
        axes[3].plot(r.time, r.measurements[4], **kw)
    for ax, lab in zip(axes, ("2nd-floor acc. (cm/s$^2$)", "base drift (cm)", "voltage (V)", r"$\rho$ = base vel. (m/s)")):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
