"""Figures of a study (PNG): box plots per controller and intensity, and metric-vs-PGA curves.

Drawn with matplotlib's object interface (no pyplot state), one subplot per time scale.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from studio.metrics import METRICS


_SUFFIXES = ("_cm_s2", "_cm", "_n", "_v", "_m_s")


def _label(metric: str) -> str:
    """Short axis label: the metric name without its unit suffix, and the unit."""
    unit = METRICS.get(metric, ("", ""))[0]
    short = next((metric[: -len(s)] for s in _SUFFIXES if metric.endswith(s)), metric)
    return f"{short} [{unit}]" if unit else short


def _title(metric: str) -> str:
    return METRICS.get(metric, ("", metric))[1]


def _colors(n: int):
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


def box_plot(rows: pd.DataFrame, metric: str, controllers: list[str], path: Path) -> Path:
    """Boxes of ``metric`` over records and samples, grouped by PGA, one box per controller."""
    ok = rows[rows["status"] == "ok"]
    scales = sorted(ok["time_scale"].unique())
    pgas = sorted(ok["pga_g"].unique())
    fig = Figure(figsize=(max(6.0, 1.2 * len(pgas) * max(1, len(controllers)) / 2.5), 3.6 * len(scales)))
    colors = _colors(len(controllers))
    width = 0.8 / max(1, len(controllers))
    for r, ts in enumerate(scales):
        ax = fig.add_subplot(len(scales), 1, r + 1)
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
            bp = ax.boxplot(data, positions=pos, widths=width * 0.85, patch_artist=True, manage_ticks=False,
                            flierprops={"markersize": 3}, medianprops={"color": "black"})
            for patch in bp["boxes"]:
                patch.set_facecolor(colors[j])
                patch.set_alpha(0.75)
            ax.plot([], [], "s", color=colors[j], label=c)
        ax.set_xticks(range(len(pgas)), [f"{p:g} g" for p in pgas])
        ax.set_xlabel("PGA")
        ax.set_ylabel(_label(metric))
        ax.set_title(f"{_title(metric)}\ntime scale {ts:g}", fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=7, ncol=min(4, len(controllers)))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def pga_curves(rows: pd.DataFrame, metric: str, controllers: list[str], path: Path) -> Path:
    """Median of ``metric`` against PGA per controller, with the 25-75 % band."""
    ok = rows[rows["status"] == "ok"]
    scales = sorted(ok["time_scale"].unique())
    fig = Figure(figsize=(6.4, 3.8 * len(scales)))
    colors = _colors(len(controllers))
    for r, ts in enumerate(scales):
        ax = fig.add_subplot(len(scales), 1, r + 1)
        sub = ok[ok["time_scale"] == ts]
        for j, c in enumerate(controllers):
            g = sub[sub["controller"] == c].groupby("pga_g")[metric]
            if g.ngroups == 0:
                continue
            q = g.quantile([0.25, 0.5, 0.75]).unstack()
            x = q.index.to_numpy(dtype=float)
            ax.plot(x, q[0.5].to_numpy(), "o-", color=colors[j], label=c, markersize=4)
            ax.fill_between(x, q[0.25].to_numpy(), q[0.75].to_numpy(), color=colors[j], alpha=0.15)
        ax.set_xlabel("PGA [g]")
        ax.set_ylabel(_label(metric))
        ax.set_title(f"{_title(metric)}\nmedian and 25-75 % band, time scale {ts:g}", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def study_figures(rows: pd.DataFrame, metrics: list[str], controllers: list[str], out_dir: Path) -> list[Path]:
    """``box_<metric>.png`` and ``pga_<metric>.png`` for each metric, in ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if not (rows["status"] == "ok").any():
        return []
    paths = []
    for m in metrics:
        if not np.isfinite(rows.loc[rows["status"] == "ok", m].to_numpy(dtype=float)).any():
            continue
        paths.append(box_plot(rows, m, controllers, out_dir / f"box_{m}.png"))
        paths.append(pga_curves(rows, m, controllers, out_dir / f"pga_{m}.png"))
    return paths
