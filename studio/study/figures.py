"""Figures of a study (PNG): box plots per controller and intensity, and metric-vs-PGA curves.

Drawn with matplotlib's object interface (no pyplot state), one panel per time scale with a
shared metric axis, the studio's controller names, one colour, marker and line style per
controller, and the legend above the panels (it covers no data).
"""

from __future__ import annotations

import io
import time

import numpy as np
import pandas as pd

from studio.metrics import METRICS
from studio.report.figures import legend_above, new_figure, palette
from studio.report.labels import axis_label, controller_name


def _label(metric: str) -> str:
    """Axis label of a metric: its name and unit (``Peak top-floor acceleration (cm/s²)``)."""
    return axis_label(metric)


def _title(metric: str) -> str:
    return METRICS.get(metric, ("", metric))[1]


#: resolution of the study figures (dots per inch)
DPI = 110


def box_figure(rows: pd.DataFrame, metric: str, controllers: list[str]):
    """Boxes of ``metric`` over records and samples, grouped by PGA, one box per controller."""
    from matplotlib.patches import Patch

    ok = rows[rows["status"] == "ok"]
    scales = sorted(ok["time_scale"].unique())
    pgas = sorted(ok["pga_g"].unique())
    fig = new_figure(max(6.5, 0.55 * len(pgas) * max(1, len(controllers)) + 1.5), 3.4 * len(scales) + 0.8)
    axes = np.atleast_1d(fig.subplots(len(scales), 1, sharex=True, sharey=True, squeeze=False)).ravel()
    style = palette(controllers)
    width = 0.8 / max(1, len(controllers))
    for ax, ts in zip(axes, scales):
        sub = ok[ok["time_scale"] == ts]
        for j, c in enumerate(controllers):
            data, pos = [], []
            for i, pga in enumerate(pgas):
                vals = sub.loc[(sub["controller"] == c) & (sub["pga_g"] == pga), metric].dropna().to_numpy()
                if vals.size:
                    data.append(vals)
                    pos.append(i - 0.4 + width * (j + 0.5))
            if not data:
                continue
            bp = ax.boxplot(data, positions=pos, widths=width * 0.8, patch_artist=True, manage_ticks=False,
                            flierprops={"markersize": 2.5, "markeredgecolor": style[c]["color"]},
                            medianprops={"color": "black", "lw": 1.2})
            for patch in bp["boxes"]:
                patch.set_facecolor(style[c]["color"])
                patch.set_alpha(0.8)
        ax.set_xticks(range(len(pgas)), [f"{p:g} g" for p in pgas])
        ax.set_ylabel(_label(metric), fontsize=9)
        ax.set_title(f"records played {ts:g}x faster", fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
        ax.set_axisbelow(True)
    axes[-1].set_xlabel("peak ground acceleration (g)")
    legend_above(fig, [Patch(color=style[c]["color"]) for c in controllers], [controller_name(c) for c in controllers],
                 ncol=min(4, len(controllers)), below=True)
    fig.suptitle(_title(metric)[:1].upper() + _title(metric)[1:] + ": boxes over records and samples", fontsize=10)
    return fig


def pga_figure(rows: pd.DataFrame, metric: str, controllers: list[str]):
    """Median of ``metric`` against PGA per controller, with the 25-75 % range as an error bar
    (controllers offset slightly along the PGA axis so that their bars do not overlap)."""
    from matplotlib.lines import Line2D

    ok = rows[rows["status"] == "ok"]
    scales = sorted(ok["time_scale"].unique())
    pgas = sorted(ok["pga_g"].unique())
    step = min(np.diff(pgas)) if len(pgas) > 1 else 0.1
    fig = new_figure(7.0, 3.6 * len(scales) + 0.8)
    axes = np.atleast_1d(fig.subplots(len(scales), 1, sharex=True, sharey=True, squeeze=False)).ravel()
    style = palette(controllers)
    offsets = (np.arange(len(controllers)) - (len(controllers) - 1) / 2) * 0.5 * step / max(1, len(controllers))
    for ax, ts in zip(axes, scales):
        sub = ok[ok["time_scale"] == ts]
        for j, c in enumerate(controllers):
            g = sub[sub["controller"] == c].groupby("pga_g")[metric]
            if g.ngroups == 0:
                continue
            q = g.quantile([0.25, 0.5, 0.75]).unstack()
            x = q.index.to_numpy(dtype=float) + offsets[j]
            med = q[0.5].to_numpy()
            err = np.vstack([med - q[0.25].to_numpy(), q[0.75].to_numpy() - med])
            st = style[c]
            ax.errorbar(x, med, yerr=err, color=st["color"], marker=st["marker"], linestyle=st["linestyle"],
                        markersize=5, lw=1.3, capsize=3, elinewidth=1.0)
        ax.set_ylabel(_label(metric), fontsize=9)
        ax.set_title(f"records played {ts:g}x faster", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.set_xticks(pgas, [f"{p:g}" for p in pgas])
    axes[-1].set_xlabel("peak ground acceleration (g)")
    handles = [Line2D([], [], color=style[c]["color"], marker=style[c]["marker"], linestyle=style[c]["linestyle"])
               for c in controllers]
    legend_above(fig, handles, [controller_name(c) for c in controllers], ncol=min(4, len(controllers)), below=True)
    fig.suptitle(_title(metric)[:1].upper() + _title(metric)[1:] + ": median, bars 25-75 % over records and samples",
                 fontsize=10)
    return fig


#: the study's figures by kind: ``<kind>_<metric>.png``
FIGURES = {"box": box_figure, "pga": pga_figure}


def figure_list(rows: pd.DataFrame, metrics: list[str]) -> list[tuple[str, str]]:
    """``(kind, metric)`` of every figure a study draws, in file order: for each metric with a
    finite value in a successful row, its box plot and its PGA curves (none without such a row)."""
    ok = rows["status"] == "ok"
    if not ok.any():
        return []
    return [(kind, m) for m in metrics if np.isfinite(rows.loc[ok, m].to_numpy(dtype=float)).any() for kind in FIGURES]


def figure_columns(metrics: list[str]) -> list[str]:
    """The columns of the rows that the figures read."""
    return ["status", "time_scale", "pga_g", "controller", *dict.fromkeys(metrics)]


def figure_png(rows: pd.DataFrame, kind: str, metric: str, controllers: list[str]) -> tuple[bytes, float]:
    """One figure of :data:`FIGURES` as PNG bytes (``<kind>_<metric>.png`` of the study's
    ``figures/``) and the seconds it took to draw; run by a Dask worker while the client writes
    the tables, or by the client when the worker was lost."""
    t0 = time.perf_counter()
    buf = io.BytesIO()
    FIGURES[kind](rows, metric, controllers).savefig(buf, format="png", dpi=DPI)
    return buf.getvalue(), time.perf_counter() - t0
