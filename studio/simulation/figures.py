"""Figures of simulated cases: time histories of several controllers on one record (drawn by
:func:`studio.report.figures.time_histories`: the table motion above the responses)."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from studio.report import figures


def time_histories(results: dict, path: str | Path | None = None, title: str = "",
                   time_scale: float | None = None) -> Figure:
    """The table acceleration above the top-floor absolute acceleration, base drift, damper
    force and voltage over time, one colour per controller (paper Figs. 4-5 style).

    Parameters
    ----------
    results : label -> :class:`~studio.simulation.SimulationResult`
    path : where to save the figure (PNG or SVG by suffix); ``None`` to only return it
    title : figure title
    time_scale : the factor the record was played faster by, stated in the title
    """
    return figures.time_histories(results, path, title, time_scale)
