"""Tables and figures of ``studio reproduce``: the paper's Tables I-II with the published values
and the percentage change beside the simulated ones (CSV, text), the record table (intensity
measures of the motions as played), and the matplotlib figures (PNG).

The tables call constant 4 V "Passive damping", as the paper's do; the passive sweep (Fig. 3)
finds other voltages best, and the figures and the report say so.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from studio.paper import published as paper
from studio.report import figures as rfig
from studio.report.labels import axis_label, case_name, controller_name
from studio.report.spectra import record_measures, response_spectrum

CASE_LABELS = {("el-centro", 0.2): "El Centro (0.2 g)", ("el-centro", 0.6): "El Centro (0.6 g)",
               ("northridge", 0.3): "Northridge (0.3 g)", ("northridge", 0.7): "Northridge (0.7 g)"}
#: row names of Tables I-II (the paper's for its three rows)
CONTROLLER_LABELS = {"without": "Without damper", "passive": "Passive damping", "lpv": "LPV control",
                     "clipped_optimal": "Clipped-optimal", "nmpc_ipopt": "NMPC (IPOPT)", "nmpc_rti": "NMPC (RTI)",
                     "lpv_no_aw": "LPV without anti-windup", "lpv_paper": "LPV, the paper's procedure",
                     "lpv_h2": "LPV H2 (force coordinates)", "passive_0v": "Passive 0 V"}
PASSIVE_NOTE = (f"'Passive damping' is a constant {paper.PASSIVE_VOLTAGE_V:g} V, the paper's passive row; the "
                "passive sweep (Fig. 3) finds other voltages best here, so the paper's best voltages are not "
                "reproduced.")
#: decimals per metric in the text and HTML tables (one precision per quantity)
DECIMALS = {"peak_acc2_cm_s2": 1, "rms_acc2_cm_s2": 1, "peak_drift_cm": 3, "rms_drift_cm": 4,
            "peak_ground_acc_cm_s2": 1, "rms_ground_acc_cm_s2": 1}
TABLE_METRICS = {1: (("peak_acc2_cm_s2", "Second floor acceleration (cm/s^2)"), ("peak_drift_cm", "Base drift (cm)")),
                 2: (("rms_acc2_cm_s2", "Second floor acceleration (cm/s^2)"), ("rms_drift_cm", "Base drift (cm)"))}
TABLE_GROUND = {1: ("peak_ground_acc_cm_s2", paper.PEAK_GROUND), 2: ("rms_ground_acc_cm_s2", paper.RMS_GROUND)}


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


def table_controllers(cases: list[dict]) -> list[str]:
    kinds = list(dict.fromkeys(x["controller"] for x in cases))
    return [c for c in CONTROLLER_LABELS if c in kinds] + [c for c in kinds if c not in CONTROLLER_LABELS]


def change_pct(sim: float | None, pub: float | None) -> float | None:
    """``100 (sim - paper) / paper``, or None where either is missing."""
    if sim is None or pub is None or pub == 0:
        return None
    return 100.0 * (sim - pub) / pub


def paper_table(cases: list[dict], metrics: tuple[tuple[str, str], ...], ground_metric: str,
                published_ground: tuple[float, ...]) -> list[list]:
    """Rows like the paper's table: a section per metric, a row per controller, and for each
    case the simulated value and the published one (empty where the paper has none); then, at
    the end of each row, the change of the simulated value against the paper's per case (%)."""
    header = ["quantity", "controller"]
    pairs = case_list(cases)
    for rec, g in pairs:
        header += [f"{case_label(rec, g)} sim", f"{case_label(rec, g)} paper"]
    header += [f"{case_label(rec, g)} change vs paper (%)" for rec, g in pairs]
    rows = [header]

    def row(label, ctrl_label, values):
        cells, changes = [label, ctrl_label], []
        for sim, pub in values:
            cells += [sim, pub]
            changes.append(change_pct(sim, pub))
        return cells + changes

    ground = []
    for rec, g in pairs:
        i = paper.case_index(rec, g)
        ground.append((_lookup(cases, rec, g, "without", ground_metric), published_ground[i] if i is not None else None))
    rows.append(row("Ground acceleration (cm/s^2)", "", ground))
    for metric, label in metrics:
        for ctrl in table_controllers(cases):
            rows.append(row(label, CONTROLLER_LABELS.get(ctrl, ctrl),
                            [(_lookup(cases, rec, g, ctrl, metric), paper.value(metric, rec, g, ctrl)) for rec, g in pairs]))
    return rows


