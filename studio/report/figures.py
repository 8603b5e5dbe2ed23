"""Figures an engineer reads: units on every axis, the studio's controller names, legends
outside the data, shared axes where panels are compared, one colour per controller across all
figures. Drawn with matplotlib's object interface (no pyplot state, safe in threads and workers);
saved as PNG or SVG by the file's suffix.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from studio.report.labels import controller_name

CM = 100.0
#: a controller kind -> its colour in every figure (tab10 and greys)
KIND_COLORS = {"without": "#7f7f7f", "passive": "#1f77b4", "lpv": "#d62728", "lpv_no_aw": "#e377c2",
               "clipped_optimal": "#2ca02c", "nmpc_rti": "#9467bd", "nmpc_ipopt": "#ff7f0e", "c": "#8c564b"}
_SPARE = ["#17becf", "#bcbd22", "#8c564b", "#393b79", "#637939", "#843c39", "#7b4173", "#3182bd"]
MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*", "<", ">"]
LINESTYLES = ["-", "--", "-.", ":"]


def _kind(key: str) -> str:
    k = str(key).split(":")[0].strip().lower().replace("-", "_")
    if k.startswith("passive"):
        return "passive"
    return k


def palette(keys) -> dict[str, dict]:
    """Distinct ``color``, ``marker`` and ``linestyle`` per controller key (kind, spec or label):
    the kind's colour where it is free, then spare colours; passive voltages in blues from light
    (0 V) to dark (``v_max``)."""
    from matplotlib import colormaps

    keys = list(dict.fromkeys(keys))
    passive = [k for k in keys if _kind(k) == "passive"]
    blues = colormaps["Blues"]
    out, used, spare = {}, set(), iter(_SPARE)
    for i, k in enumerate(keys):
        kind = _kind(k)
        if kind == "passive" and len(passive) > 1:
            j = passive.index(k)
            color = blues(0.35 + 0.6 * j / max(1, len(passive) - 1))
        else:
            color = KIND_COLORS.get(kind)
            if color is None or color in used:
                color = next(spare, f"C{i % 10}")
        used.add(color if isinstance(color, str) else None)
        out[k] = {"color": color, "marker": MARKERS[i % len(MARKERS)], "linestyle": LINESTYLES[i % len(LINESTYLES)]}
    return out


def new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    return fig


def save(fig: Figure, path: str | Path, dpi: int = 130) -> Path:
    """Write ``fig`` to ``path`` (``.png`` or ``.svg``), creating the folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def legend_above(fig: Figure, handles, labels, ncol: int | None = None, fontsize: float = 8.5,
                 below: bool = False) -> None:
    """One legend for the whole figure, above the panels (``below``: under them, for a figure
    with a suptitle), so that it covers no data; line handles drawn thick enough to read."""
    if not handles:
        return
    leg = fig.legend(handles, labels, loc="outside lower center" if below else "outside upper center",
                     ncol=ncol or min(len(labels), 4), fontsize=fontsize, frameon=False)
    for h in leg.legend_handles:
        if hasattr(h, "set_linewidth") and type(h).__name__ == "Line2D":
            h.set_linewidth(max(2.0, h.get_linewidth()))


def time_scale_note(time_scale: float | None) -> str:
    """``record played 5.25x faster (time is table time)``, or ``""`` at the recorded speed."""
    if time_scale is None or abs(time_scale - 1.0) < 1e-12:
        return ""
    return f"record played {time_scale:g}x faster (time axis: table time)"


def response_keys(result) -> dict[str, str]:
    """The output names a figure draws of a result: the top level's absolute acceleration, the
    lowest storey's drift, the first damper's force, velocity and displacement (``stroke``), and
    the names of that storey and damper (for the paper's testbed: ``acc_floor2``, ``drift_base``,
    ``damper_force``, ``damper_velocity``)."""
    levels = list(getattr(result, "levels", None) or ("base", "floor1", "floor2"))
    stories = list(getattr(result, "stories", None) or ("base", "story1", "story2"))
    dampers = list(getattr(result, "damper_names", None) or ("damper",))
    d = dampers[0]
    return {"acc": f"acc_{levels[-1]}", "drift": f"drift_{stories[0]}", "force": f"{d}_force",
            "velocity": f"{d}_velocity", "stroke": f"drift_{stories[0]}", "story": stories[0], "damper": d,
            "of_damper": f", {d}" if len(dampers) > 1 else ""}


