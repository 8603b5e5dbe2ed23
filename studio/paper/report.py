"""Tables and figures: the paper's Tables I-II laid out with the published values alongside,
CSV and text, and matplotlib figures saved as PNG."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from studio.paper import published as paper
from studio.simulation.figures import time_histories

CASE_LABELS = {("el-centro", 0.2): "El Centro (0.2 g)", ("el-centro", 0.6): "El Centro (0.6 g)",
               ("northridge", 0.3): "Northridge (0.3 g)", ("northridge", 0.7): "Northridge (0.7 g)"}
CONTROLLER_LABELS = {"without": "Without damper", "passive": "Passive damping", "lpv": "LPV control",
                     "clipped_optimal": "Clipped-optimal", "nmpc_ipopt": "NMPC (IPOPT)", "nmpc_rti": "NMPC (RTI)",
                     "lpv_no_aw": "LPV without anti-windup", "passive_0v": "Passive 0 V"}


def _lookup(cases: list[dict], record: str, pga_g: float, controller: str, metric: str) -> float | None:
    for c in cases:
        if c["record"] == record and abs(c["pga_g"] - pga_g) < 1e-9 and c["controller"] == controller:
            return c.get(metric)
    return None


def case_label(record: str, pga_g: float) -> str:
    return CASE_LABELS.get((record, round(pga_g, 6)), f"{record} ({pga_g:g} g)")


def case_list(cases: list[dict]) -> list[tuple[str, float]]:
    """The (record, PGA) pairs of the rows, in order of first appearance."""
    return list(dict.fromkeys((c["record"], c["pga_g"]) for c in cases))


def paper_table(cases: list[dict], metrics: tuple[tuple[str, str], ...], ground_metric: str,
                published_ground: tuple[float, ...]) -> list[list]:
    """Rows like the paper's table: a section per metric, a row per controller, and for each
    case the simulated value and the published one (empty where the paper has none)."""
    header = ["quantity", "controller"]
    pairs = case_list(cases)
    for rec, g in pairs:
        header += [f"{case_label(rec, g)} sim", f"{case_label(rec, g)} paper"]
    rows = [header]
    ground = ["Ground acceleration (cm/s^2)", ""]
    for rec, g in pairs:
        i = paper.case_index(rec, g)
        ground += [_lookup(cases, rec, g, "without", ground_metric), published_ground[i] if i is not None else None]
    rows.append(ground)
    kinds = list(dict.fromkeys(x["controller"] for x in cases))
    controllers = [c for c in CONTROLLER_LABELS if c in kinds] + [c for c in kinds if c not in CONTROLLER_LABELS]
    for metric, label in metrics:
        for ctrl in controllers:
            row = [label, CONTROLLER_LABELS.get(ctrl, ctrl)]
            for rec, g in pairs:
                row += [_lookup(cases, rec, g, ctrl, metric), paper.value(metric, rec, g, ctrl)]
            rows.append(row)
    return rows


def table1(cases):
    return paper_table(cases, (("peak_acc2_cm_s2", "Second floor acceleration (cm/s^2)"),
                               ("peak_drift_cm", "Base drift (cm)")), "peak_ground_acc_cm_s2", paper.PEAK_GROUND)


def table2(cases):
    return paper_table(cases, (("rms_acc2_cm_s2", "Second floor acceleration (cm/s^2)"),
                               ("rms_drift_cm", "Base drift (cm)")), "rms_ground_acc_cm_s2", paper.RMS_GROUND)


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.4g}" if abs(x) < 10 else f"{x:.1f}"
    return str(x)


def write_csv(rows: list[list], path: Path) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        for r in rows:
            w.writerow(["" if x is None else (round(x, 5) if isinstance(x, float) else x) for x in r])


def text_table(rows: list[list]) -> str:
    cells = [[_fmt(x) for x in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(cells[0]))]
    return "\n".join("  ".join(c.rjust(w) if j > 1 else c.ljust(w) for j, (c, w) in enumerate(zip(r, widths)))
                     for r in cells)


def rows_table(rows: list[dict], columns: list[str]) -> str:
    """A plain text table of dict rows."""
    return text_table([columns] + [[r.get(c) for c in columns] for r in rows])


# -- figures ------------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_passive_sweep(sweep, path: Path) -> None:
    """Paper Fig. 3: peak 2nd-floor acceleration against constant voltage, per intensity."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(sweep.pga_g), figsize=(3.2 * len(sweep.pga_g), 3.0), squeeze=False)
    for ax, g, acc, best in zip(axes[0], sweep.pga_g, sweep.peak_acc2_cm_s2, sweep.best_v):
        ax.plot(sweep.voltages_v, acc, "o-")
        ax.axvline(best, color="C1", ls="--", lw=1, label=f"best {best:g} V")
        pb = paper.BEST_PASSIVE_V.get(round(g, 6))
        if pb is not None:
            ax.axvline(pb, color="C2", ls=":", lw=1, label=f"paper {pb:g} V")
        ax.set_title(f"{sweep.record} {g:g} g")
        ax.set_xlabel("voltage (V)")
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("peak 2nd-floor acc. (cm/s$^2$)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def figure_time_histories(results: dict, path: Path, title: str = "") -> None:
    """Paper Figs. 4-5 style time histories (``results``: label -> SimulationResult)."""
    time_histories(results, path, title)


def figure_time_scale_fit(fit, path: Path) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot(fit.candidates, fit.residuals, "o-")
    ax.axvline(fit.best, color="C1", ls="--", label=f"best {fit.best:g}")
    ax.set_xlabel("time-scale factor (-)")
    ax.set_ylabel("RMS log(sim/paper)")
    ax.set_title("Without-damper rows of Tables I-II")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def bar_comparison(cases: list[dict], metric: str, path: Path, ylabel: str) -> None:
    """Grouped bars: the metric per case and controller, simulated beside published."""
    plt = _plt()
    controllers = [c for c in CONTROLLER_LABELS if any(x["controller"] == c for x in cases)]
    fig, ax = plt.subplots(figsize=(9, 3.5))
    width = 0.8 / max(1, len(controllers))
    pairs = case_list(cases)
    x = np.arange(len(pairs))
    for i, ctrl in enumerate(controllers):
        vals = [_lookup(cases, r, g, ctrl, metric) or 0.0 for r, g in pairs]
        ax.bar(x + i * width, vals, width, label=CONTROLLER_LABELS[ctrl], color=f"C{i}")
        pub = [paper.value(metric, r, g, ctrl) for r, g in pairs]
        for xi, p in zip(x, pub):
            if p is not None:
                ax.plot([xi + i * width - width / 2, xi + i * width + width / 2], [p, p], "k-", lw=1.5)
    ax.set_xticks(x + width * (len(controllers) - 1) / 2, [case_label(*c) for c in pairs], fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title("simulated (bars) and published (black lines)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