def table1(cases):
    return paper_table(cases, TABLE_METRICS[1], *TABLE_GROUND[1])


def table2(cases):
    return paper_table(cases, TABLE_METRICS[2], *TABLE_GROUND[2])


def _fmt(x, decimals: int | None = None) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        if decimals is not None:
            return f"{x:.{decimals}f}"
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


def metric_blocks(cases: list[dict], number: int) -> list[dict]:
    """Table I or II as blocks, one per quantity: ``metric``, ``label``, ``decimals`` and ``rows``
    of ``(controller row name, [(sim, paper, change %) per case])``; the first block is the ground."""
    pairs = case_list(cases)
    ground_metric, published = TABLE_GROUND[number]
    ground_vals = []
    for rec, g in pairs:
        i = paper.case_index(rec, g)
        sim, pub = _lookup(cases, rec, g, "without", ground_metric), published[i] if i is not None else None
        ground_vals.append((sim, pub, change_pct(sim, pub)))
    blocks = [{"metric": ground_metric, "label": "Ground acceleration (cm/s^2)", "decimals": 1,
               "rows": [("Ground (table) motion", ground_vals)]}]
    for metric, label in TABLE_METRICS[number]:
        rows = []
        for ctrl in table_controllers(cases):
            vals = []
            for rec, g in pairs:
                sim, pub = _lookup(cases, rec, g, ctrl, metric), paper.value(metric, rec, g, ctrl)
                vals.append((sim, pub, change_pct(sim, pub)))
            name = CONTROLLER_LABELS.get(ctrl, ctrl)
            rows.append((f"{name} ({paper.PASSIVE_VOLTAGE_V:g} V)" if ctrl == "passive" else name, vals))
        blocks.append({"metric": metric, "label": label, "decimals": DECIMALS[metric], "rows": rows})
    return blocks


def text_blocks(cases: list[dict], number: int) -> str:
    """Table I or II as narrow text: per quantity, a row per controller, per case the simulated
    value, the paper's and the change (%), one precision per quantity."""
    pairs = case_list(cases)
    out = []
    for block in metric_blocks(cases, number):
        d = block["decimals"]
        head = [block["label"]] + [case_label(r, g) for r, g in pairs]
        sub = [""] + ["sim / paper / change" for _ in pairs]
        body = []
        for name, vals in block["rows"]:
            cells = [name]
            for sim, pub, ch in vals:
                cells.append(f"{_fmt(sim, d)} / {_fmt(pub, d)} / " + ("-" if ch is None else f"{ch:+.0f}%"))
            body.append(cells)
        widths = [max(len(str(r[i])) for r in [head, sub] + body) for i in range(len(head))]
        lines = ["  ".join(str(c).ljust(w) if j == 0 else str(c).rjust(w) for j, (c, w) in enumerate(zip(r, widths)))
                 for r in [head, sub] + body]
        out.append("\n".join(lines))
    return "\n\n".join(out)


def write_tables(cases: list[dict], out: Path) -> None:
    """``table1.csv``, ``table2.csv`` (the paper's layout, change columns at the end) and
    ``table1.txt``, ``table2.txt`` (narrow, per quantity)."""
    import textwrap

    def note(text: str) -> str:
        return textwrap.fill(text, 100)

    write_csv(table1(cases), out / "table1.csv")
    write_csv(table2(cases), out / "table2.csv")
    (out / "table1.txt").write_text("TABLE I: maximum responses, simulated / paper / change of the simulated value\n\n"
                                    + text_blocks(cases, 1) + "\n\n" + note(PASSIVE_NOTE) + "\n")
    (out / "table2.txt").write_text(
        "TABLE II: RMS responses, simulated / paper / change of the simulated value\n\n" + text_blocks(cases, 2) + "\n\n"
        + note(PASSIVE_NOTE) + "\n" + note(
            "Simulated RMS values are over the record itself; the paper's ground row implies a longer averaging "
            "window (0.87x the record RMS for El Centro, 0.61x for Northridge): see docs/baselines.md.") + "\n")


