"""Reproduce's fair-ground section: every controller of the tables against the passive frontier.

Per case of the tables (record, PGA), the constant voltages ``0, 0.5, ..., v_max`` are run in one
batch (:func:`studio.simulation.batch.simulate_batch`); the frontier of peak 2nd-floor
acceleration against peak base drift is interpolated at each controller's drift
(:mod:`studio.frontier`). Each case row gets ``frontier_acc2_cm_s2`` (the passive damper that
drifts as much), ``acc2_vs_frontier`` and ``acc2_vs_passive4`` (the paper's baseline), and, with
the bound section's results, ``bound_acc2_cm_s2`` (the clairvoyant semi-active bound at the
same drift) and ``efficiency``, ``(frontier - controller) / (frontier - bound)``: the share of
the achievable gain it captures. The section writes ``table_frontier.txt``/``.csv`` (the
report's ``acc_drift_frontier.png`` draws the same frontiers).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studio.controllers.passive import Passive
from studio.frontier import efficiency, passive_frontier
from studio.simulation.batch import BatchCase, simulate_batch
from studio.simulation.case import prepare_motion
from studio.paper import report


def _bound_at(bound: dict | None, row: dict) -> float:
    """The bound section's figure for the controller of ``row`` on its case (nan without one)."""
    for block in (bound or {}).get("cases", []):
        if block["record"] == row["record"] and abs(block["pga_g"] - row["pga_g"]) < 1e-9:
            for entry in block["controllers"]:
                if entry.get("controller_spec") == row.get("controller_spec"):
                    return float(entry.get("bound_cm_s2", float("nan")))
    return float("nan")


def frontier_section(problem, cases: list[dict], out: Path, bound: dict | None = None) -> dict:
    """Add the frontier (and, given the bound section ``bound``, the efficiency) columns to
    ``cases`` (rows of reproduce) and write the table."""
    v_max = float(problem.damper.v_max)
    volts = [v_max * k / 16 for k in range(17)]
    pairs = report.case_list(cases)
    motions = [prepare_motion(problem, rec, g) for rec, g in pairs]
    metrics = simulate_batch(problem, [BatchCase(m, Passive(v)) for v in volts for m in motions])
    n = len(pairs)
    section = {"voltages_v": volts, "cases": {}}
    lines = [["case", "controller", "peak acc2 (cm/s^2)", "peak drift (cm)", "passive 4 V acc2", "frontier acc2",
              "vs passive 4 V", "vs frontier"] + (["bound acc2", "efficiency"] if bound else [])]
    for j, (rec, g) in enumerate(pairs):
        drifts = [metrics[i * n + j]["peak_drift_cm"] for i in range(len(volts))]
        accs = [metrics[i * n + j]["peak_acc2_cm_s2"] for i in range(len(volts))]
        f = passive_frontier(volts, drifts, accs)
        p4 = accs[int(np.argmin(np.abs(np.asarray(volts) - min(4.0, v_max))))]
        key = f"{rec} {g:g} g"
        section["cases"][key] = {"drifts_cm": drifts, "acc2_cm_s2": accs}
        for row in cases:
            if row["record"] != rec or abs(row["pga_g"] - g) > 1e-9 or row["controller"] == "without":
                continue
            fa = f.at(row["peak_drift_cm"])
            row["frontier_acc2_cm_s2"] = fa
            row["acc2_vs_frontier"] = row["peak_acc2_cm_s2"] / fa if np.isfinite(fa) else float("nan")
            row["acc2_vs_passive4"] = row["peak_acc2_cm_s2"] / p4
            name = row.get("label") or report.CONTROLLER_LABELS.get(row["controller"], row["controller"])
            line = [report.case_label(rec, g), name, row["peak_acc2_cm_s2"], row["peak_drift_cm"], p4, fa,
                    row["acc2_vs_passive4"], row["acc2_vs_frontier"]]
            if bound:
                row["bound_acc2_cm_s2"] = _bound_at(bound, row)
                row["efficiency"] = efficiency(row["peak_acc2_cm_s2"], fa, row["bound_acc2_cm_s2"])
                line += [row["bound_acc2_cm_s2"], row["efficiency"]]
            lines.append(line)
    report.write_csv(lines, out / "table_frontier.csv")
    (out / "table_frontier.txt").write_text(
        "Fair ground: each controller against passive 4 V (the paper's baseline) and against the passive frontier\n"
        "at its own peak drift (constant voltages 0-8 V interpolated in drift; nan: drift outside the passive range)\n"
        + ("and the share of the achievable gain it captures: efficiency = (frontier - controller) / (frontier - "
           "bound),\nthe bound being the clairvoyant semi-active optimum at the same drift (docs/bound.md)\n"
           if bound else "")
        + report.text_table(lines) + "\n")
    return section
