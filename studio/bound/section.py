"""The bound for the problem's earthquake cases, with every controller's efficiency at equal drift.

:func:`bound_section` is what ``studio reproduce`` calls (``bound_section(problem, out_dir,
quick, cases)``): for each of the problem's cases (the paper's four for its testbed) it computes

- the passive constant-voltage frontier (peak drift, peak 2nd-floor acceleration);
- the bound as a curve over drift: the bound at the drift of each of a few constant voltages;
- for each controller row given (reproduce's case rows: ``record``, ``pga_g``, ``controller``,
  ``controller_spec``, ``peak_acc2_cm_s2``, ``peak_drift_cm``), the bound at that controller's
  own drift (solved; with ``quick``, interpolated on the curve instead) and its efficiency
  ``(frontier - controller) / (frontier - bound)`` (:mod:`studio.frontier`);

and draws ``bound_pareto.png`` (frontier, bound curve and controllers per case) and
``bound_voltage.png`` (the optimal voltage history at the passive reference's drift, for the
strongest case of the longest record). A solve that fails is reported with its message in place of
its numbers; the section carries on with the other points.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from studio.bound.cache import cached_bound
from studio.bound.figures import figure_pareto, figure_voltage
from studio.bound.solve import DEFAULT_DRIFT_OF, BoundResult, BoundSettings
from studio.errors import SolverError
from studio.frontier import efficiency
from studio.problem import Problem
from studio.simulation import run_case

#: constant voltages whose drifts the bound curve passes through (V)
CURVE_VOLTAGES = (0.0, 2.0, 4.0, 6.0, 8.0)
QUICK_CURVE_VOLTAGES = (2.0, 4.0, 8.0)


def _log(msg: str) -> None:
    print(f"[studio] bound: {msg}", file=sys.stderr, flush=True)


def _interpolate(curve: list[dict], drift: float) -> float:
    pts = sorted((p["drift_cm"], p["bound_cm_s2"]) for p in curve if p.get("bound_cm_s2") is not None)
    if len(pts) < 2 or not pts[0][0] <= drift <= pts[-1][0]:
        return float("nan")
    d, b = zip(*pts)
    return float(np.interp(drift, d, b))


def _point(result: BoundResult) -> dict:
    return {"drift_cm": result.drift_limit_cm, "bound_cm_s2": result.bound_cm_s2,
            "replay_drift_cm": result.peak_drift_cm, "solver_cm_s2": result.solver_cm_s2,
            "replay_gap_pct": result.replay_gap_pct, "ipopt_iterations": result.ipopt_iterations,
            "seconds": round(result.seconds, 2), "voltage": result.voltage_summary()}


def _case_rows(cases, record: str, pga_g: float) -> list[dict]:
    return [r for r in cases if r.get("record") == record and abs(float(r.get("pga_g", -1)) - pga_g) < 1e-9
            and r.get("controller") != "without" and math.isfinite(r.get("peak_drift_cm", math.nan))]


class _CaseBounds:
    """The bound of one case at any drift, each drift solved once (a failure kept as its message)."""

    def __init__(self, problem: Problem, record: str, pga_g: float, settings: BoundSettings, voltages):
        self.problem, self.record, self.pga_g, self.settings, self.voltages = problem, record, pga_g, settings, voltages
        self.solved: dict[float, BoundResult | str] = {}

    def at(self, drift_cm: float) -> BoundResult | str:
        key = round(drift_cm, 9)
        if key not in self.solved:
            try:
                r, stored = cached_bound(self.problem, self.record, self.pga_g, drift_cm, self.settings, self.voltages)
                _log(f"{self.record} {self.pga_g:g} g, drift {drift_cm:.4f} cm: {r.bound_cm_s2:.1f} cm/s^2 "
                     + ("(solved before, from the cache)" if stored
                        else f"({r.ipopt_iterations} iterations, {r.seconds:.1f} s)"))
            except SolverError as exc:
                r = str(exc)
                _log(f"{self.record} {self.pga_g:g} g, drift {drift_cm:.4f} cm: failed: {r}")
            self.solved[key] = r
        return self.solved[key]


def _controller_entry(row: dict, frontier, bounds: _CaseBounds, curve: list[dict], solve_each: bool) -> dict:
    drift, value = float(row["peak_drift_cm"]), float(row["peak_acc2_cm_s2"])
    entry = {"controller": row.get("controller"), "controller_spec": row.get("controller_spec"),
             "peak_acc2_cm_s2": value, "peak_drift_cm": drift,
             "passive_frontier_cm_s2": frontier.at(drift) if frontier is not None else math.nan}
    if not solve_each:
        entry["bound_cm_s2"], entry["bound_source"] = _interpolate(curve, drift), "interpolated on the curve"
    else:
        r = bounds.at(drift)
        if isinstance(r, BoundResult):
            entry.update(bound_cm_s2=r.bound_cm_s2, bound_source="solved at this drift", replay_gap_pct=r.replay_gap_pct)
        else:
            entry.update(bound_cm_s2=math.nan, bound_source=f"failed: {r}")
    entry["efficiency"] = efficiency(value, entry["passive_frontier_cm_s2"], entry["bound_cm_s2"])
    return entry


def _case_block(problem: Problem, record: str, g: float, rows: list[dict], solve_each: bool, settings: BoundSettings,
                voltages, curve_voltages) -> tuple[dict, BoundResult | None, str]:
    """One case's block of the section, the bound at the reference drift and the reference's spec."""
    bounds = _CaseBounds(problem, record, g, settings, voltages)
    # first the bound at the passive reference's drift; its warm-start sweep is the frontier
    reference = next((r for r in rows if r.get("controller_spec") == DEFAULT_DRIFT_OF), rows[0])
    first = bounds.at(float(reference["peak_drift_cm"]))
    frontier = first.passive if isinstance(first, BoundResult) else None
    curve = []
    for v in curve_voltages if frontier is not None else ():
        i = int(np.argmin(np.abs(frontier.voltages_v - v)))
        if abs(frontier.voltages_v[i] - v) > 1e-9:
            continue
        r = bounds.at(float(frontier.drifts[i]))
        curve.append({"voltage_v": v, **(_point(r) if isinstance(r, BoundResult)
                                          else {"drift_cm": float(frontier.drifts[i]), "error": r})})
    block = {
        "record": record, "pga_g": g, "time_scale": problem.simulation.time_scale,
        "intervals": first.intervals if isinstance(first, BoundResult) else None,
        "passive": ({"voltages_v": frontier.voltages_v.tolist(), "peak_drift_cm": frontier.drifts.tolist(),
                     "peak_acc2_cm_s2": frontier.values.tolist()} if frontier is not None else None),
        "bound_curve": curve,
        "controllers": [_controller_entry(row, frontier, bounds, curve, solve_each) for row in rows],
        "at_reference_drift": {"controller": reference.get("controller_spec"),
                               **(_point(first) if isinstance(first, BoundResult) else {"error": first})},
    }
    return block, (first if isinstance(first, BoundResult) else None), reference.get("controller_spec") or "given"


def bound_section(problem: Problem, out_dir: str | Path, quick: bool = False, cases: list[dict] | None = None,
                  settings: BoundSettings | None = None, solve_each: bool | None = None, progress=None) -> dict:
    """The bound and the efficiencies for the problem's cases (see the module docstring).

    Parameters
    ----------
    problem : the design problem; its ``cases`` are the earthquake cases
    out_dir : where the figures go
    quick : a three-point bound curve, and efficiencies from it instead of a solve per controller
    cases : result rows of the controllers to rate (default: the passive reference only)
    settings : the bound's settings (peak objective)
    solve_each : solve the bound at each controller's own drift (default: ``not quick``); else
        interpolate it on the case's bound curve (every solve is kept on disk either way,
        :mod:`studio.bound.cache`)
    progress : a :class:`~studio.report.progress.Progress` advanced once per case

    Returns
    -------
    dict : the ``bound`` block of results.json
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    settings = settings or BoundSettings()
    solve_each = not quick if solve_each is None else solve_each
    # the frontier: every other volt with quick, else the problem's passive sweep voltages
    voltages = tuple(float(v) for v in np.arange(0.0, problem.damper.v_max + 1e-9, 2.0)) if quick else None
    curve_voltages = [v for v in (QUICK_CURVE_VOLTAGES if quick else CURVE_VOLTAGES) if v <= problem.damper.v_max]
    t0 = time.perf_counter()
    blocks, histories = [], []
    for case in problem.cases:
        record, g = case.record, float(case.pga_g)
        rows = _case_rows(cases or [], record, g) or [run_case(problem, record, g, DEFAULT_DRIFT_OF).row]
        block, first, label = _case_block(problem, record, g, rows, solve_each, settings, voltages, curve_voltages)
        blocks.append(block)
        if progress is not None:
            progress.advance()
        if first is not None:
            histories.append((first, label))
    files = {}
    if blocks:
        files["pareto"] = str(figure_pareto(blocks, out / "bound_pareto.png"))
    if histories:
        # the strongest case of the longest record: El Centro 0.6 g for the paper's cases
        r, label = max(histories, key=lambda h: (h[0].intervals, h[0].pga_g))
        files["voltage"] = str(figure_voltage(problem, r, out / "bound_voltage.png", reference=label))
    return {"cases": blocks, "objective": settings.objective, "quick": quick,
            "bound_at_controller": "solved at its drift" if solve_each else "interpolated on the bound curve",
            "settings": {"substeps": settings.transcription.substeps, "delta_m_s": settings.transcription.delta,
                         "tol": settings.tol},
            "efficiency": "(passive_frontier - controller) / (passive_frontier - bound), all at the controller's "
                          "peak drift; the frontier interpolated between the bracketing constant voltages",
            "figures": files, "seconds": round(time.perf_counter() - t0, 1)}
