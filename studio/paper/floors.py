"""Per-floor tables and figures of ``studio reproduce``, and the comparison with a problem's
published numbers (``[[reproduce.published]]``).

For every case: the peak and RMS displacement, interstory drift and absolute acceleration of
each level, and each damper's peak force, one column per controller, with the published value
beside the simulated one where the problem gives it (Dyke et al. 1996's Table 2 for
``problems/dyke1996_three_story.toml``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studio.metrics import BENCHMARK_INDICES, DAMPER_METRICS, FLOOR_METRICS, METRICS
from studio.paper.report import text_table, write_csv
from studio.report import figures as rfig
from studio.report.labels import case_name

#: the per-floor rows of the tables, in order, with their labels
TABLE_ROWS = (("peak_disp_cm", "peak displacement (cm)"), ("peak_interstory_drift_cm", "peak drift (cm)"),
              ("peak_abs_acc_cm_s2", "peak abs. acceleration (cm/s^2)"), ("rms_disp_cm", "RMS displacement (cm)"),
              ("rms_interstory_drift_cm", "RMS drift (cm)"), ("rms_abs_acc_cm_s2", "RMS abs. acceleration (cm/s^2)"))


def _label(row: dict) -> str:
    return row.get("label", row["controller"])


def simulated(row: dict, metric: str):
    """A case row's value of ``metric``: a per-level list (:data:`FLOOR_METRICS`), a per-damper
    list (``damper_<DAMPER_METRICS key>``) or a scalar (:data:`METRICS`)."""
    if metric in FLOOR_METRICS:
        return row["per_floor"][metric]
    if metric.startswith("damper_") and metric[7:] in DAMPER_METRICS:
        return row["per_damper"][metric[7:]]
    if metric in METRICS:
        return row[metric]
    raise KeyError(metric)


def _names(row: dict, metric: str) -> list[str]:
    if metric in FLOOR_METRICS:
        return row["per_floor"]["stories" if "drift" in metric else "levels"]
    if metric.startswith("damper_"):
        return row["per_damper"]["dampers"]
    return [""]


def comparison(cases: list[dict], published) -> list[dict]:
    """One entry per published number: the case, the controller label, the metric and the level
    (or damper), the simulated and the published value and their ratio."""
    out = []
    for pub in published:
        row = next((r for r in cases if _label(r) == pub.label and r["record"] == pub.record
                    and abs(r["pga_g"] - pub.pga_g) < 1e-9), None)
        if row is None:
            continue
        for metric, value in pub.values.items():
            sim = np.atleast_1d(np.asarray(simulated(row, metric), dtype=float))
            ref = np.atleast_1d(np.asarray(value, dtype=float))
            for name, s, p in zip(_names(row, metric), sim, ref):
                out.append({"label": pub.label, "record": pub.record, "pga_g": pub.pga_g, "metric": metric,
                            "at": name, "simulated": float(s), "published": float(p),
                            "ratio": float(s / p) if p else float("nan")})
    return out


def _published_value(problem, row: dict, metric: str, i: int):
    for pub in problem.reproduce.published:
        if pub.label == _label(row) and pub.record == row["record"] and abs(pub.pga_g - row["pga_g"]) < 1e-9:
            if metric in pub.values:
                v = np.atleast_1d(np.asarray(pub.values[metric], dtype=float))
                return float(v[i]) if i < v.size else None
    return None


def floor_table(problem, cases: list[dict], record: str, pga_g: float) -> list[list]:
    """The per-floor table of one case: a row per metric and level (and per damper force), a
    column per controller, the published value beside it where the problem has one."""
    rows = [r for r in cases if r["record"] == record and abs(r["pga_g"] - pga_g) < 1e-9]
    with_pub = {_label(r) for r in rows for p in problem.reproduce.published if p.label == _label(r)}
    header = ["quantity", "at"]
    for r in rows:
        header += [f"{_label(r)} sim"] + ([f"{_label(r)} paper"] if _label(r) in with_pub else [])
    table = [header]
    metrics = [(m, lab) for m, lab in TABLE_ROWS] + [("damper_peak_force_n", "peak damper force (N)")]
    for metric, lab in metrics:
        names = _names(rows[0], metric)
        for i, name in enumerate(names):
            line = [lab, name]
            for r in rows:
                line.append(simulated(r, metric)[i])
                if _label(r) in with_pub:
                    line.append(_published_value(problem, r, metric if metric != "damper_peak_force_n"
                                                 else "peak_force_n", i))
            table.append(line)
    return table


def write_tables(problem, cases: list[dict], out: Path) -> None:
    """``table_floors.csv`` (every case, one after the other) and ``table_floors.txt``."""
    pairs = list(dict.fromkeys((c["record"], c["pga_g"]) for c in cases))
    csv_rows, text = [], []
    for record, g in pairs:
        t = floor_table(problem, cases, record, g)
        csv_rows += [[f"{record} {g:g} g"]] + t + [[]]
        text.append(f"{record} {g:g} g (played {problem.simulation.time_scale:g}x faster)\n" + text_table(t))
    write_csv(csv_rows, out / "table_floors.csv")
    note = f"\nPublished values: {problem.reproduce.source}\n" if problem.reproduce.source else "\n"
    (out / "table_floors.txt").write_text("Per-floor responses (simulated" + (" vs published" if problem.reproduce.published
                                          else "") + ")\n\n" + "\n\n".join(text) + "\n" + note)


def _case_name(record: str, g: float) -> str:
    return f"{record.replace('-', '_')}_{g:g}g"


def figures(problem, runs: dict, cases: list[dict], out: Path) -> dict[str, str]:
    """Per case: time histories of every controller, and the peak per-floor responses as bars
    with the published values as black marks; returns figure name -> file."""
    files = {}
    ts = problem.simulation.time_scale
    pairs = list(dict.fromkeys((c["record"], c["pga_g"]) for c in cases))
    for record, g in pairs:
        rows = [r for r in cases if r["record"] == record and abs(r["pga_g"] - g) < 1e-9]
        # colours by controller (the without-damper row grey, passive voltages in blues), names by label
        by_spec = rfig.palette([r["controller_spec"] for r in rows])
        colors = {_label(r): by_spec[r["controller_spec"]] for r in rows}
        name = f"time_histories_{_case_name(record, g)}.png"
        rfig.time_histories({_label(r): runs[(record, g, _label(r))] for r in rows}, out / name,
                            case_name(record, g), ts, styles={k: {"color": v["color"]} for k, v in colors.items()})
        files[f"time_histories_{_case_name(record, g)}"] = name
        metrics = ("peak_disp_cm", "peak_interstory_drift_cm", "peak_abs_acc_cm_s2")
        fig = rfig.new_figure(4.0 * len(metrics), 3.6)
        axes = fig.subplots(1, len(metrics))
        width = 0.8 / max(1, len(rows))
        for ax, metric in zip(axes, metrics):
            names = _names(rows[0], metric)
            x = np.arange(len(names))
            for i, r in enumerate(rows):
                ax.bar(x + i * width, simulated(r, metric), width, label=_label(r), color=colors[_label(r)]["color"])
                for k in range(len(names)):
                    p = _published_value(problem, r, metric, k)
                    if p is not None:
                        ax.plot([x[k] + i * width - width / 2, x[k] + i * width + width / 2], [p, p], "k-", lw=1.5)
            ax.set_xticks(x + width * (len(rows) - 1) / 2, names, fontsize=8)
            ax.set_title(FLOOR_METRICS[metric][1].split(" of ")[0] + f" ({FLOOR_METRICS[metric][0]})", fontsize=9)
            ax.grid(alpha=0.3, axis="y")
        handles, labels = axes[0].get_legend_handles_labels()
        rfig.legend_above(fig, handles, labels, below=True)
        fig.suptitle(f"{case_name(record, g)}: simulated (bars)" + (" and published (black lines)"
                                                                   if problem.reproduce.published else ""),
                     fontsize=10)
        name = f"peak_floors_{_case_name(record, g)}.png"
        rfig.save(fig, out / name, dpi=120)
        files[f"peak_floors_{_case_name(record, g)}"] = name
    return files


def write_page(problem, results: dict, out: Path) -> Path:
    """``index.html`` of a ``studio reproduce`` run of a problem's ``[reproduce]`` controllers:
    the run, the per-floor table of every case (with the published values), the comparison with
    the published numbers, the benchmark indices and the figures."""
    from studio.report.html import Section, fmt, write

    cases = results["cases"]
    files = results.get("figures", {})
    comp = results.get("published", {}).get("comparison", [])
    ratios = [c["ratio"] for c in comp if c["ratio"] == c["ratio"]]
    text = (f"{len(set((c['record'], c['pga_g']) for c in cases))} earthquake case(s), "
            f"{len(set(_label(c) for c in cases))} controllers, every record played "
            f"{problem.simulation.time_scale:g}x faster. ")
    if ratios:
        text += (f"{len(ratios)} published numbers: simulated / published from {min(ratios):.2f} to "
                 f"{max(ratios):.2f} (median {float(np.median(ratios)):.2f}).")
    sec = Section("Overview", text, anchor="overview")
    sec.table("The run", ["item", "value"],
              [["problem", f"{results['problem']} ({results['problem_source']})"],
               ["sections", ", ".join(results.get("sections", []))],
               ["controllers designed on", f"the {results['design_damper']['source']} damper "
                                           f"({results['design_damper']['model']})"],
               ["controllers", ", ".join(f"{_label(c)} ({c['controller_spec']})"
                                         for c in cases if (c["record"], c["pga_g"]) ==
                                         (cases[0]["record"], cases[0]["pga_g"])) if cases else "-"],
               ["wall time (s)", fmt(results["timings_s"].get("total"), 1)]])
    sections = [sec]
    for record, g in dict.fromkeys((c["record"], c["pga_g"]) for c in cases):
        t = floor_table(problem, cases, record, g)
        s = Section(f"Per-floor responses, {case_name(record, g)}",
                    "Peak and RMS responses of every level (displacement relative to the ground, interstory "
                    "drift, absolute acceleration) and each damper's peak force, one column per controller"
                    + (", the published value beside it." if problem.reproduce.published else "."),
                    anchor=f"floors-{_case_name(record, g)}")
        s.table("Per-floor responses", t[0], [[line[0], line[1]] + [fmt(v, 4) if isinstance(v, float) else
                                                                   ("–" if v is None else v) for v in line[2:]]
                                               for line in t[1:]])
        rows = [r for r in cases if r["record"] == record and r["pga_g"] == g and "j_indices" in r]
        if rows:
            keys = [k for k in BENCHMARK_INDICES if k in rows[0]["j_indices"]]
            s.table("Benchmark indices J1-J9 (normalised by the structure without damper; docs/metrics.md)",
                    ["controller"] + keys, [[_label(r)] + [fmt(r["j_indices"][k], 3) for k in keys] for r in rows])
        for key in (f"time_histories_{_case_name(record, g)}", f"peak_floors_{_case_name(record, g)}"):
            if key in files:
                s.figure(out / files[key], "Time histories of every controller (table motion above)."
                         if key.startswith("time") else "Peak per-floor responses, simulated (bars)"
                         + (" and published (black lines)." if problem.reproduce.published else "."))
        sections.append(s)
    if comp:
        s = Section("Simulated against published", f"Published values: {problem.reproduce.source}",
                    anchor="published")
        s.table("Every published number", ["controller", "case", "quantity", "at", "simulated", "published",
                                           "simulated / published"],
                [[c["label"], case_name(c["record"], c["pga_g"]), c["metric"], c["at"], fmt(c["simulated"], 4),
                  fmt(c["published"], 4), fmt(c["ratio"], 3)] for c in comp])
        sections.append(s)
    return write(out / "index.html", f"studio reproduce: {results['problem']}", sections,
                 "Every number below comes from this run (results.json beside this page).",
                 meta=f"studio {results['studio_version']}")
