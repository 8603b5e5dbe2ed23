"""``studio reproduce``'s identification section (paper section III, Fig. 2).

The paper-like experiment: the simulated chirp experiment with the paper's modified Bingham
damper as the truth and realistic sensor noise (seed 0); both models fitted to the force
reconstructed from the noisy signals. A second run with Spencer's Bouc-Wen damper as the truth
shows both models under model mismatch.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from studio.identification.api import ModelComparison, compare_models
from studio.identification.nonlinear import FitResult
from studio.identification.experiment import Experiment, simulate_experiment
from studio.identification.figure import fit_figure, second_mode_hz
from studio.paper import published as paper
from studio.problem import Problem

FIGURE = "identification_fit.png"
FIGURE_BOUC_WEN = "identification_fit_bouc_wen.png"


def _relative_errors(fit_params: dict, truth: dict) -> dict:
    return {k: 100.0 * (v - truth[k]) / truth[k] for k, v in fit_params.items() if truth.get(k)}


def _run(problem: Problem, truth: str, starts: int, noise_seed: int) -> tuple[Experiment, ModelComparison]:
    exp = simulate_experiment(problem, truth=truth, noise_seed=noise_seed)
    return exp, compare_models(exp.signals, problem, starts=starts)


def reproduce_section(problem: Problem, out_dir: Path, quick: bool = False) -> dict:
    """The ``identification`` entry of ``results.json`` (see :func:`identify_testbed`)."""
    return identify_testbed(problem, out_dir, quick)[0]


def identify_testbed(problem: Problem, out_dir: Path, quick: bool = False, progress=None) -> tuple[dict, FitResult]:
    """Simulate the identification experiment, fit both models, write the fit figure(s).

    Returns the ``identification`` entry of ``results.json``: ``modified`` and ``standard``
    (``params`` in SI, ``rms_n`` in N, ...), ``rms_improvement_pct``, the truth and the
    relative parameter errors (%), and ``bouc_wen_truth`` with both fits under mismatch.
    ``quick`` uses 8 starts instead of the problem's ``[design.identification] starts``. Also
    returns the modified Bingham fit, the damper the later designs are made on. ``progress``
    (a :class:`~studio.report.progress.Progress`) gets a note and a unit per experiment.
    """
    say = progress.note if progress is not None else (lambda msg: print(msg, file=sys.stderr))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    starts = 8 if quick else problem.design.identification.starts
    t0 = time.perf_counter()
    f2 = second_mode_hz(problem)
    say(f"identification: the chirp experiment with the modified Bingham damper as truth, {starts} IPOPT starts")
    exp, cmp = _run(problem, "modified-bingham", starts, noise_seed=0)
    fit_figure(cmp.data, [cmp.modified, cmp.standard], out_dir / FIGURE, mode_hz=f2,
               title="Identification, simulated chirp experiment (truth: modified Bingham, sensor noise)")
    result = cmp.as_dict()
    result["modified"]["relative_error_pct"] = _relative_errors(cmp.modified.params, exp.truth_params)
    result["modified"]["starts"] = [s.as_dict() for s in cmp.modified.starts]
    result.update({
        "truth": {"model": exp.truth_model, "params": {k: exp.truth_params[k] for k in cmp.modified.params}},
        "noise": {**exp.noise.as_dict(), "seed": exp.noise_seed},
        "experiment": {"chirp_hz": [1.0, 10.0], "duration_s": 70.0, "peak_table_acc_m_s2": exp.peak_acc_m_s2,
                       "voltage": "2 Hz sine, 0-5 V", "sample_rate_hz": problem.sensors.sample_rate_hz,
                       "lowpass_hz": problem.sensors.lowpass_hz, "shaker": exp.info["shaker"],
                       "peak_base_velocity_m_s": exp.info["peak_base_velocity_m_s"],
                       "peak_base_drift_m": exp.info["peak_base_drift_m"]},
        "selection": {"min_speed_m_s": cmp.data.info["min_speed_m_s"], "guard_s": cmp.data.info["guard_s"]},
        "second_mode_hz": f2,
        "figure": FIGURE,
        "paper": {"params": dict(paper.DAMPER_PARAMS), "rms_improvement_pct": paper.RMS_IMPROVEMENT_PCT},
    })
    if progress is not None:
        progress.advance()
    say("identification: the same experiment with Spencer's Bouc-Wen damper as truth (model mismatch)")
    _, cmp_bw = _run(problem, "bouc-wen", starts, noise_seed=0)
    fit_figure(cmp_bw.data, [cmp_bw.modified, cmp_bw.standard], out_dir / FIGURE_BOUC_WEN, mode_hz=f2,
               title="Identification, simulated chirp experiment (truth: Bouc-Wen, sensor noise)")
    result["bouc_wen_truth"] = {**cmp_bw.as_dict(), "figure": FIGURE_BOUC_WEN}
    if progress is not None:
        progress.advance()
    result["seconds"] = time.perf_counter() - t0
    return result, cmp.modified