def time_histories(results: dict, path: str | Path | None = None, title: str = "", time_scale: float | None = None,
                   styles: dict | None = None) -> Figure:
    """The table (ground) acceleration above the responses of each controller: top-floor absolute
    acceleration (cm/s²), base drift (cm), damper force (N) and voltage (V), on one time axis.

    Parameters
    ----------
    results : label -> :class:`~studio.simulation.SimulationResult` (same motion)
    path : PNG or SVG to write; ``None`` to only return the figure
    title : figure title; the time compression is added to it
    time_scale : the factor the record was played faster by (stated in the title)
    styles : label -> extra line properties (e.g. a wide pale line under a thin one, for two
        controllers that nearly coincide)
    """
    fig = new_figure(8.2, 9.2)
    axes = fig.subplots(5, 1, sharex=True, gridspec_kw={"height_ratios": [0.8, 1, 1, 1, 0.8]})
    first = next(iter(results.values()))
    axes[0].plot(first.time, first.ground_acc * CM, color="0.25", lw=0.7)
    axes[0].set_ylabel("table acc.\n(cm/s²)")
    colors = palette(results)
    handles = []
    for label, r in results.items():
        kw = {"lw": 0.8, "color": colors[label]["color"], **(styles or {}).get(label, {})}
        keys = response_keys(r)
        (h,) = axes[1].plot(r.time, r[keys["acc"]] * CM, **kw)
        axes[2].plot(r.time, r[keys["drift"]] * CM, **kw)
        axes[3].plot(r.time, r[keys["force"]], **kw)
        axes[4].plot(r.time, np.atleast_2d(r.voltage)[0], **kw)
        handles.append(h)
    keys = response_keys(first)
    for ax, lab in zip(axes[1:], ("top-floor abs. acc.\n(cm/s²)", f"{keys['story']} drift\n(cm)",
                                  f"{keys['damper']} force\n(N)", "voltage\n(V)" + keys["of_damper"])):
        ax.set_ylabel(lab)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    legend_above(fig, handles, [controller_name(k) for k in results])
    note = time_scale_note(time_scale)
    if title or note:
        axes[0].set_title(title + (f"; {note}" if title and note else note), fontsize=9.5)
    if path is not None:
        save(fig, path)
    return fig


