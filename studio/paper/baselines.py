"""Baselines without feedback: the time-scale fit of the "without damper" rows, and the
passive constant-voltage sweep (paper Fig. 3).

Time scale
----------
At the recorded time scale the linear without-damper response is about three times the
paper's Table I (El Centro 0.2 g: 755 vs 250.5 cm/s^2). Scaled-model shake-table tests play
records faster; :func:`fit_time_scale` picks the factor ``s`` that best matches the paper's
without-damper rows of Tables I and II (peak and RMS 2nd-floor acceleration and base drift, four
cases), by least squares on ``log(simulated / published)``. Its residual (RMS of those logs) is
reported with the fit; the problem file carries the chosen factor.

The paper's RMS values are averaged over a window longer than the record: its ground RMS row
(26.22 cm/s^2 for El Centro at 0.2 g) is 0.87 times the RMS of the record itself for El Centro
and 0.61 times for Northridge. An RMS over a window ``T_w`` that contains a record of length
``T_r`` and a quiet tail scales by ``sqrt(T_r / T_w)``, so the simulated RMS values are multiplied
by the ratio of published to simulated ground RMS before comparison (the same window
correction for every time scale and controller; it changes no peak).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.paper import published as paper
from studio.problem import Problem
from studio.simulation.case import run_case


@dataclass
class TimeScaleFit:
    candidates: np.ndarray
    residuals: np.ndarray       # RMS of log ratios per candidate
    best: float
    best_residual: float
    ratios: dict[str, list[float]]  # simulated / published at the best factor, per metric (4 cases)

    def as_dict(self) -> dict:
        return {"candidates": self.candidates.tolist(), "rms_log_residual": self.residuals.tolist(),
                "best": self.best, "best_rms_log_residual": self.best_residual,
                "ratio_to_paper_at_best": self.ratios,
                "method": "least squares on log(sim/paper) over the without-damper rows of Tables I-II"}


def rms_window_correction(row: dict) -> float:
    """Factor converting an RMS over the record to the paper's averaging window (see above)."""
    published = paper.RMS_GROUND[paper.CASES.index((row["record"], round(row["pga_g"], 6)))]
    return published / row["rms_ground_acc_cm_s2"]


def without_damper_rows(problem: Problem, time_scale: float) -> dict[str, list[float]]:
    """Simulated without-damper metrics for the paper's four cases at one time scale, RMS values
    window-corrected to the paper's averaging window."""
    rows = {m: [] for m in paper.METRICS}
    for record, g in paper.CASES:
        row = run_case(problem, record, g, "without", time_scale=time_scale).row
        corr = rms_window_correction(row)
        for m in paper.METRICS:
            rows[m].append(row[m] * (corr if m.startswith("rms") else 1.0))
    return rows


def fit_time_scale(problem: Problem, candidates=None, progress=None) -> TimeScaleFit:
    """The time-scale factor that best fits the paper's without-damper rows (see the module
    docstring); ``progress`` (a :class:`~studio.report.progress.Progress`) gets a unit per candidate."""
    candidates = np.asarray(candidates if candidates is not None else np.arange(2.0, 8.01, 0.25), float)
    published = {m: np.array([paper.value(m, r, g, "without") for r, g in paper.CASES]) for m in paper.METRICS}
    residuals, all_rows = [], []
    for s in candidates:
        rows = without_damper_rows(problem, s)
        logs = np.concatenate([np.log(np.array(rows[m]) / published[m]) for m in paper.METRICS])
        residuals.append(float(np.sqrt(np.mean(logs ** 2))))
        all_rows.append(rows)
        if progress is not None:
            progress.advance()
    residuals = np.array(residuals)
    k = int(np.argmin(residuals))
    ratios = {m: (np.array(all_rows[k][m]) / published[m]).round(4).tolist() for m in paper.METRICS}
    return TimeScaleFit(candidates, residuals, float(candidates[k]), float(residuals[k]), ratios)


@dataclass
class PassiveSweep:
    record: str
    pga_g: list[float]
    voltages_v: list[float]
    peak_acc2_cm_s2: np.ndarray   # (n_pga, n_voltages)
    peak_drift_cm: np.ndarray
    best_v: list[float]

    def as_dict(self) -> dict:
        return {"record": self.record, "pga_g": self.pga_g, "voltages_v": self.voltages_v,
                "peak_acc2_cm_s2": self.peak_acc2_cm_s2.round(3).tolist(),
                "peak_drift_cm": self.peak_drift_cm.round(5).tolist(),
                "best_voltage_v": self.best_v, "paper_best_voltage_v": list(paper.BEST_PASSIVE_V.values())}


def passive_sweep(problem: Problem, record: str | None = None, pga_g=None, voltages=None,
                  progress=None, runner=None) -> PassiveSweep:
    """Peak top-floor acceleration and base drift for constant voltages; the best voltage
    (lowest peak acceleration) per intensity.

    ``progress`` (a :class:`~studio.report.progress.Progress`) gets a unit per closed loop;
    ``runner(record, pga_g, spec) -> CaseRun`` runs a loop (default :func:`run_case`; ``reproduce``
    passes its :class:`~studio.paper.runs.RunCache` so no loop runs twice).
    """
    spec = problem.sweep_plan()
    record = record or spec.record
    pga_g = list(pga_g if pga_g is not None else spec.pga_g)
    voltages = list(voltages if voltages is not None else spec.voltages_v)
    run = runner if runner is not None else (lambda rec, g, s: run_case(problem, rec, g, s))
    acc = np.empty((len(pga_g), len(voltages)))
    drift = np.empty_like(acc)
    for i, g in enumerate(pga_g):
        for j, v in enumerate(voltages):
            row = run(record, g, f"passive:{v:g}").row
            acc[i, j], drift[i, j] = row["peak_acc2_cm_s2"], row["peak_drift_cm"]
            if progress is not None:
                progress.advance()
    best = [float(voltages[int(np.argmin(acc[i]))]) for i in range(len(pga_g))]
    return PassiveSweep(record, pga_g, voltages, acc, drift, best)