# -- records -------------------------------------------------------------------------------
def record_table(problem, pairs, out: Path) -> list[dict]:
    """The motions of the cases as played (scaled, time-compressed): PGA, duration, Arias
    intensity and 5-95 % significant duration; also written to ``records.csv``."""
    from studio.simulation.case import prepare_motion

    rows = []
    for record, g in pairs:
        m = prepare_motion(problem, record, g)
        rows.append({"record": record, "pga_g": g, "time_scale": problem.simulation.time_scale,
                     "source": m.source, **record_measures(m.acc, m.dt)})
    cols = ["record", "pga_g", "time_scale", "dt_s", "duration_s", "pga_m_s2", "arias_m_s", "d5_95_s", "t5_s", "t95_s"]
    write_csv([cols] + [[r[c] for c in cols] for r in rows], out / "records.csv")
    return rows


def passive_by_case(problem, cache, pairs) -> list[dict]:
    """Per case, the constant-voltage loops 0 to ``v_max`` (whole volts): peak top-floor
    acceleration (cm/s^2) and peak base drift (cm) per voltage, and the best voltage."""
    out = []
    for record, g in pairs:
        volts = list(range(int(problem.damper.v_max) + 1))
        rows = [cache.case(record, g, f"passive:{v}").row for v in volts]
        acc = [r["peak_acc2_cm_s2"] for r in rows]
        out.append({"record": record, "pga_g": g, "voltages_v": volts, "peak_acc2_cm_s2": acc,
                    "peak_drift_cm": [r["peak_drift_cm"] for r in rows], "best_voltage_v": volts[int(np.argmin(acc))]})
    return out


def summary(results: dict) -> dict:
    """The headline of results.json: what a reader checks first."""
    s: dict = {}
    ps = results.get("passive_sweep")
    if ps:
        s["passive_sweep_best_voltage_v"] = {f"{ps['record']} {g:g} g": v for g, v in zip(ps["pga_g"], ps["best_voltage_v"])}
        s["paper_best_voltage_v"] = {f"{ps['record']} {float(g):g} g": v for g, v in paper.BEST_PASSIVE_V.items()}
    if results.get("passive_by_case"):
        s["best_voltage_by_case_v"] = {f"{r['record']} {r['pga_g']:g} g": r["best_voltage_v"]
                                       for r in results["passive_by_case"]}
    s["tables_passive_voltage_v"] = paper.PASSIVE_VOLTAGE_V
    lpv = results.get("lpv", {})
    s["lpv"] = {k: lpv.get(k) for k in ("gamma", "gamma_opt", "verified", "from_cache")}
    timing = {}
    for name, rep in results.get("codegen", {}).get("controllers", {}).items():
        if "timing" in rep:
            timing[name] = {k: rep["timing"][k] for k in ("median_ns", "p99_ns", "max_ns", "budget_ns", "within_budget")}
    nm = results.get("nmpc", {}).get("codegen")
    if nm and "timing" in nm:
        timing["nmpc_rti"] = {k: nm["timing"][k] for k in ("median_ns", "p99_ns", "max_ns", "budget_ns", "within_budget")}
    s["generated_c_timing"] = timing
    s["generated_c_within_budget"] = {k: v["within_budget"] for k, v in timing.items()}
    s["closed_loops"] = results.get("closed_loops")
    return s