def hysteresis(results: dict, path: str | Path | None = None, title: str = "") -> Figure:
    """Damper force against base drift (cm) and against damper velocity (cm/s), one row per
    controller, with shared axes so that the loops compare by eye.

    ``results``: label -> :class:`~studio.simulation.SimulationResult`; controllers without a
    damper are left out.
    """
    items = [(k, r) for k, r in results.items() if np.any(np.abs(r[response_keys(r)["force"]]) > 0)]
    n = max(1, len(items))
    fig = new_figure(8.0, 1.9 * n + 0.9)
    axes = np.atleast_2d(fig.subplots(n, 2, sharex="col", sharey=True, squeeze=False))
    colors = palette([k for k, _ in items])
    for row, (label, r) in zip(axes, items):
        c = colors[label]["color"]
        keys = response_keys(r)
        row[0].plot(r[keys["stroke"]] * CM, r[keys["force"]], color=c, lw=0.5)
        row[1].plot(r[keys["velocity"]] * CM, r[keys["force"]], color=c, lw=0.5)
        row[0].set_ylabel(f"{controller_name(label)}\nforce (N)", fontsize=8.5)
        for ax in row:
            ax.grid(alpha=0.3)
            ax.axhline(0, color="0.6", lw=0.5)
            ax.axvline(0, color="0.6", lw=0.5)
    story = response_keys(items[0][1])["story"] if items else "base"
    axes[-1][0].set_xlabel("base drift = damper displacement (cm)" if story == "base" else f"{story} drift (cm)")
    axes[-1][1].set_xlabel("damper velocity (cm/s)")
    axes[0][0].set_title("force vs displacement", fontsize=9)
    axes[0][1].set_title("force vs velocity", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    if path is not None:
        save(fig, path)
    return fig


def spectra(curves: dict, path: str | Path | None = None, marks: dict | None = None, title: str = "",
            note: str = "") -> Figure:
    """Pseudo-spectral acceleration (g) against period (s, log scale), one line per motion, with
    vertical lines at ``marks`` (label -> period in s, e.g. the structure's modes).

    ``curves``: label -> :class:`~studio.report.spectra.Spectrum`.
    """
    from studio.excitation import G_ACC

    fig = new_figure(7.6, 4.3)
    ax = fig.subplots()
    handles = []
    for i, (label, sp) in enumerate(curves.items()):
        (h,) = ax.plot(sp.periods_s, sp.psa_m_s2 / G_ACC, lw=1.3, color=f"C{i % 10}",
                       ls=LINESTYLES[(i // 10) % len(LINESTYLES)])
        handles.append(h)
    ax.set_xscale("log")
    ax.set_xlabel("period (s)")
    damping = next(iter(curves.values())).damping if curves else 0.05
    ax.set_ylabel(f"pseudo-spectral acceleration (g), {100 * damping:g} % damping")
    ax.grid(alpha=0.3, which="both")
    ymax = max((float(np.max(sp.psa_m_s2)) / G_ACC for sp in curves.values()), default=1.0)
    ax.set_ylim(0, 1.3 * ymax)
    for name, period in (marks or {}).items():
        ax.axvline(period, color="0.35", ls=":", lw=1)
        ax.text(period, 1.28 * ymax, f" {name}", va="top", ha="left", fontsize=7.5, color="0.25",
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1})
    from matplotlib.ticker import FuncFormatter

    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
    ax.xaxis.set_minor_formatter(FuncFormatter(lambda x, _: f"{x:g}" if f"{x:.1g}"[0] in "25" else ""))
    ax.tick_params(axis="x", which="minor", labelsize=7)
    legend_above(fig, handles, list(curves), ncol=min(4, len(curves)))
    if title or note:
        ax.set_title(title + (f"\n{note}" if title and note else note), fontsize=9.5)
    if path is not None:
        save(fig, path)
    return fig


def grouped_bars(categories: list[str], series: dict[str, list[float | None]], ylabel: str,
                 path: str | Path | None = None, references: dict[str, list[float | None]] | None = None,
                 reference_label: str = "published", title: str = "", controllers: bool = True) -> Figure:
    """Bars per category (e.g. case) and series (e.g. controller), the legend above the axes;
    ``references`` (same keys) draws a black tick over a bar (e.g. the paper's value).
    ``controllers``: the series are controllers (their colours and names), else plain labels."""
    import textwrap

    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig = new_figure(max(7.5, 1.0 + 0.32 * len(categories) * max(1, len(series))), 4.2)
    ax = fig.subplots()
    width = 0.8 / max(1, len(series))
    x = np.arange(len(categories))
    colors = palette(series) if controllers else \
        {k: {"color": c} for k, c in zip(series, ["#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860"])}
    name = controller_name if controllers else str
    handles, labels = [], []
    drew_ref = False
    for i, (key, vals) in enumerate(series.items()):
        pos = x - 0.4 + width * (i + 0.5)
        heights = [np.nan if v is None else v for v in vals]
        ax.bar(pos, heights, width * 0.92, color=colors[key]["color"])
        handles.append(Patch(color=colors[key]["color"]))
        labels.append(name(key))
        for p, ref in zip(pos, (references or {}).get(key, [])):
            if ref is not None:
                ax.plot([p - width * 0.46, p + width * 0.46], [ref, ref], color="black", lw=2.0)
                drew_ref = True
    if drew_ref:
        handles.append(Line2D([], [], color="black", lw=2.0))
        labels.append(reference_label)
    ax.set_xticks(x, ["\n".join(textwrap.wrap(c, 16)) for c in categories])
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")
    ax.set_axisbelow(True)
    legend_above(fig, handles, labels, ncol=min(5, len(labels)))
    if title:
        ax.set_title(title, fontsize=9)
    if path is not None:
        save(fig, path)
    return fig
