"""``index.html`` of a study (``studio sweep``): what was run, the summary tables and every
figure with a caption, each section opened by a "what to take from this" paragraph written from
the study's numbers.
"""

from __future__ import annotations

from pathlib import Path

from studio.report.html import Cell, Section, fmt, write
from studio.report.labels import axis_label, controller_name, metric_name


def _ratio_text(x: float) -> str:
    return "–" if x != x else f"{100 * (x - 1):+.0f} %"


def overview(result) -> Section:
    plan, spec = result.plan, result.plan.spec
    rows = result.rows
    ok = int((rows["status"] == "ok").sum())
    text = (f"{len(rows)} cases: {len(plan.records)} records x {len(spec.pga_g)} intensities x "
            f"{len(plan.time_scales)} time scales x {len(spec.controllers)} controllers x {spec.uncertainty.samples} "
            f"plant samples; {ok} succeeded, {result.failed} failed or diverged. This run computed {result.computed} "
            f"and found {result.reused} stored, in {result.seconds:.0f} s"
            + (f" on {result.workers} workers." if result.workers else "."))
    sec = Section("Overview", text, anchor="overview")
    sec.table("The study", ["item", "value"], [
        ["name", spec.name], ["problem", f"{plan.problem.name} ({plan.problem.source})"],
        ["records", ", ".join(plan.records) if len(plan.records) <= 8 else f"{len(plan.records)} records"],
        ["intensities (g)", ", ".join(f"{g:g}" for g in spec.pga_g)],
        ["time scales (records played faster by)", ", ".join(f"{t:g}x" for t in plan.time_scales)],
        ["controllers", ", ".join(controller_name(c) for c in spec.controllers)],
        ["plant samples", f"{spec.uncertainty.samples}"],
        ["passive reference", controller_name(plan.passive_reference) if plan.passive_reference else "–"],
        ["cases computed / stored / failed", f"{result.computed} / {result.reused} / {result.failed}"]])
    return sec


def metric_section(result, metric: str, out: Path) -> Section:
    s = result.summary
    s = s[s["metric"] == metric]
    plan = result.plan
    passive = plan.passive_reference
    others = s[s["controller"] != passive] if passive else s
    text = f"{metric_name(metric)} ({axis_label(metric).rsplit('(', 1)[-1].rstrip(')')}): "
    if not s.empty:
        best = s.loc[s["median"].idxmin()]
        text += f"the lowest median is {controller_name(best['controller'])}'s ({best['median']:.3g}). "
        if passive and not others.empty and others["median_vs_passive"].notna().any():
            ranked = others.sort_values("median_vs_passive")
            text += ("Against " + controller_name(passive) + ", paired case by case, the median change is "
                     + ", ".join(f"{_ratio_text(r['median_vs_passive'])} ({controller_name(r['controller'])})"
                                 for _, r in ranked.iterrows() if r["median_vs_passive"] == r["median_vs_passive"])
                     + "; the worst single case: "
                     + ", ".join(f"{_ratio_text(r['worst_vs_passive'])} ({controller_name(r['controller'])})"
                                 for _, r in ranked.iterrows() if r["worst_vs_passive"] == r["worst_vs_passive"])
                     + ".")
    sec = Section(metric_name(metric), text, anchor=metric)
    sec.table(f"{axis_label(metric)} per controller over every case",
              ["controller", "cases", "failed", "median", "max", "median vs passive", "worst vs passive",
               "median vs without", "worst vs without"],
              [[controller_name(r["controller"]), int(r["n"]), Cell(str(int(r["failed"])), "bad num" if r["failed"] else "num"),
                fmt(r["median"], 3), fmt(r["max"], 3), _ratio_text(r["median_vs_passive"]),
                _ratio_text(r["worst_vs_passive"]), _ratio_text(r["median_vs_without"]), _ratio_text(r["worst_vs_without"])]
               for _, r in s.iterrows()],
              note="Changes are paired: each case against the reference's case with the same record, PGA, time scale "
                   "and plant sample; worst = the largest ratio.")
    by = result.summary_by_pga
    by = by[by["metric"] == metric] if not by.empty else by
    if not by.empty:
        pgas = sorted(by["pga_g"].unique())
        scales = sorted(by["time_scale"].unique())
        rows = []
        for ts in scales:
            for c in plan.spec.controllers:
                sub = by[(by["controller"] == c) & (by["time_scale"] == ts)]
                vals = {float(r["pga_g"]): r["median"] for _, r in sub.iterrows()}
                rows.append([controller_name(c), f"{ts:g}x"] + [fmt(vals.get(float(g)), 3) for g in pgas])
        sec.table(f"Median {axis_label(metric)} by intensity", ["controller", "time scale"] + [f"{g:g} g" for g in pgas],
                  rows)
    figs = out / "figures"
    if (figs / f"box_{metric}.png").exists():
        sec.figure(figs / f"box_{metric}.png",
                   f"{metric_name(metric)}: one box per controller and intensity over the records and plant samples "
                   "(box: 25-75 %, line: median, whiskers: 1.5 IQR, dots: outliers).")
    if (figs / f"pga_{metric}.png").exists():
        sec.figure(figs / f"pga_{metric}.png",
                   f"{metric_name(metric)} against the peak ground acceleration: median per controller, bars from the "
                   "25th to the 75th percentile; controllers offset slightly along the axis so that no bar hides "
                   "another.")
    return sec


def failures(result) -> Section | None:
    bad = result.rows[result.rows["status"] != "ok"]
    if bad.empty:
        return None
    sec = Section("Failed cases", f"{len(bad)} cases did not give finite metrics; the first are listed.",
                  anchor="failed")
    sec.table("Failed or diverged cases", ["case", "status", "error"],
              [[r["key"], r["status"], str(r["error"])[:160]] for _, r in bad.head(30).iterrows()])
    return sec


def write_page(result, out: str | Path | None = None) -> Path:
    """Write ``index.html`` into the study's folder (or ``out``) from a
    :class:`~studio.study.execute.StudyResult`."""
    out = Path(out) if out is not None else Path(result.out_dir)
    sections = [overview(result)] + [metric_section(result, m, out) for m in result.plan.spec.metrics]
    extra = failures(result)
    if extra is not None:
        sections.append(extra)
    return write(out / "index.html", f"studio sweep: {result.plan.spec.name}", sections,
                 "A study over records, intensities, controllers and plant uncertainty; every number below comes "
                 "from the cases stored beside this page (cases.csv, summary.csv).")

