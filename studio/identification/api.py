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
#: measured signals shorter than this many periods of the low-pass cut-off are refused: the
#: zero-phase filter and the differentiation need them (10 periods: 0.56 s at 18 Hz)
MIN_FILTER_PERIODS = 10
#: fewest samples a fit is attempted on, per parameter of the model
MIN_SAMPLES_PER_PARAMETER = 10
#: voltage spread (1st to 99th percentile of the fitted samples) below this fraction of the
#: problem's v_max: the voltage dependence (f_b, c_0v) cannot be identified
MIN_VOLTAGE_SPREAD = 0.05


def _starts(problem: Problem | None) -> int:
    return (problem or default_problem()).design.identification.starts


def prepare(data: ForceData | MeasuredSignals, problem: Problem | None = None, min_speed: float | None = None,
            guard_s: float | None = None) -> ForceData:
    """Direct-form data for the fits: the force reconstructed from measured signals (with the
    problem's structure and low-pass cut-off) and the samples where the damper moves selected."""
    problem = problem or default_problem()
    where = getattr(data, "source", "") or "data"
    if isinstance(data, MeasuredSignals):
        lowpass = problem.sensors.lowpass_hz
        duration = float(data.time[-1] - data.time[0])
        if duration < MIN_FILTER_PERIODS / lowpass:
            raise StudioInputError(
                f"{where}: {data.n} rows ({duration:.3g} s) are too short to identify a damper from measured "
                f"signals: the force reconstruction low-passes at {lowpass:g} Hz and needs at least "
                f"{MIN_FILTER_PERIODS / lowpass:.2g} s of record (a few seconds of varied excitation in practice)")
        data = reconstruct_force(data, problem.structure, lowpass)
    elif not isinstance(data, ForceData):
        raise StudioInputError(f"identification needs ForceData or MeasuredSignals, got {type(data).__name__}")
    need = MIN_SAMPLES_PER_PARAMETER * 5
    if data.n < need:
        raise StudioInputError(f"{where}: only {data.n} rows: fitting a damper model needs at least {need} samples "
                               "(a few seconds of varied excitation in practice)")
    selected = select_moving(data, min_speed, guard_s)
    v = selected.voltage[selected.used]
    lo, hi = np.percentile(v, [1, 99])
    if hi - lo < MIN_VOLTAGE_SPREAD * problem.damper.v_max:
        raise StudioInputError(
            f"{where}: the voltage hardly varies over the fitted samples ({lo:.3g} to {hi:.3g} V, less than "
            f"{100 * MIN_VOLTAGE_SPREAD:g} % of v_max = {problem.damper.v_max:g} V): the voltage dependence (f_b, "
            "c_0v) cannot be identified; record the damper at several voltages")
    return selected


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
