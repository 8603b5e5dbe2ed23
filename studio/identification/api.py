"""One call from data to identified damper: reconstruct (if needed), select, fit, compare."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.errors import StudioInputError
from studio.identification.linear import fit_bingham_ls
from studio.identification.nonlinear import FIT_DELTA, FitResult, fit_nonlinear
from studio.identification.reconstruct import reconstruct_force
from studio.identification.selection import select_moving
from studio.identification.signals import ForceData, MeasuredSignals
from studio.problem import Problem, default_problem

MODELS = ("modified-bingham", "bingham")


def _starts(problem: Problem | None) -> int:
    return (problem or default_problem()).design.identification.starts


def prepare(data: ForceData | MeasuredSignals, problem: Problem | None = None, min_speed: float | None = None,
            guard_s: float | None = None) -> ForceData:
    """Direct-form data for the fits: the force reconstructed from measured signals (with the
    problem's structure and low-pass cut-off) and the samples where the damper moves selected."""
    if isinstance(data, MeasuredSignals):
        problem = problem or default_problem()
        data = reconstruct_force(data, problem.structure, problem.sensors.lowpass_hz)
    elif not isinstance(data, ForceData):
        raise StudioInputError(f"identification needs ForceData or MeasuredSignals, got {type(data).__name__}")
    return select_moving(data, min_speed, guard_s)


def identify(data: ForceData | MeasuredSignals, model: str = "modified-bingham", problem: Problem | None = None, *,
             starts: int | None = None, seed: int = 0, min_speed: float | None = None,
             guard_s: float | None = None, ranges: dict | None = None, delta: float = FIT_DELTA,
             ipopt_options: dict | None = None, prepared: bool = False) -> FitResult:
    """Identify a damper model from data.

    ``modified-bingham``: IPOPT multi-start (:func:`~studio.identification.nonlinear.fit_nonlinear`);
    ``bingham``: linear least squares (:func:`~studio.identification.linear.fit_bingham_ls`).
    ``prepared=True`` skips :func:`prepare` (``data`` is already selected ForceData).
    ``starts``: default the problem's ``[design.identification] starts``.
    """
    if model not in MODELS:
        raise StudioInputError(f"unknown model {model!r} to identify; choose one of {', '.join(MODELS)}")
    d = data if prepared else prepare(data, problem, min_speed, guard_s)
    starts = _starts(problem) if starts is None else starts
    if model == "bingham":
        return fit_bingham_ls(d, delta=delta)
    return fit_nonlinear(d, model, starts=starts, seed=seed, ranges=ranges, delta=delta, ipopt_options=ipopt_options)


@dataclass
class ModelComparison:
    """Both models fitted to the same samples (paper section III, Fig. 2)."""

    data: ForceData
    modified: FitResult
    standard: FitResult

    @property
    def rms_improvement_pct(self) -> float:
        """How much lower the modified model's RMS error is than the standard one's (%)."""
        return 100.0 * (self.standard.rms_n - self.modified.rms_n) / self.standard.rms_n

    def as_dict(self) -> dict:
        def short(f: FitResult) -> dict:
            return {"params": dict(f.params), "rms_n": f.rms_n, "nrms": f.nrms, "std_errors": f.std_errors,
                    "condition_number": f.stats.condition_number, "identifiable": f.identifiable,
                    "warnings": f.warnings}
        return {"modified": short(self.modified), "standard": short(self.standard),
                "rms_improvement_pct": self.rms_improvement_pct, "n_samples": int(self.data.n),
                "n_fitted": int(np.count_nonzero(self.data.used))}


def compare_models(data: ForceData | MeasuredSignals, problem: Problem | None = None, *,
                   starts: int | None = None, seed: int = 0, min_speed: float | None = None,
                   guard_s: float | None = None, ipopt_options: dict | None = None) -> ModelComparison:
    """Fit the modified (IPOPT) and the standard (least squares) Bingham model to the same samples."""
    d = prepare(data, problem, min_speed, guard_s)
    starts = _starts(problem) if starts is None else starts
    mod = identify(d, "modified-bingham", starts=starts, seed=seed, ipopt_options=ipopt_options, prepared=True)
    std = identify(d, "bingham", prepared=True)
    return ModelComparison(d, mod, std)
