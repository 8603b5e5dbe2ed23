"""Figures of simulated cases: time histories of several controllers on one record."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure


def _series(r):
    """(top-floor acceleration, lowest drift, damper velocity as measured) of a result and their labels."""
    levels = list(getattr(r, "levels", ("base", "floor1", "floor2")))
    stories = list(getattr(r, "stories", ("base", "story1", "story2")))
    dampers = list(getattr(r, "damper_names", ("damper",)))
    names = list(getattr(r, "measurement_names", ()))
    vel = next((n for n in names if n.endswith("_vel_m_s")), None)
    rho = r.measurements[names.index(vel)] if vel is not None else r.outputs[f"{dampers[0]}_velocity"]
    volts = r.voltage if getattr(r.voltage, "ndim", 1) == 1 else r.voltage[0]
    return (r.outputs[f"acc_{levels[-1]}"], r.outputs[f"drift_{stories[0]}"], volts, rho), \
        (f"{levels[-1]} acc. (cm/s$^2$)", f"{stories[0]} drift (cm)",
         "voltage (V)" + (f", {dampers[0]}" if len(dampers) > 1 else ""),
         (rf"$\rho$ = {vel[:-len('_vel_m_s')]} velocity (m/s)" if vel else f"{dampers[0]} velocity (m/s)"))


def time_histories(results: dict, path: str | Path | None = None, title: str = "") -> Figure:
    """Top-floor absolute acceleration, base (lowest) drift, voltage and rho (the damper velocity
    measured) over time, one colour per controller (paper Figs. 4-5 style).

    Parameters
    ----------
    results : label -> :class:`~studio.simulation.SimulationResult`
    path : where to save the figure (PNG or SVG by suffix); ``None`` to only return it
    title : figure title
    """
    fig = Figure(figsize=(8, 8))
    axes = fig.subplots(4, 1, sharex=True)
    labels = ("2nd-floor acc. (cm/s$^2$)", "base drift (cm)", "voltage (V)", r"$\rho$ = base vel. (m/s)")
    for i, (label, r) in enumerate(results.items()):
        kw = {"lw": 0.8, "color": f"C{i}", "label": label}
        (acc, drift, volts, rho), names = _series(r)
        if names[0] != "floor2 acc. (cm/s$^2$)" or names[1] != "base drift (cm)":
            labels = names
        axes[0].plot(r.time, acc * 100, **kw)
        axes[1].plot(r.time, drift * 100, **kw)
        axes[2].plot(r.time, volts, **kw)
        axes[3].plot(r.time, rho, **kw)
    for ax, lab in zip(axes, labels):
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