def design_summaries(specs: list[str], cache, results: dict) -> list[dict]:
    """One line per table controller: its kind, spec, the damper it was designed on and a
    summary of its design in words and numbers."""
    dp = cache.design_problem
    dd = results.get("design_damper", {})
    lpv = results.get("lpv", {})
    out = []
    for spec in specs:
        kind = spec.split(":")[0]
        designed_on = f"{dd.get('source', 'nominal')} {dd.get('model', dp.damper.model)} damper"
        if kind == "without":
            text, designed_on = "the structure alone, damper removed", "-"
        elif kind == "passive":
            volts = spec.partition(":")[2] or f"{paper.PASSIVE_VOLTAGE_V:g}"
            text = f"constant {volts.replace(',', ' / ')} V" + (" (the paper's 'passive damping')"
                                                                 if volts == f"{paper.PASSIVE_VOLTAGE_V:g}" else "")
            designed_on = "-"
        elif kind in ("lpv", "lpv_no_aw"):
            text = (f"gamma {lpv.get('gamma', float('nan')):.4f} (minimum {lpv.get('gamma_opt', float('nan')):.4f}), "
                    f"{lpv.get('grid_points')} grid points over |rho| <= {lpv.get('rho_max')} m/s, rate <= "
                    f"{lpv.get('rate_bound')} m/s², {lpv.get('controller_states')} states; Tustin at "
                    f"{dp.sensors.sample_rate_hz:g} Hz, tables on 41 rho points, zero-velocity rule; anti-windup "
                    + ("off" if kind == "lpv_no_aw" else "on (observer back-calculation)"))
        elif kind == "lpv_paper":
            text = ("the paper's procedure taken literally: its weights on the plant alone, Y = Y0 + rho Y1, gamma "
                    "as the only objective, a uniform grid; its rate-bounded certificate fails, so it runs for "
                    "comparison only (docs/synthesis.md)")
        elif kind == "clipped_optimal":
            c = dp.design.clipped_optimal
            text = (f"LQR on Bryson's weights x (acc {c.acc_weight:g}, drift {c.drift_weight:g}, force "
                    f"{c.force_weight:g}), Kalman estimator with a {c.ground_band_hz:g} Hz ground model, "
                    + (f"design PGA {c.design_pga_g:g} g; " if c.design_pga_g is not None
                       else "design PGA: the mean of the cases; ")
                    + f"{c.velocity_source} velocity, {c.force_estimate} force; switches 0 / {dp.damper.v_max:g} V")
        elif kind in ("nmpc_rti", "nmpc_ipopt"):
            n = dp.design.nmpc
            h = n.interval_samples * dp.sensors.dt
            text = (f"horizon {n.horizon} x {1e3 * h:g} ms = {1e3 * n.horizon * h:g} ms, weights drift "
                    f"{n.drift_weight:g}, stroke {n.stroke_weight:g}, rate {n.rate_weight:g}; "
                    + (f"one Gauss-Newton iteration per sample, box QP ({n.qp_iterations} iterations)"
                       if kind == "nmpc_rti" else f"IPOPT to convergence (<= {n.ipopt_max_iter} iterations, "
                                                  f"{n.ipopt_budget_s:g} s budget)"))
        else:
            text = cache.controller(spec).name
        out.append({"controller": kind, "spec": spec.split(":")[0] if kind.startswith("lpv") else spec,
                    "designed_on": designed_on, "summary": text})
    return out


# -- figures -------------------------------------------------------------------------------
def figure_passive_sweep(sweep, path: Path) -> Path:
    """Paper Fig. 3: peak top-floor acceleration against constant voltage, one panel per
    intensity, one shared y axis from zero; the best voltage found here, the paper's best and the
    tables' 4 V marked."""
    n = len(sweep.pga_g)
    fig = rfig.new_figure(2.7 * n + 1.0, 3.9)
    axes = fig.subplots(1, n, sharey=True, squeeze=False)[0]
    top = float(np.max(sweep.peak_acc2_cm_s2)) * 1.12
    for ax, g, acc, best in zip(axes, sweep.pga_g, sweep.peak_acc2_cm_s2, sweep.best_v):
        ax.plot(sweep.voltages_v, acc, "o-", color="#1f77b4", ms=4, lw=1.3)
        i = int(np.argmin(acc))
        ax.plot([best], [acc[i]], "o", ms=10, mfc="none", mec="#d62728", mew=1.8)
        ax.axvline(best, color="#d62728", ls="--", lw=1.1)
        pb = paper.BEST_PASSIVE_V.get(round(g, 6))
        if pb is not None:
            ax.axvline(pb, color="#2ca02c", ls=":", lw=1.6)
        ax.axvline(paper.PASSIVE_VOLTAGE_V, color="0.45", ls="-.", lw=0.9)
        spread = 100 * (acc.max() - acc.min()) / acc.min()
        ax.set_title(f"{case_name(sweep.record, g)}\nbest here {best:g} V"
                     + (f", paper {pb:g} V" if pb is not None else "") + f"; spread {spread:.0f} %", fontsize=8.5)
        ax.set_xlabel("constant voltage (V)")
        ax.set_ylim(0, top)
        ax.grid(alpha=0.3)
    fig.supylabel(axis_label("peak_acc2_cm_s2"), fontsize=9.5)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="#1f77b4", marker="o", lw=1.3), Line2D([], [], color="#d62728", ls="--"),
               Line2D([], [], color="#2ca02c", ls=":", lw=1.6), Line2D([], [], color="0.45", ls="-.")]
    labels = ["simulated", "best voltage found here", "paper's best voltage (Fig. 3)",
              f"{paper.PASSIVE_VOLTAGE_V:g} V: the tables' 'Passive damping'"]
    rfig.legend_above(fig, handles, labels, ncol=4)
    return rfig.save(fig, path)


def figure_time_histories(results: dict, path: Path, title: str = "", time_scale: float | None = None,
                          styles: dict | None = None) -> None:
    """Paper Figs. 4-5 style time histories with the table motion above (``results``: label ->
    SimulationResult)."""
    rfig.time_histories(results, path, title, time_scale, styles)


def figure_time_scale_fit(fit, path: Path) -> Path:
    fig = rfig.new_figure(5.6, 3.4)
    ax = fig.subplots()
    ax.plot(fit.candidates, fit.residuals, "o-", ms=4)
    ax.axvline(fit.best, color="#d62728", ls="--", label=f"best fit {fit.best:g}x")
    ax.set_xlabel("time compression: record played s times faster (-)")
    ax.set_ylabel("RMS of ln(simulated / paper) (-)")
    ax.set_title("Without-damper rows of Tables I-II, four cases", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper center")
    return rfig.save(fig, path)


def bar_comparison(cases: list[dict], metric: str, path: Path, ylabel: str | None = None) -> Path:
    """Grouped bars: the metric per case and controller, with the published value as a black
    tick on the bars where the paper has one."""
    controllers = table_controllers(cases)
    pairs = case_list(cases)
    series = {c: [_lookup(cases, r, g, c, metric) for r, g in pairs] for c in controllers}
    refs = {c: [paper.value(metric, r, g, c) for r, g in pairs] for c in controllers}
    names = {c: (f"passive:{paper.PASSIVE_VOLTAGE_V:g}" if c == "passive" else c) for c in controllers}
    fig = rfig.grouped_bars([case_name(r, g) for r, g in pairs], {names[c]: v for c, v in series.items()},
                            ylabel or axis_label(metric), None, {names[c]: v for c, v in refs.items()},
                            "paper (Tables I-II)")
    return rfig.save(fig, path)


def figure_frontier(by_case: list[dict], cases: list[dict], path: Path) -> Path:
    """Per case, peak top-floor acceleration against peak base drift: the constant voltages as a
    line (the passive frontier, labelled in volts) and each controller as a marker."""
    n = len(by_case)
    cols = min(2, n)
    rows_n = int(np.ceil(n / cols))
    fig = rfig.new_figure(4.3 * cols + 0.6, 3.5 * rows_n + 0.6)
    axes = np.atleast_1d(fig.subplots(rows_n, cols, squeeze=False)).ravel()
    kinds = [c for c in table_controllers(cases) if c not in ("without",)]
    style = rfig.palette(kinds)
    handles = {}
    for ax, pc in zip(axes, by_case):
        (h,) = ax.plot(pc["peak_drift_cm"], pc["peak_acc2_cm_s2"], "-", color="0.55", lw=1.2, marker=".", ms=5)
        handles["constant voltage (V)"] = h
        for v, d, a in zip(pc["voltages_v"], pc["peak_drift_cm"], pc["peak_acc2_cm_s2"]):
            if v in (0, pc["voltages_v"][-1]) or v == pc["best_voltage_v"] or v % 2 == 0:
                ax.annotate(f"{v} V", (d, a), textcoords="offset points", xytext=(3, 3), fontsize=6.5, color="0.35")
        for k in kinds:
            a = _lookup(cases, pc["record"], pc["pga_g"], k, "peak_acc2_cm_s2")
            d = _lookup(cases, pc["record"], pc["pga_g"], k, "peak_drift_cm")
            if a is None:
                continue
            if k == "passive":
                continue  # on the line already (4 V)
            (h,) = ax.plot([d], [a], linestyle="none", marker=style[k]["marker"], color=style[k]["color"], ms=7)
            handles[controller_name(k)] = h
        ax.set_title(case_name(pc["record"], pc["pga_g"]), fontsize=9)
        ax.margins(x=0.1, y=0.08)
        ax.set_xlabel(axis_label("peak_drift_cm"), fontsize=8.5)
        ax.set_ylabel(axis_label("peak_acc2_cm_s2"), fontsize=8.5)
        ax.grid(alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    rfig.legend_above(fig, list(handles.values()), list(handles), ncol=min(4, len(handles)))
    return rfig.save(fig, path)


def figure_spectra(problem, pairs, path: Path) -> Path:
    """5 % damped pseudo-spectral acceleration of the case motions as played, with the
    structure's natural periods (without damper) marked."""
    from studio.models.structure import ShearBuilding
    from studio.simulation.case import prepare_motion

    curves = {}
    for record, g in pairs:
        m = prepare_motion(problem, record, g)
        curves[case_name(record, g)] = response_spectrum(m.acc, m.dt)
    f = ShearBuilding.from_spec(problem.structure).modal().frequencies_hz
    marks = {f"mode {i + 1}: {1 / fi:.3f} s": 1 / fi for i, fi in enumerate(f)}
    return_note = rfig.time_scale_note(problem.simulation.time_scale)
    fig = rfig.spectra(curves, None, marks, "Response spectra of the motions as played", return_note)
    return rfig.save(fig, path)


def _figure_name(prefix: str, record: str, g: float) -> str:
    return f"{prefix}_{record.replace('-', '_')}_{g:g}g.png"


def figures(problem, cache, cases: list[dict], results: dict, out: Path) -> dict[str, str]:
    """Fig. 4 (the last case, 0 V passive and LPV), Fig. 5 (the strongest case of the first
    record, without damper and LPV), the comparison bars, the hysteresis loops of every
    controller on that case, the acceleration-drift frontier and the response spectra; returns
    name -> file (with the figures the sections wrote)."""
    ts = problem.simulation.time_scale
    last = problem.cases[-1]
    first = max((c for c in problem.cases if c.record == problem.cases[0].record), key=lambda c: c.pga_g)
    lpv_spec = next((c["controller_spec"] for c in cases if c["controller"] == "lpv"), None)
    files = {}

    def hist(record, g, specs):
        return {s: cache.case(record, g, s).result for s in specs if s is not None}

    name = _figure_name("fig4", last.record, last.pga_g)
    figure_time_histories({**hist(last.record, last.pga_g, ["passive:0"]),
                           **({"lpv": cache.case(last.record, last.pga_g, lpv_spec).result} if lpv_spec else {})},
                          out / name, f"{case_name(last.record, last.pga_g)}: passive 0 V and LPV", ts)
    files["fig4"] = name
    name = _figure_name("fig5", first.record, first.pga_g)
    figure_time_histories({"without": cache.case(first.record, first.pga_g, "without").result,
                           **({"lpv": cache.case(first.record, first.pga_g, lpv_spec).result} if lpv_spec else {})},
                          out / name, f"{case_name(first.record, first.pga_g)}: without damper and LPV", ts)
    files["fig5"] = name
    bar_comparison(cases, "peak_acc2_cm_s2", out / "peak_acc2_comparison.png")
    bar_comparison(cases, "peak_drift_cm", out / "peak_drift_comparison.png")
    files["peak_acc2_comparison"] = "peak_acc2_comparison.png"
    files["peak_drift_comparison"] = "peak_drift_comparison.png"
    specs = [c["controller_spec"] for c in cases if c["record"] == first.record and c["pga_g"] == first.pga_g
             and c["controller"] not in ("without", "lpv_no_aw")]
    loops = {("passive:4" if s.startswith("passive") else s.split(":")[0]): cache.case(first.record, first.pga_g, s).result
             for s in specs}
    name = _figure_name("hysteresis", first.record, first.pga_g)
    rfig.save(rfig.hysteresis(loops, None, f"Damper hysteresis, {case_name(first.record, first.pga_g)}"), out / name)
    files["hysteresis"] = name
    if results.get("passive_by_case"):
        figure_frontier(results["passive_by_case"], cases, out / "acc_drift_frontier.png")
        files["acc_drift_frontier"] = "acc_drift_frontier.png"
    figure_spectra(problem, case_list(cases), out / "response_spectra.png")
    files["response_spectra"] = "response_spectra.png"
    for key, fig in (("fig3", "fig3_passive_sweep.png"), ("time_scale_fit", "time_scale_fit.png"),
                     ("lpv_frequency_response", "lpv_frequency_response.png"),
                     ("identification", "identification_fit.png"), ("identification_bouc_wen", "identification_fit_bouc_wen.png"),
                     ("nmpc_time_histories", "nmpc_el_centro_0.6g.png"), ("nmpc_robustness", "nmpc_robustness.png")):
        if (out / fig).exists():
            files[key] = fig
    return files
